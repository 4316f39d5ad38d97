"""Write a recorded camera session to one self-contained MCAP file that Foxglove opens
(layout in `stabilizer.session.mcap_layout`).

Written with the `mcap` package's protobuf writer (`mcap_protobuf.writer`) and Foxglove's
well-known schemas as compiled protobuf classes (`foxglove_schemas_protobuf`): the schemas
travel in the file as descriptor sets, so any MCAP reader decodes the messages.

A tag detection in an exported session is the project's tracker observation
(`stabilizer.session.tag_track.track_session`, the same call `stabilize --replay/--evaluate`
makes): the plane position of the base and end-effector tag centres per frame (NaN = not
seen), drawn on the image at the centre's pixel (the plane -> image homography, docs/design.md) and
published as plane points, transforms and the end-effector error --evaluate measures.
"""

from __future__ import annotations

import json
import time
from collections import deque
from collections.abc import Callable, Iterator
from concurrent.futures import ThreadPoolExecutor
from dataclasses import asdict, dataclass
from pathlib import Path

import cv2
import numpy as np
from foxglove_schemas_protobuf.CameraCalibration_pb2 import CameraCalibration
from foxglove_schemas_protobuf.CircleAnnotation_pb2 import CircleAnnotation
from foxglove_schemas_protobuf.Color_pb2 import Color
from foxglove_schemas_protobuf.CompressedImage_pb2 import CompressedImage
from foxglove_schemas_protobuf.FrameTransform_pb2 import FrameTransform
from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms
from foxglove_schemas_protobuf.ImageAnnotations_pb2 import ImageAnnotations
from foxglove_schemas_protobuf.JointState_pb2 import JointState
from foxglove_schemas_protobuf.JointStates_pb2 import JointStates
from foxglove_schemas_protobuf.Point2_pb2 import Point2
from foxglove_schemas_protobuf.Point3_pb2 import Point3
from foxglove_schemas_protobuf.Point3InFrame_pb2 import Point3InFrame
from foxglove_schemas_protobuf.Quaternion_pb2 import Quaternion
from foxglove_schemas_protobuf.TextAnnotation_pb2 import TextAnnotation
from foxglove_schemas_protobuf.Vector3_pb2 import Vector3
from google.protobuf.timestamp_pb2 import Timestamp
from mcap.reader import make_reader
from mcap_protobuf.writer import Writer
from scipy.spatial.transform import Rotation

from clikit import FailedCheck, atomic_path, check_output
from stabilizer.control.loop import LOG_COLUMNS
from stabilizer.interfaces import TrackedSession
from stabilizer.session import mcap_layout as L
from stabilizer.session.meta import FRAMES, MOTORS, TRUTH, SessionError
from stabilizer.session.reader import Session
from stabilizer.session.tag_track import recorded_errors, track_session

PNG_COMPRESSION = 6
"""zlib level of the PNG frames: on sim_motion_held 2.6 kB/frame at 8 ms, against 4.4 kB at
6 ms for level 1 and 2.0 kB at 15 ms for level 9 (measured on this machine)."""

OPENCV_TO_FOXGLOVE_PX = 0.5
"""Foxglove image annotations put the origin at the top-left corner of the top-left pixel;
OpenCV (the tracker's convention) at that pixel's centre."""

BASE_COLOUR = (0.1, 0.6, 1.0)
EE_COLOUR = (1.0, 0.45, 0.0)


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


# ---------------------------------------------------------------- message builders

def _stamp(t_ns: int) -> Timestamp:
    return Timestamp(seconds=t_ns // 1_000_000_000, nanos=t_ns % 1_000_000_000)


def _point(t_ns: int, xy_m) -> Point3InFrame:
    return Point3InFrame(timestamp=_stamp(t_ns), frame_id=L.PLANE_FRAME,
                         point=Point3(x=float(xy_m[0]), y=float(xy_m[1]), z=0.0))


def _vector(xy_m) -> Vector3:
    return Vector3(x=float(xy_m[0]), y=float(xy_m[1]), z=0.0)


def _joints(t_ns: int, pan_rad: float, ext_rad: float) -> JointStates:
    return JointStates(timestamp=_stamp(t_ns), joints=[
        JointState(name=L.PAN_JOINT, position=float(pan_rad)),
        JointState(name=L.EXT_JOINT, position=float(ext_rad))])


def _colour(rgb) -> Color:
    return Color(r=rgb[0], g=rgb[1], b=rgb[2], a=1.0)


def plane_to_px(homography_px_to_m: np.ndarray, xy_m: np.ndarray) -> np.ndarray:
    """Plane metres (N, 2) -> OpenCV pixels (N, 2) through the inverse of the session's
    image -> plane homography."""
    p = np.c_[np.atleast_2d(xy_m), np.ones(len(np.atleast_2d(xy_m)))] @ \
        np.linalg.inv(homography_px_to_m).T
    return p[:, :2] / p[:, 2:3]


def tag_annotations(t_ns: int, homography: np.ndarray, tag_size_m: float,
                    tags: list[tuple[str, np.ndarray, tuple]]) -> ImageAnnotations:
    """A circle (the tag's edge length across) and a label at each seen tag's centre pixel;
    an empty message for a frame with no tag seen, so Foxglove clears the old ones."""
    circles, texts = [], []
    for label, xy_m, rgb in tags:
        if not np.all(np.isfinite(xy_m)):
            continue
        centre, edge = plane_to_px(homography, np.array([xy_m, xy_m + [tag_size_m, 0.0]]))
        at = centre + OPENCV_TO_FOXGLOVE_PX
        diameter = float(np.hypot(*(edge - centre)))
        circles.append(CircleAnnotation(
            timestamp=_stamp(t_ns), position=Point2(x=at[0], y=at[1]), diameter=diameter,
            thickness=2.0, outline_color=_colour(rgb), fill_color=Color(r=0, g=0, b=0, a=0)))
        texts.append(TextAnnotation(  # beside the circle, clear of the tag
            timestamp=_stamp(t_ns), position=Point2(x=at[0] + diameter / 2 + 4.0, y=at[1]),
            text=label, font_size=14.0, text_color=_colour(rgb),
            background_color=Color(r=0, g=0, b=0, a=0.6)))
    return ImageAnnotations(circles=circles, texts=texts)


def camera_calibration(t_ns: int, meta) -> CameraCalibration:
    """The session's intrinsics as Foxglove's CameraCalibration (no rectification)."""
    k = np.asarray(meta.camera_matrix, float)
    d = [float(v) for v in meta.dist_coeffs]
    return CameraCalibration(
        timestamp=_stamp(t_ns), frame_id=L.CAMERA_FRAME, width=int(meta.frame_width),
        height=int(meta.frame_height),
        distortion_model="plumb_bob" if len(d) == 5 else "rational_polynomial", D=d,
        K=k.ravel().tolist(), R=np.eye(3).ravel().tolist(),
        P=np.c_[k, np.zeros(3)].ravel().tolist())


def _transform(t_ns: int, child: str, xyz_m, quat_xyzw=(0.0, 0.0, 0.0, 1.0)) -> FrameTransform:
    return FrameTransform(
        timestamp=_stamp(t_ns), parent_frame_id=L.PLANE_FRAME, child_frame_id=child,
        translation=Vector3(x=float(xyz_m[0]), y=float(xyz_m[1]), z=float(xyz_m[2])),
        rotation=Quaternion(x=float(quat_xyzw[0]), y=float(quat_xyzw[1]),
                            z=float(quat_xyzw[2]), w=float(quat_xyzw[3])))


def camera_in_plane(camera_pose: dict) -> tuple[np.ndarray, np.ndarray]:
    """Camera origin (m) and orientation (quaternion x, y, z, w) in the plane frame, from
    session.json's plane -> camera rvec/tvec (OpenCV: p_cam = R p_plane + t)."""
    r, _ = cv2.Rodrigues(np.asarray(camera_pose["rvec"], float))
    t = np.asarray(camera_pose["tvec"], float)
    return -r.T @ t, Rotation.from_matrix(r.T).as_quat()


# ---------------------------------------------------------------- event streams

Event = tuple[int, str, object]
"""(log time ns, topic, protobuf message)."""


def tracked_events(tracked: TrackedSession) -> list[Event]:
    """Tracker positions, their transforms and the recorded end-effector error per frame."""
    out: list[Event] = []
    err = recorded_errors(tracked)
    for t_s, base, ee, e in zip(tracked.t_s, tracked.base_xy_m, tracked.ee_xy_m, err):
        t_ns = L.time_ns(t_s)
        tfs = []
        for topic, frame, xy in ((L.TRACKED_BASE_TOPIC, L.BASE_FRAME, base),
                                 (L.TRACKED_EE_TOPIC, L.EE_FRAME, ee)):
            if np.all(np.isfinite(xy)):
                out.append((t_ns, topic, _point(t_ns, xy)))
                tfs.append(_transform(t_ns, frame, (xy[0], xy[1], 0.0)))
        if tfs:
            out.append((t_ns, L.TF_TOPIC, FrameTransforms(transforms=tfs)))
        if np.all(np.isfinite(e)):
            out.append((t_ns, L.TRACKED_ERROR_TOPIC, _vector(e)))
    return out


def motor_events(motors: dict[str, np.ndarray]) -> list[Event]:
    """Present joint states and goals of motors.csv."""
    out: list[Event] = []
    for t_s, gp, pp, ge, pe in zip(*(motors[c] for c in MOTORS.columns)):
        t_ns = L.time_ns(t_s)
        out.append((t_ns, L.JOINT_STATES_TOPIC, _joints(t_ns, pp, pe)))
        out.append((t_ns, L.GOALS_TOPIC, _joints(t_ns, gp, ge)))
    return out


def truth_events(truth: dict[str, np.ndarray]) -> list[Event]:
    """Simulator truth: base and end-effector positions, and the end-effector error from its
    first truth position (the quantity --evaluate estimates from the video)."""
    out: list[Event] = []
    t, base_x, base_y, ee_x, ee_y = (truth[c] for c in TRUTH.columns)
    ee = np.c_[ee_x, ee_y]
    for t_s, bx, by, xy in zip(t, base_x, base_y, ee):
        t_ns = L.time_ns(t_s)
        out.append((t_ns, L.TRUTH_BASE_TOPIC, _point(t_ns, (bx, by))))
        out.append((t_ns, L.TRUTH_EE_TOPIC, _point(t_ns, xy)))
        out.append((t_ns, L.TRUTH_ERROR_TOPIC, _vector(xy - ee[0])))
    return out


def loop_events(log: dict[str, np.ndarray]) -> list[Event]:
    """A `stabilize --log` run: the base positions each joint's predictor used, the goals
    sent and the end-effector error, where the log has them (NaN rows skipped)."""
    out: list[Event] = []
    for i, t_s in enumerate(log["t"]):
        t_ns = L.time_ns(t_s)
        for topic, cx, cy in ((L.LOOP_PRED_PAN_TOPIC, "pred_pan_x", "pred_pan_y"),
                              (L.LOOP_PRED_EXT_TOPIC, "pred_ext_x", "pred_ext_y")):
            xy = (log[cx][i], log[cy][i])
            if np.all(np.isfinite(xy)):
                out.append((t_ns, topic, _point(t_ns, xy)))
        if np.isfinite(log["goal_pan"][i]) and np.isfinite(log["goal_ext"][i]):
            out.append((t_ns, L.LOOP_GOALS_TOPIC,
                        _joints(t_ns, log["goal_pan"][i], log["goal_ext"][i])))
        e = (log["err_dx"][i], log["err_dy"][i])
        if np.all(np.isfinite(e)):
            out.append((t_ns, L.LOOP_ERROR_TOPIC, _vector(e)))
    return out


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
    ok, png = cv2.imencode(".png", image, [cv2.IMWRITE_PNG_COMPRESSION, PNG_COMPRESSION])
    if not ok:
        raise FailedCheck(f"OpenCV could not PNG-encode a {image.shape} frame")
    return png.tobytes()


def lossless_png(frame) -> bytes:
    """The frame's PNG, FailedCheck unless it decodes back to the very same pixels."""
    png = encode_png(frame.image)
    back = cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_UNCHANGED)
    if back is None or not np.array_equal(back, frame.image):
        raise FailedCheck(f"frame {frame.index}: PNG does not decode to the same pixels")
    return png


def _image_messages(session: Session, tracked: TrackedSession, threads: int,
                    progress: Callable[[], None] | None) -> Iterator[list[Event]]:
    """Per frame, in order: its PNG image and tag annotations. PNGs are encoded on `threads`
    threads (OpenCV releases the GIL), a bounded number in flight."""
    meta = session.meta
    homography = meta.homography()

    def messages(frame, base, ee, png) -> list[Event]:
        t_ns = L.time_ns(frame.t_s)
        return [(t_ns, L.IMAGE_TOPIC, CompressedImage(
                    timestamp=_stamp(t_ns), frame_id=L.CAMERA_FRAME, data=png, format="png")),
                (t_ns, L.TAGS_TOPIC, tag_annotations(
                    t_ns, homography, meta.tag_size_m,
                    [(f"base {meta.base_tag_id}", base, BASE_COLOUR),
                     (f"ee {meta.ee_tag_id}", ee, EE_COLOUR)]))]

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
    start = time.perf_counter()
    target = check_output(target, force, "output")
    _check_times(session)
    tracked = track_session(session, threads=threads)
    events = tracked_events(tracked)
    if session.motors is not None:
        events += motor_events(session.motors)
    if session.truth is not None:
        events += truth_events(session.truth)
    if loop_log is not None:
        check_loop_log(loop_log, session)
        events += loop_events(loop_log)
    t0_ns = L.time_ns(session.frame_t_s[0])
    meta = session.meta
    first = [(t0_ns, L.CALIBRATION_TOPIC, camera_calibration(t0_ns, meta))]
    if meta.camera_pose is not None:
        xyz, quat = camera_in_plane(meta.camera_pose)
        first.append((t0_ns, L.TF_TOPIC, FrameTransforms(
            transforms=[_transform(t0_ns, L.CAMERA_FRAME, xyz, quat)])))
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
