"""Property tests of the readers and the CLIs on random content (issue 14): whatever the bytes
of a CSV, .trc or JSON file and whatever an option's value, a reader returns data that passes
its own checks or raises its one input error, and a console script exits 0, 2 or 3 with at
most one stderr line for an error and never a traceback."""

from __future__ import annotations

import json
import math
import tempfile
from pathlib import Path

import numpy as np
from hostile_util import STEP_CSV, model_dict, trc_text
from hypothesis import HealthCheck, given, settings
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


option_value = st.one_of(st.floats(allow_nan=True, allow_infinity=True).map(repr),
                         st.integers(-10**12, 10**12).map(str),
                         st.sampled_from(["", "nan", "-0", "1e999", "abc", "1,2", "--force"]))


@settings(max_examples=40, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(option=st.sampled_from(["--rate", "--order", "--horizon", "--max-order", "--split",
                               "--max-rows"]), value=option_value)
def test_predict_option_values(option, value, capsys):
    from predict.cli import main

    code = main(["/nonexistent/motion.csv", option, value])
    err = capsys.readouterr().err
    assert code == 2 and "Traceback" not in err and len(err.strip().splitlines()) == 1


@settings(max_examples=40, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(option=st.sampled_from(["--poles", "--zeros", "--delay", "--max-delay", "--camera-rate",
                               "--min-fit", "--max-rows"]), value=option_value)
def test_sysid_option_values(option, value, capsys):
    from sysid.cli import main

    code = main([str(STEP_CSV), option, value, "--save", "/nonexistent/dir/m.json"])
    err = capsys.readouterr().err
    assert code == 2 and "Traceback" not in err and len(err.strip().splitlines()) == 1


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
