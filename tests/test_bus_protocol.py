"""Protocol 2.0 packet functions against the real dynamixel-sdk: its CRC, its stuffing and
the exact bytes it writes to a serial port (a Linux pty)."""

import os
import random
import select
import time

import dynamixel_sdk as sdk
import pytest

import stabilizer.dynamixel.control_table as dxt
from sim import protocol2 as p2


@pytest.fixture
def sdk_port():
    """SDK PortHandler on the slave side of a pty; yields (port, packet handler, master fd)."""
    master, slave = os.openpty()
    port = sdk.PortHandler(os.ttyname(slave))
    assert port.openPort() and port.setBaudRate(1_000_000)
    yield port, sdk.PacketHandler(2.0), master
    port.closePort()
    os.close(master)
    os.close(slave)


def _drain(fd) -> bytes:
    out = b""
    while select.select([fd], [], [], 0.01)[0]:
        out += os.read(fd, 4096)
    return out


def test_crc_matches_sdk_and_known_vector():
    ph = sdk.Protocol2PacketHandler()
    rng = random.Random(1)
    for n in range(0, 200, 7):
        data = bytes(rng.randrange(256) for _ in range(n))
        assert p2.crc16(data) == ph.updateCRC(0, list(data), len(data))
    # ROBOTIS e-manual example: ping id 1 is FF FF FD 00 01 03 00 01 19 4E.
    assert p2.encode_instruction(1, p2.PING) == bytes.fromhex("FFFFFD0001030001194E")


def test_stuffing_matches_sdk_and_round_trips():
    ph = sdk.Protocol2PacketHandler()
    rng = random.Random(2)
    for _ in range(300):
        params = bytes(rng.choice([0xFF, 0xFD, 0x00, rng.randrange(256)]) for _ in range(12))
        body = bytes([p2.WRITE]) + params
        raw = [0xFF, 0xFF, 0xFD, 0, 1, *(len(body) + 2).to_bytes(2, "little"), *body, 0, 0]
        sdk_out = ph.addStuffing(raw)
        mine = p2.stuff(body, bytes(raw[5:7]))
        assert bytes(sdk_out[7:-2]) == mine
        assert p2.unstuff(mine) == body
    assert p2.stuff(b"\x03\xff\xff\xfd\x01") == b"\x03\xff\xff\xfd\xfd\x01"


def test_packets_equal_what_the_sdk_writes(sdk_port):
    port, ph, master = sdk_port
    ph.write4ByteTxOnly(port, 1, 116, 3000)
    assert _drain(master) == p2.encode_instruction(1, p2.WRITE, p2.write_params(116,
                                                   (3000).to_bytes(4, "little")))
    ph.readTx(port, 2, 132, 4)
    assert _drain(master) == p2.encode_instruction(2, p2.READ, p2.read_params(132, 4))
    port.is_using = False  # readTx keeps the port until a readRx that never comes here

    t0 = time.monotonic()
    _, result, _ = ph.ping(port, 7)  # nobody answers
    assert result == sdk.COMM_RX_TIMEOUT and time.monotonic() - t0 < 0.2
    assert _drain(master) == p2.encode_instruction(7, p2.PING)

    sw = sdk.GroupSyncWrite(port, ph, 116, 4)
    sw.addParam(1, list((2048).to_bytes(4, "little")))
    sw.addParam(2, list((4095).to_bytes(4, "little")))
    sw.txPacket()
    frame = _drain(master)
    assert frame == p2.encode_instruction(p2.BROADCAST_ID, p2.SYNC_WRITE, p2.sync_write_params(
        116, 4, {1: (2048).to_bytes(4, "little"), 2: (4095).to_bytes(4, "little")}))
    accesses = p2.parse_accesses(p2.decode(frame))
    assert [(a.dxl_id, a.address, int.from_bytes(a.data, "little")) for a in accesses] == [
        (1, 116, 2048), (2, 116, 4095)]

    sr = sdk.GroupSyncRead(port, ph, 132, 4)
    sr.addParam(1)
    sr.addParam(2)
    sr.txPacket()
    frame = _drain(master)
    assert frame == p2.encode_instruction(p2.BROADCAST_ID, p2.SYNC_READ,
                                          p2.sync_read_params(132, 4, [1, 2]))
    assert [(a.dxl_id, a.address, a.length) for a in p2.parse_accesses(p2.decode(frame))] == [
        (1, 132, 4), (2, 132, 4)]
    port.is_using = False

    br = sdk.GroupBulkRead(port, ph)
    br.addParam(1, 132, 4)
    br.addParam(2, 70, 1)
    br.txPacket()
    accesses = p2.parse_accesses(p2.decode(_drain(master)))
    assert [(a.dxl_id, a.address, a.length) for a in accesses] == [(1, 132, 4), (2, 70, 1)]


def test_sdk_does_not_stuff_what_it_sends_and_both_forms_decode(sdk_port):
    """dynamixel-sdk 4.1 drops the result of addStuffing in txPacket, so FF FF FD in the
    data goes out unstuffed. Goals in 0..4095 never contain that pattern (the backend
    asserts the range); the emulator's decoder accepts either form."""
    port, ph, master = sdk_port
    value = (0x00FDFFFF).to_bytes(4, "little")
    ph.write4ByteTxOnly(port, 1, 116, 0x00FDFFFF)
    sent = _drain(master)
    stuffed = p2.encode_instruction(1, p2.WRITE, p2.write_params(116, value))
    assert len(sent) == len(stuffed) - 1
    for frame in (sent, stuffed):
        assert p2.parse_accesses(p2.decode(frame)) == [p2.Access(1, 116, 4, value)]


def test_status_packets_are_accepted_by_the_sdk(sdk_port):
    port, ph, master = sdk_port
    value = 0xFDFFFF01
    os.write(master, p2.encode_status(3, 0, value.to_bytes(4, "little")))
    ph.readTx(port, 3, 132, 4)
    _drain(master)
    os.write(master, p2.encode_status(3, dxt.ERR_ALERT, value.to_bytes(4, "little")))
    got, result, error = ph.read4ByteRx(port, 3)
    assert (got, result, error) == (value, sdk.COMM_SUCCESS, dxt.ERR_ALERT)


def test_stream_decoder_skips_garbage_and_flags_bad_crc():
    good = p2.encode_status(1, 0, b"\x01\x02")
    packet, used = p2.decode_stream(b"\x00\x13" + good + b"\xff")
    assert packet == p2.Packet(1, p2.STATUS, b"\x01\x02", 0) and used == 2 + len(good)
    assert p2.decode_stream(good[:-1]) == (None, 0)
    assert p2.decode_stream(b"\x00\x01\xff\xff") == (None, 2)
    bad = good[:-1] + bytes([good[-1] ^ 1])
    with pytest.raises(p2.CrcError):
        p2.decode_stream(bad)
    with pytest.raises(ValueError):
        p2.parse_accesses(p2.Packet(1, p2.SYNC_WRITE, p2.sync_read_params(116, 4, [1, 2])))
