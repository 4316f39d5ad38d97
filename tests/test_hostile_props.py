"""Property tests of the readers and the CLIs on random content: whatever the bytes
of a CSV, .trc or JSON file and whatever an option's value, a reader returns data that passes
its own checks or raises its one input error, and a console script exits 0, 2 or 3 with at
most one stderr line for an error and never a traceback."""

from __future__ import annotations

import json
import math
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from hostile_util import STEP_CSV, model_dict, motion_csv, trc_text
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from clikit import BadInput, InputFileError, read_columns
from predict.base import load_predictor
from predict.io import read_motion
from stabilizer.session.meta import SessionError, SessionMeta
from sysid.model_file import check_model_dict

SETTINGS = settings(max_examples=60, deadline=None, derandomize=True,
                    suppress_health_check=[HealthCheck.function_scoped_fixture])

cell = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.integers(-10**30, 10**30).map(str),
    st.sampled_from(["", "nan", "NaN", "inf", "-inf", "1e999", "x", "\"1\"", " 2 ", "#", "1,2",
                     "\ufeff", "0x10", "1_000", "١"]),
    st.text(max_size=5),
)
row = st.lists(cell, min_size=0, max_size=5).map(",".join)
csv_text = st.tuples(st.sampled_from(["t,x,y", "\ufefft,x,y", "t,u,y", "x,t", "", "t,x,y,z"]),
                     st.lists(row, max_size=30)).map(lambda hr: "\n".join([hr[0], *hr[1]]))


def _tmp(text: str | bytes, suffix: str) -> Path:
    fd, name = tempfile.mkstemp(suffix=suffix)
    with open(fd, "wb") as fh:
        fh.write(text.encode("utf-8", "surrogatepass") if isinstance(text, str) else text)
    return Path(name)


@SETTINGS
@given(text=csv_text, allow_missing=st.booleans())
def test_read_columns_returns_finite_columns_or_one_input_error(text, allow_missing):
    p = _tmp(text, ".csv")
    try:
        tab = read_columns(p, ("t", "x"), allow_missing=allow_missing, max_rows=20)
    except InputFileError as exc:
        assert "\n" not in str(exc) and str(exc).startswith(str(p))
    else:
        assert len(tab) <= 20
        for c in ("t", "x"):
            v = tab[c]
            assert not np.isinf(v).any()
            assert allow_missing or np.isfinite(v).all()
    finally:
        p.unlink()


@SETTINGS
@given(text=st.one_of(csv_text, st.binary(max_size=200)), trc=st.booleans(),
       marker=st.sampled_from(["centelbow", "wrist", ""]))
def test_read_motion_accepts_only_usable_series(text, trc, marker):
    p = _tmp(text, ".trc" if trc else ".csv")
    try:
        m = read_motion(p, marker or None)
    except BadInput as exc:
        assert "\n" not in str(exc)
    else:
        assert len(m.t_s) >= 2 and np.all(np.diff(m.t_s) > 0) and np.isfinite(m.t_s).all()
        assert np.nanmax(np.abs(m.xy_m)) <= 100.0
    finally:
        p.unlink()


@SETTINGS
@given(rows=st.lists(st.tuples(*[st.floats(-1e4, 1e4)] * 4), min_size=0, max_size=20),
       units=st.sampled_from(["mm", "m", "cm", "in"]),
       marker=st.sampled_from(["centelbow", "wristA", "wrist"]))
def test_read_trc_marker_and_units(rows, units, marker):
    t = np.arange(len(rows)) / 100.0
    data = np.column_stack([t, np.asarray(rows).reshape(-1, 4)[:, :3],
                            np.asarray(rows).reshape(-1, 4)[:, 1:]]) if rows else \
        np.zeros((0, 7))
    p = _tmp(trc_text(("centelbow", "wristA"), data, units), ".trc")
    try:
        m = read_motion(p, marker)
    except BadInput as exc:
        if units == "in":
            assert "unknown units 'in'" in str(exc)
        elif marker == "wrist":
            assert "no marker 'wrist'" in str(exc)
    else:
        assert marker != "wrist" and units != "in"
        scale = {"mm": 1e-3, "m": 1.0, "cm": 1e-2}[units]
        col = 1 if marker == "centelbow" else 4
        np.testing.assert_allclose(m.xy_m[:, 0], np.round(data[:, col], 5) * scale, atol=1e-12)
    finally:
        p.unlink()


json_value = st.recursive(
    st.one_of(st.none(), st.booleans(), st.integers(-10**6, 10**6),
              st.floats(allow_nan=True, allow_infinity=True), st.text(max_size=4)),
    lambda inner: st.one_of(st.lists(inner, max_size=5),
                            st.dictionaries(st.text(max_size=6), inner, max_size=4)),
    max_leaves=12)
MODEL_KEYS = ("num", "den", "delay_s", "poles", "zeros", "horizon_steps", "sample_rate_hz")


@SETTINGS
@given(over=st.dictionaries(st.sampled_from(MODEL_KEYS), json_value, max_size=3))
def test_model_check_accepts_only_stable_proper_models(over):
    d = model_dict(**over)
    try:
        check_model_dict(d)
    except ValueError as exc:
        assert "field" in str(exc)
    else:
        den = np.trim_zeros(np.asarray(d["den"], float), "f")
        assert np.all(np.roots(den).real < 0) and den[-1] != 0
        assert len(np.trim_zeros(np.asarray(d["num"], float), "f")) < len(den)
        assert 0 <= (d.get("delay_s") or 0.0) <= 5.0


@SETTINGS
@given(over=st.dictionaries(st.sampled_from(["rate_hz", "fits", "name", "mean", "levels"]),
                            json_value, max_size=2),
       coefs=st.lists(st.floats(-3, 3), min_size=1, max_size=4))
def test_predictor_file_check(over, coefs):
    from predict.predictors import LinearPredictor

    d = LinearPredictor.from_coefs(coefs, [0.5], 26.0, (1e-6, 1e-6)).to_dict()
    d.update(over)
    try:
        p = load_predictor(json.loads(json.dumps(d)))
    except (ValueError, KeyError, TypeError):
        return
    assert 0 < p.rate_hz <= 1e4 and math.isfinite(p.rate_hz)
    for fit in getattr(p, "fits", {}).values():
        assert fit.coefs.size == 0 or np.abs(np.roots([1.0, *-fit.coefs])).max() < 1


@SETTINGS
@given(over=st.dictionaries(st.sampled_from(["base_tag_id", "ee_tag_id", "format_version",
                                             "frame_width", "tag_size_m", "nominal_rate_hz",
                                             "camera_matrix", "video"]),
                            json_value, max_size=2))
def test_session_json_fields_are_typed(over):
    from hostile_util import SESSION

    d = json.loads((SESSION / "session.json").read_text())
    d.update(over)
    try:
        meta = SessionMeta.from_dict(d)
    except SessionError as exc:
        assert "\n" not in str(exc)
    else:
        for k in ("base_tag_id", "ee_tag_id", "format_version", "frame_width"):
            v = getattr(meta, k)
            assert isinstance(v, int) and not isinstance(v, bool) and v >= 0


# ---------------------------------------------------------------- option values
# Each option test runs a console script on a good input with one option's drawn value. The
# expected outcome follows from the value alone (the oracles below, written from the option's
# documented type and the input's known size): a value the option refuses exits 2 with one
# stderr line naming the option; a value it accepts runs (exit 0, or 3 where the fit itself
# may fail its checks), or exits 2 with the one data limit the value breaks.

option_value = st.one_of(st.floats(allow_nan=True, allow_infinity=True).map(repr),
                         st.integers(-10**12, 10**12).map(str),
                         st.sampled_from(["", "nan", "-0", "1e999", "abc", "1,2", "--force",
                                          " 2 ", "1_0", "0x10", "auto", " NONE "]))


def ints(lo: int, hi: int):
    return st.integers(lo, hi).map(str)


def floats(lo: float, hi: float):
    return st.floats(lo, hi).map(repr)


def option_and_value(near: dict):
    """(option, value): any hostile value, or one near the option's own limits (half each)."""
    return st.sampled_from(sorted(near)).flatmap(
        lambda o: st.tuples(st.just(o), st.one_of(option_value, near[o])))


PREDICT_NEAR = {"--rate": floats(0.5, 140.0), "--order": ints(0, 24), "--horizon": ints(0, 34),
                "--max-order": ints(0, 30), "--split": floats(0.0, 1.0),
                "--max-rows": ints(100, 160)}
SYSID_NEAR = {"--poles": ints(0, 9), "--zeros": ints(-1, 8), "--max-rows": ints(140, 160),
              "--delay": st.one_of(st.sampled_from(["auto", "none", " None "]),
                                   floats(0.0, 0.1)),
              "--max-delay": floats(0.0, 3.2), "--camera-rate": floats(1.0, 100.0),
              "--min-fit": floats(0.99, 1.0)}
OPTION_SETTINGS = settings(max_examples=40, deadline=None, derandomize=True,
                           suppress_health_check=[HealthCheck.function_scoped_fixture])


@dataclass(frozen=True)
class Outcome:
    """Exit codes allowed for a drawn value and the fragment an exit-2 line must hold."""

    codes: frozenset[int]
    says: str = ""


def ok(*codes: int) -> Outcome:
    return Outcome(frozenset(codes or (0,)))


def refused(says: str) -> Outcome:
    return Outcome(frozenset({2}), says)


def as_int(text: str) -> int | None:
    """The integer a click INT option reads from text (Python's int()), or None."""
    try:
        return int(text)
    except ValueError:
        return None


def as_float(text: str) -> float | None:
    """The finite float a FiniteFloat option reads from text, or None (also for nan, inf)."""
    try:
        v = float(text)
    except ValueError:
        return None
    return v if math.isfinite(v) else None


PREDICT_ROWS = 130                      # the motion file: 130 samples at 26 Hz
PREDICT_SPLIT = 0.77                    # predict's default --split
PREDICT_RATE_ROWS = 600                 # --max-rows while --rate is drawn: at most 600 samples


def predict_outcome(option: str, value: str, span_s: float) -> Outcome:
    """What `predict motion.csv OPTION VALUE` must do (predict's MIN_TRAIN = 20 training
    samples, 5 per AR order, default horizon 2 and max order 20)."""
    bad = refused(f"'{option}'")
    if option == "--rate":
        r = as_float(value)
        if r is None or r <= 0:
            return bad
        x = float(span_s) * r + 1e-9       # resampled samples: floor(x) + 1
        if x >= PREDICT_RATE_ROWS:
            return refused("lower --rate")
        n = math.floor(x) + 1
        return refused("training samples") if round(PREDICT_SPLIT * n) < 20 else ok()
    if option == "--split":
        s = as_float(value)
        if s is None or not 0 < s < 1:
            return bad
        cut = round(s * PREDICT_ROWS)
        if cut < 20:
            return refused("training samples")
        return refused("validation samples") if PREDICT_ROWS - cut <= 2 else ok()
    k = as_int(value)
    if k is None or k < 1:
        return bad
    n_train = round(PREDICT_SPLIT * PREDICT_ROWS)             # 100
    if option == "--horizon":
        return refused("more than the horizon") if k >= PREDICT_ROWS - n_train else ok()
    if option == "--order":                # 5 samples per order; AR(p) needs 5p lag rows
        if k > n_train // 5:
            return refused("--order")
        return refused("no usable training data") if k > 16 else ok()
    if option == "--max-rows":
        return refused("--max-rows") if k < PREDICT_ROWS else ok()
    return ok()                            # --max-order: BIC stops at what the data allow


@OPTION_SETTINGS
@given(case=option_and_value(PREDICT_NEAR))
@example(case=("--rate", "1.7976931348623157e+308"))   # span * rate overflows a float
def test_predict_option_values(case, capsys, tmp_path_factory):
    from predict.cli import main

    option, value = case
    path = motion_csv(tmp_path_factory.getbasetemp() / "motion_130.csv", PREDICT_ROWS)
    t = np.loadtxt(path, delimiter=",", skiprows=1)[:, 0]
    want = predict_outcome(option, value, t[-1] - t[0])
    extra = ["--max-gap", "1e6", "--max-rows", str(PREDICT_RATE_ROWS)] \
        if option == "--rate" else []
    code = main([str(path), option, value, *extra, "--json"])
    out, err = capsys.readouterr()
    assert "Traceback" not in err and code in want.codes, (option, value, code, err)
    if code == 2:
        lines = [ln for ln in err.strip().splitlines() if ": warning: " not in ln]
        assert len(lines) == 1 and want.says in lines[0], (option, value, err)
    else:
        got = json.loads(out)
        if option == "--horizon":
            assert got["horizon"] == as_int(value)
        if option == "--split":
            assert got["n_train"] == round(as_float(value) * PREDICT_ROWS)


STEP_ROWS = 150                         # recordings/step_pan_encoder.csv: 2.98 s at 50 Hz
STEP_SPAN_S = 2.98
STEP_FIT = 0.9969                       # its NRMSE fit with 3 poles and no delay


def sysid_outcome(option: str, value: str) -> Outcome:
    """What `sysid step_pan_encoder.csv OPTION VALUE` must do (3 poles, 0 zeros by default)."""
    bad = refused(f"'{option}'")
    if option == "--delay":
        if value.strip().lower() in ("auto", "none"):
            return ok()
        d = as_float(value)
        if d is None or d < 0:
            return bad
        if d >= STEP_SPAN_S:               # refused like --max-delay, or fitted and failed
            return Outcome(frozenset({2, 3}), "--delay")
        return ok() if d <= 0.02 else ok(0, 3)   # a long fixed delay may not fit: exit 3
    if option in ("--poles", "--zeros", "--max-rows"):
        n = as_int(value)
        if option == "--poles":
            if n is None or not 1 <= n <= 8:
                return bad
            return ok() if n <= 3 else ok(0, 3)    # four poles and more over-fit this step
        if option == "--zeros":
            if n is None or not 0 <= n <= 7:
                return bad
            return refused("--zeros") if n >= 3 else ok()
        if n is None or n < 1:
            return bad
        return refused("--max-rows") if n < STEP_ROWS else ok()
    v = as_float(value)
    if option == "--min-fit":
        if v is None or v > 1:
            return bad
        return ok() if v <= STEP_FIT - 5e-4 else ok(3) if v >= STEP_FIT + 5e-4 else ok(0, 3)
    if v is None or v <= 0:
        return bad
    if option == "--max-delay":            # delay estimated: the bound must be inside the record
        if v >= STEP_SPAN_S + 0.01:
            return refused("--max-delay")
        if v < 2e-3:                       # the estimate (0.24 ms) may sit on the bound
            return ok(0, 3)
        return ok() if v < STEP_SPAN_S - 0.01 else ok(0, 2)
    return ok()                            # --camera-rate only sets the horizon


@settings(OPTION_SETTINGS, max_examples=30)
@given(case=option_and_value(SYSID_NEAR))
@example(case=("--delay", "1e18"))           # more delay samples than a C long holds
def test_sysid_option_values(case, capsys):
    from sysid.cli import main

    option, value = case

    want = sysid_outcome(option, value)
    fixed = [] if option in ("--delay", "--max-delay") else ["--delay", "none"]
    code = main([str(STEP_CSV), option, value, *fixed, "--json"])
    out, err = capsys.readouterr()
    assert "Traceback" not in err and code in want.codes, (option, value, code, err)
    if code in (2, 3):
        lines = [ln for ln in err.strip().splitlines() if ": warning: " not in ln]
        assert len(lines) == 1, (option, value, err)
        assert code == 3 or want.says in lines[0], (option, value, err)
    else:
        got = json.loads(out)
        if option == "--poles":
            assert len(got["poles"]) == as_int(value)


@settings(max_examples=25, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(text=csv_text)
def test_sysid_cli_on_random_csv(text, capsys):
    from sysid.cli import main

    p = _tmp(text, ".csv")
    try:
        code = main([str(p)])
    finally:
        p.unlink()
    err = capsys.readouterr().err
    assert code in (0, 2, 3) and "Traceback" not in err
    assert code == 0 or len(err.strip().splitlines()) == 1
