"""A camera served over a Unix socket (`sim emulate --camera-link SOCK`): the emulated
world's overhead camera for `stabilize --backend dynamixel --camera-device stream:SOCK`.

Wire format, each message `u32 json_len | json | u32 image_len | image bytes` (little
endian): the first message is the header {"meta": session.json dict, "camera": "ideal" |
"render"}; then one message per frame {"index", "t", "base", "ee"} (plane metres, ideal
camera, null when not seen) or {"index", "t", "w", "h"} with a w*h grey image. The server
sends each frame when it is delivered (capture time + camera latency, wall clock), so the
client sees the lag a real camera has. The client's first byte (sent when it starts
reading frames, after the servos are configured) starts the emulated world's clock.
"""

from __future__ import annotations

import json
import socket
import struct
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from stabilizer.interfaces import Frame, Observation
from stabilizer.session.meta import SessionMeta

PREFIX = "stream:"


class StreamError(ValueError):
    """The stream socket is absent or sent something malformed (one line)."""


def encode_message(header: dict, image: np.ndarray | None = None) -> bytes:
    """One message: JSON header and optional raw grey image."""
    js = json.dumps(header).encode()
    img = b"" if image is None else np.ascontiguousarray(image, np.uint8).tobytes()
    return struct.pack("<I", len(js)) + js + struct.pack("<I", len(img)) + img


def _recv_exact(sock: socket.socket, n: int) -> bytes | None:
    out = bytearray()
    while len(out) < n:
        chunk = sock.recv(n - len(out))
        if not chunk:
            return None
        out += chunk
    return bytes(out)


def recv_message(sock: socket.socket) -> tuple[dict, bytes] | None:
    """(header, image bytes) or None at end of stream."""
    head = _recv_exact(sock, 4)
    if head is None:
        return None
    js = _recv_exact(sock, struct.unpack("<I", head)[0])
    size = _recv_exact(sock, 4)
    if js is None or size is None:
        raise StreamError("camera stream ended inside a message")
    img = _recv_exact(sock, struct.unpack("<I", size)[0]) if struct.unpack("<I", size)[0] else b""
    try:
        return json.loads(js), img
    except json.JSONDecodeError:
        raise StreamError("camera stream sent malformed JSON") from None


def _xy(value) -> np.ndarray | None:
    return None if value is None else np.asarray(value, float)


class StreamCamera:
    """FrameSource over the socket; `meta` (session.json of the emulated camera) and
    `camera` are read from the header on construction."""

    def __init__(self, path: str | Path):
        self.path = Path(str(path).removeprefix(PREFIX))
        if not self.path.exists():
            raise StreamError(f"{self.path}: no camera stream (start `sim emulate "
                              f"--camera-link {self.path}` first)")
        self._sock = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        try:
            self._sock.connect(str(self.path))
        except OSError as exc:
            raise StreamError(f"{self.path}: cannot connect ({exc.strerror})") from None
        first = recv_message(self._sock)
        if first is None or "meta" not in first[0]:
            raise StreamError(f"{self.path}: no header from the camera stream")
        self.meta = SessionMeta.from_dict(first[0]["meta"])
        self.camera = first[0].get("camera", "render")

    def frames(self) -> Iterator[Frame]:
        try:
            self._sock.sendall(b"\x01")
            while (msg := recv_message(self._sock)) is not None:
                h, img = msg
                t = float(h["t"])
                if self.camera == "ideal":
                    yield Frame(int(h["index"]), t, None,
                                Observation(t, _xy(h.get("base")), _xy(h.get("ee"))))
                else:
                    image = np.frombuffer(img, np.uint8).reshape(int(h["h"]), int(h["w"]))
                    yield Frame(int(h["index"]), t, image)
        finally:
            self._sock.close()
