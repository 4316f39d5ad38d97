"""Hostile input for kincal, stabilize-export, errmodel and stabilize-sweep (the other
console scripts are in tests/test_hostile_cli.py): each case asserts the exit code, exactly one
stderr line with the fragment that makes it actionable, no traceback, and that nothing in
the inputs directory changed, appeared or vanished (`hostile_util.snapshot`)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from hostile_util import snapshot

REPO = Path(__file__).resolve().parents[1]
SESSION = REPO / "recordings" / "sim_ext_step_camera"
K, X, E, W = "kincal", "stabilize-export", "errmodel", "stabilize-sweep"


def _mains():
    from stabilizer.app.errmodel_cli import main as errmodel
    from stabilizer.app.export_cli import main as export
    from stabilizer.sweep.cli import main as sweep
    from sysid.kincal.cli import main as kincal

    return {K: kincal, X: export, E: errmodel, W: sweep}


@pytest.fixture(scope="module")
def inputs(tmp_path_factory) -> Path:
    d = tmp_path_factory.mktemp("hostile_new")
    rng = np.random.default_rng(0)
    q, xyz_mm = rng.uniform(-2, 2, (60, 6)), rng.uniform(-800, 800, (60, 3))
    header = "q1,q2,q3,q4,q5,q6,x,y,z"
    np.savetxt(d / "mm.csv", np.c_[q, xyz_mm], delimiter=",", header=header, comments="")
    np.savetxt(d / "m.csv", np.c_[q, xyz_mm / 1000], delimiter=",", header=header,
               comments="")
    nan = np.c_[q, xyz_mm]
    nan[5, 7] = np.nan
    np.savetxt(d / "nan.csv", nan, delimiter=",", header=header, comments="")
    np.savetxt(d / "few.csv", np.c_[q, xyz_mm][:5], delimiter=",", header=header, comments="")
    np.savetxt(d / "cols.csv", np.c_[q, xyz_mm][:, :8], delimiter=",",
               header="q1,q2,q3,q4,q5,q6,x,y", comments="")
    (d / "motion.csv").write_text("t,x,y\n0,0,0\n")
    (d / "exist.mcap").write_bytes(b"mine")
    (d / "notsession").mkdir()
    (d / "notsession" / "thesis.txt").write_text("keep me")
    return d


CASES = [
    # kincal: data files, units, options, output paths
    (K, "fit {d}/nope.csv --robot ur10", "cannot read"),
    (K, "fit {d}/motion.csv --robot ur10", "not an ipa measurement file"),
    (K, "fit {d}/motion.csv --robot nosuch", "unknown robot"),
    (K, "fit {d}/motion.csv --format xyz", "--format"),
    (K, "fit {d}/motion.csv --prior -1", "--prior"),
    (K, "fit {d}/motion.csv --seed -1", "--seed"),
    (K, "fit {d}/m.csv --format csv --robot ur10", "metres? expected mm"),
    (K, "fit {d}/nan.csv --format csv --robot ur10", "nan.csv:7: column y is nan"),
    (K, "fit {d}/few.csv --format csv --robot ur10", "too few"),
    (K, "fit {d}/cols.csv --format csv --robot ur10", "missing column(s) z"),
    (K, "fit {d}/mm.csv --format csv --robot ur10 --split bogus:1", "bad split"),
    (K, "fit {d}/mm.csv --format csv --robot ur10 --save /proc/x.json", "cannot write"),
    (K, "mc {d}/nope.json", "not a kincal calibration file"),
    (K, "mc {d}/mm.csv --draws 0", "--draws"),
    (K, "compensate {d}/nope.json {d}/mm.csv -o {d}/j.csv", "not a kincal calibration file"),
    (K, "report {d}/nope.json --plot {d}/x.png", "not a kincal calibration file"),
    # stabilize-export
    (X, "{d}/nope -o {d}/out.mcap", "not a session directory"),
    (X, "{d}/notsession -o {d}/out.mcap", "no session.json"),
    (X, f"{SESSION} -o {{d}}/exist.mcap", "use --force"),
    (X, f"{SESSION} -o {{d}}/nodir/out.mcap", "does not exist"),
    (X, f"{SESSION} -o {{d}}/notsession", "is a directory"),
    (X, f"{SESSION} -o {{d}}/notsession --force", "is a directory"),
    # errmodel
    (E, "train {d}/nope", "not a session directory"),
    (E, "train --bogus", "--bogus"),
    (E, "eval {d}/nope.json {d}/nope", "cannot read"),
    (E, "nist {d}/nope.csv", "cannot read"),
    # stabilize-sweep: every cell is checked by stabilize's own parser before anything runs
    (W, "--predictors magic --seeds 0 --durations 2 -o {d}/s.csv", "--predict"),
    (W, "--seeds -1 -o {d}/s.csv", "--seeds"),
    (W, "--durations nan -o {d}/s.csv", "--duration"),
    (W, "--grid {d}/nope.toml -o {d}/s.csv", "no such file"),
    (W, "--workers 0 -o {d}/s.csv", "--workers"),
]


@pytest.mark.parametrize("cmd,argv,says", CASES, ids=[f"{c}:{a}" for c, a, _ in CASES])
def test_hostile_case_new_commands(cmd, argv, says, inputs, capsys):
    args = argv.replace("{d}", str(inputs)).split()
    before = snapshot(inputs)
    capsys.readouterr()
    code = _mains()[cmd](args)
    _, err = capsys.readouterr()
    lines = err.strip().splitlines()
    assert "Traceback" not in err, err
    assert code == 2, f"exit {code}, stderr {err!r}"
    assert len(lines) == 1, f"stderr has {len(lines)} lines: {err!r}"
    assert says in lines[0], lines[0]
    assert snapshot(inputs) == before, "files changed, appeared or vanished"
