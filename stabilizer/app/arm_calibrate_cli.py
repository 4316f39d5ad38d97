"""`stabilize-calibrate --arm SESSION`: the arm calibration of a recorded pose sweep, its
report (human table or --json) and the file `stabilize --arm-calibration` reads
(stabilizer.arm.calibration); `stabilize --arm-sweep N`: record such a pose sweep."""

from __future__ import annotations

import json
from pathlib import Path

import click
import numpy as np

import clikit
from stabilizer.arm import calibration as ac
from stabilizer.arm.model import PARAM_NAMES
from stabilizer.arm.pose_sweep import sweep_poses
from stabilizer.interfaces import TrackedSession
from stabilizer.session.meta import SessionError
from sysid.kincal.uncertainty import MC_DRAWS


def track_still(session) -> TrackedSession:
    """Track the tags in the frames a pose sweep held still only (the rest stay NaN): the moves
    are most of a pose sweep's video and tell the calibration nothing."""
    from stabilizer.session.tag_track import track_frames  # AprilTags and OpenCV: when run

    motors = ac.require_motors(session.motors, str(session.path))
    keep = np.array([g is not None for g in ac.still_goals(motors, session.frame_t_s)])
    if not keep.any():
        raise ac.ArmCalibrationError(f"{session.path}: the joints never stood still for "
                                     f"{ac.STILL_S:g} s: not a sweep")
    return track_frames(session, keep)


def calibrate_arm_command(session_path: Path, save_path: Path | None, residual: str,
                          free_params: tuple[str, ...], draws: int | None, seed: int,
                          force: bool, as_json: bool) -> int:
    """Track the pose sweep, calibrate, propagate, report and save."""
    from stabilizer.session.mcap_import import open_session
    from stabilizer.session.tag_track import ReplayError

    save = clikit.check_output(save_path, force, "--save")
    unknown = [n for n in free_params if n not in PARAM_NAMES]
    if unknown:
        raise ac.ArmCalibrationError(f"--free {unknown[0]}: not an arm parameter "
                                     f"({', '.join(PARAM_NAMES)})")
    try:
        session = open_session(session_path)
        tracked = track_still(session)
    except (SessionError, ReplayError) as exc:
        raise ac.ArmCalibrationError(str(exc)) from None
    poses = ac.still_poses(session.motors, tracked, session.truth, str(session_path))
    fixed = tuple(n for n in ac.MEASURED_ON_PART if n not in free_params)
    cal = ac.calibrate_arm(poses, fixed)
    mc = ac.monte_carlo(cal, poses.pan_rad, poses.ext_motor_rad,
                        MC_DRAWS if draws is None else draws, seed)
    out = ac.report(cal, poses, str(session_path), mc)
    if residual == "forest":
        out["residual"] = ac.residual_forest(poses, cal, seed)
    if save is not None:
        clikit.write_atomic(save, json.dumps(out, indent=1))
    if as_json:
        shown = {k: v for k, v in out.items() if k not in ("cov", "residual_cov_m2")}
        if "residual" in shown:
            shown["residual"] = {k: v for k, v in shown["residual"].items()
                                 if k not in ("q", "residual_mm")}
        click.echo(json.dumps(shown))
    else:
        click.echo(human(out, save))
    return 0


def _si(value: float, unit: str) -> str:
    """A parameter in mm or mrad (the pinion radius in mm)."""
    return f"{value * 1e3:+9.3f} {'mrad' if unit == 'rad' else 'mm'}"


def human(r: dict, save: Path | None) -> str:
    """The report as text: parameters with std, identifiability, fit, uncertainty, truth."""
    lines = [f"arm calibration from {r['session']}: {r['n_poses']} still poses "
             f"({r['frames_per_pose']:.1f} frames each), fit RMS {r['fit_rms_mm']:.3f} mm, "
             f"condition number {r['condition_number']:.1f}",
             "parameter              nominal        value          std"]
    for p in r["parameters"]:
        std = "fixed" if p["fixed"] else _si(p["std"], p["unit"]).replace("+", " ")
        lines.append(f"{p['name']:<18} {_si(p['nominal'], p['unit'])} {_si(p['value'], p['unit'])}"
                     f" {std:>14}")
    lines.append(f"identifiable: {', '.join(r['identifiable'])}; fixed: "
                 f"{', '.join(r['unidentifiable']) or 'none'}")
    for c in r["correlations"]:
        lines.append(f"strong correlation {c['a']} ~ {c['b']}: r = {c['r']:+.3f}")
    u = r.get("uncertainty")
    if u:
        lines.append(f"end-effector uncertainty ({u['draws']} draws, seed {u['seed']}), x / y: "
                     f"u {u['u_m'][0] * 1e3:.3f} / {u['u_m'][1] * 1e3:.3f} mm (linearised "
                     f"{u['u_linearised_m'][0] * 1e3:.3f} / {u['u_linearised_m'][1] * 1e3:.3f}),"
                     f" U {u['U_m'][0] * 1e3:.3f} / {u['U_m'][1] * 1e3:.3f} mm at "
                     f"{100 * u['level']:.0f} %; with the fit residual u "
                     f"{u['u_total_m'][0] * 1e3:.3f} / {u['u_total_m'][1] * 1e3:.3f} mm")
    t = r.get("truth")
    if t:
        lines.append(f"truth (simulator): end-effector error nominal {t['nominal_mean_mm']:.3f} "
                     f"mm mean -> calibrated {t['calibrated_mean_mm']:.3f} mm (sweep poses)")
    f = r.get("residual")
    if f:
        lines.append(f"residual forest: RMS {f['residual_rms_mm']:.3f} -> "
                     f"{f['after_forest_rms_mm']:.3f} mm on held-out poses, R^2 "
                     f"{f['test']['r2']:.3f} (not applied by the loop)")
    if save is not None:
        lines.append(f"wrote {save}")
    return "\n".join(lines)


def arm_sweep_command(options, n_poses: int, seed: int, record: Path | None, force: bool,
                      as_json: bool) -> int:
    """`stabilize --arm-sweep N --record DIR`: drive the backend's servos (simulator or real)
    over an N-pose pose sweep (stabilizer.arm.pose_sweep) and record it for --arm."""
    from dataclasses import replace

    from stabilizer.app.backends import BackendError, make_backend
    from stabilizer.arm.pose_sweep import SweepDriver
    from stabilizer.session.writer import SessionWriter, record_frames

    if record is None:
        raise clikit.BadInput("--arm-sweep N needs --record DIR (the session to calibrate from)")
    poses = sweep_poses(n_poses, seed)
    try:
        probe = make_backend(replace(options, duration_s=1.0))
        probe.arm.close()
        driver = SweepDriver(poses, probe.frame_period_s)
        backend = make_backend(replace(options, duration_s=driver.max_duration_s()))
    except BackendError as exc:
        raise clikit.BadInput(str(exc)) from None
    if backend.metadata is None:
        raise clikit.BadInput("this backend cannot record sessions")
    visited: list[int] = []

    def motors_after(frame):
        state = backend.arm.read()
        goal = poses[visited[-1]] if visited else (np.nan, np.nan)
        return goal[0], state.pan_rad, goal[1], state.ext_motor_rad

    truth_at = None
    if backend.base_true_m is not None and backend.ee_true_at is not None:
        def truth_at(t_s):
            return backend.base_true_m(t_s), backend.ee_true_at(t_s)
    try:
        # the writer commits when the sweep ends (the frame source may run on)
        with SessionWriter(record, backend.metadata, force=force) as writer:
            frames = record_frames(backend.frames(), writer, truth_at, motors_after)
            n_frames = sum(1 for _ in driver.drive(frames, backend.arm, visited))
    except SessionError as exc:
        raise clikit.BadInput(str(exc)) from None
    finally:
        backend.arm.close()
    out = {"record": str(record), "poses": n_poses, "visited": len(visited),
           "frames": n_frames, "seed": seed}
    click.echo(json.dumps(out) if as_json else
               f"sweep of {len(visited)}/{n_poses} poses, {n_frames} frames -> {record}; "
               f"calibrate with: stabilize-calibrate --arm {record} --save arm.json")
    if len(visited) < n_poses:
        raise clikit.FailedCheck(f"the camera stopped after {len(visited)} of {n_poses} poses")
    return 0
