"""A live camera (or a video file opened as one) as a FrameSource, through cv2.VideoCapture.

Capture times: the driver's (CAP_PROP_POS_MSEC: V4L2 buffer timestamps, a file's
presentation times) when it gives strictly increasing values, else the time the frame was
received (monotonic clock). Times are relative to the first frame. A file is paced at its
own timestamps by default, so the loop, and servos on a bus, see it in real time as they
would a camera. OpenCV is imported where it is used: importing this module stays cheap.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from stabilizer.interfaces import Frame

if TYPE_CHECKING:
    import cv2


class CameraError(ValueError):
    """The camera or video cannot be opened or read (one-line message)."""


def parse_device(device: str) -> int | str:
    """'0' -> device index 0; anything else is a path (/dev/video2, file.mkv)."""
    text = str(device).strip()
    return int(text) if text.isdigit() else text


def to_grey(image: np.ndarray) -> np.ndarray:
    """A 2-D uint8 grey image from what VideoCapture returns (grey video decodes as BGR)."""
    if image.ndim == 2:
        return image
    if np.array_equal(image[:, :, 0], image[:, :, 1]) and np.array_equal(image[:, :, 1],
                                                                         image[:, :, 2]):
        return image[:, :, 0].copy()  # lossless round trip of a grey recording
    import cv2

    return cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)


class CameraFrames:
    """FrameSource over cv2.VideoCapture; `frames()` opens the device each time it is called.

    `pace` (default: only for files) sleeps so frames come out at their timestamps;
    `max_frames` / `duration_s` end a live stream.
    """

    def __init__(self, device: str | int, pace: bool | None = None,
                 max_frames: int | None = None, duration_s: float | None = None,
                 clock: Callable[[], float] = time.monotonic):
        self.device = parse_device(device) if isinstance(device, str) else device
        self.is_file = isinstance(self.device, str) and Path(self.device).is_file()
        if isinstance(self.device, str) and not self.is_file and \
                not self.device.startswith("/dev/"):
            raise CameraError(f"{self.device}: no such video file or camera device")
        self.pace = self.is_file if pace is None else pace
        self.max_frames = max_frames
        self.duration_s = duration_s
        self.clock = clock
        self.timestamps = "unknown"
        """'driver' or 'receive' once frames() has decided."""
        self.size_wh, self.rate_hz = self.probe()

    def _open(self) -> cv2.VideoCapture:
        import cv2

        cv2.utils.logging.setLogLevel(cv2.utils.logging.LOG_LEVEL_ERROR)
        cap = cv2.VideoCapture(self.device)
        if not cap.isOpened():
            raise CameraError(f"cannot open camera {self.device!r}")
        return cap

    def probe(self) -> tuple[tuple[int, int], float]:
        """(width, height) and the nominal rate (Hz; 0 when the driver does not say)."""
        import cv2

        cap = self._open()
        try:
            w, h = int(cap.get(cv2.CAP_PROP_FRAME_WIDTH)), int(cap.get(cv2.CAP_PROP_FRAME_HEIGHT))
            rate = float(cap.get(cv2.CAP_PROP_FPS) or 0.0)
        finally:
            cap.release()
        if w <= 0 or h <= 0:
            raise CameraError(f"camera {self.device!r} reports no frame size")
        return (w, h), rate if np.isfinite(rate) and rate > 0 else 0.0

    def frames(self) -> Iterator[Frame]:
        cap = self._open()
        try:
            yield from self._frames(cap)
        finally:
            cap.release()

    def _frames(self, cap: cv2.VideoCapture) -> Iterator[Frame]:
        import cv2

        raw: list[tuple[np.ndarray, float, float]] = []  # (image, driver ms, receive s)
        start_wall = None
        t_first_driver = t_first_rx = None
        index = 0
        while self.max_frames is None or index < self.max_frames:
            ok, image = cap.read()
            if not ok:
                break
            raw.append((to_grey(image), float(cap.get(cv2.CAP_PROP_POS_MSEC)), self.clock()))
            if self.timestamps == "unknown":
                if len(raw) < 2:
                    continue
                (_, d0, r0), (_, d1, _) = raw[0], raw[1]
                self.timestamps = "driver" if np.isfinite(d0) and d1 > d0 >= 0 else "receive"
                t_first_driver, t_first_rx = d0, r0
            while raw:
                img, d_ms, rx_s = raw.pop(0)
                t = ((d_ms - t_first_driver) / 1e3 if self.timestamps == "driver"
                     else rx_s - t_first_rx)
                if self.duration_s is not None and t > self.duration_s or \
                        self.max_frames is not None and index >= self.max_frames:
                    return
                if self.pace:
                    start_wall = self.clock() - t if start_wall is None else start_wall
                    delay = start_wall + t - self.clock()
                    if delay > 0:
                        time.sleep(delay)
                yield Frame(index=index, t_s=t, image=img)
                index += 1
        if raw:  # a one-frame stream: its only time is 0
            self.timestamps = "receive" if self.timestamps == "unknown" else self.timestamps
            yield Frame(index=index, t_s=0.0, image=raw[0][0])
