"""The session video: lossless greyscale frames in and out through OpenCV (imported where it
is used: importing this module stays cheap)."""

from __future__ import annotations

import os
from collections.abc import Iterator
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from stabilizer.session.meta import SessionError

if TYPE_CHECKING:
    import cv2

# FFmpeg's own log lines ("[matroska,webm @ 0x...] File ended prematurely") would land on
# stderr beside the command's one line; OpenCV's FFmpeg backend reads this level (-8 =
# AV_LOG_QUIET) when it first opens a video. Our own checks report a short video.
os.environ.setdefault("OPENCV_FFMPEG_LOGLEVEL", "-8")

VIDEO_FOURCC = "FFV1"
"""FFV1 in Matroska: lossless (checked on this OpenCV build); lossy codecs move corners ~0.15 px."""


def open_video_writer(path: Path, size_wh: tuple[int, int], rate_hz: float) -> cv2.VideoWriter:
    """A lossless (FFV1) greyscale video writer; SessionError if this OpenCV cannot write it."""
    import cv2

    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*VIDEO_FOURCC), float(rate_hz),
                             tuple(int(v) for v in size_wh), False)
    if not writer.isOpened():
        raise SessionError(f"{path}: this OpenCV build cannot write {VIDEO_FOURCC} video")
    return writer


def read_video(path: Path) -> Iterator[np.ndarray]:
    """Frames of a video file as 2-D uint8 grey images."""
    import cv2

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
