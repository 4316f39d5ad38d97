"""Hostile input to `stabilize`, table-driven and in process like
tests/test_hostile_cli.py: exit code, one stderr line naming the option or file, no traceback,
nothing in the inputs directory changed, appeared or vanished (--force included). Every case
fails before a run starts, so the table stays fast."""

from __future__ import annotations

import pytest
from hostile_util import Case, check_case, make_inputs

T = "stabilize"
RUN = "--duration 2 --camera ideal"
HW = ("--backend dynamixel --duration 1 --camera-device {d}/session/video.mkv "
      "--calibration {d}/session/session.json")  # a video file as the camera


def _c(id_, argv, code=2, says=""):
    return Case(id_, T, tuple(argv.split()), code, says)


CASES = [
    _c("seed-neg", f"{RUN} --seed -1", says="--seed"),
    _c("fit-s-neg", f"{RUN} --fit-s -4", says="--fit-s"),
    _c("fit-s-nan", f"{RUN} --fit-s nan", says="--fit-s"),
    _c("hold-timeout-nan", f"{RUN} --hold-timeout nan", says="--hold-timeout"),
    _c("hold-timeout-0", f"{RUN} --hold-timeout 0", says="--hold-timeout"),
    _c("duration-nan", "--duration nan", says="--duration"),
    _c("duration-1e9", "--duration 1e9", says="--duration"),
    _c("duration-0", "--duration 0", says="--duration"),
    _c("drop-1", f"{RUN} --drop 1", says="--drop"),
    _c("drop-nan", f"{RUN} --drop nan", says="--drop"),
    _c("burst-0", f"{RUN} --burst 0", says="--burst"),
    _c("baud-0", f"{RUN} --baud 0", says="--baud"),
    _c("ids-one", f"{RUN} --ids 1", says="--ids"),
    _c("ids-range", f"{RUN} --ids 1,999", says="--ids"),
    _c("scale-0", f"{RUN} --scale 0", says="--scale"),
    _c("scale-nan", f"{RUN} --scale nan", says="--scale"),
    _c("horizon-neg", f"{RUN} --horizon -1", says="--horizon"),
    _c("horizon-auto-no-model", f"{RUN} --horizon auto", says="--model"),
    _c("mpc-and-preview", f"{RUN} --mpc --preview", says="--mpc"),
    _c("evaluate-no-replay", f"{RUN} --evaluate", says="--replay"),
    _c("predict-bogus", f"{RUN} --predict magic", says="--predict"),
    _c("camera-bogus", "--camera fisheye", says="--camera"),
    # model and predictor files
    _c("model-missing", f"{RUN} --model {{d}}/nope.json", says="nope.json"),
    _c("model-notjson", f"{RUN} --model {{d}}/notjson.json", says="notjson.json"),
    _c("model-list", f"{RUN} --model {{d}}/model_list.json", says="JSON object"),
    _c("model-nan", f"{RUN} --model {{d}}/model_nan.json", says="field den"),
    _c("model-unstable", f"{RUN} --model {{d}}/model_unstable.json", says="unstable"),
    _c("model-zero-a0", f"{RUN} --model {{d}}/model_zero_a0.json", says="A0"),
    _c("model-more-zeros", f"{RUN} --model {{d}}/model_zeros.json", says="zeros"),
    _c("model-neg-delay", f"{RUN} --model {{d}}/model_neg_delay.json", says="delay_s"),
    _c("model-1e9-delay", f"{RUN} --model {{d}}/model_big_delay.json", says="delay_s"),
    _c("pan-model-unstable", f"{RUN} --pan-model {{d}}/model_unstable.json", says="unstable"),
    _c("predictor-missing", f"{RUN} --predictor {{d}}/nope.json", says="nope.json"),
    _c("predictor-unstable", f"{RUN} --predictor {{d}}/pred_unstable.json", says="unstable"),
    _c("predictor-nan", f"{RUN} --predictor {{d}}/pred_nan.json", says="not a finite number"),
    _c("predictor-neg-rate", f"{RUN} --predictor {{d}}/pred_rate.json", says="rate_hz"),
    _c("predictor-format", f"{RUN} --predictor {{d}}/pred_format.json",
       says="not a predictor file"),
    # motion and sessions in
    _c("motion-missing", f"{RUN} --motion {{d}}/nope.csv", says="nope.csv"),
    _c("motion-ms", f"{RUN} --motion {{d}}/motion_ms.csv", says="milliseconds"),
    _c("motion-inf", f"{RUN} --motion {{d}}/motion_inf.csv", says="not finite"),
    _c("motion-trc-marker", f"{RUN} --motion {{d}}/motion.trc:wrist", says="wrist"),
    _c("replay-missing", "--replay {d}/nope", says="nope"),
    _c("replay-not-session", "--replay {d}/adir", says="adir"),
    _c("replay-bool-tags", "--replay {d}/session_booltags", says="base_tag_id"),
    _c("replay-str-version", "--replay {d}/session_strversion", says="format_version"),
    _c("replay-nan-homography", "--replay {d}/session_nanh", says="plane_homography"),
    _c("fit-on-missing", f"{RUN} --fit-on {{d}}/nope.csv", says="nope.csv"),
    # outputs
    _c("record-userdir-force", f"{RUN} --record {{d}}/userdir --force",
       says="not a session directory"),
    _c("record-file-force", f"{RUN} --record {{d}}/existing.csv --force", says="is a file"),
    _c("record-session-noforce", f"{RUN} --record {{d}}/session", says="--force"),
    _c("record-no-parent", f"{RUN} --record {{d}}/no/rec", says="does not exist"),
    _c("log-exists", f"{RUN} --log {{d}}/existing.csv", says="--force"),
    _c("log-dir", f"{RUN} --log {{d}}/adir --force", says="is a directory"),
    _c("log-proc", f"{RUN} --log /proc/log.csv", says="cannot write"),
    _c("plot-exists", f"{RUN} --plot {{d}}/existing.png", says="--force"),
    _c("plot-no-parent", f"{RUN} --plot {{d}}/no/p.png", says="does not exist"),
    # the hardware path
    _c("port-dev-null", f"{HW} --port /dev/null", says="--port /dev/null: cannot open"),
    _c("port-missing", f"{HW} --port /nonexistent/ttyUSB9",
       says="--port /nonexistent/ttyUSB9: cannot open"),
    _c("port-none", "--backend dynamixel --duration 1", says="--port"),
]


@pytest.fixture(scope="module")
def inputs(tmp_path_factory):
    return make_inputs(tmp_path_factory.mktemp("hostile_stabilize"))


@pytest.mark.parametrize("case", CASES, ids=[c.id for c in CASES])
def test_hostile_stabilize_case(case, inputs, capsys):
    check_case(case, inputs, capsys)


def test_stabilize_help_names_the_console_scripts(capsys):
    from stabilizer.app.stabilize_cli import main

    assert main(["--help"]) == 0
    text = capsys.readouterr().out
    assert "python -m" not in text
    assert "Exit codes: 0 ok, 2 bad input" in text and "stabilize-calibrate" in text
