"""`sim` command line: step tests (`sim step`), recorded camera sessions (`sim record`),
arm-calibration pose sweeps (`sim sweep`, optionally of a seeded as-built arm) and the
emulated Dynamixel bus (`sim emulate`, `sim.emulator_cli`).

Exit codes (docs/design.md, `clikit.errors`): 0 ok, 2 bad input or usage (one line on
stderr), 3 the run finished but failed its own checks (e.g. a servo fault during the run),
130 interrupted.

The simulator itself (pymunk, OpenCV, scipy) is imported inside each command, so `sim --help`
loads only click, numpy and the arm's constants.
"""

from __future__ import annotations

import json
from pathlib import Path

import click
import numpy as np

import clikit
from clikit import BadInput, FailedCheck, FiniteFloat
from sim.emulator_cli import emulate
from stabilizer.arm.joint_maps import PROFILE_VELOCITY_LIMITS
from stabilizer.arm.kinematics import EXT_SPEED_LIMIT_RAD_S, PAN_SPEED_LIMIT_RAD_S
from stabilizer.arm.pose_sweep import FRAMES_PER_POSE, SETTLE_S, SWEEP_PAN_HALF_RAD
from sysid.paper import TABLE2_STEPS

PROG = "sim"
MAX_DURATION_S = 3600.0
"""Longest simulated run a command accepts (an hour of 26 Hz frames is already 94k frames)."""
STEP_AMPLITUDE_RAD = {"pan": TABLE2_STEPS["MX-64"]["step_rad"],
                      "extension": TABLE2_STEPS["MX-28"]["step_rad"]}
"""Default step of `sim step` per joint (rad of the joint's motor): the paper's Table-2 steps,
as in the recorded step tests (recordings/README.md); the extension's is centred in the DoF-3
travel (sim.runs.step_start)."""


def _as_built(seed: int | None):
    """The seeded as-built arm of --as-built SEED (sim.as_built), or None: the drawing's."""
    if seed is None:
        return None
    from sim.as_built import as_built

    return as_built(seed)


as_built_option = click.option(
    "--as-built", "as_built_seed", type=clikit.NON_NEGATIVE_INT, default=None, metavar="SEED",
    help="simulate a seeded as-built arm (horn, tag, pinion and extension-zero errors, "
         "backlash, lens distortion; sim.as_built) instead of the drawing's")


@click.group(PROG, context_settings=clikit.CONTEXT_SETTINGS, epilog=clikit.epilog(PROG),
             help="Simulator of the wearable arm: step tests, recorded camera sessions and "
                  "arm-calibration pose sweeps.")
def cli() -> None:
    pass


@cli.command(help="Step one joint and write the response as a CSV (t,u,y) for sysid.",
             epilog=clikit.epilog(PROG))
@click.option("--joint", type=click.Choice(["pan", "extension"]), required=True)
@click.option("--amplitude", type=FiniteFloat(), default=None,
              help="step size in rad of the joint's motor (default "
                   f"{STEP_AMPLITUDE_RAD['pan']} pan, {STEP_AMPLITUDE_RAD['extension']} "
                   "extension)")
@click.option("--sensor", type=click.Choice(["encoder", "camera"]), default="encoder",
              show_default=True)
@clikit.duration_option(3.0, max_s=MAX_DURATION_S)
@clikit.seed_option()
@click.option("--rate", type=FiniteFloat(0.0, 1000.0, min_open=True), default=None,
              help="encoder only: probe the encoder at this rate (Hz) instead of the 50 Hz bus")
@click.option("--camera", "camera_mode", type=click.Choice(["ideal", "render"]),
              default="ideal", show_default=True,
              help="camera sensor: ideal positions + noise, or rendered frames + AprilTag "
                   "detection")
@click.option("--profile-velocity", type=click.IntRange(0, 32767), default=0, show_default=True,
              help="Dynamixel profile velocity register of the stepped joint (0 = unlimited, "
                   f"as in Table 2; {PROFILE_VELOCITY_LIMITS[0]} / {PROFILE_VELOCITY_LIMITS[1]} "
                   f"= the paper's {PAN_SPEED_LIMIT_RAD_S} / {EXT_SPEED_LIMIT_RAD_S} rad/s)")
@click.option("-o", "--output", type=click.Path(path_type=Path), required=True,
              help="CSV file to write")
@clikit.force_option
@clikit.json_option
def step(joint, amplitude, sensor, duration_s, seed, rate, camera_mode, profile_velocity,
         output, force, as_json):
    from sim.runs import STEP_TIME_S, run_step
    from stabilizer.session.csv_table import format_csv

    amplitude = amplitude if amplitude is not None else STEP_AMPLITUDE_RAD[joint]
    if amplitude == 0:
        raise BadInput("--amplitude must be non-zero")
    if rate is not None and sensor != "encoder":
        raise BadInput("--rate needs --sensor encoder")
    clikit.check_output(output, force, "--output")
    pv = (profile_velocity, 0) if joint == "pan" else (0, profile_velocity)
    try:
        run = run_step(joint, amplitude, sensor, duration_s, seed, rate, camera_mode, pv)
    except ValueError as exc:
        raise BadInput(str(exc)) from None
    head = (f"# sim step --joint {joint} --amplitude {amplitude:g} --sensor {sensor} "
            f"--duration {duration_s:g} --seed {seed}"
            + (f" --rate {rate:g}" if rate else "")
            + (f" --camera {camera_mode}" if sensor == "camera" else "")
            + (f" --profile-velocity {profile_velocity}" if profile_velocity else "")
            + "\n# u: goal, y: measured, rad of the joint motor relative to the start pose; "
              f"step at {STEP_TIME_S:g} s; y "
            + ("from the encoder" if sensor == "encoder" else
               "from the camera through IK, stamped at frame delivery") + "\n")
    text = head + format_csv(("t", "u", "y"), np.column_stack([run.t_s, run.u, run.y]),
                             "%.6f")
    clikit.write_atomic(output, text)
    summary = {"output": str(output), "joint": joint, "sensor": sensor, "amplitude": amplitude,
               "rows": int(len(run.t_s)), "duration_s": duration_s, "seed": seed,
               "final_y": float(run.y[-1]), "peak_y": float(np.max(run.y * np.sign(amplitude))
                                                            * np.sign(amplitude))}
    if as_json:
        click.echo(json.dumps(summary))
    else:
        for k, v in summary.items():
            click.echo(f"{k:12s} {v}")


@cli.command(help="Record a camera session (video, frames.csv, truth.csv, motors.csv, "
                  "session.json).", epilog=clikit.epilog(PROG))
@click.option("-o", "--output", type=click.Path(path_type=Path), required=True,
              help="session directory to create")
@clikit.duration_option(60.0, max_s=MAX_DURATION_S)
@click.option("--motion", default="ar", show_default=True,
              help="ar | sines | none | FILE.csv (t,x,y) | FILE.trc:MARKER | session dir")
@click.option("--hold-motors", is_flag=True, help="torque on, holding the start pose "
                                                  "(default: torque off)")
@click.option("--step", "step_spec", default=None, metavar="JOINT:RAD",
              help="instead: a step test at 0.5 s, e.g. extension:1.0 (motors on)")
@clikit.seed_option()
@click.option("--no-blur", is_flag=True, help="render without motion blur")
@click.option("--noise", type=FiniteFloat(0.0, 50.0), default=2.0, show_default=True,
              help="sensor noise, grey levels (std)")
@as_built_option
@clikit.force_option
@clikit.json_option
def record(output, duration_s, motion, hold_motors, step_spec, seed, no_blur, noise,
           as_built_seed, force, as_json):

    from predict.motion import MotionError
    from sim.backend import SimConfig
    from sim.runs import JOINTS, record_session
    from stabilizer.session.meta import SessionError
    from stabilizer.session.writer import check_session_output

    step = None
    if step_spec is not None:
        joint, _, amp = step_spec.partition(":")
        try:
            step = (joint, float(amp))
        except ValueError:
            raise BadInput(f"--step must be JOINT:RAD, got {step_spec!r}") from None
        if not np.isfinite(step[1]):
            raise BadInput(f"--step amplitude must be a finite number, got {amp!r}")
        if joint not in JOINTS:
            raise BadInput(f"--step joint must be one of {JOINTS}, got {joint!r}")
    check_session_output(output, force, "--output")
    try:
        cfg = SimConfig(motion=motion, seed=seed, camera="render", duration_s=duration_s,
                        blur=not no_blur, noise_grey=noise, as_built=_as_built(as_built_seed))
        bar = clikit.progress_bar(round(duration_s, 1), None, "sim s")
        with bar:
            sim = record_session(output, cfg, hold_motors, step, force,
                                 lambda t: bar.update(round(t, 1) - bar.n))
    except (MotionError, SessionError, ValueError) as exc:
        raise BadInput(str(exc)) from None
    if sim.motion.end_s < duration_s:
        click.echo(f"sim: warning: motion {sim.motion.source} ends at {sim.motion.end_s:.2f} s; "
                   "the base holds its last position after that", err=True)
    faults = sorted({s.fault for s in sim.bus_log if s.fault})
    summary = {"output": str(output), "frames": len(sim.camera.capture_t_s),
               "duration_s": duration_s, "motion": sim.motion.source, "seed": seed,
               "size_bytes": sum(p.stat().st_size for p in output.iterdir()),
               "faults": faults}
    _report(summary, faults, "the run", as_json)


def _report(summary: dict, faults: list, during: str, as_json: bool) -> None:
    """Print a recording's summary (JSON or one key a line); a servo fault fails the check."""
    if as_json:
        click.echo(json.dumps(summary))
    else:
        for k, v in summary.items():
            click.echo(f"{k:12s} {v}")
    if faults:
        raise FailedCheck(f"servo fault during {during}: {faults[0]}")


@cli.command(help="Record an arm-calibration pose sweep: the servos visit a seeded grid of "
                  "pan / extension poses and hold each while the camera records (for "
                  "stabilize-calibrate --arm).", epilog=clikit.epilog(PROG))
@click.option("-o", "--output", "--record", "output", type=click.Path(path_type=Path),
              required=True, help="session directory to create")
@click.option("--poses", "n_poses", type=click.IntRange(1, 2000), default=40, show_default=True,
              help=f"number of poses (Latin hypercube over pan +/-{SWEEP_PAN_HALF_RAD} rad and "
                   "the extension)")
@as_built_option
@clikit.seed_option()
@click.option("--settle", "settle_s", type=FiniteFloat(0.25, 10.0), default=SETTLE_S,
              show_default=True, help="seconds each pose is held after the encoders reach it, "
                                      "before its frames count")
@click.option("--frames-per-pose", type=click.IntRange(2, 100), default=FRAMES_PER_POSE,
              show_default=True,
              help="frames kept per pose")
@click.option("--noise", type=FiniteFloat(0.0, 50.0), default=2.0, show_default=True,
              help="sensor noise, grey levels (std)")
@clikit.force_option
@clikit.json_option
def sweep(output, n_poses, as_built_seed, seed, settle_s, frames_per_pose, noise, force,
          as_json):

    from sim.backend import SimConfig
    from sim.runs import record_pose_sweep
    from stabilizer.arm.pose_sweep import SweepDriver, sweep_poses
    from stabilizer.session.meta import SessionError
    from stabilizer.session.writer import check_session_output

    check_session_output(output, force, "--output")
    poses = sweep_poses(n_poses, seed)
    cfg = SimConfig(motion="none", seed=seed, camera="render", blur=False, noise_grey=noise,
                    as_built=_as_built(as_built_seed))
    driver = SweepDriver(poses, 1.0 / cfg.camera_rate_hz, settle_s, frames_per_pose)
    bar = clikit.progress_bar(n_poses, None, "pose")
    try:
        with bar:
            sim = record_pose_sweep(output, cfg, driver, force,
                                    lambda k: bar.update(k - bar.n))
    except (SessionError, ValueError) as exc:
        raise BadInput(str(exc)) from None
    faults = sorted({s.fault for s in sim.bus_log if s.fault})
    summary = {"output": str(output), "poses": n_poses, "frames": len(sim.camera.capture_t_s),
               "duration_s": round(sim.t_s, 3), "seed": seed, "as_built": as_built_seed,
               "faults": faults}
    _report(summary, faults, "the pose sweep", as_json)


cli.add_command(emulate)


def main(argv: list[str] | None = None) -> int:
    """Console entry point (`sim`): the exit code under the CLI contract (clikit)."""
    return clikit.run(cli, argv, PROG)


if __name__ == "__main__":
    raise SystemExit(main())
