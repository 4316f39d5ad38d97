"""Hostile input over every console script, table-driven and in process: each case
asserts the exit code, exactly one stderr line (with the fragment that makes it actionable),
no traceback, and that nothing in the inputs directory changed, appeared (no leftover or
partial output, no temporary file) or vanished (pre-existing outputs untouched, --force
included)."""

from __future__ import annotations

import pytest
from hostile_util import Case, check_case, make_inputs

S, P, M, C = "sysid", "predict", "sim", "stabilize-calibrate"
STEP = "{d}/step.csv"
MOTION = "{d}/motion.csv"


def _c(id_, cmd, argv, code=2, says=""):
    return Case(id_, cmd, tuple(argv.split()), code, says)


CASES = [
    # ---- sysid: options -------------------------------------------------------------------
    _c("sysid-poles-0", S, f"{STEP} --poles 0", says="--poles"),
    _c("sysid-poles-9", S, f"{STEP} --poles 9", says="--poles"),
    _c("sysid-zeros-ge-poles", S, f"{STEP} --poles 2 --zeros 2", says="--zeros"),
    _c("sysid-zeros-neg", S, f"{STEP} --zeros -1", says="--zeros"),
    _c("sysid-delay-neg", S, f"{STEP} --delay -1", says="--delay"),
    _c("sysid-delay-nan", S, f"{STEP} --delay nan", says="--delay"),
    _c("sysid-delay-word", S, f"{STEP} --delay soon", says="--delay"),
    _c("sysid-max-delay-0", S, f"{STEP} --max-delay 0", says="--max-delay"),
    _c("sysid-max-delay-inf", S, f"{STEP} --max-delay inf", says="--max-delay"),
    _c("sysid-max-delay-long", S, f"{STEP} --max-delay 100", says="--max-delay"),
    _c("sysid-camera-rate-0", S, f"{STEP} --camera-rate 0", says="--camera-rate"),
    _c("sysid-camera-rate-nan", S, f"{STEP} --camera-rate nan", says="--camera-rate"),
    _c("sysid-min-fit-nan", S, f"{STEP} --min-fit nan", says="--min-fit"),
    _c("sysid-min-fit-2", S, f"{STEP} --min-fit 2", says="--min-fit"),
    _c("sysid-max-rows-0", S, f"{STEP} --max-rows 0", says="--max-rows"),
    _c("sysid-max-rows-small", S, f"{STEP} --max-rows 10", says="raise it with --max-rows"),
    _c("sysid-unknown-option", S, f"{STEP} --bogus", says="--bogus"),
    _c("sysid-no-file", S, "", says="FILE"),
    _c("sysid-t-col-missing", S, f"{STEP} --t-col time", says="missing column"),
    # ---- sysid: input files -------------------------------------------------------------------
    _c("sysid-missing-file", S, "{d}/nope.csv", says="no such file"),
    _c("sysid-dir-as-file", S, "{d}/adir", says="directory"),
    _c("sysid-empty", S, "{d}/empty.csv", says="empty file"),
    _c("sysid-binary", S, "{d}/binary.csv", says="UTF-8"),
    _c("sysid-times-ms", S, "{d}/step_ms.csv", says="milliseconds"),
    _c("sysid-times-1e12", S, "{d}/step_1e12.csv", says="not seconds"),
    _c("sysid-huge", S, "{d}/step_huge.csv", says="wrong unit"),
    _c("sysid-flat-u", S, "{d}/step_flat.csv", says="never changes"),
    _c("sysid-short", S, "{d}/step_short.csv", says="need at least"),
    _c("sysid-dup-time", S, "{d}/step_dup.csv", says="strictly increasing"),
    _c("sysid-nan-cell", S, "{d}/step_nan.csv", says="not finite"),
    _c("sysid-motion-file", S, MOTION, says="missing column"),
    # ---- sysid: --dynamics model files ----------------------------------------------------------
    _c("sysid-dyn-missing", S, f"{STEP} --dynamics {{d}}/nope.json", says="no such file"),
    _c("sysid-dyn-notjson", S, f"{STEP} --dynamics {{d}}/notjson.json", says="not JSON"),
    _c("sysid-dyn-list", S, f"{STEP} --dynamics {{d}}/model_list.json", says="JSON object"),
    _c("sysid-dyn-nan", S, f"{STEP} --dynamics {{d}}/model_nan.json", says="field den"),
    _c("sysid-dyn-unstable", S, f"{STEP} --dynamics {{d}}/model_unstable.json",
       says="unstable"),
    _c("sysid-dyn-zero-a0", S, f"{STEP} --dynamics {{d}}/model_zero_a0.json", says="A0"),
    _c("sysid-dyn-more-zeros", S, f"{STEP} --dynamics {{d}}/model_zeros.json",
       says="fewer zeros than poles"),
    _c("sysid-dyn-neg-delay", S, f"{STEP} --dynamics {{d}}/model_neg_delay.json",
       says="delay_s"),
    _c("sysid-dyn-huge-delay", S, f"{STEP} --dynamics {{d}}/model_big_delay.json",
       says="delay_s"),
    _c("sysid-dyn-str", S, f"{STEP} --dynamics {{d}}/model_str.json", says="field den"),
    _c("sysid-dyn-horizon-bool", S, f"{STEP} --dynamics {{d}}/model_horizon.json",
       says="horizon_steps"),
    _c("sysid-dyn-rate", S, f"{STEP} --dynamics {{d}}/model_rate.json",
       says="sample_rate_hz"),
    # ---- sysid: outputs ----------------------------------------------------------------------
    _c("sysid-save-exists", S, f"{STEP} --save {{d}}/existing.json", says="--force"),
    _c("sysid-save-dir-force", S, f"{STEP} --save {{d}}/adir --force", says="is a directory"),
    _c("sysid-save-no-parent", S, f"{STEP} --save {{d}}/no/dir/m.json", says="does not exist"),
    _c("sysid-save-under-file", S, f"{STEP} --save {{d}}/existing.csv/m.json",
       says="not a directory"),
    _c("sysid-save-proc", S, f"{STEP} --save /proc/m.json", says="cannot write"),
    _c("sysid-plot-exists", S, f"{STEP} --plot {{d}}/existing.png", says="--force"),
    _c("sysid-plot-dir", S, f"{STEP} --plot {{d}}/adir --force", says="is a directory"),
    # ---- predict: options -------------------------------------------------------------------
    _c("predict-rate-nan", P, f"{MOTION} --rate nan", says="--rate"),
    _c("predict-rate-inf", P, f"{MOTION} --rate inf", says="--rate"),
    _c("predict-rate-0", P, f"{MOTION} --rate 0", says="--rate"),
    _c("predict-rate-neg", P, f"{MOTION} --rate -26", says="--rate"),
    _c("predict-rate-huge", P, f"{MOTION} --rate 1e9", says="raise it with --max-rows"),
    _c("predict-order-neg", P, f"{MOTION} --order -1", says="--order"),
    _c("predict-order-0", P, f"{MOTION} --order 0", says="--order"),
    _c("predict-order-huge", P, f"{MOTION} --order 1000", says="--order"),
    _c("predict-horizon-0", P, f"{MOTION} --horizon 0", says="--horizon"),
    _c("predict-horizon-word", P, f"{MOTION} -k two", says="--horizon"),
    _c("predict-horizon-huge", P, f"{MOTION} -k 100000", says="horizon"),
    _c("predict-max-order-0", P, f"{MOTION} --max-order 0", says="--max-order"),
    _c("predict-split-0", P, f"{MOTION} --split 0", says="--split"),
    _c("predict-split-1", P, f"{MOTION} --split 1", says="--split"),
    _c("predict-split-nan", P, f"{MOTION} --split nan", says="--split"),
    _c("predict-method-bogus", P, f"{MOTION} --method magic", says="--method"),
    _c("predict-max-rows-small", P, f"{MOTION} --max-rows 50", says="raise it with --max-rows"),
    _c("predict-no-file", P, "", says="FILES"),
    # ---- predict: input files ----------------------------------------------------------------
    _c("predict-missing", P, "{d}/nope.csv", says="no such file"),
    _c("predict-empty", P, "{d}/empty.csv", says="empty file"),
    _c("predict-binary", P, "{d}/binary.csv", says="UTF-8"),
    _c("predict-no-header", P, "{d}/motion_nohead.csv", says="no header"),
    _c("predict-text-cell", P, "{d}/motion_text.csv", says="not a number"),
    _c("predict-missing-col", P, "{d}/noy.csv", says="missing column"),
    _c("predict-inf", P, "{d}/motion_inf.csv", says="not finite"),
    _c("predict-huge", P, "{d}/motion_huge.csv", says="wrong unit"),
    _c("predict-mm", P, "{d}/motion_mm.csv", says="wrong unit"),
    _c("predict-times-ms", P, "{d}/motion_ms.csv", says="milliseconds"),
    _c("predict-times-epoch-ms", P, "{d}/motion_epoch_ms.csv", says="not seconds"),
    _c("predict-times-1e12", P, "{d}/motion_1e12.csv", says="seconds"),
    _c("predict-short", P, "{d}/motion_short.csv", says="need a series"),
    _c("predict-constant", P, "{d}/motion_const.csv", says="constant"),
    _c("predict-dup-time", P, "{d}/motion_dup.csv", says="not increasing"),
    _c("predict-step-file", P, STEP, says="missing column"),
    _c("predict-trc-no-marker", P, "{d}/motion.trc", says="--marker"),
    _c("predict-trc-wrong-marker", P, "{d}/motion.trc --marker wrist", says="no marker 'wrist'"),
    _c("predict-trc-units", P, "{d}/bad_units.trc --marker centelbow", says="units"),
    _c("predict-not-trc", P, "{d}/not.trc --marker centelbow", says="not a .trc"),
    _c("predict-session-no-truth", P, "{d}/adir", says="truth.csv"),
    _c("predict-validate-missing", P, f"{MOTION} --validate {{d}}/nope.csv", says="no such"),
    # ---- predict: outputs --------------------------------------------------------------------
    _c("predict-plot-exists", P, f"{MOTION} --plot {{d}}/existing.png", says="--force"),
    _c("predict-acf-exists", P, f"{MOTION} --acf-plot {{d}}/existing.png", says="--force"),
    _c("predict-save-exists", P, f"{MOTION} --save {{d}}/existing.json", says="--force"),
    _c("predict-save-no-parent", P, f"{MOTION} --save {{d}}/out/nodir/p.json",
       says="does not exist"),
    _c("predict-save-dir", P, f"{MOTION} --save {{d}}/adir --force", says="is a directory"),
    _c("predict-plot-proc", P, f"{MOTION} --plot /proc/p.png", says="cannot write"),
    _c("predict-acf-dir", P, f"{MOTION} --acf-plot {{d}}/adir", says="is a directory"),
    # ---- sim ---------------------------------------------------------------------------------
    _c("sim-no-command", M, "", says="missing command"),
    _c("sim-bogus-command", M, "fly", says="fly"),
    _c("sim-step-duration-nan", M, "step --joint pan -o {d}/s.csv --duration nan",
       says="--duration"),
    _c("sim-step-duration-1e9", M, "step --joint pan -o {d}/s.csv --duration 1e9",
       says="--duration"),
    _c("sim-step-duration-neg", M, "step --joint pan -o {d}/s.csv --duration -1",
       says="--duration"),
    _c("sim-step-seed-neg", M, "step --joint pan -o {d}/s.csv --seed -1", says="--seed"),
    _c("sim-step-amp-nan", M, "step --joint pan -o {d}/s.csv --amplitude nan",
       says="--amplitude"),
    _c("sim-step-amp-0", M, "step --joint pan -o {d}/s.csv --amplitude 0", says="--amplitude"),
    _c("sim-step-joint", M, "step --joint elbow -o {d}/s.csv", says="--joint"),
    _c("sim-step-rate-camera", M, "step --joint pan --sensor camera --rate 50 -o {d}/s.csv",
       says="--rate"),
    _c("sim-step-rate-inf", M, "step --joint pan --rate inf -o {d}/s.csv", says="--rate"),
    _c("sim-step-pv-neg", M, "step --joint pan --profile-velocity -1 -o {d}/s.csv",
       says="--profile-velocity"),
    _c("sim-step-exists", M, "step --joint pan -o {d}/existing.csv", says="--force"),
    _c("sim-step-dir", M, "step --joint pan -o {d}/adir --force", says="is a directory"),
    _c("sim-step-no-parent", M, "step --joint pan -o {d}/no/s.csv", says="does not exist"),
    _c("sim-step-proc", M, "step --joint pan -o /proc/s.csv", says="cannot write"),
    _c("sim-record-userdir-force", M, "record -o {d}/userdir --force --duration 1",
       says="not a session directory"),
    _c("sim-record-file-force", M, "record -o {d}/existing.csv --force --duration 1",
       says="is a file"),
    _c("sim-record-session-noforce", M, "record -o {d}/session --duration 1", says="--force"),
    _c("sim-record-no-parent", M, "record -o {d}/no/sess --duration 1", says="does not exist"),
    _c("sim-record-noise-neg", M, "record -o {d}/r --noise -1", says="--noise"),
    _c("sim-record-step-bad", M, "record -o {d}/r --step elbow:1", says="--step"),
    _c("sim-record-step-nan", M, "record -o {d}/r --step pan:nan", says="--step"),
    _c("sim-record-duration-inf", M, "record -o {d}/r --duration inf", says="--duration"),
    _c("sim-record-motion-missing", M, "record -o {d}/r --motion {d}/nope.csv --duration 1",
       says="nope.csv"),
    _c("sim-emulate-link-no-parent", M, "emulate --link {d}/no/dxl --no-world --duration 1",
       says="does not exist"),
    _c("sim-emulate-link-exists", M, "emulate --link {d}/existing.csv --no-world --duration 1",
       says="--force"),
    _c("sim-emulate-fault-neg", M, "emulate --link {d}/dxl --fault drop:-1", says="T must"),
    _c("sim-emulate-fault-nan", M, "emulate --link {d}/dxl --fault drop:nan", says="T must"),
    _c("sim-emulate-fault-kind", M, "emulate --link {d}/dxl --fault melt:1", says="bad fault"),
    _c("sim-emulate-fault-count", M, "emulate --link {d}/dxl --fault drop:1:0", says="N must"),
    _c("sim-emulate-ticks-range", M, "emulate --link {d}/dxl --start-ticks 1,99999",
       says="--start-ticks"),
    _c("sim-emulate-ticks-neg", M, "emulate --link {d}/dxl --start-ticks -5,2",
       says="--start-ticks"),
    _c("sim-emulate-ticks-count", M, "emulate --link {d}/dxl --start-ticks 1", says="ticks"),
    _c("sim-emulate-ids-range", M, "emulate --link {d}/dxl --no-world --ids 1,300",
       says="--ids"),
    _c("sim-emulate-baud", M, "emulate --link {d}/dxl --baud 12345", says="--baud"),
    _c("sim-emulate-seed", M, "emulate --link {d}/dxl --seed -1", says="--seed"),
    # ---- stabilize-calibrate -----------------------------------------------------------------
    _c("cal-base-id-neg", C, "img.png --tag 0:0,0 --out {d}/c.json --base-id -1",
       says="--base-id"),
    _c("cal-ee-id-word", C, "img.png --tag 0:0,0 --out {d}/c.json --ee-id one", says="--ee-id"),
    _c("cal-tag-size-0", C, "img.png --tag 0:0,0 --out {d}/c.json --tag-size 0",
       says="--tag-size"),
    _c("cal-rate-nan", C, "img.png --tag 0:0,0 --out {d}/c.json --rate nan", says="--rate"),
    _c("cal-tag-bad", C, "img.png --tag zero --out {d}/c.json", says="--tag"),
    _c("cal-tag-nan", C, "img.png --tag 0:nan,0 --out {d}/c.json", says="--tag"),
    _c("cal-tag-neg-id", C, "img.png --tag -3:0,0 --out {d}/c.json", says="--tag"),
    _c("cal-out-exists", C, "img.png --tag 0:0,0 --out {d}/existing.json", says="--force"),
    _c("cal-out-dir", C, "img.png --tag 0:0,0 --out {d}/adir --force", says="is a directory"),
    _c("cal-out-no-parent", C, "img.png --tag 0:0,0 --out {d}/no/c.json", says="does not exist"),
    _c("cal-source-missing", C, "{d}/nope.png --tag 0:0,0 --out {d}/c.json", says="nope.png"),
    _c("cal-source-text", C, "{d}/existing.csv --tag 0:0,0 --out {d}/c.json",
       says="existing.csv"),
    _c("cal-no-tag", C, "img.png --out {d}/c.json", says="--tag"),
]


@pytest.fixture(scope="module")
def inputs(tmp_path_factory):
    return make_inputs(tmp_path_factory.mktemp("hostile"))


@pytest.mark.parametrize("case", CASES, ids=[c.id for c in CASES])
def test_hostile_case(case, inputs, capsys):
    check_case(case, inputs, capsys)


def test_case_table_is_large_and_unique():
    ids = [c.id for c in CASES]
    assert len(ids) == len(set(ids))
    assert len(ids) >= 100
    counts = {cmd: sum(c.command == cmd for c in CASES) for cmd in (S, P, M, C)}
    assert min(counts.values()) >= 10, counts


@pytest.mark.parametrize("argv", [["sysid"], ["predict"], ["sim"], ["sim", "step"],
                                  ["sim", "record"], ["sim", "emulate"],
                                  ["stabilize-calibrate"]], ids=" ".join)
def test_help_lists_exit_codes_and_names_the_console_scripts(argv, capsys):
    from hostile_util import mains

    assert mains()[argv[0]]([*argv[1:], "-h"]) == 0
    text = " ".join(capsys.readouterr().out.split())
    assert "Exit codes: 0 ok, 2 bad input or usage, 3 the computation failed its own checks, " \
           "130 interrupted" in text
    import clikit

    others = set(clikit.COMMANDS) - {argv[0]}
    assert all(f"{name} (" in text for name in others), text
    assert "python -m" not in text
