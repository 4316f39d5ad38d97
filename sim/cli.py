"""`sim` command line: step tests (`sim step`) and recorded camera sessions (`sim record`).

Exit codes (DESIGN.md): 0 ok, 2 bad input or usage (one line on stderr), 3 the run finished
but failed its own checks (e.g. a servo fault during the run).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import click
import numpy as np

from sim.emulator_cli import emulate

EXIT_BAD_INPUT = 2
EXIT_FAILED_CHECK = 3


class BadInput(click.ClickException):
    exit_code = EXIT_BAD_INPUT


def _refuse_existing(path: Path, force: bool) -> None:
    if path.exists() and not force:
        raise BadInput(f"{path} exists; use --force to overwrite")


@click.group(help="Simulator of the wearable arm: step tests and recorded camera sessions.")
def cli() -> None:
    pass


@cli.command(help="Step one joint and write the response as a CSV (t,u,y) for sysid.")
@click.option("--joint", type=click.Choice(["pan", "extension"]), required=True)
@click.option("--amplitude", type=float, default=None,
              help="step size in rad of the joint's motor (default 0.2 pan, 1.0 extension)")
@click.option("--sensor", type=click.Choice(["encoder", "camera"]), default="encoder",
              show_default=True)
@click.option("--duration", type=float, default=3.0, show_default=True, help="seconds")
@click.option("--seed", type=int, default=0, show_default=True)
@click.option("--rate", type=float, default=None,
              help="encoder only: probe the encoder at this rate (Hz) instead of the 50 Hz bus")
@click.option("--camera", "camera_mode", type=click.Choice(["ideal", "render"]),
              default="ideal", show_default=True,
              help="camera sensor: ideal positions + noise, or rendered frames + AprilTag "
                   "detection")
@click.option("--profile-velocity", type=int, default=0, show_default=True,
              help="Dynamixel profile velocity register of the stepped joint (0 = unlimited, "
                   "as in Table 2; 46 / 125 = the paper's 1.1 / 3.0 rad/s)")
@click.option("-o", "--output", type=click.Path(path_type=Path), required=True)
@click.option("--force", is_flag=True, help="overwrite an existing output file")
@click.option("--json", "as_json", is_flag=True, help="one JSON object on stdout")
def step(joint, amplitude, sensor, duration, seed, rate, camera_mode, profile_velocity, output,
         force, as_json):
    from sim.runs import run_step
    from stabilizer.csv_table import format_csv

    amplitude = amplitude if amplitude is not None else (0.2 if joint == "pan" else 1.0)
    if not np.isfinite(amplitude) or amplitude == 0:
        raise BadInput(f"amplitude must be a non-zero number, got {amplitude}")
    if rate is not None and (sensor != "encoder" or not 0 < rate <= 1000):
        raise BadInput("--rate needs --sensor encoder and 0 < rate <= 1000 Hz")
    if not 0 <= profile_velocity <= 32767:
        raise BadInput(f"profile velocity must be in 0..32767, got {profile_velocity}")
    _refuse_existing(output, force)
    pv = (profile_velocity, 0) if joint == "pan" else (0, profile_velocity)
    try:
        run = run_step(joint, amplitude, sensor, duration, seed, rate, camera_mode, pv)
    except ValueError as exc:
        raise BadInput(str(exc)) from None
    head = (f"# sim step --joint {joint} --amplitude {amplitude:g} --sensor {sensor} "
            f"--duration {duration:g} --seed {seed}"
            + (f" --rate {rate:g}" if rate else "")
            + (f" --camera {camera_mode}" if sensor == "camera" else "")
            + (f" --profile-velocity {profile_velocity}" if profile_velocity else "")
            + "\n# u: goal, y: measured, rad of the joint motor relative to the start pose; "
              f"step at 0.5 s; y {'from the encoder' if sensor == 'encoder' else 'from the camera through IK, stamped at frame delivery'}\n")  # noqa: E501
    text = head + format_csv(("t", "u", "y"), np.column_stack([run.t_s, run.u, run.y]),
                             "%.6f")
    output.parent.mkdir(parents=True, exist_ok=True)
    tmp = output.with_name(f".{output.name}.tmp")
    tmp.write_text(text)
    tmp.replace(output)
    summary = {"output": str(output), "joint": joint, "sensor": sensor, "amplitude": amplitude,
               "rows": int(len(run.t_s)), "duration_s": duration, "seed": seed,
               "final_y": float(run.y[-1]), "peak_y": float(np.max(run.y * np.sign(amplitude))
                                                            * np.sign(amplitude))}
    if as_json:
        click.echo(json.dumps(summary))
    else:
        for k, v in summary.items():
            click.echo(f"{k:12s} {v}")


@cli.command(help="Record a camera session (video, frames.csv, truth.csv, motors.csv, "
                  "session.json).")
@click.option("-o", "--output", type=click.Path(path_type=Path), required=True,
              help="session directory to create")
@click.option("--duration", type=float, default=60.0, show_default=True, help="seconds")
@click.option("--motion", default="ar", show_default=True,
              help="ar | sines | none | FILE.csv (t,x,y) | FILE.trc:MARKER | session dir")
@click.option("--hold-motors", is_flag=True, help="torque on, holding the start pose "
                                                  "(default: torque off)")
@click.option("--step", "step_spec", default=None, metavar="JOINT:RAD",
              help="instead: a step test at 0.5 s, e.g. extension:1.0 (motors on)")
@click.option("--seed", type=int, default=0, show_default=True)
@click.option("--no-blur", is_flag=True, help="render without motion blur")
@click.option("--noise", type=float, default=2.0, show_default=True,
              help="sensor noise, grey levels (std)")
@click.option("--force", is_flag=True, help="replace an existing session directory")
@click.option("--json", "as_json", is_flag=True, help="one JSON object on stdout")
def record(output, duration, motion, hold_motors, step_spec, seed, no_blur, noise, force,
           as_json):
    from tqdm import tqdm

    from sim.backend import SimConfig
    from sim.motion import MotionError
    from sim.runs import JOINTS, record_session
    from stabilizer.session_meta import SessionError

    if not 0 < duration <= 3600:
        raise BadInput(f"duration must be in (0, 3600] s, got {duration}")
    if not 0 <= noise <= 50:
        raise BadInput(f"noise must be in [0, 50] grey levels, got {noise}")
    step = None
    if step_spec is not None:
        joint, _, amp = step_spec.partition(":")
        try:
            step = (joint, float(amp))
        except ValueError:
            raise BadInput(f"--step must be JOINT:RAD, got {step_spec!r}") from None
        if joint not in JOINTS:
            raise BadInput(f"--step joint must be one of {JOINTS}, got {joint!r}")
    _refuse_existing(output, force)
    try:
        cfg = SimConfig(motion=motion, seed=seed, camera="render", duration_s=duration,
                        blur=not no_blur, noise_grey=noise)
        bar = tqdm(total=round(duration, 1), unit="sim s", file=sys.stderr,
                   disable=not sys.stderr.isatty())
        with bar:
            sim = record_session(output, cfg, hold_motors, step, force,
                                 lambda t: bar.update(round(t, 1) - bar.n))
    except (MotionError, SessionError, ValueError) as exc:
        raise BadInput(str(exc)) from None
    if sim.motion.end_s < duration:
        click.echo(f"sim: warning: motion {sim.motion.source} ends at {sim.motion.end_s:.2f} s; "
                   "the base holds its last position after that", err=True)
    faults = sorted({s.fault for s in sim.bus_log if s.fault})
    summary = {"output": str(output), "frames": len(sim.camera.capture_t_s),
               "duration_s": duration, "motion": sim.motion.source, "seed": seed,
               "size_bytes": sum(p.stat().st_size for p in output.iterdir()),
               "faults": faults}
    if as_json:
        click.echo(json.dumps(summary))
    else:
        for k, v in summary.items():
            click.echo(f"{k:12s} {v}")
    if faults:
        click.echo(f"sim: servo fault during the run: {faults[0]}", err=True)
        sys.exit(EXIT_FAILED_CHECK)


cli.add_command(emulate)


def main(argv: list[str] | None = None) -> None:
    """Console entry point: click in non-standalone mode so every error is one line."""
    try:
        cli.main(args=argv, prog_name="sim", standalone_mode=False)
    except click.ClickException as exc:
        click.echo(f"sim: error: {exc.format_message()}", err=True)
        sys.exit(exc.exit_code if isinstance(exc, BadInput) else EXIT_BAD_INPUT)
    except click.exceptions.Abort:
        click.echo("sim: aborted", err=True)
        sys.exit(EXIT_BAD_INPUT)


if __name__ == "__main__":
    main()
