"""Recorded camera sessions (docs/design.md): the directory layout and session.json, with its
validation. A session is a directory with session.json, a lossless video, frames.csv
(`frame,t` capture times), optional motors.csv and truth.csv.

Why a sidecar layout: video files carry no capture timestamps, so times live in frames.csv
and everything needed to turn pixels into plane metres lives in session.json. Written by
`stabilizer.session.writer`, read (and validated, raising `SessionError` with a one-line
message) by `stabilizer.session.reader`.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from stabilizer.vision.homography import plane_to_pixel_homography

FORMAT_VERSION = 1
SESSION_JSON = "session.json"
VIDEO_NAMES = ("video.mkv", "video.avi")


@dataclass(frozen=True)
class CsvFile:
    """One CSV file of a session: its name in the directory and its columns."""

    name: str
    columns: tuple[str, ...]


FRAMES = CsvFile("frames.csv", ("frame", "t"))
MOTORS = CsvFile("motors.csv", ("t", "goal_pan", "present_pan", "goal_ext", "present_ext"))
TRUTH = CsvFile("truth.csv", ("t", "base_x", "base_y", "ee_x", "ee_y"))

SOURCES = ("sim", "camera")


class SessionError(ValueError):
    """A session directory or file is missing, malformed or inconsistent (one-line message)."""


@dataclass
class SessionMeta:
    """Contents of session.json. Matrices are nested lists (JSON), metres and seconds.

    plane_homography_px_to_m maps homogeneous image pixels (OpenCV convention, pixel centres
    at integers) to plane metres; camera_pose (rvec, tvec of the plane frame in the camera
    frame, OpenCV convention) is the alternative or complement. At least one is required.
    """

    frame_width: int
    frame_height: int
    camera_matrix: list
    tag_size_m: float
    base_tag_id: int
    ee_tag_id: int
    nominal_rate_hz: float
    source: str
    plane_homography_px_to_m: list | None = None
    camera_pose: dict | None = None
    dist_coeffs: list = field(default_factory=lambda: [0.0, 0.0, 0.0, 0.0, 0.0])
    tag_family: str = "tag36h11"
    video: str = VIDEO_NAMES[0]
    notes: str = ""
    format_version: int = FORMAT_VERSION

    def validate(self) -> SessionMeta:
        """Raise SessionError on the first inconsistent field; return self."""
        for name in ("format_version", "frame_width", "frame_height", "base_tag_id",
                     "ee_tag_id"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int):
                raise SessionError(f"session field {name} must be an integer, got {value!r}")
        for name in ("tag_size_m", "nominal_rate_hz"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise SessionError(f"session field {name} must be a number, got {value!r}")
        for name in ("source", "tag_family", "video", "notes"):
            if not isinstance(getattr(self, name), str):
                raise SessionError(f"session field {name} must be a string, got "
                                   f"{getattr(self, name)!r}")
        if self.base_tag_id < 0 or self.ee_tag_id < 0:
            raise SessionError(f"session tag ids must be >= 0, got base {self.base_tag_id}, "
                               f"end effector {self.ee_tag_id}")
        if self.format_version != FORMAT_VERSION:
            raise SessionError(f"unsupported session format_version {self.format_version} "
                               f"(this reader knows {FORMAT_VERSION})")
        if self.source not in SOURCES:
            raise SessionError(f"session source must be one of {SOURCES}, got {self.source!r}")
        if int(self.frame_width) <= 0 or int(self.frame_height) <= 0:
            raise SessionError(f"frame size must be positive, got {self.frame_width}x"
                               f"{self.frame_height}")
        _matrix(self.camera_matrix, (3, 3), "camera_matrix")
        if self.plane_homography_px_to_m is None and self.camera_pose is None:
            raise SessionError("session.json needs plane_homography_px_to_m or camera_pose")
        if self.plane_homography_px_to_m is not None:
            h = _matrix(self.plane_homography_px_to_m, (3, 3), "plane_homography_px_to_m")
            if abs(np.linalg.det(h)) < 1e-300:
                raise SessionError("plane_homography_px_to_m is singular")
        if self.camera_pose is not None:
            if not isinstance(self.camera_pose, dict) or set(self.camera_pose) != {"rvec", "tvec"}:
                raise SessionError("camera_pose must be an object with keys rvec and tvec")
            _matrix(self.camera_pose["rvec"], (3,), "camera_pose.rvec")
            _matrix(self.camera_pose["tvec"], (3,), "camera_pose.tvec")
        if not np.isfinite(self.tag_size_m) or self.tag_size_m <= 0:
            raise SessionError(f"tag_size_m must be positive, got {self.tag_size_m}")
        if not np.isfinite(self.nominal_rate_hz) or self.nominal_rate_hz <= 0:
            raise SessionError(f"nominal_rate_hz must be positive, got {self.nominal_rate_hz}")
        if self.base_tag_id == self.ee_tag_id:
            raise SessionError(f"base and end-effector tag ids must differ "
                               f"(both {self.base_tag_id})")
        if self.video not in VIDEO_NAMES:
            raise SessionError(f"video must be one of {VIDEO_NAMES}, got {self.video!r}")
        return self

    def to_json(self) -> str:
        """session.json text (stable key order, so equal metadata gives equal bytes)."""
        return json.dumps(asdict(self), indent=2, sort_keys=True) + "\n"

    @classmethod
    def from_dict(cls, data: dict) -> SessionMeta:
        """Build and validate from parsed JSON; unknown or missing keys are SessionErrors."""
        if not isinstance(data, dict):
            raise SessionError("session.json must hold a JSON object")
        known = set(cls.__dataclass_fields__)
        unknown = sorted(set(data) - known)
        if unknown:
            raise SessionError(f"session.json has unknown keys: {', '.join(unknown)}")
        try:
            meta = cls(**data)
        except TypeError as exc:
            raise SessionError(f"session.json: {exc}") from None
        return meta.validate()

    def homography(self) -> np.ndarray:
        """Image pixels -> plane metres (3x3); derived from the camera pose when not stored."""
        if self.plane_homography_px_to_m is not None:
            return np.asarray(self.plane_homography_px_to_m, dtype=float)
        return np.linalg.inv(plane_to_pixel_homography(
            self.camera_matrix, self.camera_pose["rvec"], self.camera_pose["tvec"]))


def _matrix(value, shape: tuple, name: str) -> np.ndarray:
    """A finite float array of the given shape, or a SessionError naming the field."""
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise SessionError(f"{name} must be numeric") from None
    if arr.shape != shape:
        raise SessionError(f"{name} must be an array of shape {shape}, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise SessionError(f"{name} must hold finite numbers, got {np.asarray(value).tolist()}")
    return arr


def read_meta(path: str | Path) -> SessionMeta:
    """The one reader of session.json (a session directory's, or a calibration file of the
    same layout written by `stabilize-calibrate`), validated; SessionError (one line) when it
    is missing, unreadable, not JSON or not a session's metadata."""
    path = Path(path)
    if path.is_dir():
        path = path / SESSION_JSON
    try:
        text = path.read_text()
    except FileNotFoundError:
        raise SessionError(f"{path}: not found") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise SessionError(f"{path}: cannot read ({exc})") from None
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise SessionError(f"{path}: invalid JSON ({exc.msg} at line {exc.lineno})") from None
    return SessionMeta.from_dict(data)
