"""Recorded camera sessions (DESIGN.md): a directory with session.json, a lossless video,
frames.csv (`frame,t` capture times), optional motors.csv and truth.csv.

Why a sidecar layout: video files carry no capture timestamps, so times live in frames.csv
and everything needed to turn pixels into plane metres lives in session.json. Sessions are
written atomically (a hidden temporary directory beside the target, renamed at the end) and
never replace an existing directory unless `force=True`. Reading validates everything and
raises `SessionError` with a one-line message.
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
from collections.abc import Iterable, Iterator
from dataclasses import asdict, dataclass, field
from pathlib import Path

import cv2
import numpy as np

from stabilizer.interfaces import Frame

FORMAT_VERSION = 1
SESSION_JSON = "session.json"
FRAMES_CSV = "frames.csv"
MOTORS_CSV = "motors.csv"
TRUTH_CSV = "truth.csv"
VIDEO_NAMES = ("video.mkv", "video.avi")

FRAMES_COLUMNS = ("frame", "t")
MOTORS_COLUMNS = ("t", "goal_pan", "present_pan", "goal_ext", "present_ext")
TRUTH_COLUMNS = ("t", "base_x", "base_y", "ee_x", "ee_y")

VIDEO_FOURCC = "FFV1"
"""FFV1 in Matroska: lossless (checked on this OpenCV build); lossy codecs move corners ~0.15 px."""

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
        rot, _ = cv2.Rodrigues(np.asarray(self.camera_pose["rvec"], dtype=float))
        t = np.asarray(self.camera_pose["tvec"], dtype=float)
        plane_to_px = np.asarray(self.camera_matrix, dtype=float) @ np.column_stack(
            [rot[:, 0], rot[:, 1], t])
        return np.linalg.inv(plane_to_px)


def _matrix(value, shape: tuple, name: str) -> np.ndarray:
    """A finite float array of the given shape, or a SessionError naming the field."""
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise SessionError(f"{name} must be numeric") from None
    if arr.shape != shape or not np.all(np.isfinite(arr)):
        raise SessionError(f"{name} must be a finite array of shape {shape}, got {arr.shape}")
    return arr


def px_to_plane(homography: np.ndarray, pts_px: np.ndarray) -> np.ndarray:
    """Apply an image->plane homography to (N, 2) pixel points: (N, 2) plane metres."""
    pts = np.atleast_2d(np.asarray(pts_px, dtype=float))
    hom = np.column_stack([pts, np.ones(len(pts))]) @ np.asarray(homography).T
    return hom[:, :2] / hom[:, 2:3]


# ---------------------------------------------------------------- CSV helpers

def format_csv(columns: Iterable[str], rows: np.ndarray, fmt: str = "%.9g") -> str:
    """CSV text with a header row; fixed float format so equal data gives equal bytes."""
    columns = list(columns)
    rows = np.asarray(rows, dtype=float).reshape(-1, len(columns)) if len(rows) else \
        np.zeros((0, len(columns)))
    if rows.shape[1] != len(columns):
        raise ValueError(f"{len(columns)} columns but rows have {rows.shape[1]}")
    lines = [",".join(columns)]
    lines += [",".join(fmt % v for v in row) for row in rows]
    return "\n".join(lines) + "\n"


def write_csv(path: Path, columns: Iterable[str], rows: np.ndarray, fmt: str = "%.9g") -> None:
    """Write a CSV with a header row (see format_csv)."""
    Path(path).write_text(format_csv(columns, rows, fmt))


def read_csv(path: Path, required: Iterable[str]) -> dict[str, np.ndarray]:
    """Read a numeric CSV with a header ('#' comment lines allowed) into column arrays;
    SessionError when the file, a required column or a number is missing or bad."""
    path = Path(path)
    if not path.is_file():
        raise SessionError(f"{path}: file not found")
    lines = [ln.strip() for ln in path.read_text().splitlines()]
    lines = [ln for ln in lines if ln and not ln.startswith("#")]
    if not lines:
        raise SessionError(f"{path}: empty (no header row)")
    header = [h.strip() for h in lines[0].split(",")]
    missing = [c for c in required if c not in header]
    if missing:
        raise SessionError(f"{path}: missing column(s) {', '.join(missing)} "
                           f"(header is {','.join(header)})")
    data = np.zeros((len(lines) - 1, len(header)))
    for i, ln in enumerate(lines[1:]):
        cells = ln.split(",")
        if len(cells) != len(header):
            raise SessionError(f"{path}: line {i + 2} has {len(cells)} fields, "
                               f"expected {len(header)}")
        try:
            data[i] = [float(c) for c in cells]
        except ValueError:
            raise SessionError(f"{path}: line {i + 2} is not numeric: {ln[:60]!r}") from None
    if not np.all(np.isfinite(data)):
        raise SessionError(f"{path}: contains NaN or infinite values")
    return {name: data[:, j] for j, name in enumerate(header)}


# ---------------------------------------------------------------- video

def open_video_writer(path: Path, size_wh: tuple[int, int], rate_hz: float) -> cv2.VideoWriter:
    """A lossless (FFV1) greyscale video writer; SessionError if this OpenCV cannot write it."""
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*VIDEO_FOURCC), float(rate_hz),
                             tuple(int(v) for v in size_wh), False)
    if not writer.isOpened():
        raise SessionError(f"{path}: this OpenCV build cannot write {VIDEO_FOURCC} video")
    return writer


def read_video(path: Path) -> Iterator[np.ndarray]:
    """Frames of a video file as 2-D uint8 grey images."""
    cap = cv2.VideoCapture(str(path))
    if not cap.isOpened():
        raise SessionError(f"{path}: cannot open video")
    try:
        while True:
            ok, img = cap.read()
            if not ok:
                return
            yield img[:, :, 0].copy() if img.ndim == 3 else img
    finally:
        cap.release()


# ---------------------------------------------------------------- writer

class SessionWriter:
    """Write a session frame by frame; `close()` commits it atomically (rename).

    Use as a context manager: on an exception the temporary directory is removed and the
    target is left untouched.
    """

    def __init__(self, target: Path, meta: SessionMeta, force: bool = False):
        self.target = Path(target)
        self.meta = meta.validate()
        self.force = force
        if self.target.exists() and not force:
            raise SessionError(f"{self.target} exists (use force to overwrite)")
        parent = self.target.parent
        parent.mkdir(parents=True, exist_ok=True)
        self._tmp = Path(tempfile.mkdtemp(prefix=f".{self.target.name}.", dir=parent))
        self._video = open_video_writer(self._tmp / meta.video,
                                        (meta.frame_width, meta.frame_height),
                                        meta.nominal_rate_hz)
        self._frame_t: list[float] = []
        self._motors: list[tuple] = []
        self._truth: list[tuple] = []

    def add_frame(self, t_s: float, image: np.ndarray) -> None:
        """Append one grey frame captured at t_s."""
        if image.shape != (self.meta.frame_height, self.meta.frame_width):
            raise SessionError(f"frame shape {image.shape} does not match session "
                               f"{self.meta.frame_height}x{self.meta.frame_width}")
        if self._frame_t and t_s <= self._frame_t[-1]:
            raise SessionError(f"frame times must increase ({t_s} after {self._frame_t[-1]})")
        self._video.write(np.ascontiguousarray(image, dtype=np.uint8))
        self._frame_t.append(float(t_s))

    def add_motors(self, t_s, goal_pan, present_pan, goal_ext, present_ext) -> None:
        """Append one motors.csv row (rad; ext is the DoF-3 motor angle)."""
        self._motors.append((t_s, goal_pan, present_pan, goal_ext, present_ext))

    def add_truth(self, t_s, base_xy_m, ee_xy_m) -> None:
        """Append one truth.csv row (plane metres)."""
        self._truth.append((t_s, base_xy_m[0], base_xy_m[1], ee_xy_m[0], ee_xy_m[1]))

    def close(self) -> Path:
        """Finish the files and rename the temporary directory onto the target."""
        self._video.release()
        frames = np.column_stack([np.arange(len(self._frame_t)), self._frame_t]) \
            if self._frame_t else np.zeros((0, 2))
        (self._tmp / FRAMES_CSV).write_text(_frames_csv(frames))
        if self._motors:
            write_csv(self._tmp / MOTORS_CSV, MOTORS_COLUMNS, np.array(self._motors))
        if self._truth:
            write_csv(self._tmp / TRUTH_CSV, TRUTH_COLUMNS, np.array(self._truth))
        (self._tmp / SESSION_JSON).write_text(self.meta.to_json())
        if self.target.exists():
            if not self.force:
                self.abort()
                raise SessionError(f"{self.target} appeared while writing (use force)")
            old = Path(tempfile.mkdtemp(prefix=f".{self.target.name}.old.", dir=self.target.parent))
            os.replace(self.target, old / "x")
            os.replace(self._tmp, self.target)
            shutil.rmtree(old, ignore_errors=True)
        else:
            os.replace(self._tmp, self.target)
        return self.target

    def abort(self) -> None:
        """Drop everything written so far."""
        self._video.release()
        shutil.rmtree(self._tmp, ignore_errors=True)

    def __enter__(self) -> SessionWriter:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is None:
            self.close()
        else:
            self.abort()


def _frames_csv(frames: np.ndarray) -> str:
    """frames.csv text: integer frame index, capture time with microsecond-exact digits."""
    lines = [",".join(FRAMES_COLUMNS)]
    lines += [f"{int(i)},{t:.9f}" for i, t in frames]
    return "\n".join(lines) + "\n"


# ---------------------------------------------------------------- reader

@dataclass
class Session:
    """A validated recorded session. Implements FrameSource (`frames()` yields grey images)."""

    path: Path
    meta: SessionMeta
    frame_t_s: np.ndarray
    motors: dict[str, np.ndarray] | None
    truth: dict[str, np.ndarray] | None

    @property
    def video_path(self) -> Path:
        return self.path / self.meta.video

    def frames(self) -> Iterator[Frame]:
        """Frames in capture order; SessionError if the video and frames.csv disagree."""
        n = 0
        for n, image in enumerate(read_video(self.video_path), start=1):
            if n > len(self.frame_t_s):
                raise SessionError(f"{self.video_path}: more frames than {FRAMES_CSV} rows "
                                   f"({len(self.frame_t_s)})")
            if image.shape != (self.meta.frame_height, self.meta.frame_width):
                raise SessionError(f"{self.video_path}: frame shape {image.shape} differs from "
                                   f"session.json")
            yield Frame(index=n - 1, t_s=float(self.frame_t_s[n - 1]), image=image)
        if n != len(self.frame_t_s):
            raise SessionError(f"{self.video_path}: {n} frames but {FRAMES_CSV} has "
                               f"{len(self.frame_t_s)} rows")


def read_session(path: Path) -> Session:
    """Open and validate a session directory (metadata, CSVs, video presence)."""
    path = Path(path)
    if not path.is_dir():
        raise SessionError(f"{path}: not a session directory")
    js = path / SESSION_JSON
    if not js.is_file():
        raise SessionError(f"{path}: no {SESSION_JSON}")
    try:
        data = json.loads(js.read_text())
    except json.JSONDecodeError as exc:
        raise SessionError(f"{js}: invalid JSON ({exc.msg} at line {exc.lineno})") from None
    meta = SessionMeta.from_dict(data)
    if not (path / meta.video).is_file():
        raise SessionError(f"{path}: video file {meta.video} missing")
    frames = read_csv(path / FRAMES_CSV, FRAMES_COLUMNS)
    idx, t = frames["frame"], frames["t"]
    if not np.array_equal(idx, np.arange(len(idx))):
        raise SessionError(f"{path / FRAMES_CSV}: frame column must count 0, 1, 2, ...")
    if len(t) > 1 and not np.all(np.diff(t) > 0):
        raise SessionError(f"{path / FRAMES_CSV}: capture times must strictly increase")
    motors = read_csv(path / MOTORS_CSV, MOTORS_COLUMNS) if (path / MOTORS_CSV).exists() else None
    truth = read_csv(path / TRUTH_CSV, TRUTH_COLUMNS) if (path / TRUTH_CSV).exists() else None
    return Session(path=path, meta=meta, frame_t_s=t, motors=motors, truth=truth)
