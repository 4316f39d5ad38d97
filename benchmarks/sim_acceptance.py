"""Acceptance figures of the simulator, printed with their targets:

1. Table 2 from `sim step --sensor encoder` (python-control step_info on a 1 kHz encoder
   probe, on the unquantised shaft probe, and of the SRIVC model sysid fits to the 50 Hz
   bus record, whose -3 dB bandwidth is compared too);
2. tau_d and horizon from `sysid` on `sim step --sensor camera` (extension, 10 seeds) with
   the dynamics held from the encoder fit;
3. pupil-apriltags on a blur-free rendered session: frames with both tags, median plane
   error against truth.csv;
4. determinism: truth.csv / frames.csv of two `sim record` runs with one seed.

    python benchmarks/sim_acceptance.py [--seeds 10] [--session-s 60] [--json]
"""

from __future__ import annotations

import json
import sys
import tempfile
from pathlib import Path

import click
import control
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from predict.paper import PAPER_RATE_HZ  # noqa: E402
from sim.backend import SimConfig  # noqa: E402
from sim.cli import STEP_AMPLITUDE_RAD as AMPLITUDE  # noqa: E402
from sim.runs import STEP_TIME_S, record_session, run_step  # noqa: E402
from stabilizer.session.reader import read_session  # noqa: E402
from stabilizer.vision.homography import apply_homography  # noqa: E402
from stabilizer.vision.tracker import SafeDetector  # noqa: E402
from sysid.paper import STEP_INFO_FIELDS, TABLE2_STEPS, TAU_D_S  # noqa: E402

TABLE2 = {joint: dict(zip(("rise", "settling", "overshoot", "peak", "bw"),
                          (TABLE2_STEPS[servo][k] for k in STEP_INFO_FIELDS)))
          for joint, servo in (("pan", "MX-64"), ("extension", "MX-28"))}
"""The paper's Table 2 step characteristics (s, %, Hz) the simulated servos must reproduce."""


def _info(t, y, amp):
    after = t >= STEP_TIME_S
    i = control.step_info(y[after] / amp, t[after] - STEP_TIME_S)
    return dict(rise=i["RiseTime"], settling=i["SettlingTime"], overshoot=i["Overshoot"],
                peak=i["PeakTime"])


def table2() -> dict:
    from sysid.identification import identify

    out = {}
    for joint, amp in AMPLITUDE.items():
        fine = run_step(joint, amp, "encoder", 3.0, 0, rate_hz=1000)
        bus = run_step(joint, amp, "encoder", 3.0, 0)
        model = identify(bus.t_s, bus.u, bus.y, delay=None)
        si = model.step_info
        out[joint] = {"encoder_1khz": _info(fine.t_s, fine.y, amp),
                      "shaft_1khz": _info(fine.t_s, fine.y_shaft, amp),
                      "srivc_model": dict(rise=si.rise_time_s, settling=si.settling_time_s,
                                          overshoot=si.overshoot_pct, peak=si.peak_time_s,
                                          bw=si.bandwidth_hz, fit=model.fit_nrmse),
                      "model": model}
    return out


def delays(seeds: int, models: dict) -> list[dict]:
    from sysid.identification import identify

    rows = []
    for seed in range(seeds):
        cam = run_step("extension", AMPLITUDE["extension"], "camera", 3.0, seed)
        m = identify(cam.t_s, cam.u, cam.y, dynamics=models["extension"],
                     camera_rate_hz=PAPER_RATE_HZ)
        rows.append({"seed": seed, "tau_d_ms": 1e3 * m.delay_s, "horizon": m.horizon_steps,
                     "fit": m.fit_nrmse})
    return rows


def detection(duration_s: float, seed: int) -> dict:

    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "s"
        record_session(out, SimConfig(seed=seed, duration_s=duration_s, blur=False),
                       hold_motors=True, step=None, force=False)
        s = read_session(out)
        h = s.meta.homography()
        det = SafeDetector(families="tag36h11")
        both, errs = 0, []
        ids = (s.meta.base_tag_id, s.meta.ee_tag_id)
        for f in s.frames():
            found = {d.tag_id: apply_homography(h, d.center - 0.5)[0] for d in det.detect(f.image)}
            both += all(i in found for i in ids)
            truth = [(s.truth["base_x"][f.index], s.truth["base_y"][f.index]),
                     (s.truth["ee_x"][f.index], s.truth["ee_y"][f.index])]
            errs += [np.hypot(*(found[i] - np.array(p))) for i, p in zip(ids, truth, strict=True)
                     if i in found]
        return {"frames": len(s.frame_t_s), "both_found": both,
                "median_err_mm": 1e3 * float(np.median(errs)),
                "p95_err_mm": 1e3 * float(np.percentile(errs, 95))}


def determinism(seed: int) -> bool:
    with tempfile.TemporaryDirectory() as tmp:
        paths = [Path(tmp) / n for n in ("a", "b")]
        for p in paths:
            record_session(p, SimConfig(seed=seed, duration_s=5.0), hold_motors=True,
                           step=None, force=False)
        return all((paths[0] / n).read_bytes() == (paths[1] / n).read_bytes()
                   for n in ("truth.csv", "frames.csv"))


@click.command()
@click.option("--seeds", type=int, default=10, show_default=True)
@click.option("--session-s", type=float, default=60.0, show_default=True)
@click.option("--json", "as_json", is_flag=True)
def main(seeds, session_s, as_json):
    t2 = table2()
    models = {j: r.pop("model") for j, r in t2.items()}
    dl = delays(seeds, models)
    det = detection(session_s, seed=1)
    same = determinism(seed=2)
    result = {"table2": t2, "delays": dl, "detection": det, "deterministic": same}
    if as_json:
        click.echo(json.dumps(result))
        return
    for joint, r in t2.items():
        ref = TABLE2[joint]
        click.echo(f"\n{joint} step {AMPLITUDE[joint]} rad (Table 2 | error)")
        click.echo(f"{'measure':14s} " + " ".join(f"{k:>16s}" for k in ref))
        click.echo(f"{'Table 2':14s} " + " ".join(f"{v:16.3f}" for v in ref.values()))
        for name, vals in r.items():
            cells = []
            for k, v in ref.items():
                if k not in vals:
                    cells.append(f"{'-':>16s}")
                elif k == "overshoot":
                    cells.append(f"{vals[k]:8.3f} {vals[k] - v:+6.2f}pp")
                else:
                    cells.append(f"{vals[k]:8.3f} {100 * (vals[k] / v - 1):+6.1f}%")
            click.echo(f"{name:14s} " + " ".join(cells))
    taus = np.array([d["tau_d_ms"] for d in dl])
    paper_ms = 1e3 * TAU_D_S
    ok = sum(abs(d["tau_d_ms"] - paper_ms) <= 8 and d["horizon"] == 2 for d in dl)
    click.echo(f"\ncamera extension step, sysid --dynamics (encoder fit): tau_d per seed (ms) "
               f"{np.round(taus, 2).tolist()}")
    click.echo(f"median {np.median(taus):.2f} ms; within 8 ms of {paper_ms:.2f} with horizon 2: "
               f"{ok}/{len(dl)} seeds (target >= 9/10)")
    click.echo(f"\ndetection, {session_s:g} s blur-free session: both tags in "
               f"{det['both_found']}/{det['frames']} frames; plane error median "
               f"{det['median_err_mm']:.3f} mm, p95 {det['p95_err_mm']:.3f} mm (target 1 mm)")
    click.echo(f"same seed -> identical truth.csv and frames.csv: {same}")


if __name__ == "__main__":
    main()
