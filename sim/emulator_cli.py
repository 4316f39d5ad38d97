"""`sim emulate`: serve an emulated Dynamixel bus on a pty until Ctrl-C (or --duration).

Point any Protocol 2.0 client at the link, e.g.
`stabilize --backend dynamixel --port /tmp/dxl`. Stopped by Ctrl-C or SIGTERM it still
prints its summary, then exits as every command does when interrupted (130, `clikit`).
"""

from __future__ import annotations

import json
from pathlib import Path

import click

import clikit
import sim.protocol2 as p2
from clikit import BadInput, IntList
from stabilizer.arm.joint_maps import EXT_MAP, PAN_MAP
from stabilizer.arm.kinematics import START_EXT_MOTOR_RAD, START_PAN_RAD
from stabilizer.dynamixel.control_table import (
    ADDR_TORQUE_ENABLE,
    BAUD_RATES,
    DEFAULT_BAUD,
    MODEL_NUMBERS,
    TICKS_PER_REV,
)

# The emulator (the servo model with scipy, the pymunk world) is imported when the command
# runs, not here: `sim --help` must not pay for it.


@click.command("emulate", context_settings=clikit.CONTEXT_SETTINGS,
               epilog=clikit.epilog("sim"))
@click.option("--link", required=True, type=click.Path(path_type=Path),
              help="Symlink to create for the pty (the 'serial port' clients open).")
@click.option("--ids", type=IntList(min=0, max=p2.MAX_ID), default="1,2", show_default=True,
              help="Servo ids, comma-separated.")
@click.option("--models", default="mx64,mx28", show_default=True,
              help=f"Model per id ({', '.join(MODEL_NUMBERS)}).")
@click.option("--baud", default=DEFAULT_BAUD, show_default=True, type=int,
              help="Bus baud rate; a client at another rate gets no replies, as on hardware.")
@click.option("--start-ticks", type=IntList(min=0, max=TICKS_PER_REV - 1), default=None,
              help="Initial positions (ticks) per id; default: the arm's start pose.")
@click.option("--fault", "faults", multiple=True, metavar="KIND:T[:N]",
              help="Inject a fault at T s (world clock; without a world, after start): "
                   "drop:T[:N] drops N replies, crc:T[:N] corrupts N CRCs, overload:T[:ID] "
                   "raises overload on a servo. Repeatable.")
@click.option("--world/--no-world", default=True, show_default=True,
              help="Mount the servos in the pymunk world (ids 1,2 = mx64 pan, mx28 extension) "
                   "or serve free-standing servos with any ids.")
@click.option("--motion", default="ar11", show_default=True,
              help="World: the wearer's motion (as stabilize --motion).")
@clikit.seed_option()
@click.option("--camera", type=click.Choice(["ideal", "render"]), default="ideal",
              show_default=True, help="World: exact positions + noise, or rendered frames.")
@click.option("--camera-link", type=click.Path(path_type=Path), default=None,
              help="World: serve the camera on this Unix socket (stabilize --camera-device "
                   "stream:PATH); the world clock starts when the client reads frames.")
@clikit.duration_option(None)
@clikit.force_option
@clikit.json_option
def emulate(link, ids, models, baud, start_ticks, faults, world, motion, seed, camera,
            camera_link, duration_s, force, as_json):
    """Serve an emulated Dynamixel Protocol 2.0 bus (MX-64/MX-28 control tables) on a pty.

    With the world, --duration is the session length (default 60 s; the emulator exits 3 s
    after it) and --seed the motion's seed; without, it stops after --duration seconds.
    --force replaces a stale symlink or socket at --link / --camera-link.
    """
    from sim.emulator import PtyEmulator, make_bus

    model_list = [m.strip().lower() for m in models.split(",") if m.strip()]
    try:
        ticks, schedule = _checked(ids, model_list, baud, start_ticks, faults, world,
                                   camera_link)
        bus = None if world else make_bus(ids, model_list, baud, ticks)
    except ValueError as exc:
        raise BadInput(str(exc)) from None
    _free_links(link, camera_link, force)
    session = None
    if world:
        session = _world_session(motion, seed, camera, duration_s, camera_link, baud)
        bus = session.bus
        duration_s = None
    emu = PtyEmulator(bus, link, schedule, world=session)
    names = ", ".join(f"{i} ({m})" for i, m in zip(ids, model_list, strict=True))
    click.echo(f"emulating ids {names} at {baud} baud on {emu.port} -> {link}; Ctrl-C stops",
               err=True)
    interrupted = _serve(emu, duration_s)
    summary = _summary(emu, link, baud, bus, session)
    if as_json:
        click.echo(json.dumps(summary))
    else:
        _print_summary(summary)
    if interrupted:
        raise KeyboardInterrupt  # the summary is out; exit as an interrupted command


def _checked(ids, models, baud, start_ticks, faults, world, camera_link):
    """The start ticks (default: the arm's start pose) and the parsed fault schedule of
    consistent options; ValueError names the first inconsistency."""
    from sim.emulator import ScheduledFault

    if start_ticks is None:
        default = [PAN_MAP.to_tick(START_PAN_RAD), EXT_MAP.to_tick(START_EXT_MOTOR_RAD)]
        ticks = (default + [TICKS_PER_REV // 2] * len(ids))[:len(ids)]
    else:
        ticks = start_ticks
    if baud not in BAUD_RATES.values():
        raise ValueError(f"--baud {baud} is not a Dynamixel rate "
                         f"({', '.join(map(str, sorted(BAUD_RATES.values())))})")
    if len(ticks) != len(ids):
        raise ValueError(f"{len(ticks)} start ticks for {len(ids)} ids")
    schedule = [ScheduledFault.parse(f) for f in faults]
    for f in schedule:
        if f.kind == "overload" and f.dxl_id not in ids:
            raise ValueError(f"fault overload names id {f.dxl_id}, not on the bus {ids}")
    if world and (ids != [1, 2] or models != ["mx64", "mx28"]):
        raise ValueError("the world has ids 1,2 = mx64,mx28; use --no-world for others")
    if camera_link is not None and not world:
        raise ValueError("--camera-link needs the world")
    return ticks, schedule


def _world_session(motion, seed, camera, duration_s, camera_link, baud):
    """The servos mounted in the pymunk world (sim.emulator_world); a 60 s session unless
    --duration says otherwise."""
    from predict.motion import MotionError
    from sim.emulator_world import WorldSession

    try:
        return WorldSession(motion, seed, camera, duration_s or 60.0, camera_link, baud)
    except (MotionError, OSError, ValueError) as exc:
        raise BadInput(str(exc)) from None


def _serve(emu, duration_s) -> bool:
    """Serve until done (the link is removed after); True if interrupted by Ctrl-C or SIGTERM,
    which clikit.run turns into KeyboardInterrupt too."""
    try:
        emu.serve(duration_s)
    except KeyboardInterrupt:
        return True
    finally:
        emu.close()  # removes the link
    return False


def _free_links(link, camera_link, force) -> None:
    """Check the --link / --camera-link paths; with --force remove a stale symlink or socket."""
    for path, option in ((link, "--link"), (camera_link, "--camera-link")):
        if path is None:
            continue
        clikit.check_output(path, True, option)  # parent exists, writable; not a directory
        if (path.is_symlink() or path.is_socket()) and force:
            path.unlink()
        elif path.exists() or path.is_symlink():
            raise BadInput(f"{path} exists; use --force to replace a stale link")


def _summary(emu, link, baud, bus, session) -> dict:
    """What the emulator served: traffic, faults, world truth errors and each servo's state."""
    return {
        "port": emu.port, "link": str(link), "baud": baud,
        "elapsed_s": round(emu.elapsed_s(), 3),
        "packets_in": emu.stats.packets_in, "replies_out": emu.stats.replies_out,
        "crc_errors_in": emu.stats.crc_errors_in, "baud_mismatch": emu.stats.baud_mismatch,
        "dropped": bus.faults.dropped, "corrupted": bus.faults.corrupted,
        **(session.truth_errors_cm() if session is not None else {}),
        **({"frames_sent": session.frames_sent} if session is not None else {}),
        "servos": {str(i): {"torque": d.register(ADDR_TORQUE_ENABLE, 1),
                            "hardware_error": d.hardware_error(),
                            "position_tick": d.position_tick,
                            "goal_writes": len(d.goal_writes),
                            "rejected_goals": d.rejected_goals}
                   for i, d in bus.devices.items()},
    }


def _print_summary(summary: dict) -> None:
    """The summary as a short table on stdout."""
    click.echo(f"{'packets in':<16}{summary['packets_in']}\n{'replies out':<16}"
               f"{summary['replies_out']}\n{'dropped/corrupt':<16}{summary['dropped']}/"
               f"{summary['corrupted']}")
    click.echo(f"{'id':>4} {'torque':>7} {'hw error':>9} {'tick':>6} {'goals':>7} {'rejected':>9}")
    for i, s in summary["servos"].items():
        click.echo(f"{i:>4} {s['torque']:>7} {s['hardware_error']:>9} {s['position_tick']:>6} "
                   f"{s['goal_writes']:>7} {s['rejected_goals']:>9}")


if __name__ == "__main__":
    raise SystemExit(clikit.run(emulate, None, "sim emulate"))
