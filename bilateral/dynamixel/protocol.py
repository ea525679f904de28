"""Dynamixel Protocol 2.0 framing, written for the emulator (the backend speaks through
``dynamixel-sdk``; the tests check the two against each other).

A packet is ``FF FF FD 00 | ID | LEN_L LEN_H | INSTRUCTION | PARAMETERS | CRC_L CRC_H`` where
LEN counts the instruction, the parameters and the CRC. Inside the instruction and parameters,
every ``FF FF FD`` is followed by an inserted ``FD`` (byte stuffing, counted in LEN). The CRC is
CRC-16 with polynomial 0x8005, initial value 0, no reflection, over the whole stuffed packet
before the CRC. A status packet's instruction is 0x55, followed by the error byte.
"""

from __future__ import annotations

from dataclasses import dataclass

HEADER = b"\xff\xff\xfd\x00"
BROADCAST_ID = 0xFE
PING, READ, WRITE, REBOOT = 0x01, 0x02, 0x03, 0x08
SYNC_READ, SYNC_WRITE, FAST_SYNC_READ = 0x82, 0x83, 0x8A
BULK_READ, BULK_WRITE = 0x92, 0x93
STATUS = 0x55
INSTRUCTION_NAMES = {
    PING: "PING",
    READ: "READ",
    WRITE: "WRITE",
    REBOOT: "REBOOT",
    SYNC_READ: "SYNC_READ",
    SYNC_WRITE: "SYNC_WRITE",
    FAST_SYNC_READ: "FAST_SYNC_READ",
    BULK_READ: "BULK_READ",
    BULK_WRITE: "BULK_WRITE",
    STATUS: "STATUS",
}


def _crc_table() -> list[int]:
    table = []
    for byte in range(256):
        crc = byte << 8
        for _ in range(8):
            crc = ((crc << 1) ^ 0x8005) if crc & 0x8000 else (crc << 1)
        table.append(crc & 0xFFFF)
    return table


_TABLE = _crc_table()


def crc16(data: bytes | bytearray, crc: int = 0) -> int:
    """CRC-16/0x8005 (MSB first, initial 0) of ``data``, continuing from ``crc``."""
    for b in data:
        crc = ((crc << 8) ^ _TABLE[((crc >> 8) ^ b) & 0xFF]) & 0xFFFF
    return crc


def stuff(body: bytes) -> bytes:
    """Insert ``FD`` after every ``FF FF FD`` of ``body`` (instruction and parameters).

    The three bytes before the body (``ID LEN_L LEN_H``) never start a pattern: the ID is at
    most 0xFE and the sequence must lie inside the body, as ROBOTIS's reference code does."""
    out = bytearray()
    for b in body:
        out.append(b)
        if b == 0xFD and len(out) >= 3 and out[-3] == 0xFF and out[-2] == 0xFF:
            out.append(0xFD)
    return bytes(out)


def unstuff(body: bytes) -> bytes:
    """Remove the ``FD`` inserted after every ``FF FF FD``."""
    out = bytearray()
    i = 0
    while i < len(body):
        out.append(body[i])
        if body[i] == 0xFD and len(out) >= 3 and out[-3] == 0xFF and out[-2] == 0xFF:
            if i + 1 < len(body) and body[i + 1] == 0xFD:
                i += 1
        i += 1
    return bytes(out)


def build(servo_id: int, instruction: int, params: bytes = b"", stuffed: bool = True) -> bytes:
    """One complete packet (header, length, CRC); ``stuffed`` False for a Fast Sync Read reply,
    which the SDK reads without removing stuffing."""
    body = bytes([instruction]) + bytes(params)
    if stuffed:
        body = stuff(body)
    length = len(body) + 2
    head = HEADER + bytes([servo_id, length & 0xFF, length >> 8])
    crc = crc16(head + body)
    return head + body + bytes([crc & 0xFF, crc >> 8])


def status(servo_id: int, error: int, data: bytes = b"") -> bytes:
    """A status packet: instruction 0x55, the error byte, then ``data``."""
    return build(servo_id, STATUS, bytes([error]) + bytes(data))


@dataclass
class Packet:
    servo_id: int
    instruction: int
    params: bytes  # unstuffed

    @property
    def name(self) -> str:
        return INSTRUCTION_NAMES.get(self.instruction, f"0x{self.instruction:02X}")


class Parser:
    """Splits a byte stream into packets. ``feed`` returns the complete packets so far and
    counts what it dropped: ``crc_errors`` (a whole packet with a bad CRC) and ``garbage``
    (bytes before a header)."""

    MAX_LENGTH = 1024

    def __init__(self) -> None:
        self.buffer = bytearray()
        self.crc_errors = 0
        self.garbage = 0

    def feed(self, data: bytes) -> list[Packet]:
        self.buffer += data
        out = []
        while True:
            start = self.buffer.find(HEADER)
            if start < 0:
                keep = 3 if len(self.buffer) >= 3 else len(self.buffer)
                self.garbage += len(self.buffer) - keep
                del self.buffer[: len(self.buffer) - keep]
                return out
            if start:
                self.garbage += start
                del self.buffer[:start]
            if len(self.buffer) < 7:
                return out
            length = self.buffer[5] | (self.buffer[6] << 8)
            if length < 3 or length > self.MAX_LENGTH:
                self.garbage += 1
                del self.buffer[:1]
                continue
            total = 7 + length
            if len(self.buffer) < total:
                return out
            raw = bytes(self.buffer[:total])
            del self.buffer[:total]
            if crc16(raw[:-2]) != (raw[-2] | (raw[-1] << 8)):
                self.crc_errors += 1
                continue
            body = unstuff(raw[7:-2])
            out.append(Packet(raw[4], body[0], body[1:]))
