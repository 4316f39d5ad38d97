"""Dynamixel Protocol 2.0 packets as pure functions over bytes: CRC-16, byte stuffing,
instruction and status packet encode/decode, and the parameter layouts of ping, read, write,
sync read, sync write, bulk read and bulk write.

Used by the bus emulator (`sim.emulator`), which must understand exactly what the real
dynamixel-sdk writes; the tests check these functions against the SDK's own packets.

Packet: FF FF FD 00 | ID | LEN_L LEN_H | INST | (ERR) | PARAMS... | CRC_L CRC_H,
LEN counts INST..CRC after stuffing; the CRC covers everything before it, stuffed.
"""

from __future__ import annotations

from dataclasses import dataclass

HEADER = b"\xff\xff\xfd\x00"
BROADCAST_ID = 0xFE
MAX_ID = 0xFC

PING = 0x01
READ = 0x02
WRITE = 0x03
STATUS = 0x55
SYNC_READ = 0x82
SYNC_WRITE = 0x83
BULK_READ = 0x92
BULK_WRITE = 0x93

# Error byte of a status packet: low 7 bits a result code, bit 7 the hardware alert
# (stabilizer.dynamixel.control_table.ERR_ALERT).
ERR_RESULT_FAIL = 1
ERR_INSTRUCTION = 2
ERR_CRC = 3
ERR_DATA_RANGE = 4
ERR_DATA_LENGTH = 5
ERR_DATA_LIMIT = 6
ERR_ACCESS = 7


def _crc_table() -> tuple[int, ...]:
    """Table of the MSB-first CRC-16 with polynomial 0x8005 (CRC-16/BUYPASS, init 0)."""
    table = []
    for byte in range(256):
        crc = byte << 8
        for _ in range(8):
            crc = ((crc << 1) ^ 0x8005) if crc & 0x8000 else (crc << 1)
        table.append(crc & 0xFFFF)
    return tuple(table)


_CRC_TABLE = _crc_table()


def crc16(data: bytes, crc: int = 0) -> int:
    """Dynamixel CRC-16: crc = (crc << 8) ^ T[(crc >> 8) ^ byte], polynomial 0x8005."""
    for byte in data:
        crc = ((crc << 8) ^ _CRC_TABLE[((crc >> 8) ^ byte) & 0xFF]) & 0xFFFF
    return crc


def stuff(body: bytes, before: bytes = b"\x00\x00") -> bytes:
    """Byte stuffing: after every FF FF FD in the body (instruction..params) insert an extra FD.

    `before` are the two bytes preceding the body on the wire (LEN_L LEN_H), which the SDK
    includes when it looks for the pattern.
    """
    out = bytearray()
    window = bytearray(before[-2:])
    for byte in body:
        out.append(byte)
        if byte == 0xFD and window[-2:] == b"\xff\xff":
            out.append(0xFD)
        window.append(byte)
    return bytes(out)


def unstuff(body: bytes) -> bytes:
    """Inverse of stuff(): drop the FD that follows every FF FF FD."""
    out = bytearray()
    i = 0
    while i < len(body):
        out.append(body[i])
        if body[i] == 0xFD and out[-3:-1] == b"\xff\xff" and i + 1 < len(body) \
                and body[i + 1] == 0xFD:
            i += 1
        i += 1
    return bytes(out)


def _encode(dxl_id: int, body: bytes) -> bytes:
    """Frame a body (instruction [+ error] + params): stuff, length, header, CRC."""
    if not 0 <= dxl_id <= BROADCAST_ID:
        raise ValueError(f"Dynamixel id {dxl_id} out of range 0..254")
    # The length bytes themselves take part in the SDK's stuffing look-back.
    provisional = (len(body) + 2).to_bytes(2, "little")
    stuffed = stuff(body, provisional)
    frame = HEADER + bytes([dxl_id]) + (len(stuffed) + 2).to_bytes(2, "little") + stuffed
    return frame + crc16(frame).to_bytes(2, "little")


def encode_instruction(dxl_id: int, instruction: int, params: bytes = b"") -> bytes:
    """Instruction packet for one id (or BROADCAST_ID)."""
    return _encode(dxl_id, bytes([instruction]) + bytes(params))


def encode_status(dxl_id: int, error: int = 0, params: bytes = b"") -> bytes:
    """Status packet (instruction 0x55) from one device: error byte then params."""
    return _encode(dxl_id, bytes([STATUS, error]) + bytes(params))


@dataclass(frozen=True)
class Packet:
    """A decoded packet: id, instruction, and the unstuffed bytes after the instruction
    (for a status packet `error` is split off and `params` follow it)."""

    dxl_id: int
    instruction: int
    params: bytes
    error: int = 0


class CrcError(ValueError):
    """A complete packet whose CRC does not match its bytes."""


def decode_stream(buf: bytes) -> tuple[Packet | None, int]:
    """Find the first complete packet in buf: (packet, bytes consumed) or (None, bytes to drop).

    Garbage before a header is dropped; an incomplete packet consumes nothing. A complete
    packet with a bad CRC raises CrcError carrying the consumed length in `args[1]`.
    """
    start = _find_header(buf)
    if start < 0:
        # Keep a possible partial header at the end of the buffer.
        keep = next((k for k in (3, 2, 1) if HEADER.startswith(buf[-k:])), 0) if buf else 0
        return None, len(buf) - keep
    if len(buf) < start + 7:
        return None, start
    length = int.from_bytes(buf[start + 5:start + 7], "little")
    end = start + 7 + length
    if length < 3:
        return None, start + 4
    if len(buf) < end:
        return None, start
    frame = buf[start:end]
    if crc16(frame[:-2]) != int.from_bytes(frame[-2:], "little"):
        raise CrcError("CRC mismatch", end)
    body = unstuff(frame[7:-2])
    dxl_id, instruction = frame[4], body[0]
    if instruction == STATUS:
        if len(body) < 2:
            return None, end
        return Packet(dxl_id, STATUS, bytes(body[2:]), body[1]), end
    return Packet(dxl_id, instruction, bytes(body[1:])), end


def _find_header(buf: bytes) -> int:
    """Index of the first FF FF FD 00 (a stuffed FF FF FD FD is not a header), or -1."""
    return buf.find(HEADER)


def decode(frame: bytes) -> Packet:
    """Decode exactly one complete packet (raises ValueError/CrcError otherwise)."""
    packet, used = decode_stream(frame)
    if packet is None or used != len(frame):
        raise ValueError("not exactly one complete Protocol 2.0 packet")
    return packet


# --- parameter layouts ------------------------------------------------------------------

def _u16(value: int) -> bytes:
    return int(value).to_bytes(2, "little")


def read_params(address: int, length: int) -> bytes:
    """READ: start address (2) + data length (2)."""
    return _u16(address) + _u16(length)


def write_params(address: int, data: bytes) -> bytes:
    """WRITE: start address (2) + data."""
    return _u16(address) + bytes(data)


def sync_read_params(address: int, length: int, ids: list[int]) -> bytes:
    """SYNC READ: start address (2) + data length (2) + one id per device."""
    return _u16(address) + _u16(length) + bytes(ids)


def sync_write_params(address: int, length: int, data: dict[int, bytes]) -> bytes:
    """SYNC WRITE: start address (2) + data length (2) + (id + data) per device."""
    out = bytearray(_u16(address) + _u16(length))
    for dxl_id, chunk in data.items():
        if len(chunk) != length:
            raise ValueError(f"sync write data for id {dxl_id} is {len(chunk)} bytes, not {length}")
        out += bytes([dxl_id]) + bytes(chunk)
    return bytes(out)


@dataclass(frozen=True)
class Access:
    """One device's part of an instruction: id, start address, length, data (writes only)."""

    dxl_id: int
    address: int
    length: int
    data: bytes = b""


def parse_accesses(packet: Packet) -> list[Access]:
    """The per-device accesses an instruction packet asks for (ping: address/length 0).

    Raises ValueError for a parameter block of the wrong size.
    """
    p, inst = packet.params, packet.instruction
    if inst == PING:
        return [Access(packet.dxl_id, 0, 0)]
    if inst == READ:
        _need(len(p) == 4, "READ needs 4 parameter bytes")
        return [Access(packet.dxl_id, _get16(p, 0), _get16(p, 2))]
    if inst == WRITE:
        _need(len(p) >= 3, "WRITE needs an address and data")
        return [Access(packet.dxl_id, _get16(p, 0), len(p) - 2, p[2:])]
    if inst == SYNC_READ:
        _need(len(p) >= 5, "SYNC READ needs address, length and ids")
        addr, n = _get16(p, 0), _get16(p, 2)
        return [Access(i, addr, n) for i in p[4:]]
    if inst == SYNC_WRITE:
        _need(len(p) >= 4, "SYNC WRITE needs address and length")
        addr, n = _get16(p, 0), _get16(p, 2)
        _need(n > 0 and (len(p) - 4) % (n + 1) == 0, "SYNC WRITE data blocks are misaligned")
        return [Access(p[k], addr, n, p[k + 1:k + 1 + n]) for k in range(4, len(p), n + 1)]
    if inst == BULK_READ:
        _need(len(p) % 5 == 0 and p, "BULK READ needs (id, addr, len) blocks of 5 bytes")
        return [Access(p[k], _get16(p, k + 1), _get16(p, k + 3)) for k in range(0, len(p), 5)]
    if inst == BULK_WRITE:
        out, k = [], 0
        while k < len(p):
            _need(k + 5 <= len(p), "BULK WRITE block truncated")
            n = _get16(p, k + 3)
            _need(k + 5 + n <= len(p), "BULK WRITE data truncated")
            out.append(Access(p[k], _get16(p, k + 1), n, p[k + 5:k + 5 + n]))
            k += 5 + n
        return out
    raise ValueError(f"unsupported instruction 0x{inst:02x}")


def _get16(p: bytes, at: int) -> int:
    return int.from_bytes(p[at:at + 2], "little")


def _need(ok: bool, message: str) -> None:
    if not ok:
        raise ValueError(message)
