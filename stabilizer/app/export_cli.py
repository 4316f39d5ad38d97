"""`stabilize-export SESSION -o run.mcap`: a recorded camera session as one MCAP file for
Foxglove (layout in `stabilizer.session.mcap_layout`), readable back by `stabilize --replay`.

CLI contract (docs/design.md): one line on stderr per error, exit 0 ok, 2 bad input, 3 a
written file that failed its read-back checks; never overwrites without --force; the file
appears only when complete (temporary name + rename).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import click

from clikit import (
    CONTEXT_SETTINGS,
    BadInput,
    check_output,
    epilog,
    force_option,
    json_option,
    progress_bar,
    read_columns,
    run,
)


@click.command(context_settings=CONTEXT_SETTINGS, epilog=epilog("stabilize-export"))
@click.argument("session", type=click.Path(path_type=Path))
@click.option("-o", "--output", "output", type=click.Path(path_type=Path), required=True,
              help="MCAP file to write (e.g. run.mcap).")
@click.option("--log", "log_path", type=click.Path(path_type=Path),
              help="A `stabilize --log` CSV of the same run: adds predicted base positions, "
                   "loop goals and errors.")
@force_option
@json_option
def command(session: Path, output: Path, log_path: Path | None, force: bool,
            as_json: bool) -> int:
    """Export a recorded camera SESSION (directory, or an exported .mcap) to MCAP: PNG frames,
    tracked tags, base/end-effector tracks, joint states and goals, truth and errors."""
    output = check_output(output, force, "-o")

    from stabilizer.control.loop import LOG_COLUMNS
    from stabilizer.session.mcap_export import export_session
    from stabilizer.session.mcap_import import open_session
    from stabilizer.session.meta import SessionError
    from stabilizer.session.tag_track import ReplayError
    from stabilizer.vision.tracker import TrackerConfigError

    try:
        sess = open_session(session)
        loop_log = None
        if log_path is not None:
            loop_log = read_columns(log_path, LOG_COLUMNS, all_columns=True,
                                    allow_missing=True).columns
        bar = progress_bar(len(sess.frame_t_s), "exporting", "frame")
        try:
            summary = export_session(sess, output, force=force, loop_log=loop_log,
                                     progress=bar.update)
        finally:
            bar.close()
    except (SessionError, ReplayError, TrackerConfigError) as exc:
        raise BadInput(str(exc)) from None
    out = {"session": str(session), "output": str(summary.path), "frames": summary.frames,
           "duration_s": summary.duration_s, "bytes": summary.bytes,
           "export_s": round(summary.export_s, 3), "topics": summary.topics,
           "tracked_base_frames": summary.tracked_base_frames,
           "tracked_ee_frames": summary.tracked_ee_frames}
    if as_json:
        click.echo(json.dumps(out))
        return 0
    click.echo(f"stabilize-export {session} -> {summary.path}: {summary.frames} frames, "
               f"{summary.duration_s:.1f} s, {summary.bytes / 1e6:.2f} MB in "
               f"{summary.export_s:.1f} s (base tag in {summary.tracked_base_frames}, "
               f"end-effector tag in {summary.tracked_ee_frames} frames)")
    width = max(map(len, summary.topics))
    for topic, count in summary.topics.items():
        click.echo(f"  {topic:<{width}}  {count:>6} messages")
    return 0


def main(argv=None) -> int:
    """Console entry point (clikit runner: one-line errors, exit 2 / 3)."""
    return run(command, argv, prog="stabilize-export")


if __name__ == "__main__":
    sys.exit(main())
