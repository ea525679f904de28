"""The link's frame layout and codec: how one side's response (theta, omega, tau^res) becomes
CAN frames and back. Transports are in :mod:`bilateral.link`, the acceptance rule every
receiver applies in :mod:`bilateral.acceptance`.

Frame layout (documented for other tools, see :class:`FrameCodec`)
-------------------------------------------------------------------
Arbitration IDs (11 bit): ``0x100 | sender << 4 | part`` with sender 0 = leader, 1 = follower,
2 = policy (autonomous command); part 0 for CAN-FD, 0..9 for classic CAN.
Values: theta int16 at 1e-4 rad (+-3.2767 rad), omega int16 at 1e-3 rad/s (+-32.767 rad/s),
tau^res int16 at 1e-3 Nm (+-32.767 Nm), little endian, joints 0-7.

Every message carries its sender's **session** (the rig's bus identifier, 0-255), **epoch**
(bumped at every start and episode of the sender, so a restart is recognised at once), send
**tick** (32 bits, the sender's 2 ms clock), the **echo** of the newest tick it accepted from
its peer and the **hold** since then (ticks; 255 = 255 or more), from which the receiver
measures the clock offset between two hosts (:mod:`bilateral.acceptance`).

- CAN-FD (64 bytes): tick u32 | echo u32 | theta[8] | omega[8] | tau[8] (i16) | flags u8
  (bit 0: the sender is in its safe state) | session u8 | epoch u8 | hold u8 | CRC-32 u32 over
  bytes 0..59.
- Classic CAN (10 frames of 8 bytes): parts 0..7 ``part (4 bits) | seq (4 bits) << 4`` | three
  i16 values (values 3 part .. 3 part + 2 of the 24 in the order theta, omega, tau) | CRC-8
  (AUTOSAR) over bytes 0..6; part 8: ``part | seq`` | tick u32 | epoch u8 | flags u8 | hold u8;
  part 9: ``part | seq`` | session u8 | echo u32 | CRC-16 (CCITT-FALSE) over the whole message
  (parts 0..8, then part 9's bytes 0..5). A message is accepted only when all 10 parts of one
  seq arrived and its CRC-16 holds, so parts of two messages never mix. Classic CAN cannot
  carry this at 500 Hz in both directions (tools/can_busload.py): it runs at 250 Hz
  (``link_period=2``), the receiver holding the last command in between.

Non-finite values are refused (:class:`NonFiniteMessage`) instead of being quantised.
:func:`bus_load` gives the bus load of this layout.
"""

from __future__ import annotations

import struct
import zlib
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path

import numpy as np

LEADER, FOLLOWER, POLICY = 0, 1, 2
SENDER_NAMES = {LEADER: "leader", FOLLOWER: "follower", POLICY: "policy"}
#: Signal names of the 24 values in the DBC files, in the response layout.
VALUE_NAMES = tuple(f"{kind}_{j}" for kind in ("theta", "omega", "tau") for j in range(8))
#: The published layouts (tools/make_dbc.py writes them; the codec packs through them).
DBC_DIR = Path(__file__).with_name("dbc")
FD_DBC = DBC_DIR / "crane_x7_bilateral_fd.dbc"
CLASSIC_DBC = DBC_DIR / "crane_x7_bilateral_classic.dbc"
BASE_ID = 0x100
SCALE = np.repeat([1e-4, 1e-3, 1e-3], 8)  # theta, omega, tau per LSB
_FD_SIZE = 64
CLASSIC_VALUE_PARTS = 8  # parts 0..7 carry the 24 values
CLASSIC_HEAD, CLASSIC_TAIL = 8, 9  # part 8: tick, epoch, flags, hold; part 9: session, echo, CRC
CLASSIC_PARTS = 10
NO_ECHO = 0xFFFFFFFF  # the sender has accepted nothing from its peer yet
MAX_HOLD = 255
#: Message flag bits.
FLAG_SAFE = 1  # the sender is in its safe state: its force is not a command for the peer
STALE = "stale or reordered"


class NonFiniteMessage(ValueError):
    """A message with NaN/Inf values was handed to a link (refused, not sent)."""


@dataclass
class Message:
    """One side's response at a tick (or a policy command), with what the receiver's
    acceptance rule reads: session, epoch, send tick, and the echo for the clock offset."""

    sender: int
    seq: int
    tick: int
    values: np.ndarray  # (24,) theta[8], omega[8], tau[8] in SI units
    flags: int = 0  # FLAG_SAFE
    session: int = 0
    epoch: int = 0
    echo: int = NO_ECHO  # newest peer tick the sender had accepted when it sent this
    hold: int = MAX_HOLD  # sender ticks from that acceptance to this send (MAX_HOLD: unknown)

    @property
    def theta(self) -> np.ndarray:
        return self.values[:8]

    @property
    def omega(self) -> np.ndarray:
        return self.values[8:16]

    @property
    def tau(self) -> np.ndarray:
        return self.values[16:]


@dataclass
class LinkStats:
    sent: int = 0
    received: int = 0
    rejected: dict = field(default_factory=dict)
    dropped: int = 0  # by fault injection
    outage_dropped: int = 0
    frames_lost: int = 0  # single CAN frames lost by fault injection (Faults.frame_loss)
    resyncs: int = 0  # a sender's new epoch adopted (restart or new episode)
    bus_errors: int = 0
    max_age_ticks: int = 0  # oldest accepted message (receive tick - send tick)
    _age_sum: int = 0
    _aged: int = 0

    def reject(self, reason: str) -> None:
        self.rejected[reason] = self.rejected.get(reason, 0) + 1

    def age(self, ticks: int) -> None:
        self.max_age_ticks = max(self.max_age_ticks, ticks)
        self._age_sum += ticks
        self._aged += 1

    def as_dict(self) -> dict:
        return {
            "sent": self.sent,
            "received": self.received,
            "rejected": dict(self.rejected),
            "dropped": self.dropped,
            "outage_dropped": self.outage_dropped,
            "frames_lost": self.frames_lost,
            "resyncs": self.resyncs,
            "bus_errors": self.bus_errors,
            "age_ticks": {
                "max": self.max_age_ticks,
                "mean": self._age_sum / self._aged if self._aged else None,
            },
        }


def crc8(data: bytes) -> int:
    """CRC-8/AUTOSAR (polynomial 0x2F, initial and final XOR 0xFF): an all-zero frame fails."""
    from crccheck.crc import Crc8Autosar  # crccheck: a cantools dependency

    return Crc8Autosar.calc(data)


def crc16(data: bytes) -> int:
    """CRC-16/CCITT-FALSE over a whole classic message."""
    from crccheck.crc import Crc16CcittFalse

    return Crc16CcittFalse.calc(data)


@lru_cache(maxsize=2)
def load_database(fd: bool = True):
    """The published DBC database of a layout (cantools)."""
    import cantools

    return cantools.database.load_file(str(FD_DBC if fd else CLASSIC_DBC), strict=True)


def _sender_of(arbitration_id: int) -> int:
    return (arbitration_id >> 4) & 0x3


class FrameCodec:
    """Encode and decode :class:`Message` as CAN frames through cantools and the published DBC
    (see the module docstring). The integrity checks (CRC-32, CRC-8, CRC-16, part index) and
    the rejection counters are the link's own; cantools packs and unpacks the signals."""

    def __init__(self, fd: bool = True) -> None:
        self.fd = fd
        self._messages = {m.frame_id: m for m in load_database(fd).messages}
        self._part_names = [VALUE_NAMES[3 * p : 3 * p + 3] for p in range(CLASSIC_VALUE_PARTS)]

    @staticmethod
    def quantise(values: np.ndarray) -> np.ndarray:
        q = np.round(np.asarray(values, float) / SCALE)
        return np.clip(q, -32768, 32767).astype("<i2")

    def _pack(self, frame_id: int, signals: dict) -> bytearray:
        return bytearray(self._messages[frame_id].encode(signals, scaling=False, strict=False))

    def encode(self, msg: Message) -> list[tuple[int, bytes]]:
        if not np.isfinite(msg.values).all():
            raise NonFiniteMessage(
                f"message of sender {msg.sender} at tick {msg.tick} has non-finite values "
                f"at {np.flatnonzero(~np.isfinite(msg.values)).tolist()}; not encoded"
            )
        raw = self.quantise(msg.values).tolist()
        head = {
            "tick": msg.tick & 0xFFFFFFFF,
            "echo": msg.echo & 0xFFFFFFFF,
            "flags": msg.flags & 0xFF,
            "session": msg.session & 0xFF,
            "epoch": msg.epoch & 0xFF,
            "hold": min(max(msg.hold, 0), MAX_HOLD),
        }
        if self.fd:
            frame_id = BASE_ID | msg.sender << 4
            signals = dict(zip(VALUE_NAMES, raw, strict=True)) | head | {"crc32": 0}
            data = self._pack(frame_id, signals)
            data[-4:] = struct.pack("<I", zlib.crc32(bytes(data[:-4])))
            return [(frame_id, bytes(data))]
        frames, seq = [], msg.seq & 0xF
        for part in range(CLASSIC_PARTS):
            frame_id = BASE_ID | msg.sender << 4 | part
            signals = {"part": part, "seq": seq}
            if part < CLASSIC_VALUE_PARTS:
                values = raw[3 * part : 3 * part + 3]
                signals |= dict(zip(self._part_names[part], values, strict=True)) | {"crc8": 0}
            elif part == CLASSIC_HEAD:
                signals |= {k: head[k] for k in ("tick", "epoch", "flags", "hold")}
            else:
                signals |= {"session": head["session"], "echo": head["echo"], "crc16": 0}
            data = self._pack(frame_id, signals)
            if part < CLASSIC_VALUE_PARTS:
                data[7] = crc8(bytes(data[:7]))
            frames.append((frame_id, data))
        whole = b"".join(bytes(d) for _, d in frames[:-1]) + bytes(frames[-1][1][:6])
        frames[-1][1][6:8] = struct.pack("<H", crc16(whole))
        return [(i, bytes(d)) for i, d in frames]

    def decode_fd(self, arbitration_id: int, data: bytes, stats: LinkStats) -> Message | None:
        """The message, or None (counted in ``stats``)."""
        message = self._messages.get(arbitration_id)
        if message is None:
            stats.reject("unknown id")
            return None
        if len(data) != _FD_SIZE:
            stats.reject("bad length")
            return None
        if struct.unpack("<I", data[-4:])[0] != zlib.crc32(data[:-4]):
            stats.reject("bad crc")
            return None
        d = message.decode(data, decode_choices=False, scaling=False)
        q = np.array([d[name] for name in VALUE_NAMES], dtype=np.int16)
        return Message(
            _sender_of(arbitration_id), d["tick"], d["tick"], q * SCALE, d["flags"],
            d["session"], d["epoch"], d["echo"], d["hold"],
        )  # fmt: skip

    def decode_part(self, arbitration_id: int, data: bytes, stats: LinkStats):
        """One classic frame as (sender, seq, part, signals, raw bytes), or None."""
        message = self._messages.get(arbitration_id)
        if message is None:
            stats.reject("unknown id")
            return None
        part = arbitration_id & 0xF
        if len(data) != 8:
            stats.reject("bad length")
            return None
        if part < CLASSIC_VALUE_PARTS and crc8(data[:7]) != data[7]:
            stats.reject("bad crc")
            return None
        d = message.decode(data, decode_choices=False, scaling=False)
        if d["part"] != part:
            stats.reject("bad crc")
            return None
        return _sender_of(arbitration_id), d["seq"], part, d, data

    def assemble(self, sender: int, parts: dict, stats: LinkStats) -> Message | None:
        """The message of 10 parts of one seq (``{part: (signals, raw bytes)}``), or None when
        its CRC-16 fails (counted)."""
        whole = b"".join(parts[k][1] for k in range(CLASSIC_TAIL)) + parts[CLASSIC_TAIL][1][:6]
        tail = parts[CLASSIC_TAIL][0]
        if crc16(whole) != tail["crc16"]:
            stats.reject("bad message crc")
            return None
        q = np.array(
            [parts[p][0][n] for p in range(CLASSIC_VALUE_PARTS) for n in self._part_names[p]],
            dtype=np.int16,
        )
        head = parts[CLASSIC_HEAD][0]
        return Message(
            sender, head["tick"], head["tick"], q * SCALE, head["flags"],
            tail["session"], head["epoch"], tail["echo"], head["hold"],
        )  # fmt: skip


def frame_time_us(payload_bytes: int, fd: bool, nominal_bps: float, data_bps: float) -> float:
    """Worst-case on-wire time of one 11-bit-ID frame [us], bit stuffing included.

    Classic CAN: 47 overhead bits + 8 n data bits, worst-case stuffing of the 34 + 8 n stuffed
    bits (one stuff bit per 4). CAN-FD with bit-rate switch: arbitration, control head and
    trailer (ACK, EOF, IFS) at the nominal rate; the data field, stuff count and CRC (17 bits up
    to 16 bytes, 21 above) with their fixed stuff bits at the data rate.
    """
    if not fd:
        bits = 47 + 8 * payload_bytes + (34 + 8 * payload_bytes - 1) // 4
        return bits / nominal_bps * 1e6
    crc = 17 if payload_bytes <= 16 else 21
    nominal_bits = 1 + 11 + 1 + 1 + 1 + 1 + 1  # SOF, ID, RRS, IDE, FDF, res, BRS
    nominal_bits += (nominal_bits - 1) // 4 + 1 + 2 + 7 + 3  # stuffing, CRC delim, ACK, EOF, IFS
    data_bits = 1 + 4 + 8 * payload_bytes  # ESI, DLC, data
    data_bits += data_bits // 4  # dynamic stuffing (worst case)
    data_bits += 4 + crc + (4 + crc) // 4 + 1  # stuff count, CRC, fixed stuff bits
    return nominal_bits / nominal_bps * 1e6 + data_bits / data_bps * 1e6


def bus_load(
    fd: bool = True,
    rate_hz: float = 500.0,
    nominal_bps: float = 1e6,
    data_bps: float = 5e6,
    directions: int = 2,
) -> dict:
    """Bus load of this module's frame layout: both arms' messages at ``rate_hz``."""
    frames, payload = (1, _FD_SIZE) if fd else (CLASSIC_PARTS, 8)
    per_message = frames * frame_time_us(payload, fd, nominal_bps, data_bps)
    load = per_message * directions * rate_hz * 1e-6
    return {
        "layout": "CAN-FD 64 B" if fd else f"classic CAN {frames} x 8 B",
        "rate_hz": rate_hz,
        "frames_per_message": frames,
        "frame_time_us": per_message / frames,
        "message_time_us": per_message,
        "bus_load": load,
        "fits": load <= 0.7,
    }
