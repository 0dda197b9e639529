"""Dynamixel Protocol 2.0 framing for the emulator: CRC-16, byte stuffing, packet encode/decode.

Packet: FF FF FD 00 | ID | LEN_L LEN_H | INST | params (stuffed) | CRC_L CRC_H, where LEN counts
INST + stuffed params + CRC. Stuffing (e-Manual "Packet Process"): in INST..params every
"FF FF FD" is followed by an extra FD. The CRC (poly 0x8005, init 0, no reflection, as in the
e-Manual's CRC page and dynamixel_sdk) covers header..params with the stuffing applied.
"""
from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass

HEADER = b"\xff\xff\xfd\x00"
BROADCAST_ID = 0xFE
INST_PING = 0x01
INST_READ = 0x02
INST_WRITE = 0x03
INST_REBOOT = 0x08
INST_STATUS = 0x55
INST_SYNC_READ = 0x82
INST_SYNC_WRITE = 0x83
MAX_LENGTH = 1024  # longest accepted LEN field; longer means a corrupt header


def _crc_table() -> list[int]:
    table = []
    for i in range(256):
        crc = i << 8
        for _ in range(8):
            crc = ((crc << 1) ^ 0x8005) if crc & 0x8000 else crc << 1
        table.append(crc & 0xFFFF)
    return table


_CRC_TABLE = _crc_table()


def crc16(data: bytes, crc: int = 0) -> int:
    """CRC-16 of the Dynamixel protocol (CRC-16/BUYPASS)."""
    for byte in data:
        crc = ((crc << 8) ^ _CRC_TABLE[((crc >> 8) ^ byte) & 0xFF]) & 0xFFFF
    return crc


def stuff(body: bytes) -> bytes:
    """Insert FD after every FF FF FD (body = instruction + params)."""
    out = bytearray()
    for byte in body:
        out.append(byte)
        if byte == 0xFD and out[-3:-1] == b"\xff\xff":
            out.append(0xFD)
    return bytes(out)


def unstuff(body: bytes) -> bytes:
    """Drop the FD that follows every FF FF FD."""
    out = bytearray()
    i = 0
    while i < len(body):
        out.append(body[i])
        if body[i] == 0xFD and out[-3:-1] == b"\xff\xff" and i + 1 < len(body) and body[i + 1] == 0xFD:
            i += 1
        i += 1
    return bytes(out)


def encode(dxl_id: int, instruction: int, params: bytes = b"") -> bytes:
    """A complete packet (instruction or status) with stuffing and CRC."""
    body = stuff(bytes([instruction]) + params)
    frame = HEADER + bytes([dxl_id]) + (len(body) + 2).to_bytes(2, "little") + body
    return frame + crc16(frame).to_bytes(2, "little")


def encode_status(dxl_id: int, error: int, params: bytes = b"") -> bytes:
    """A status packet: instruction 0x55, error byte, then the parameters."""
    return encode(dxl_id, INST_STATUS, bytes([error]) + params)


@dataclass(frozen=True)
class Packet:
    """A decoded packet. crc_ok False: framing was complete but the CRC did not match."""

    dxl_id: int
    instruction: int
    params: bytes
    crc_ok: bool = True


class PacketParser:
    """Streaming decoder: feed bytes, iterate complete packets; garbage before a header is skipped."""

    def __init__(self) -> None:
        self._buf = bytearray()

    def feed(self, data: bytes) -> Iterator[Packet]:
        self._buf.extend(data)
        while True:
            start = self._buf.find(HEADER)
            if start < 0:
                del self._buf[:max(0, len(self._buf) - 3)]  # keep a possible partial header
                return
            del self._buf[:start]
            if len(self._buf) < 7:
                return
            length = int.from_bytes(self._buf[5:7], "little")
            if length < 3 or length > MAX_LENGTH:
                del self._buf[:1]  # not a real header: resynchronise
                continue
            total = 7 + length
            if len(self._buf) < total:
                return
            frame = bytes(self._buf[:total])
            del self._buf[:total]
            crc_ok = crc16(frame[:-2]) == int.from_bytes(frame[-2:], "little")
            body = unstuff(frame[7:-2]) if crc_ok else frame[7:-2]
            yield Packet(frame[4], body[0], bytes(body[1:]), crc_ok)
