"""Emulated Dynamixel X servos: a control table per servo and one arm's bus of them.

:class:`Servo` keeps the control table (bilateral.dynamixel.table) as bytes and enforces its
rules: read-only registers, EEPROM writable only with torque off, value ranges (data range
error), Goal Current within Current Limit (data limit error), the alert bit while a hardware
error is latched, the Bus Watchdog. :class:`ServoBus` answers Protocol 2.0 instructions for
the servos of one arm: PING, READ, WRITE, REBOOT, SYNC_READ, FAST_SYNC_READ, SYNC_WRITE,
BULK_READ, BULK_WRITE; with injected faults (:class:`Fault`).
"""

from __future__ import annotations

from dataclasses import dataclass

from bilateral.dynamixel import protocol as pr
from bilateral.dynamixel import table as tb

FAULT_KINDS = (
    "drop", "late", "bad_crc", "stray", "silent", "overload", "brownout", "watchdog",
    "error_field", "glitch",
)  # fmt: skip


@dataclass(frozen=True)
class Fault:
    """One injected fault on ``arm`` (0 leader, 1 follower), servo ``servo_id``, from the
    emulator's physics tick ``start_tick`` for ``ticks`` ticks.

    drop: no reply; late: the reply ``late_ms`` late; bad_crc: a reply with a wrong CRC; stray:
    the reply preceded by the servo's answer to another read (Torque Enable..Hardware Error
    Status, 7 bytes), as a late answer to an earlier request reaches the host; silent:
    the servo never answers again; error_field: the reply's error field says the instruction
    failed (Result Fail) and its data are garbage, with a valid CRC; glitch: the Present
    Position of the reply ``offset_counts`` off (a valid packet: CRC, ID, length); overload:
    Hardware Error Status overload, torque off, alert bit (until REBOOT); brownout: the servo's
    RAM back to power-on values (torque off); watchdog: the Bus Watchdog expires now."""

    kind: str
    arm: int
    servo_id: int
    start_tick: int
    ticks: int = 1
    late_ms: float = 10.0
    offset_counts: int = 196  # glitch: about 0.3 rad

    def __post_init__(self) -> None:
        if self.kind not in FAULT_KINDS:
            raise ValueError(f"fault kind {self.kind!r}: expected one of {', '.join(FAULT_KINDS)}")
        if self.arm not in (0, 1):
            raise ValueError(f"fault arm {self.arm}: expected 0 (leader) or 1 (follower)")
        if self.servo_id not in tb.SERVO_IDS:
            raise ValueError(f"fault servo_id {self.servo_id}: expected one of {tb.SERVO_IDS}")
        if self.start_tick < 0 or self.ticks < 1:
            raise ValueError("fault start_tick must be >= 0 and ticks >= 1")

    def active(self, tick: int) -> bool:
        return self.start_tick <= tick < self.start_tick + self.ticks


class Servo:
    """One servo's control table and state."""

    def __init__(self, model: int, servo_id: int) -> None:
        self.model, self.servo_id = model, servo_id
        self.mem = bytearray(tb.TABLE_SIZE)
        self.silent = False
        self.power_on()

    def power_on(self) -> None:
        """Every register to its power-on value (EEPROM kept when already set)."""
        keep = {r.name: self.get(r.name) for r in tb.REGISTERS if r.eeprom} if any(self.mem) else {}
        for name, value in tb.defaults(self.model, self.servo_id).items():
            self.set(name, keep.get(name, value))
        self.last_instruction_s: float | None = None

    def get(self, name: str) -> int:
        r = tb.BY_NAME[name]
        return tb.decode(self.mem[r.address : r.address + r.size], r.signed)

    def set(self, name: str, value: int) -> None:
        r = tb.BY_NAME[name]
        self.mem[r.address : r.address + r.size] = tb.encode(int(value), r.size)

    @property
    def torque_on(self) -> bool:
        return bool(self.get("torque_enable"))

    @property
    def watchdog_expired(self) -> bool:
        return self.get("bus_watchdog") == 255

    def error_byte(self, error: int = 0) -> int:
        return error | (tb.ALERT_BIT if self.get("hardware_error_status") else 0)

    def read(self, address: int, length: int) -> tuple[int, bytes]:
        if length < 1 or address + length > tb.TABLE_SIZE:
            return tb.ERR_ACCESS, b""
        return 0, bytes(self.mem[address : address + length])

    def write(self, address: int, data: bytes) -> int:
        """Write ``data`` at ``address``: 0, or the error number (nothing is written then)."""
        writes, at = [], address
        while at < address + len(data):
            r = tb.BY_ADDRESS.get(at)
            if r is None or at + r.size > address + len(data):
                return tb.ERR_ACCESS  # not a whole register
            if r.access == "R" or (r.eeprom and self.torque_on):
                return tb.ERR_ACCESS
            value = tb.decode(data[at - address : at - address + r.size], r.signed)
            low, high = r.low, r.high
            if r.name == "current_limit":
                high = tb.MAX_CURRENT_LIMIT[self.model]
            if low is not None and value < low or high is not None and value > high:
                return tb.ERR_DATA_RANGE
            if r.name == "goal_current":
                if self.watchdog_expired:
                    return tb.ERR_DATA_RANGE  # goal values frozen until the watchdog is cleared
                if abs(value) > self.get("current_limit"):
                    return tb.ERR_DATA_LIMIT
            if r.name == "torque_enable" and value and self.get("hardware_error_status"):
                return tb.ERR_ACCESS  # a latched hardware error: REBOOT first
            writes.append((r.name, value))
            at += r.size
        for name, value in writes:
            if name == "bus_watchdog" and value == 0 and self.watchdog_expired:
                self.set("bus_watchdog", 0)  # cleared
                continue
            self.set(name, value)
        return 0

    def reboot(self) -> None:
        """REBOOT: hardware error cleared, RAM to power-on values, EEPROM kept."""
        self.set("hardware_error_status", 0)
        self.power_on()

    def hardware_error(self, bits: int) -> None:
        """Latch a hardware error: torque off (the Shutdown register's default cuts it)."""
        self.set("hardware_error_status", self.get("hardware_error_status") | bits)
        if self.get("shutdown") & bits:
            self.set("torque_enable", 0)

    def check_watchdog(self, now_s: float) -> bool:
        """Expire the Bus Watchdog when no instruction came for its period; True on expiry."""
        period = self.get("bus_watchdog")
        if period in (0, 255) or self.last_instruction_s is None:
            return False
        if now_s - self.last_instruction_s > period * tb.BUS_WATCHDOG_UNIT_S:
            self.expire_watchdog()
            return True
        return False

    def expire_watchdog(self) -> None:
        self.set("bus_watchdog", 255)
        self.set("goal_current", 0)


class ServoBus:
    """One arm's servos (IDs 2-9) on one bus, answering instruction packets.

    :meth:`handle` takes one packet and returns the status packets to send, each with the
    seconds to hold it back (late replies). ``goal_written`` is set when a SYNC_WRITE or
    BULK_WRITE reaches Goal Current: the lockstep emulator's sign that this arm's tick is in."""

    def __init__(self, arm: int, faults: tuple[Fault, ...] = ()) -> None:
        self.arm = arm
        self.servos = {i: Servo(m, i) for i, m in zip(tb.SERVO_IDS, tb.SERVO_MODELS, strict=True)}
        self.faults = tuple(f for f in faults if f.arm == arm)
        self.tick = 0
        self.goal_written = False
        self.counts = {
            "packets": 0, "replies": 0, "dropped": 0, "corrupted": 0, "late": 0, "stray": 0,
            "error_field": 0, "glitched": 0,
        }  # fmt: skip

    def apply_tick_faults(self) -> list[str]:
        """Start the faults due at this tick (overload, brownout, watchdog, silent)."""
        events = []
        for f in self.faults:
            if f.start_tick != self.tick:
                continue
            servo = self.servos[f.servo_id]
            if f.kind == "overload":
                servo.hardware_error(tb.HW_OVERLOAD)
            elif f.kind == "brownout":
                servo.power_on()
            elif f.kind == "watchdog":
                servo.expire_watchdog()
            elif f.kind == "silent":
                servo.silent = True
            else:
                continue
            events.append(f"tick {self.tick}: arm {self.arm} servo {f.servo_id} {f.kind}")
        return events

    def _reply(self, servo: Servo, error: int, data: bytes = b"") -> list[tuple[float, bytes]]:
        if servo.silent:
            return []
        delay = 0.0
        packet = pr.status(servo.servo_id, servo.error_byte(error), data)
        for f in self.faults:
            if f.servo_id != servo.servo_id or not f.active(self.tick):
                continue
            if f.kind == "drop":
                self.counts["dropped"] += 1
                return []
            if f.kind == "bad_crc":
                self.counts["corrupted"] += 1
                packet = packet[:-1] + bytes([packet[-1] ^ 0x5A])
            if f.kind == "late":
                self.counts["late"] += 1
                delay = f.late_ms * 1e-3
            if f.kind == "glitch" and len(data) == tb.PRESENT_BLOCK[1]:
                self.counts["glitched"] += 1
                raw = tb.decode(data[6:10], True) + f.offset_counts
                packet = pr.status(servo.servo_id, servo.error_byte(error),
                                   data[:6] + tb.encode(raw, 4))  # fmt: skip
            if f.kind == "error_field" and data:
                self.counts["error_field"] += 1
                packet = pr.status(servo.servo_id, servo.error_byte(tb.ERR_RESULT),
                                   bytes(0xA5 for _ in data))  # fmt: skip
            if f.kind == "stray" and len(data) != 7:
                self.counts["stray"] += 1
                stray = pr.status(servo.servo_id, servo.error_byte(), servo.read(64, 7)[1])
                self.counts["replies"] += 1
                return [(delay, stray + packet)]
        self.counts["replies"] += 1
        return [(delay, packet)]

    def handle(self, packet: pr.Packet, now_s: float) -> list[tuple[float, bytes]]:
        self.counts["packets"] += 1
        for servo in self.servos.values():
            if packet.servo_id in (servo.servo_id, pr.BROADCAST_ID):
                servo.last_instruction_s = now_s
        handler = {
            pr.PING: self._ping,
            pr.READ: self._read,
            pr.WRITE: self._write,
            pr.REBOOT: self._reboot,
            pr.SYNC_READ: self._sync_read,
            pr.FAST_SYNC_READ: self._fast_sync_read,
            pr.SYNC_WRITE: self._sync_write,
            pr.BULK_READ: self._bulk_read,
            pr.BULK_WRITE: self._bulk_write,
        }.get(packet.instruction)
        if handler is None:
            servo = self.servos.get(packet.servo_id)
            return self._reply(servo, tb.ERR_INSTRUCTION) if servo else []
        return handler(packet)

    def _ping(self, p: pr.Packet) -> list:
        targets = self.servos.values() if p.servo_id == pr.BROADCAST_ID else [self._one(p)]
        out = []
        for s in targets:
            if s is not None:
                info = tb.encode(s.model, 2) + bytes([s.get("firmware_version")])
                out += self._reply(s, 0, info)
        return out

    def _one(self, p: pr.Packet) -> Servo | None:
        return self.servos.get(p.servo_id)

    def _read(self, p: pr.Packet) -> list:
        s = self._one(p)
        if s is None or len(p.params) != 4:
            return self._reply(s, tb.ERR_DATA_LENGTH) if s else []
        address, length = tb.decode(p.params[:2], False), tb.decode(p.params[2:], False)
        error, data = s.read(address, length)
        return self._reply(s, error, data)

    def _write(self, p: pr.Packet) -> list:
        targets = self.servos.values() if p.servo_id == pr.BROADCAST_ID else [self._one(p)]
        out = []
        for s in targets:
            if s is None:
                continue
            error = (
                s.write(tb.decode(p.params[:2], False), p.params[2:]) if len(p.params) > 2 else 5
            )
            if p.servo_id != pr.BROADCAST_ID:
                out += self._reply(s, error)
        return out

    def _reboot(self, p: pr.Packet) -> list:
        s = self._one(p)
        if s is None:
            return []
        reply = self._reply(s, 0)
        s.reboot()
        return reply

    def _sync_ids(self, p: pr.Packet) -> tuple[int, int, list[int]]:
        address, length = tb.decode(p.params[:2], False), tb.decode(p.params[2:4], False)
        return address, length, list(p.params[4:])

    def _sync_read(self, p: pr.Packet) -> list:
        address, length, ids = self._sync_ids(p)
        out = []
        for i in ids:
            s = self.servos.get(i)
            if s is not None:
                error, data = s.read(address, length)
                out += self._reply(s, error, data)
        return out

    def _fast_sync_read(self, p: pr.Packet) -> list:
        """One merged reply: per servo ERR, ID, DATA, CRC (of that segment); the whole packet is
        sent without stuffing, as the SDK reads it. A dropped or silent servo drops it all."""
        address, length, ids = self._sync_ids(p)
        params, delay = bytearray(), 0.0
        for i in ids:
            s = self.servos.get(i)
            if s is None:
                continue
            replies = self._reply(s, 0)
            if not replies:
                return []
            delay = max(delay, replies[0][0])
            error, data = s.read(address, length)
            segment = bytes([s.error_byte(error), i]) + data
            crc = pr.crc16(segment)
            params += segment + bytes([crc & 0xFF, crc >> 8])
        body = pr.build(pr.BROADCAST_ID, pr.STATUS, bytes(params), stuffed=False)
        return [(delay, body)]

    def _sync_write(self, p: pr.Packet) -> list:
        address, length = tb.decode(p.params[:2], False), tb.decode(p.params[2:4], False)
        data = p.params[4:]
        for k in range(0, len(data) - length, length + 1):
            s = self.servos.get(data[k])
            if s is not None:
                s.write(address, data[k + 1 : k + 1 + length])
        if address == tb.BY_NAME["goal_current"].address:
            self.goal_written = True
        return []

    def _bulk_read(self, p: pr.Packet) -> list:
        out = []
        for k in range(0, len(p.params) - 4, 5):
            s = self.servos.get(p.params[k])
            if s is not None:
                address = tb.decode(p.params[k + 1 : k + 3], False)
                error, data = s.read(address, tb.decode(p.params[k + 3 : k + 5], False))
                out += self._reply(s, error, data)
        return out

    def _bulk_write(self, p: pr.Packet) -> list:
        k, params = 0, p.params
        while k + 5 <= len(params):
            address, length = (
                tb.decode(params[k + 1 : k + 3], False),
                tb.decode(params[k + 3 : k + 5], False),
            )
            s = self.servos.get(params[k])
            if s is not None:
                s.write(address, params[k + 5 : k + 5 + length])
                if address == tb.BY_NAME["goal_current"].address:
                    self.goal_written = True
            k += 5 + length
        return []
