"""Reading a recorded session (layout in `stabilizer.session.meta`): everything is validated,
and every problem is a `SessionError` with a one-line message."""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from stabilizer.interfaces import Frame
from stabilizer.session.csv_table import read_csv
from stabilizer.session.meta import (
    FRAMES,
    MOTORS,
    SESSION_JSON,
    TRUTH,
    CsvFile,
    SessionError,
    SessionMeta,
    read_meta,
)
from stabilizer.session.video import read_video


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
                raise SessionError(f"{self.video_path}: more frames than {FRAMES.name} rows "
                                   f"({len(self.frame_t_s)})")
            if image.shape != (self.meta.frame_height, self.meta.frame_width):
                raise SessionError(f"{self.video_path}: frame shape {image.shape} differs from "
                                   f"session.json")
            yield Frame(index=n - 1, t_s=float(self.frame_t_s[n - 1]), image=image)
        if n != len(self.frame_t_s):
            raise SessionError(f"{self.video_path}: {n} frames but {FRAMES.name} has "
                               f"{len(self.frame_t_s)} rows")


def read_session(path: Path) -> Session:
    """Open and validate a session directory (metadata, CSVs, video presence)."""
    path = Path(path)
    if not path.is_dir():
        raise SessionError(f"{path}: not a session directory")
    if not (path / SESSION_JSON).is_file():
        raise SessionError(f"{path}: no {SESSION_JSON}")
    meta = read_meta(path)
    if not (path / meta.video).is_file():
        raise SessionError(f"{path}: video file {meta.video} missing")
    frames = read_csv(path / FRAMES.name, FRAMES.columns)
    idx, t = frames["frame"], frames["t"]
    if not np.array_equal(idx, np.arange(len(idx))):
        raise SessionError(f"{path / FRAMES.name}: frame column must count 0, 1, 2, ...")
    if len(t) > 1 and not np.all(np.diff(t) > 0):
        raise SessionError(f"{path / FRAMES.name}: capture times must strictly increase")
    return Session(path=path, meta=meta, frame_t_s=t, motors=_optional_csv(path, MOTORS),
                   truth=_optional_csv(path, TRUTH))


def _optional_csv(path: Path, csv_file: CsvFile) -> dict[str, np.ndarray] | None:
    """The columns of an optional session CSV, or None when the session has no such file."""
    file = path / csv_file.name
    return read_csv(file, csv_file.columns) if file.exists() else None
