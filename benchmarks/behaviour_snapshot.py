"""Snapshot of the commands' --json outputs, for refactors that must not change behaviour.

    python benchmarks/behaviour_snapshot.py OUT_DIR        # run every command, one JSON per case
    diff -r BEFORE_DIR AFTER_DIR                           # byte-identical except timing fields

Timing fields (wall-clock figures such as ``realtime_factor``) are removed before writing,
so two snapshots of the same behaviour are byte-identical.
"""

from __future__ import annotations

import json
import subprocess
import sys
import tempfile
from pathlib import Path

TIMING_KEYS = {"realtime_factor", "wall_s", "elapsed_s", "fit_time_s", "time_s", "seconds", "bus"}


def _strip(obj):
    if isinstance(obj, dict):
        return {k: _strip(v) for k, v in obj.items() if k not in TIMING_KEYS}
    if isinstance(obj, list):
        return [_strip(v) for v in obj]
    return obj


def _cases(tmp: Path) -> dict[str, list[str]]:
    rec = "recordings"
    cases = {}
    for seed in (0, 1, 2):
        for cam in ("ideal", "render"):
            cases[f"stabilize_compare_{cam}_seed{seed}"] = [
                "stabilize", "--compare", "--json", "--duration", "30",
                "--seed", str(seed), "--camera", cam]
    for name in ("step_pan_encoder", "step_extension_encoder",
                 "step_pan_camera", "step_extension_camera"):
        cases[f"sysid_{name}"] = ["sysid", f"{rec}/{name}.csv", "--json"]
    cases["sysid_ext_encoder_nodelay"] = [
        "sysid", f"{rec}/step_extension_encoder.csv", "--delay", "none", "--json",
        "--save", str(tmp / "ext.json")]
    cases["sysid_ext_camera_dynamics"] = [
        "sysid", f"{rec}/step_extension_camera.csv", "--dynamics", str(tmp / "ext.json"),
        "--camera-rate", "26", "--json"]
    cases["predict_sim_motion_held"] = ["predict", f"{rec}/sim_motion_held", "--json"]
    cases["predict_sim_motion_held_all"] = [
        "predict", f"{rec}/sim_motion_held", "--method", "all", "--json"]
    cases["predict_sim_motion_held_order11"] = [
        "predict", f"{rec}/sim_motion_held", "--order", "11", "--json"]
    cases["stabilize_replay_evaluate"] = [
        "stabilize", "--replay", f"{rec}/sim_motion_held", "--evaluate", "--json"]
    for shaper in ("--preview", "--mpc"):
        cases[f"stabilize_compare{shaper[1:]}"] = [
            "stabilize", "--compare", "--json", "--duration", "15", shaper, "--horizon", "4,6"]
    cases["sim_step_pan_encoder"] = [
        "sim", "step", "--joint", "pan", "--json", "-o", str(tmp / "pan.csv")]
    cases["sim_sweep_as_built"] = [
        "sim", "sweep", "-o", str(tmp / "sweep"), "--poses", "12", "--as-built", "3", "--json"]
    cases["calibrate_arm_sweep"] = [
        "stabilize-calibrate", "--arm", str(tmp / "sweep"), "--json"]
    cases["errmodel_train_linear"] = [
        "errmodel", "train", f"{rec}/sim_motion_held", "--model", "linear", "--json"]
    ipa = Path(__file__).resolve().parents[1] / ".." / "shared" / "data" / "robot_accuracy" / "ipa"
    series_d = ipa / "Series_D" / "measurements_iso_cubes.csv"
    if series_d.exists():
        cases["kincal_fit_series_d"] = [
            "kincal", "fit", str(series_d), "--split", "random:0.5", "--prior", "1", "--json",
            "--save", str(tmp / "cal.json")]
        cases["kincal_mc_series_d"] = [
            "kincal", "mc", str(tmp / "cal.json"), "--poses", str(series_d), "--draws", "2000",
            "--json"]
    return cases


def main(argv: list[str]) -> int:
    out = Path(argv[1])
    out.mkdir(parents=True, exist_ok=True)
    bindir = Path(sys.executable).parent
    with tempfile.TemporaryDirectory() as tmp:
        for name, cmd in _cases(Path(tmp)).items():
            proc = subprocess.run([str(bindir / cmd[0]), *cmd[1:]], capture_output=True,
                                  text=True)
            try:
                body = json.dumps(_strip(json.loads(proc.stdout)), indent=1, sort_keys=True)
            except json.JSONDecodeError:
                body = proc.stdout
            body = body.replace(tmp, "$TMP")  # the temporary directory differs per run
            (out / f"{name}.txt").write_text(f"exit {proc.returncode}\n{body}\n")
            print(f"{name}: exit {proc.returncode}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv))
