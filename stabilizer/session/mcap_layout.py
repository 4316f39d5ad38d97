"""The layout of a recorded camera session in an MCAP file (docs/design.md, "recorded camera
session"): topic names, attachment names and the clock conversion, shared by the exporter
(`stabilizer.session.mcap_export`) and the reader (`stabilizer.session.mcap_import`).

Messages use Foxglove's well-known schemas, protobuf-encoded, so Foxglove shows them without
a layout file. They are stamped with the session's clock: log_time = publish_time = the
capture (or sample) time in integer nanoseconds. The exact session tables travel as
attachments (float64 written with round-trip precision), so a session read back from the
file equals the directory it came from; the messages are the same data for viewing.
"""

from __future__ import annotations

import math

import numpy as np

from stabilizer.session.meta import FRAMES, MOTORS, SESSION_JSON, TRUTH, SessionError

PROFILE = ""
"""MCAP header profile: none (protobuf messages of Foxglove's schemas need no ROS profile)."""

SESSION_LAYOUT_VERSION = 1
"""Version of this layout, in the `export` metadata record."""

# ---------------------------------------------------------------- topics (schema in comment)
IMAGE_TOPIC = "/camera/image"  # foxglove.CompressedImage, PNG (lossless), one per frame
CALIBRATION_TOPIC = "/camera/calibration"  # foxglove.CameraCalibration, once
TAGS_TOPIC = "/camera/tags"  # foxglove.ImageAnnotations: tracked tag centres, one per frame
TRACKED_BASE_TOPIC = "/tracker/base"  # foxglove.Point3InFrame (plane m), frames seen
TRACKED_EE_TOPIC = "/tracker/ee"  # foxglove.Point3InFrame (plane m), frames seen
TRACKED_ERROR_TOPIC = "/tracker/ee_error"  # foxglove.Vector3 (m), what --evaluate measures
TF_TOPIC = "/tf"  # foxglove.FrameTransforms: plane -> base, plane -> ee (tracked)
JOINT_STATES_TOPIC = "/motors/joint_states"  # foxglove.JointStates: present pan, ext (rad)
GOALS_TOPIC = "/motors/goals"  # foxglove.JointStates: goal pan, ext (rad)
TRUTH_BASE_TOPIC = "/truth/base"  # foxglove.Point3InFrame (plane m), simulator sessions
TRUTH_EE_TOPIC = "/truth/ee"  # foxglove.Point3InFrame
TRUTH_ERROR_TOPIC = "/truth/ee_error"  # foxglove.Vector3: ee minus its first truth position
LOOP_PRED_PAN_TOPIC = "/loop/predicted_base_pan"  # foxglove.Point3InFrame (with --log)
LOOP_PRED_EXT_TOPIC = "/loop/predicted_base_ext"  # foxglove.Point3InFrame (with --log)
LOOP_GOALS_TOPIC = "/loop/goals"  # foxglove.JointStates (with --log)
LOOP_ERROR_TOPIC = "/loop/ee_error"  # foxglove.Vector3 (with --log)

PLANE_FRAME = "plane"
"""Frame id of plane positions (m, x right, y forward; docs/design.md "Conventions")."""
CAMERA_FRAME = "camera"
BASE_FRAME = "base"
EE_FRAME = "ee"
PAN_JOINT = "pan"
EXT_JOINT = "ext_motor"

# ---------------------------------------------------------------- attachments and metadata
SESSION_ATTACHMENT = SESSION_JSON
"""Attachments carry the session directory's files under their names (tables re-formatted
with round-trip precision)."""
FRAMES_ATTACHMENT = FRAMES.name
MOTORS_ATTACHMENT = MOTORS.name
TRUTH_ATTACHMENT = TRUTH.name
LOOP_LOG_ATTACHMENT = "loop_log.csv"
JSON_MEDIA_TYPE = "application/json"
CSV_MEDIA_TYPE = "text/csv"
SESSION_METADATA = "session"
EXPORT_METADATA = "export"


def time_ns(t_s: float) -> int:
    """Session seconds -> MCAP nanoseconds (nearest; exact for times with <= 9 decimals)."""
    if not math.isfinite(t_s) or t_s < 0:
        raise SessionError(f"time {t_s} s cannot be an MCAP log time (finite, >= 0 needed)")
    return int(round(t_s * 1e9))


def format_table(columns, rows: np.ndarray) -> str:
    """CSV text whose floats read back bit-identical (Python's shortest round-trip repr)."""
    lines = [",".join(columns)]
    lines += [",".join(repr(float(v)) for v in row) for row in np.asarray(rows, float)]
    return "\n".join(lines) + "\n"


def parse_table(text: str, required, name: str) -> dict[str, np.ndarray]:
    """Columns of a `format_table` text; ValueError naming `name` when a column is missing."""
    lines = [ln for ln in text.splitlines() if ln.strip()]
    if not lines:
        raise ValueError(f"{name}: empty")
    header = lines[0].split(",")
    missing = [c for c in required if c not in header]
    if missing:
        raise ValueError(f"{name}: missing column(s) {', '.join(missing)}")
    rows = [ln.split(",") for ln in lines[1:]]
    if any(len(r) != len(header) for r in rows):
        raise ValueError(f"{name}: a row's length differs from the header's")
    try:
        data = np.array([[float(c) for c in r] for r in rows], float)
    except ValueError:
        raise ValueError(f"{name}: a value is not a number") from None
    data = data.reshape(len(lines) - 1, len(header))
    return {c: data[:, j] for j, c in enumerate(header)}
