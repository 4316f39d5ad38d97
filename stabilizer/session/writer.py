"""Writing a recorded session (layout in `stabilizer.session.meta`) frame by frame.

Sessions are written atomically (a hidden temporary directory beside the target, renamed at
the end, removed on any failure or interrupt) with the permissions the umask gives, and never
replace an existing directory unless `force=True` -- and even then only a directory this tool
wrote (`check_replaceable`): anything else may hold the user's data.
"""

from __future__ import annotations

import os
import shutil
import tempfile
from collections.abc import Callable, Iterable, Iterator
from pathlib import Path

import numpy as np

import clikit
from clikit import BadInput
from stabilizer.interfaces import Frame
from stabilizer.session.csv_table import write_csv
from stabilizer.session.meta import (
    FRAMES,
    MOTORS,
    SESSION_JSON,
    TRUTH,
    VIDEO_NAMES,
    SessionError,
    SessionMeta,
    read_meta,
)
from stabilizer.session.video import open_video_writer

SESSION_FILES = frozenset({SESSION_JSON, FRAMES.name, MOTORS.name, TRUTH.name, *VIDEO_NAMES})
"""Every name a session directory written by `SessionWriter` may hold."""


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def check_replaceable(target: Path) -> None:
    """SessionError unless ``target`` may be replaced by a new session: an empty directory, or
    one holding a session.json that parses as a session and nothing but session files."""
    target = Path(target)
    if target.is_symlink() or (target.exists() and not target.is_dir()):
        raise SessionError(f"{target}: is not a directory; refusing to replace it with a "
                           "session")
    entries = sorted(p.name for p in target.iterdir())
    if not entries:
        return
    foreign = [n for n in entries if n not in SESSION_FILES]
    if foreign or SESSION_JSON not in entries:
        what = f"holds {', '.join(foreign[:3])}" if foreign else f"has no {SESSION_JSON}"
        raise SessionError(f"{target}: not a session directory ({what}); refusing to replace "
                           "it even with --force")
    try:
        read_meta(target)
    except (ValueError, OSError) as exc:
        raise SessionError(f"{target}: its {SESSION_JSON} is not a valid session ({exc}); "
                           "refusing to replace it even with --force") from None


def check_session_output(target: Path | None, force: bool, option: str) -> Path | None:
    """A session directory given as `option` that may be written: clikit.check_output, and
    with --force only a session this tool wrote is replaced, never the user's directory
    (BadInput otherwise)."""
    target = clikit.check_output(target, force, option, directory=True)
    if target is not None and target.exists():
        try:
            check_replaceable(target)
        except SessionError as exc:
            raise BadInput(f"{option} {exc}") from None
    return target


class SessionWriter:
    """Write a session frame by frame; `close()` commits it atomically (rename).

    Use as a context manager: on an exception the temporary directory is removed and the
    target is left untouched.
    """

    def __init__(self, target: Path, meta: SessionMeta, force: bool = False):
        self.target = Path(target)
        self.meta = meta.validate()
        self.force = force
        if self.target.exists() or self.target.is_symlink():
            if not force:
                raise SessionError(f"{self.target} exists (use --force to overwrite)")
            check_replaceable(self.target)
        parent = self.target.parent
        if not parent.is_dir():
            raise SessionError(f"{self.target}: directory {parent} does not exist")
        self._tmp = Path(tempfile.mkdtemp(prefix=f".{self.target.name}.", dir=parent))
        os.chmod(self._tmp, 0o777 & ~_umask())  # mkdtemp made it 0700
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
        try:
            return self._commit()
        except BaseException:
            self.abort()
            raise

    def _commit(self) -> Path:
        self._video.release()
        frames = np.column_stack([np.arange(len(self._frame_t)), self._frame_t]) \
            if self._frame_t else np.zeros((0, 2))
        (self._tmp / FRAMES.name).write_text(_frames_csv(frames))
        if self._motors:
            write_csv(self._tmp / MOTORS.name, MOTORS.columns, np.array(self._motors))
        if self._truth:
            write_csv(self._tmp / TRUTH.name, TRUTH.columns, np.array(self._truth))
        (self._tmp / SESSION_JSON).write_text(self.meta.to_json())
        if self.target.exists():
            if not self.force:
                raise SessionError(f"{self.target} appeared while writing (use --force)")
            check_replaceable(self.target)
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
    lines = [",".join(FRAMES.columns)]
    lines += [f"{int(i)},{t:.9f}" for i, t in frames]
    return "\n".join(lines) + "\n"


def record_frames(frames: Iterable[Frame], writer: SessionWriter,
                  truth_at: Callable[[float], tuple] | None = None,
                  motors_after: Callable[[Frame], tuple | None] | None = None
                  ) -> Iterator[Frame]:
    """Pass image frames through while adding them to `writer` (the caller commits it); once
    a frame has been used, its motors row `motors_after(frame)` (goal_pan, present_pan,
    goal_ext, present_ext; None: no row) and its truth `truth_at(t_s)` (base, ee in m)."""
    for frame in frames:
        if frame.image is None:
            raise SessionError("recording a session needs image frames (--camera render)")
        writer.add_frame(frame.t_s, frame.image)
        yield frame
        if motors_after is not None:
            row = motors_after(frame)
            if row is not None:
                writer.add_motors(frame.t_s, *row)
        if truth_at is not None:
            writer.add_truth(frame.t_s, *truth_at(frame.t_s))
