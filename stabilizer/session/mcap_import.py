"""Read a recorded camera session back from an MCAP file written by `stabilize-export`
(layout in `stabilizer.session.mcap_layout`), as the same `Session` the directory reader gives, so
`stabilize --replay run.mcap` replays it; `open_session` picks the reader by path.

Metadata and tables come from the file's attachments (exact float64); frames are the
PNG images of the camera topic, decoded with the schema stored in the file
(`mcap_protobuf.decoder`), each checked against its frames.csv time.

mcap, its protobuf decoder and OpenCV are imported where they are used: importing this
module (as `stabilize` does for `open_session`) stays cheap.
"""

from __future__ import annotations

import json
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np

import stabilizer.session.mcap_layout as L
from stabilizer.interfaces import Frame
from stabilizer.session.meta import FRAMES, MOTORS, TRUTH, SessionError, SessionMeta
from stabilizer.session.reader import Session, read_session

MCAP_SUFFIX = ".mcap"
IMAGE_SCHEMA = "foxglove.CompressedImage"


@dataclass
class McapSession(Session):
    """A session whose frames are the PNG images of an MCAP file (`path` is the file)."""

    @property
    def video_path(self) -> Path:
        return self.path

    def frames(self) -> Iterator[Frame]:
        """Frames in capture order; SessionError if images and frames.csv disagree."""
        from mcap.reader import make_reader
        from mcap_protobuf.decoder import DecoderFactory

        n = 0
        try:
            with open(self.path, "rb") as f:
                reader = make_reader(f, decoder_factories=[DecoderFactory()])
                for _, _, message, image in reader.iter_decoded_messages(
                        topics=[L.IMAGE_TOPIC], log_time_order=True):
                    if n >= len(self.frame_t_s):
                        raise SessionError(f"{self.path}: more images than {L.FRAMES_ATTACHMENT} "
                                           f"rows ({len(self.frame_t_s)})")
                    t_s = float(self.frame_t_s[n])
                    if message.log_time != L.time_ns(t_s):
                        raise SessionError(f"{self.path}: image {n} logged at "
                                           f"{message.log_time} ns, frames.csv says {t_s} s")
                    yield Frame(index=n, t_s=t_s, image=self._decode(image.data, image.format, n))
                    n += 1
        except SessionError:
            raise
        except Exception as exc:  # mcap, zstd, lz4 and protobuf each have their own types
            raise SessionError(f"{self.path}: cannot read MCAP ({exc})") from None
        if n != len(self.frame_t_s):
            raise SessionError(f"{self.path}: {n} images but frames.csv has "
                               f"{len(self.frame_t_s)} rows")

    def _decode(self, data: bytes, fmt: str, n: int) -> np.ndarray:
        """A grey uint8 image of the session's size from a PNG payload."""
        if fmt != "png":
            raise SessionError(f"{self.path}: image {n} is {fmt!r}, expected lossless png")
        import cv2

        img = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_UNCHANGED)
        shape = (self.meta.frame_height, self.meta.frame_width)
        if img is None or img.dtype != np.uint8 or img.shape != shape:
            raise SessionError(f"{self.path}: image {n} is not a {shape[1]}x{shape[0]} grey "
                               f"8-bit PNG")
        return img


def _attachments(path: Path) -> tuple[dict[str, bytes], dict]:
    """Attachments by name and the summary (schemas, channels, statistics) of an MCAP file."""
    from mcap.reader import make_reader

    try:
        with open(path, "rb") as f:
            reader = make_reader(f)
            summary = reader.get_summary()
            attachments = {a.name: a.data for a in reader.iter_attachments()}
    except Exception as exc:  # mcap, zstd, lz4 and struct each have their own types
        raise SessionError(f"{path}: not a readable MCAP file ({exc})") from None
    if summary is None:
        raise SessionError(f"{path}: MCAP file has no summary section (not finished?)")
    return attachments, summary


def _table(attachments: dict[str, bytes], name: str, columns, path: Path,
           required: bool) -> dict[str, np.ndarray] | None:
    if name not in attachments:
        if required:
            raise SessionError(f"{path}: no {name} attachment (not written by stabilize-export)")
        return None
    try:
        table = L.parse_table(attachments[name].decode(), columns, name)
    except (ValueError, UnicodeDecodeError) as exc:
        raise SessionError(f"{path}: attachment {exc}") from None
    if not all(np.all(np.isfinite(v)) for v in table.values()):
        raise SessionError(f"{path}: attachment {name} has NaN or infinite values")
    return table


def read_mcap_session(path: Path) -> McapSession:
    """Open and validate a session MCAP file (metadata, tables, image channel and count)."""
    path = Path(path)
    if not path.is_file():
        raise SessionError(f"{path}: no such MCAP file")
    attachments, summary = _attachments(path)
    if L.SESSION_ATTACHMENT not in attachments:
        raise SessionError(f"{path}: no {L.SESSION_ATTACHMENT} attachment "
                           f"(not written by stabilize-export)")
    try:
        data = json.loads(attachments[L.SESSION_ATTACHMENT])
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise SessionError(f"{path}: attachment {L.SESSION_ATTACHMENT} is not JSON ({exc})") \
            from None
    meta = SessionMeta.from_dict(data)
    frames = _table(attachments, L.FRAMES_ATTACHMENT, FRAMES.columns, path, True)
    idx, t = frames["frame"], frames["t"]
    if not np.array_equal(idx, np.arange(len(idx))):
        raise SessionError(f"{path}: {L.FRAMES_ATTACHMENT} frame column must count 0, 1, ...")
    if len(t) > 1 and not np.all(np.diff(t) > 0):
        raise SessionError(f"{path}: {L.FRAMES_ATTACHMENT} capture times must strictly increase")
    images = [(cid, c) for cid, c in summary.channels.items() if c.topic == L.IMAGE_TOPIC]
    if len(images) != 1:
        raise SessionError(f"{path}: expected one {L.IMAGE_TOPIC} channel, found {len(images)}")
    cid, channel = images[0]
    schema = summary.schemas.get(channel.schema_id)
    if schema is None or schema.name != IMAGE_SCHEMA:
        raise SessionError(f"{path}: {L.IMAGE_TOPIC} is not {IMAGE_SCHEMA}")
    count = summary.statistics.channel_message_counts.get(cid, 0) if summary.statistics else None
    if count != len(t):
        raise SessionError(f"{path}: {count} images but {L.FRAMES_ATTACHMENT} has {len(t)} rows")
    motors = _table(attachments, L.MOTORS_ATTACHMENT, MOTORS.columns, path, False)
    truth = _table(attachments, L.TRUTH_ATTACHMENT, TRUTH.columns, path, False)
    return McapSession(path=path, meta=meta, frame_t_s=t, motors=motors, truth=truth)


def is_mcap(path: Path) -> bool:
    """An exported session file (stabilize-export), not a session directory."""
    return Path(path).suffix.lower() == MCAP_SUFFIX and not Path(path).is_dir()


def open_session(path: Path) -> Session:
    """A session directory (read_session) or a `.mcap` file (read_mcap_session)."""
    path = Path(path)
    return read_mcap_session(path) if is_mcap(path) else read_session(path)
