"""Shared fixtures of the hostile-input suite: a directory of valid and broken
inputs, a snapshot of a directory tree, and one in-process run of a console script that
checks the CLI contract (exit code, one stderr line, no traceback, nothing written)."""

from __future__ import annotations

import hashlib
import json
import shutil
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
STEP_CSV = REPO / "recordings" / "step_pan_encoder.csv"
SESSION = REPO / "recordings" / "sim_motion_held"


def snapshot(root: Path) -> dict[str, str]:
    """Relative path -> content hash (files), "dir" (directories), "link" (symlinks)."""
    out = {}
    for p in sorted(root.rglob("*")):
        rel = str(p.relative_to(root))
        if p.is_symlink():
            out[rel] = "link"
        elif p.is_dir():
            out[rel] = "dir"
        else:
            out[rel] = hashlib.sha1(p.read_bytes()).hexdigest()
    return out


def _motion_rows(n: int, rate_hz: float, seed: int = 0) -> np.ndarray:
    """(n, 3) t, x, y of a smooth random base motion (m) at rate_hz."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) / rate_hz
    xy = np.cumsum(np.cumsum(rng.normal(0, 2e-4, (n, 2)), axis=0), axis=0) * 0.1
    return np.column_stack([t, 0.3 + xy[:, 0], 0.1 + xy[:, 1]])


def _csv(path: Path, header: str, rows: np.ndarray, fmt: str = "%.6f") -> Path:
    np.savetxt(path, rows, fmt=fmt, delimiter=",", header=header, comments="")
    return path


def motion_csv(path: Path, n: int, rate_hz: float = 26.0) -> Path:
    """A valid motion CSV (t,x,y in s and m) of n samples of a smooth random motion."""
    return _csv(path, "t,x,y", _motion_rows(n, rate_hz))


def trc_text(markers: tuple[str, ...], rows: np.ndarray, units: str = "mm") -> str:
    """An OpenSim .trc file: rows (t, x, y, z per marker), 100 Hz."""
    head = ["PathFileType\t4\t(X/Y/Z)\tmotion.trc",
            "DataRate\tCameraRate\tNumFrames\tNumMarkers\tUnits\tOrigDataRate",
            f"100\t100\t{len(rows)}\t{len(markers)}\t{units}\t100",
            "Frame#\tTime\t" + "\t\t\t".join(markers) + "\t\t",
            "\t\t" + "\t".join(f"X{i}\tY{i}\tZ{i}" for i in range(1, len(markers) + 1)),
            ""]
    body = ["\t".join([str(i + 1)] + [f"{v:.5f}" for v in r]) for i, r in enumerate(rows)]
    return "\n".join(head + body) + "\n"


def model_dict(**over) -> dict:
    """A valid sysid model file (the paper's Table 2 MX-28 loop shape), fields overridden."""
    d = {"format": "sysid-model/1", "num": [3000.0], "den": [1.0, 60.0, 1000.0, 3000.0],
         "delay_s": 0.1, "fit_nrmse": 0.95, "sample_rate_hz": 50.0, "camera_rate_hz": 26.0,
         "horizon_steps": 3, "step_info": {}}
    d.update(over)
    return d


def make_inputs(d: Path) -> Path:
    """Write every input the hostile cases name into d; return d."""
    d.mkdir(parents=True, exist_ok=True)
    shutil.copy(STEP_CSV, d / "step.csv")
    shutil.copytree(SESSION, d / "session")
    m = _motion_rows(400, 26.0)
    _csv(d / "motion.csv", "t,x,y", m)
    (d / "motion_bom.csv").write_bytes(b"\xef\xbb\xbf" + (d / "motion.csv").read_bytes())
    _csv(d / "motion_inf.csv", "t,x,y", m)
    text = (d / "motion_inf.csv").read_text().splitlines()
    text[5] = "0.153846,inf,0.1"
    (d / "motion_inf.csv").write_text("\n".join(text) + "\n")
    _csv(d / "motion_huge.csv", "t,x,y", m * [1, 1e300, 1])
    _csv(d / "motion_mm.csv", "t,x,y", m * [1, 1000, 1000])
    _csv(d / "motion_ms.csv", "t,x,y", m * [1000, 1, 1])
    _csv(d / "motion_epoch_ms.csv", "t,x,y", m + [1.7e12, 0, 0])
    _csv(d / "motion_1e12.csv", "t,x,y", m * [1e12, 1, 1], "%.6g")
    _csv(d / "motion_short.csv", "t,x,y", m[:1])
    _csv(d / "motion_const.csv", "t,x,y", m * [1, 0, 1])
    (d / "motion_dup.csv").write_text("t,x,y\n0,0,0\n0,1,1\n1,2,2\n")
    (d / "motion_nohead.csv").write_text("0,0,0\n1,1,1\n")
    (d / "motion_text.csv").write_text("t,x,y\n0,a,b\n")
    (d / "empty.csv").write_text("")
    (d / "binary.csv").write_bytes(bytes(range(256)) * 4)
    (d / "noy.csv").write_text("t,x\n0,1\n1,2\n")
    rows = np.column_stack([m[:, 0], m[:, 1] * 1e3, np.zeros(len(m)), m[:, 2] * 1e3,
                            m[:, 1] * 1e3, np.ones(len(m)), m[:, 2] * 1e3])
    (d / "motion.trc").write_text(trc_text(("centelbow", "wristA"), rows))
    (d / "bad_units.trc").write_text(trc_text(("centelbow",), rows[:, :4], units="furlong"))
    (d / "not.trc").write_text("hello\n")
    step = np.loadtxt(STEP_CSV, delimiter=",", comments="#", skiprows=3)
    _csv(d / "step_ms.csv", "t,u,y", step * [1000, 1, 1])
    _csv(d / "step_1e12.csv", "t,u,y", step + [1e12, 0, 0], "%.6f")
    _csv(d / "step_huge.csv", "t,u,y", step * [1, 1, 1e300], "%.6g")
    _csv(d / "step_flat.csv", "t,u,y", step * [1, 0, 1])
    _csv(d / "step_short.csv", "t,u,y", step[:5])
    sb = step.copy()
    sb[10, 0] = sb[9, 0]
    _csv(d / "step_dup.csv", "t,u,y", sb)
    sn = (d / "step.csv").read_text().splitlines()
    sn[10] = "0.14,nan,0"
    (d / "step_nan.csv").write_text("\n".join(sn) + "\n")
    models = {
        "model_ok": model_dict(),
        "model_nan": model_dict(den=[1.0, float("nan"), 1000.0, 3000.0]),
        "model_unstable": model_dict(den=[1.0, -60.0, 1000.0, 3000.0]),
        "model_zero_a0": model_dict(den=[1.0, 60.0, 1000.0, 0.0]),
        "model_zeros": model_dict(num=[1.0, 2.0, 3.0, 4.0, 5.0]),
        "model_neg_delay": model_dict(delay_s=-0.1),
        "model_big_delay": model_dict(delay_s=1e9),
        "model_str": model_dict(den="abc"),
        "model_horizon": model_dict(horizon_steps=True),
        "model_rate": model_dict(sample_rate_hz=-5.0),
    }
    for name, m_d in models.items():
        (d / f"{name}.json").write_text(json.dumps(m_d))
    (d / "model_list.json").write_text("[1, 2]")
    (d / "notjson.json").write_text("{nope")
    from predict.predictors import LinearPredictor

    ar = LinearPredictor.from_coefs([1.5, -0.6], [0.9], 26.0, (1e-6, 1e-6)).to_dict()
    (d / "pred_ok.json").write_text(json.dumps(ar))
    bad = json.loads(json.dumps(ar))
    bad["fits"]["x"]["coefs"] = [1.2, 0.3]
    (d / "pred_unstable.json").write_text(json.dumps(bad))
    (d / "pred_nan.json").write_text(json.dumps(ar).replace("1.5", "NaN", 1))
    (d / "pred_rate.json").write_text(json.dumps({**ar, "rate_hz": -26.0}))
    (d / "pred_format.json").write_text(json.dumps({"format": "nope"}))
    for name, over in (("session_booltags", {"base_tag_id": True, "ee_tag_id": False}),
                       ("session_strversion", {"format_version": "1"}),
                       ("session_nanh", {"plane_homography_px_to_m": [[1, 0, 0], [0, 1, 0],
                                                                      [0, 0, None]]})):
        shutil.copytree(SESSION, d / name)
        js = json.loads((d / name / "session.json").read_text())
        js.update(over)
        (d / name / "session.json").write_text(json.dumps(js))
    (d / "existing.json").write_text("precious\n")
    (d / "existing.png").write_bytes(b"precious png")
    (d / "existing.csv").write_text("precious,csv\n")
    (d / "adir").mkdir()
    (d / "userdir").mkdir()
    (d / "userdir" / "thesis.txt").write_text("four years of work\n")
    return d


@dataclass(frozen=True)
class Case:
    """One hostile invocation: command, argv ({d} = the inputs directory), expected exit code
    and a fragment its one stderr line must hold."""

    id: str
    command: str
    argv: tuple[str, ...]
    code: int
    says: str = ""


def mains() -> dict[str, Callable[[list[str]], int]]:
    """In-process entry points of the console scripts."""
    from predict.cli import main as predict
    from sim.cli import main as sim
    from stabilizer.app.calibrate_cli import main as calibrate
    from stabilizer.app.stabilize_cli import main as stabilize
    from sysid.cli import main as sysid

    return {"sysid": sysid, "predict": predict, "sim": sim, "stabilize-calibrate": calibrate,
            "stabilize": stabilize}


def check_case(case: Case, d: Path, capsys) -> str:
    """Run one case in process; assert the contract; return the stderr line."""
    argv = [a.replace("{d}", str(d)) for a in case.argv]
    before = snapshot(d)
    capsys.readouterr()
    code = mains()[case.command](argv)
    out, err = capsys.readouterr()
    lines = err.strip().splitlines()
    assert "Traceback" not in err, err
    assert code == case.code, f"exit {code}, stderr {err!r}"
    assert len(lines) == 1, f"stderr has {len(lines)} lines: {err!r}"
    assert case.says in lines[0], lines[0]
    assert snapshot(d) == before, "files changed, appeared or vanished"
    return lines[0]
