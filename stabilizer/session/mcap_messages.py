"""A recorded camera session's data as Foxglove messages (the well-known schemas, compiled
protobuf classes of `foxglove_schemas_protobuf`), on the topics of
`stabilizer.session.mcap_layout`: tracked tags and their transforms, joint states and goals,
simulator truth, a `stabilize --log` run, the camera's calibration and pose, and each frame's
image with its tag annotations. `stabilizer.session.mcap_export` writes them.

The protobuf modules are slow to import: this module is imported only when a session is
exported.
"""

from __future__ import annotations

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
from scipy.spatial.transform import Rotation

import stabilizer.session.mcap_layout as L
from stabilizer.interfaces import TrackedSession
from stabilizer.session.meta import MOTORS, TRUTH, SessionMeta
from stabilizer.session.tag_track import recorded_errors
from stabilizer.vision.homography import apply_homography

OPENCV_TO_FOXGLOVE_PX = 0.5
"""Foxglove image annotations put the origin at the top-left corner of the top-left pixel;
OpenCV (the tracker's convention) at that pixel's centre."""

BASE_COLOUR = (0.1, 0.6, 1.0)
EE_COLOUR = (1.0, 0.45, 0.0)

Event = tuple[int, str, object]
"""(log time ns, topic, protobuf message)."""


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


def tag_annotations(t_ns: int, homography: np.ndarray, tag_size_m: float,
                    tags: list[tuple[str, np.ndarray, tuple]]) -> ImageAnnotations:
    """A circle (the tag's edge length across) and a label at each seen tag's centre pixel;
    an empty message for a frame with no tag seen, so Foxglove clears the old ones."""
    circles, texts = [], []
    for label, xy_m, rgb in tags:
        if not np.all(np.isfinite(xy_m)):
            continue
        # plane -> pixels through the inverse of the session's image -> plane homography
        centre, edge = apply_homography(np.linalg.inv(homography),
                                        np.array([xy_m, xy_m + [tag_size_m, 0.0]]))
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
    import cv2

    r, _ = cv2.Rodrigues(np.asarray(camera_pose["rvec"], float))
    t = np.asarray(camera_pose["tvec"], float)
    # p_plane = R^T (p_cam - t): the camera origin (p_cam = 0) is -R^T t, its rotation R^T
    return -r.T @ t, Rotation.from_matrix(r.T).as_quat()


def first_events(t0_ns: int, meta: SessionMeta) -> list[Event]:
    """At the first frame: the camera calibration and, when session.json has it, the camera's
    pose in the plane frame."""
    first = [(t0_ns, L.CALIBRATION_TOPIC, camera_calibration(t0_ns, meta))]
    if meta.camera_pose is not None:
        xyz, quat = camera_in_plane(meta.camera_pose)
        first.append((t0_ns, L.TF_TOPIC, FrameTransforms(
            transforms=[_transform(t0_ns, L.CAMERA_FRAME, xyz, quat)])))
    return first


def frame_events(t_s: float, png: bytes, meta: SessionMeta, homography: np.ndarray,
                 base_xy_m: np.ndarray, ee_xy_m: np.ndarray) -> list[Event]:
    """One frame's PNG image and the annotations of its tracked tags."""
    t_ns = L.time_ns(t_s)
    return [(t_ns, L.IMAGE_TOPIC, CompressedImage(
                timestamp=_stamp(t_ns), frame_id=L.CAMERA_FRAME, data=png, format="png")),
            (t_ns, L.TAGS_TOPIC, tag_annotations(
                t_ns, homography, meta.tag_size_m,
                [(f"base {meta.base_tag_id}", base_xy_m, BASE_COLOUR),
                 (f"ee {meta.ee_tag_id}", ee_xy_m, EE_COLOUR)]))]


# ---------------------------------------------------------------- event streams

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
