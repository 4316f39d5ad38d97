"""Write a recorded camera session to one self-contained MCAP file that Foxglove opens
(layout in `stabilizer.session.mcap_layout`).

Written with the `mcap` package's protobuf writer (`mcap_protobuf.writer`) and Foxglove's
well-known schemas as compiled protobuf classes (`stabilizer.session.mcap_messages` builds
the messages): the schemas travel in the file as descriptor sets, so any MCAP reader decodes
the messages. mcap, protobuf and OpenCV are imported when a session is exported: importing
this module stays cheap.

A tag detection in an exported session is the project's tracker observation
(`stabilizer.session.tag_track.track_session`, the same call `stabilize --replay/--evaluate`
makes): the plane position of the base and end-effector tag centres per frame (NaN = not
seen), drawn on the image at the centre's pixel (the plane -> image homography,
docs/design.md) and published as plane points, transforms and the end-effector error
--evaluate measures.
"""

from __future__ import annotations

import json
import time
from collections import deque
from collections.abc import Callable, Iterator
from concurrent.futures import ThreadPoolExecutor
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

import stabilizer.session.mcap_layout as L
from clikit import FailedCheck, atomic_path, check_output
from stabilizer.control.loop import LOG_COLUMNS
from stabilizer.interfaces import TrackedSession
from stabilizer.session.meta import FRAMES, SessionError
from stabilizer.session.reader import Session
from stabilizer.session.tag_track import track_session

if TYPE_CHECKING:
    from mcap_protobuf.writer import Writer

    from stabilizer.session.mcap_messages import Event

PNG_COMPRESSION = 6
"""zlib level of the PNG frames, chosen by measurement on sim_motion_held: level 1 gives
much larger files for little less time, level 9 takes about twice as long for a little less
size."""


@dataclass(frozen=True)
class ExportSummary:
    """What was written: the file, its size, the message count of every topic, the time."""

    path: Path
    frames: int
    duration_s: float
    bytes: int
    export_s: float
    topics: dict[str, int]
    tracked_base_frames: int
    tracked_ee_frames: int


def check_loop_log(log: dict[str, np.ndarray], session: Session) -> None:
    """SessionError unless the log has every LOG_COLUMNS column and runs on the session's
    clock (its ticks inside the session's frame-time span)."""
    missing = [c for c in LOG_COLUMNS if c not in log]
    if missing:
        raise SessionError(f"loop log: missing column(s) {', '.join(missing)}")
    t0, t1 = session.frame_t_s[0], session.frame_t_s[-1]
    if not len(log["t"]):
        raise SessionError("loop log: no rows")
    if log["t"][0] > t1 or log["t"][-1] < t0:
        raise SessionError(f"loop log times {log['t'][0]:.3f}..{log['t'][-1]:.3f} s do not "
                           f"overlap the session's frames {t0:.3f}..{t1:.3f} s")


# ---------------------------------------------------------------- the writer

def _tables(session: Session) -> list[tuple[str, str]]:
    """(attachment name, text) of the exact session tables."""
    out = [(L.FRAMES_ATTACHMENT, L.format_table(
        FRAMES.columns, np.c_[np.arange(len(session.frame_t_s)), session.frame_t_s]))]
    for name, table in ((L.MOTORS_ATTACHMENT, session.motors),
                        (L.TRUTH_ATTACHMENT, session.truth)):
        if table is not None:
            out.append((name, L.format_table(list(table), np.column_stack(list(table.values())))))
    return out


def _check_times(session: Session) -> None:
    """Frame times must be MCAP times that read back exactly (>= 0, at most 9 decimals)."""
    t = np.asarray(session.frame_t_s, float)
    if len(t) == 0:
        raise SessionError(f"{session.path}: no frames to export")
    for t_s in t:
        if t_s < 0 or L.time_ns(t_s) / 1e9 != t_s:
            raise SessionError(f"{session.path}: frame time {t_s!r} s is not a whole number "
                               f"of nanoseconds >= 0 (MCAP log times are)")


def encode_png(image: np.ndarray) -> bytes:
    """A grey frame as PNG bytes (lossless)."""
    import cv2

    ok, png = cv2.imencode(".png", image, [cv2.IMWRITE_PNG_COMPRESSION, PNG_COMPRESSION])
    if not ok:
        raise FailedCheck(f"OpenCV could not PNG-encode a {image.shape} frame")
    return png.tobytes()


def lossless_png(frame) -> bytes:
    """The frame's PNG, FailedCheck unless it decodes back to the very same pixels."""
    import cv2

    png = encode_png(frame.image)
    back = cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_UNCHANGED)
    if back is None or not np.array_equal(back, frame.image):
        raise FailedCheck(f"frame {frame.index}: PNG does not decode to the same pixels")
    return png


def _image_messages(session: Session, tracked: TrackedSession, threads: int,
                    progress: Callable[[], None] | None) -> Iterator[list[Event]]:
    """Per frame, in order: its PNG image and tag annotations. PNGs are encoded on `threads`
    threads (OpenCV releases the GIL), a bounded number in flight."""
    from stabilizer.session.mcap_messages import frame_events

    meta = session.meta
    homography = meta.homography()

    def messages(frame, base, ee, png) -> list[Event]:
        return frame_events(frame.t_s, png, meta, homography, base, ee)

    with ThreadPoolExecutor(max_workers=threads) as pool:
        pending: deque = deque()
        for frame, base, ee in zip(session.frames(), tracked.base_xy_m, tracked.ee_xy_m):
            pending.append((frame, base, ee, pool.submit(lossless_png, frame)))
            while len(pending) > 4 * threads or (pending and pending[0][3].done()):
                frame0, base0, ee0, png = pending.popleft()
                yield messages(frame0, base0, ee0, png.result())
                if progress:
                    progress()
        while pending:
            frame0, base0, ee0, png = pending.popleft()
            yield messages(frame0, base0, ee0, png.result())
            if progress:
                progress()


def _verify(path: Path, expected: dict[str, int]) -> None:
    """FailedCheck unless the written file reads back (mcap's reader, summary section) with
    exactly the expected message count on every topic and a schema for every channel."""
    from mcap.reader import make_reader

    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
    if summary is None or summary.statistics is None:
        raise FailedCheck(f"{path}: written file has no summary section")
    got: dict[str, int] = {}
    for cid, channel in summary.channels.items():
        if channel.schema_id not in summary.schemas:
            raise FailedCheck(f"{path}: channel {channel.topic} has no schema")
        got[channel.topic] = summary.statistics.channel_message_counts.get(cid, 0)
    if got != expected:
        raise FailedCheck(f"{path}: message counts read back {got} differ from written "
                          f"{expected}")


def export_session(session: Session, target: Path, *, force: bool = False,
                   loop_log: dict | None = None, threads: int = 2,
                   progress: Callable[[], None] | None = None) -> ExportSummary:
    """Write `session` (and a `stabilize --log` table, optional) to the MCAP file `target`
    atomically (temporary name + rename; nothing left on failure); an existing target is
    replaced only with force (BadInput otherwise, before any work). Tracking and PNG encoding
    run on `threads` threads; the file is the same for any number."""
    from mcap_protobuf.writer import Writer

    import stabilizer.session.mcap_messages as M

    start = time.perf_counter()
    target = check_output(target, force, "output")
    _check_times(session)
    tracked = track_session(session, threads=threads)
    events = M.tracked_events(tracked)
    if session.motors is not None:
        events += M.motor_events(session.motors)
    if session.truth is not None:
        events += M.truth_events(session.truth)
    if loop_log is not None:
        check_loop_log(loop_log, session)
        events += M.loop_events(loop_log)
    t0_ns = L.time_ns(session.frame_t_s[0])
    first = M.first_events(t0_ns, session.meta)
    events = sorted(first + events, key=lambda e: e[0])  # stable: topic order kept per time

    counts: dict[str, int] = {}
    with atomic_path(target) as tmp:
        with open(tmp, "wb") as f:
            writer = Writer(f, profile=L.PROFILE)

            def write(batch):
                for t_ns, topic, msg in batch:
                    writer.write_message(topic, msg, log_time=t_ns, publish_time=t_ns,
                                         sequence=counts.get(topic, 0))
                    counts[topic] = counts.get(topic, 0) + 1

            _write_records(writer, session, tracked, loop_log, t0_ns)
            i = 0
            for frame_batch in _image_messages(session, tracked, threads, progress):
                t_ns = frame_batch[0][0]
                j = i
                while j < len(events) and events[j][0] <= t_ns:
                    j += 1
                write(events[i:j])
                write(frame_batch)
                i = j
            write(events[i:])
            writer.finish()
        if counts.get(L.IMAGE_TOPIC, 0) != len(session.frame_t_s):
            raise FailedCheck(f"{session.path}: wrote {counts.get(L.IMAGE_TOPIC, 0)} images "
                              f"for {len(session.frame_t_s)} frames")
        _verify(tmp, counts)
    t = tracked.t_s
    return ExportSummary(
        path=target, frames=len(t), duration_s=float(t[-1] - t[0]),
        bytes=target.stat().st_size, export_s=time.perf_counter() - start, topics=counts,
        tracked_base_frames=_seen(tracked.base_xy_m), tracked_ee_frames=_seen(tracked.ee_xy_m))


def _seen(xy_m: np.ndarray) -> int:
    """Frames in which the tracker saw the tag (finite position)."""
    return int(np.sum(np.all(np.isfinite(xy_m), axis=1)))


def _write_records(writer: Writer, session: Session, tracked: TrackedSession,
                   loop_log: dict | None, t0_ns: int) -> None:
    """Attachments (session.json and the exact tables) and the metadata records."""
    meta = session.meta
    writer.add_attachment(0, t0_ns, L.SESSION_ATTACHMENT, L.JSON_MEDIA_TYPE,
                          meta.to_json().encode())
    for name, text in _tables(session):
        writer.add_attachment(0, t0_ns, name, L.CSV_MEDIA_TYPE, text.encode())
    if loop_log is not None:
        writer.add_attachment(0, t0_ns, L.LOOP_LOG_ATTACHMENT, L.CSV_MEDIA_TYPE, L.format_table(
            list(loop_log), np.column_stack(list(loop_log.values()))).encode())
    writer.add_metadata(L.SESSION_METADATA,
                        {k: json.dumps(v) for k, v in asdict(meta).items()})
    writer.add_metadata(L.EXPORT_METADATA, {
        "tool": "stabilize-export", "layout_version": str(L.SESSION_LAYOUT_VERSION),
        "source": str(session.path), "frames": str(len(tracked.t_s)),
        "tracked_base_frames": str(_seen(tracked.base_xy_m)),
        "tracked_ee_frames": str(_seen(tracked.ee_xy_m)),
        "tag_ids_seen": ",".join(map(str, sorted(tracked.seen_ids))),
        "tag_detection": "stabilizer.session.tag_track.track_session: tag centre, plane metres",
    })
