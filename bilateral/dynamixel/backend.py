"""The real arms as an :class:`bilateral.arms.ArmPair`: Dynamixel X servos in current mode over
``dynamixel-sdk``, one USB-RS485 adapter per arm.

Per 2 ms tick and arm: one Sync Read of the 10-byte block Present Current/Velocity/Position
(126..135) and one Sync Write of Goal Current (102); the two arms' transfers overlap (both
requests go out before either reply is read). Every 50 ticks one servo of each arm is asked for
its voltage and temperature. The open sequence, the watchdogs and the trips are those of the
README's "Running on the real arms".
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from bilateral.dynamixel import table as tb
from bilateral.dynamixel.calibration import Calibration
from bilateral.dynamixel.clock import DeadlineClock
from controllers.safety import (
    HOST_STALL,
    POSITION_LIMIT,
    SERVO_COMMUNICATION,
    SERVO_HARDWARE_ERROR,
    SERVO_HEALTH,
)
from robot_model import spec
from robot_model.timing import CONTROL_PERIOD_S

ARM_NAMES = ("leader", "follower")
#: A Goal Current of at least this many units [2.69 mA] with no current read back for
#: UNAPPLIED_TICKS ticks: the servo is not applying its goals (an expired Bus Watchdog).
UNAPPLIED_GOAL_UNITS = 30
UNAPPLIED_TICKS = 2


class DynamixelError(RuntimeError):
    """The arms cannot be opened or driven; the message names the port, servo and register."""


@dataclass
class DynamixelConfig:
    """Settings of the hardware path (defaults: docs/reference/dynamixel.md).

    ``max_missed_ticks``: a missing or corrupt reply repeats the arm's last reading for at most
    this many consecutive ticks, then the arm trips (3 ticks = 6 ms: shorter than the servos'
    Bus Watchdog). ``bus_watchdog_units``: the servos' own watchdog, 20 ms units (5 = 100 ms:
    a servo whose host went silent stops by itself). ``lockstep``: no wall clock (the emulator's
    lockstep mode sets the pace) and replies are waited for with the SDK's default latency
    constant (16 ms), so a loaded machine does not turn a slow emulator into lost replies.
    ``open_attempts``: each instruction of the open and close sequences is tried this often
    before giving up (a lost status packet is common on a real bus)."""

    ports: tuple[str, str] = ("/dev/ttyUSB0", "/dev/ttyUSB1")
    baud: int = 4_000_000
    calibration: Calibration = field(default_factory=Calibration)
    latency_timer_ms: float = 1.0
    max_missed_ticks: int = 3
    bus_watchdog_units: int = 5
    temperature_limit_c: float = 70.0
    voltage_range_v: tuple[float, float] = (10.0, 14.8)
    health_every_ticks: int = 50
    #: Every this many ticks, alternately, one Sync Read of Torque Enable..Hardware Error
    #: Status (64..70) and one of Bus Watchdog (98) on each arm: a servo that lost torque
    #: (brown-out, reset) or whose watchdog expired is found within twice this many ticks.
    status_every_ticks: int = 25
    start_pose_margin_rad: float = 0.05
    lockstep: bool = False
    #: More deadlines missed in one stall than this puts both arms into their safe state
    #: (HOST_STALL): 20 ms without a closed loop, a fifth of the servos' Bus Watchdog.
    max_missed_deadlines: int = 10
    #: Fast Sync Read (one reply for all servos). The SDK's parser drops each servo's error
    #: field there, so a failed read's data would be decoded: off by default.
    fast_sync_read: bool = False
    open_attempts: int = 3

    def __post_init__(self) -> None:
        if self.baud not in tb.BAUD_RATES.values():
            raise DynamixelError(
                f"baud {self.baud}: expected one of {sorted(tb.BAUD_RATES.values())}"
            )
        if len(self.ports) != 2 or self.ports[0] == self.ports[1]:
            raise DynamixelError("ports: give two different adapters (leader, follower)")
        if not 1 <= self.max_missed_ticks <= 10:
            raise DynamixelError("max_missed_ticks must lie in 1..10 (2-20 ms)")
        if not 1 <= self.bus_watchdog_units <= 127:
            raise DynamixelError("bus_watchdog_units must lie in 1..127 (20 ms units)")
        if not 0.5 <= self.latency_timer_ms <= 16:
            raise DynamixelError("latency_timer_ms must lie in 0.5..16")


def current_clip_units(calibration, arm: int) -> np.ndarray:
    """Per joint, the Goal Current clip [2.69 mA units]: the specification's torque clip (never
    more than the model's Current Limit)."""
    units = np.abs(calibration.arms[arm].current_units(spec.TORQUE_CLIP))
    limit = np.array([tb.MAX_CURRENT_LIMIT[m] for m in tb.SERVO_MODELS])
    return np.minimum(np.floor(units), limit).astype(int)


class DynamixelArms:
    """Both arms over two adapters. ``open()`` runs the open sequence; then per tick ``read()``
    and ``write()``; ``close()`` sets zero current and turns torque off on every servo."""

    simulated = False

    def __init__(self, config: DynamixelConfig) -> None:
        import dynamixel_sdk
        import dynamixel_sdk.port_handler

        self.sdk = dynamixel_sdk
        # The SDK's reply timeout is a module constant: 16 ms would stall a missing reply for
        # about 34 ms, longer than the servos' own watchdog.
        latency = 16.0 if config.lockstep else config.latency_timer_ms
        dynamixel_sdk.port_handler.LATENCY_TIMER = latency
        self.config = config
        self.calibration = config.calibration
        self.ph = dynamixel_sdk.PacketHandler(2.0)
        self.ports = [dynamixel_sdk.PortHandler(p) for p in config.ports]
        self.clock = DeadlineClock()
        #: Servos whose torque-off write never succeeded at a close (named in the report).
        self.torque_not_off: list[str] = []
        #: Host stalls over ``max_missed_deadlines``: the tick after each and how many
        #: deadlines it skipped (the tick count runs on as if they had been kept).
        self.stalls: list[dict] = []
        #: The Goal Current last written [units], and for how many ticks in a row each servo
        #: has read no current against a goal that is not small (goals not applied).
        self._goal_units = np.zeros((2, spec.N_JOINTS))
        self._unapplied = np.zeros((2, spec.N_JOINTS), dtype=int)
        self.ticks = 0
        self.theta = np.zeros((2, spec.N_JOINTS))
        self.velocity = np.zeros((2, spec.N_JOINTS))
        self.current_units = np.zeros((2, spec.N_JOINTS))
        self.missed = np.zeros(2, dtype=int)
        self.counts = {
            "reads": 0,
            "missed_reads": 0,
            "alerts": 0,
            "health_reads": 0,
            "stray_replies": 0,
            "error_replies": 0,
            "watchdogs_cleared": 0,
        }
        self.hardware_errors: dict[tuple[int, int], int] = {}
        #: Servos found without torque or with an expired watchdog: (arm, id) -> what.
        self.status_faults: dict[tuple[int, int], str] = {}
        self.health: dict[tuple[int, int], tuple[float, float]] = {}
        self._faults: list[tuple[int, str, tuple[int, ...]]] = []
        self._tripped: list[set[str]] = [set(), set()]
        self._clip = [current_clip_units(self.calibration, a) for a in (0, 1)]
        self._reads = []
        self._writes = []
        self.is_open = False

    # ----------------------------------------------------------------------------- opening
    def _check(self, arm: int, servo_id: int, what: str, result: tuple) -> int:
        comm, error = result[-2], result[-1]
        where = f"{ARM_NAMES[arm]} ({self.config.ports[arm]}) servo {servo_id}"
        if comm != self.sdk.COMM_SUCCESS:
            raise DynamixelError(f"{where}: {what}: {self.ph.getTxRxResult(comm)}")
        if error & 0x7F:
            raise DynamixelError(f"{where}: {what}: {self.ph.getRxPacketError(error)}")
        return result[0] if len(result) == 3 else 0

    def _write(self, arm: int, servo_id: int, name: str, value: int, what: str = "") -> None:
        r = tb.BY_NAME[name]
        fn = {1: self.ph.write1ByteTxRx, 2: self.ph.write2ByteTxRx, 4: self.ph.write4ByteTxRx}
        raw = value & ((1 << (8 * r.size)) - 1)
        result = self._retry(lambda: fn[r.size](self.ports[arm], servo_id, r.address, raw))
        self._check(arm, servo_id, what or f"write {name}={value}", result)

    def _retry(self, call):
        """``call()`` until its communication succeeds, at most ``open_attempts`` times."""
        for _ in range(self.config.open_attempts):
            result = call()
            if result[-2] == self.sdk.COMM_SUCCESS:
                break
        return result

    def open(self) -> None:
        """Ping and check every servo, configure it (Return Delay Time 0, current mode, Current
        Limit at the torque clip, Bus Watchdog), zero Goal Current, check the start pose, torque
        on at zero current. DynamixelError names the step that failed; torque stays off then."""
        try:
            self._open()
        except Exception:
            self.close()
            raise
        self.is_open = True

    def _open(self) -> None:
        sdk, cfg = self.sdk, self.config
        for arm, port in enumerate(self.ports):
            try:
                opened = port.openPort()
            except Exception as exc:  # pyserial's SerialException: no such device, no access
                raise DynamixelError(
                    f"{ARM_NAMES[arm]}: cannot open {cfg.ports[arm]} ({exc})"
                ) from None
            if not opened:
                raise DynamixelError(f"{ARM_NAMES[arm]}: cannot open {cfg.ports[arm]}")
            if not port.setBaudRate(cfg.baud):
                raise DynamixelError(f"{ARM_NAMES[arm]}: {cfg.ports[arm]} refuses {cfg.baud} bit/s")
            for j, (servo_id, model) in enumerate(zip(tb.SERVO_IDS, tb.SERVO_MODELS, strict=True)):
                found = self._check(
                    arm,
                    servo_id,
                    "ping",
                    self._retry(lambda p=port, i=servo_id: self.ph.ping(p, i)),
                )
                if found != model:
                    raise DynamixelError(
                        f"{ARM_NAMES[arm]} servo {servo_id} (joint {j}): model {found}, "
                        f"expected {model} ({tb.MODEL_NAMES[model]})"
                    )
                self._write(arm, servo_id, "torque_enable", 0)
                self._write(arm, servo_id, "return_delay_time", 0)
                self._write(arm, servo_id, "operating_mode", tb.CURRENT_MODE)
                self._write(arm, servo_id, "current_limit", int(self._clip[arm][j]))
                self._write(arm, servo_id, "goal_current", 0, "zero the goal (no stale jump)")
                self._write(arm, servo_id, "bus_watchdog", 0)
                self._write(arm, servo_id, "bus_watchdog", cfg.bus_watchdog_units)
            group = sdk.GroupSyncRead(port, self.ph, *tb.PRESENT_BLOCK)
            writer = sdk.GroupSyncWrite(port, self.ph, tb.BY_NAME["goal_current"].address, 2)
            for servo_id in tb.SERVO_IDS:
                group.addParam(servo_id)
                writer.addParam(servo_id, [0, 0])
            self._reads.append(group)
            self._writes.append(writer)
        for arm in (0, 1):
            if not any(self._read_arm_blocking(arm) for _ in range(cfg.open_attempts)):
                raise DynamixelError(f"{ARM_NAMES[arm]}: no reading of the start pose")
        margin = cfg.start_pose_margin_rad
        for arm in (0, 1):
            low = self.theta[arm] < spec.LOWER_LIMIT + margin
            high = self.theta[arm] > spec.UPPER_LIMIT - margin
            bad = np.flatnonzero(low | high)
            if bad.size:
                j = int(bad[0])
                raise DynamixelError(
                    f"{ARM_NAMES[arm]} joint {j} ({spec.JOINT_LABELS[j]}) starts at "
                    f"{self.theta[arm, j]:.3f} rad, outside [{spec.LOWER_LIMIT[j] + margin:.3f}, "
                    f"{spec.UPPER_LIMIT[j] - margin:.3f}]: check the calibration or move the arm"
                )
        for arm in (0, 1):
            for servo_id in tb.SERVO_IDS:
                self._write(arm, servo_id, "torque_enable", 1, "torque on at zero current")
        self.clock.start()

    # ------------------------------------------------------------------------------ the tick
    def _reply(self, port, servo_id: int, length: int) -> tuple[bytes, int] | None:
        """The status packet of ``servo_id`` carrying ``length`` bytes of data: (data, error
        byte), or None when none arrives before the request's timeout. The SDK's ``readRx``
        takes any status packet of the right ID; a late answer to an earlier read of another
        length (a status or health read) would then be decoded as these registers. Such a
        packet is skipped and counted (``stray_replies``)."""
        while True:
            packet, comm = self.ph.rxPacket(port, False)
            if comm != self.sdk.COMM_SUCCESS:
                port.is_using = False
                return None
            n_data = (packet[5] | packet[6] << 8) - 4  # LENGTH: instruction, error, data, CRC
            if packet[4] == servo_id and n_data == length:
                return bytes(packet[9 : 9 + length]), packet[8]
            self.counts["stray_replies"] += 1

    def _rx_arm(self, arm: int) -> bool:
        """Read the replies of arm's Sync Read; False when one is missing or corrupt. The alert
        bit of a reply latches a hardware-error read."""
        group, port = self._reads[arm], self.ports[arm]
        raw = np.zeros((3, spec.N_JOINTS))
        if self.config.fast_sync_read:
            if group.fastSyncReadRxPacket() != self.sdk.COMM_SUCCESS:
                return False
            blocks = [
                (group.getData(i, 126, 2), group.getData(i, 128, 4), group.getData(i, 132, 4), 0)
                for i in tb.SERVO_IDS
            ]
        else:
            blocks = []
            for servo_id in tb.SERVO_IDS:
                reply = self._reply(port, servo_id, tb.PRESENT_BLOCK[1])
                if reply is None:
                    return False
                d, error = reply
                if error & ~tb.ALERT_BIT:  # the servo says the read failed: its data are not
                    self.counts["error_replies"] += 1  # a reading (a missed one instead)
                    return False
                blocks.append((tb.decode(d[0:2], False), tb.decode(d[2:6], False),
                               tb.decode(d[6:10], False), error))  # fmt: skip
        for j, (cur, vel, pos, error) in enumerate(blocks):
            raw[0, j] = tb.decode(tb.encode(cur, 2), True)
            raw[1, j] = tb.decode(tb.encode(vel, 4), True)
            raw[2, j] = tb.decode(tb.encode(pos, 4), True)  # signed: unsigned decoding swings
            if error & tb.ALERT_BIT:
                self._alert(arm, tb.SERVO_IDS[j])
        cal = self.calibration.arms[arm]
        self._watch_goals(arm, raw[0])
        self.current_units[arm] = raw[0]
        self.velocity[arm] = cal.velocities(raw[1])
        self.theta[arm] = cal.angles(raw[2])
        return True

    def _watch_goals(self, arm: int, present: np.ndarray) -> None:
        """A servo whose Bus Watchdog expired refuses every Goal Current until it is cleared,
        and reads no current. Present Current near 0 against a goal of at least
        UNAPPLIED_GOAL_UNITS for UNAPPLIED_TICKS ticks: its Bus Watchdog is read at once."""
        idle = (np.abs(self._goal_units[arm]) >= UNAPPLIED_GOAL_UNITS) & (np.abs(present) <= 2)
        self._unapplied[arm] = np.where(idle, self._unapplied[arm] + 1, 0)
        if (self._unapplied[arm] >= UNAPPLIED_TICKS).any():
            self._unapplied[arm] = 0
            self._check_watchdog(arm)

    def _check_watchdog(self, arm: int) -> None:
        """Read the Bus Watchdog of ``arm``'s servos; an expired one is cleared and armed again
        (its goals are accepted again: the safe state's hold reaches the arm) and reported."""
        port = self.ports[arm]
        group = self.sdk.GroupSyncRead(port, self.ph, 98, 1)
        for servo_id in tb.SERVO_IDS:
            group.addParam(servo_id)
        if group.txPacket() != self.sdk.COMM_SUCCESS:
            return
        replies = [self._reply(port, servo_id, 1) for servo_id in tb.SERVO_IDS]
        for j, (servo_id, reply) in enumerate(zip(tb.SERVO_IDS, replies, strict=True)):
            if reply is not None and reply[0][0] == 255:
                self._expired(arm, servo_id, j)

    def _expired(self, arm: int, servo_id: int, joint: int) -> None:
        self._fault(arm, SERVO_HARDWARE_ERROR, (joint,))
        try:
            self._write(arm, servo_id, "bus_watchdog", 0, "clear the expired Bus Watchdog")
            self._write(arm, servo_id, "bus_watchdog", self.config.bus_watchdog_units)
        except DynamixelError as exc:
            self.status_faults[(arm, servo_id)] = f"bus watchdog expired, not cleared ({exc})"
            return
        self.counts["watchdogs_cleared"] += 1
        self.status_faults[(arm, servo_id)] = "bus watchdog expired (cleared and armed again)"

    def _read_arm_blocking(self, arm: int) -> bool:
        group = self._reads[arm]
        tx = group.fastSyncReadTxPacket() if self.config.fast_sync_read else group.txPacket()
        return tx == self.sdk.COMM_SUCCESS and self._rx_arm(arm)

    def _alert(self, arm: int, servo_id: int) -> None:
        self.counts["alerts"] += 1
        if (arm, servo_id) in self.hardware_errors:
            return
        value, comm, _ = self.ph.read1ByteTxRx(
            self.ports[arm], servo_id, tb.BY_NAME["hardware_error_status"].address
        )
        status = value if comm == self.sdk.COMM_SUCCESS else -1
        self.hardware_errors[(arm, servo_id)] = status
        self._fault(arm, SERVO_HARDWARE_ERROR, (tb.SERVO_IDS.index(servo_id),))

    def _fault(self, arm: int, reason: str, joints: tuple[int, ...] = ()) -> None:
        if reason not in self._tripped[arm]:
            self._tripped[arm].add(reason)
            self._faults.append((arm, reason, joints))

    def read(self) -> np.ndarray:
        if not self.is_open:
            raise DynamixelError("the arms are not open (call open() first)")
        if not self.config.lockstep:
            self.clock.wait()
            lost = self.clock.lost_last
            if lost > self.config.max_missed_deadlines:  # every stall, not once per run
                self.stalls.append({"tick": self.ticks, "deadlines_missed": lost})
                self._faults.extend((arm, HOST_STALL, ()) for arm in (0, 1))
        self._free_ports()
        fast = self.config.fast_sync_read
        sent = [
            (g.fastSyncReadTxPacket() if fast else g.txPacket()) == self.sdk.COMM_SUCCESS
            for g in self._reads
        ]
        for arm in (0, 1):
            self.counts["reads"] += 1
            if sent[arm] and self._rx_arm(arm):
                self.missed[arm] = 0
            else:
                self.counts["missed_reads"] += 1
                self.missed[arm] += 1
                if self.missed[arm] > self.config.max_missed_ticks:
                    self._fault(arm, SERVO_COMMUNICATION)
            limits = (self.theta[arm] < spec.LOWER_LIMIT) | (self.theta[arm] > spec.UPPER_LIMIT)
            limits[spec.LOCKED_JOINT] = False
            if limits.any():
                self._fault(arm, POSITION_LIMIT, tuple(int(j) for j in np.flatnonzero(limits)))
        if self.ticks % self.config.health_every_ticks == 0:
            self._check_health()
        every = self.config.status_every_ticks
        if self.ticks % every == every - 1:
            self._check_status(watchdog=(self.ticks // every) % 2 == 1)
        return self.theta.copy()

    def _check_status(self, watchdog: bool) -> None:
        """Torque still on, no latched hardware error, Bus Watchdog not expired: a servo can
        lose torque without an alert (a brown-out resets it)."""
        address, length = (98, 1) if watchdog else (64, 7)
        for arm, port in enumerate(self.ports):
            group = self.sdk.GroupSyncRead(port, self.ph, address, length)
            for servo_id in tb.SERVO_IDS:
                group.addParam(servo_id)
            if group.txPacket() != self.sdk.COMM_SUCCESS:
                continue
            replies = [self._reply(port, servo_id, length) for servo_id in tb.SERVO_IDS]
            if any(r is None for r in replies):
                continue  # a lost reply: the Sync Read of the next tick counts it
            for j, (servo_id, (data, _)) in enumerate(zip(tb.SERVO_IDS, replies, strict=True)):
                if watchdog:
                    if data[0] == 255:
                        self._expired(arm, servo_id, j)
                    continue
                if data[70 - 64]:
                    self._alert(arm, servo_id)
                elif data[64 - 64] == 0:
                    self.status_faults[(arm, servo_id)] = "torque off (brown-out or reset)"
                    self._fault(arm, SERVO_HARDWARE_ERROR, (j,))

    def _check_health(self) -> None:
        k = (self.ticks // self.config.health_every_ticks) % len(tb.SERVO_IDS)
        servo_id = tb.SERVO_IDS[k]
        low, high = self.config.voltage_range_v
        for arm, port in enumerate(self.ports):
            sent = self.ph.readTx(port, servo_id, *tb.HEALTH_BLOCK) == self.sdk.COMM_SUCCESS
            reply = self._reply(port, servo_id, tb.HEALTH_BLOCK[1]) if sent else None
            if reply is None:
                continue  # counted by the next Sync Read if the servo is really gone
            data = reply[0]
            self.counts["health_reads"] += 1
            volts = tb.decode(bytes(data[:2]), False) * tb.VOLTAGE_UNIT_V
            celsius = float(data[2])
            self.health[(arm, servo_id)] = (volts, celsius)
            if celsius > self.config.temperature_limit_c or not low <= volts <= high:
                self._fault(arm, SERVO_HEALTH, (k,))

    def take_faults(self) -> list[tuple[int, str, tuple[int, ...]]]:
        """The trips found since the last call: (arm, reason, joints)."""
        out, self._faults = self._faults, []
        return out

    def write(self, torque: np.ndarray, operator_torque: np.ndarray | None = None) -> None:
        if operator_torque is not None:
            raise ValueError("a real backend has a real hand: no simulated operator torque")
        torque = np.asarray(torque, dtype=float)
        for arm, writer in enumerate(self._writes):
            units = self.calibration.arms[arm].current_units(torque[arm])
            units = np.clip(np.round(units), -self._clip[arm], self._clip[arm])
            units[~np.isfinite(units)] = 0
            self._goal_units[arm] = units
            for servo_id, u in zip(tb.SERVO_IDS, units.astype(int), strict=True):
                writer.changeParam(servo_id, list(tb.encode(int(u), 2)))
            writer.txPacket()
        self.ticks += 1

    @property
    def time(self) -> float:
        return self.ticks * CONTROL_PERIOD_S

    # ---------------------------------------------------------------------------- recovery
    def reboot(self, arm: int, servo_id: int) -> None:
        """Clear a servo's latched hardware error: REBOOT, configure it again, torque on at
        zero current. The session's arm still needs an explicit re-arm."""
        port = self.ports[arm]
        self._check(arm, servo_id, "reboot", self.ph.reboot(port, servo_id))
        self._write(arm, servo_id, "return_delay_time", 0)
        self._write(arm, servo_id, "operating_mode", tb.CURRENT_MODE)
        self._write(arm, servo_id, "goal_current", 0)
        self._write(arm, servo_id, "bus_watchdog", self.config.bus_watchdog_units)
        self._write(arm, servo_id, "torque_enable", 1)
        self.hardware_errors.pop((arm, servo_id), None)
        self.status_faults.pop((arm, servo_id), None)
        self._tripped[arm].discard(SERVO_HARDWARE_ERROR)

    def _free_ports(self) -> None:
        """Clear the SDK's busy flag of every port. ``txPacket`` sets it and ``rxPacket`` clears
        it, so a serial exception between the two leaves it set and every later transfer of
        that port is refused (COMM_PORT_BUSY), torque-off writes included. One thread drives
        the ports: a flag still set when a tick or the close begins is always such a leftover."""
        for port in self.ports:
            port.is_using = False

    def close(self) -> None:
        """Zero Goal Current, then torque off on every servo of both arms (an arm held up
        against gravity then falls: park it or support it first), whatever happened before:
        each port's busy flag cleared first, each write tried up to 3 times and guarded on its
        own, so one failure skips nothing else. A servo whose torque-off write never succeeded
        is kept in ``torque_not_off`` (and the report), and :class:`DynamixelError` names them
        after every other servo was tried. Safe to call twice."""
        not_off = []
        for arm, port in enumerate(self.ports):
            if not port.is_open or port.ser is None:
                continue
            for servo_id in tb.SERVO_IDS:
                done = {}
                for address, size in ((102, 2), (64, 1)):
                    fn = self.ph.write2ByteTxRx if size == 2 else self.ph.write1ByteTxRx
                    done[address] = False
                    for _ in range(3):  # a reply lost now must not leave torque on
                        port.is_using = False
                        try:
                            comm, _ = fn(port, servo_id, address, 0)
                        except Exception:  # pyserial's SerialException: try again, then go on
                            continue
                        if comm == self.sdk.COMM_SUCCESS:
                            done[address] = True
                            break
                if not done[64]:
                    not_off.append(f"{ARM_NAMES[arm]} servo {servo_id}")
            try:
                port.closePort()
            except Exception:  # the device is gone; nothing more can be sent
                pass
        self.is_open = False
        self.torque_not_off += not_off
        if not_off:
            raise DynamixelError(
                f"torque off not confirmed on {', '.join(not_off)}: they may still drive their "
                "last current; cut their power"
            )

    def report(self) -> dict:
        return {
            "ticks": self.ticks,
            "counts": dict(self.counts),
            "clock": {"overruns": self.clock.overruns, "missed_deadlines": self.clock.missed},
            "torque_not_off": list(self.torque_not_off),
            "stalls": list(self.stalls),
            "hardware_errors": {
                f"{ARM_NAMES[a]} servo {i}": tb.hardware_error_text(s) if s >= 0 else "unreadable"
                for (a, i), s in self.hardware_errors.items()
            },
            "health": {
                f"{ARM_NAMES[a]} servo {i}": {"volts": v, "celsius": c}
                for (a, i), (v, c) in self.health.items()
            },  # fmt: skip
        }


def shutdown(session, hold_s: float = 0.5) -> None:
    """The end of every hardware run (normal exit, signal, exception): both arms to their safe
    state (damped hold of the present pose), ``hold_s`` of holding, then zero current and
    torque off. The hold lets the arms come to rest; at torque off an arm that is not parked
    falls under gravity."""
    session.emergency_stop()
    try:
        for _ in range(int(math.ceil(hold_s / CONTROL_PERIOD_S))):
            session.tick()
    finally:
        session.arms.close()
