"""Two emulated CRANE-X7 arms on pseudo-terminals, one Protocol 2.0 bus each, driven by the
MuJoCo scene: try the hardware path without arms, and test it in CI.

Goal Current becomes joint torque through the emulated servos' own calibration (their mount
offsets, directions and torque constants); Present Position, Velocity and Current come from the
simulation at the servos' resolution (4096 counts per turn, 0.229 rpm, 2.69 mA). The scripted
operator of bilateral.task acts on the leader, as a person would. The world resets (object at
the next position, arms at the start pose) when torque comes on after every servo was off: what
a person resetting the table between episodes does.

Two timings:

- **lockstep** (tests): replies at once; physics advances one 2 ms step when both arms' Goal
  Current writes of a tick have arrived. Deterministic, whatever the machine's load: the
  servos' Bus Watchdog counts simulated time too (time stands still while the host is away;
  the ``watchdog`` fault expires it on purpose).
- **real time**: physics every 2 ms of wall time on absolute deadlines; each reply leaves after
  the wire time of the request and of the replies before it at the configured baud rate (10
  bits per byte) plus each servo's Return Delay Time.
"""

from __future__ import annotations

import heapq
import os
import select
import time
import tty
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from bilateral.dynamixel import protocol as pr
from bilateral.dynamixel import table as tb
from bilateral.dynamixel.calibration import ArmCalibration, Calibration
from bilateral.dynamixel.servo import Fault, ServoBus
from robot_model import spec
from robot_model.timing import CONTROL_PERIOD_S, TICKS_PER_FRAME


@dataclass
class EmulatorConfig:
    """``positions`` (grid positions of successive episodes), ``seed`` (of the first episode's
    object perturbation and operator variation; +1 per episode), ``mount``: the emulated
    servos' true offsets, directions and torque constants (a real arm's, unknown to the host
    until calibrated)."""

    lockstep: bool = True
    baud: int = 4_000_000
    positions: tuple[float, ...] = (2.0,)
    seed: int = 0
    operator: bool = True
    perturbation: bool = False
    mount: Calibration = field(default_factory=Calibration)
    faults: tuple[Fault, ...] = ()
    #: When set, the scene's 64 x 64 policy camera is published here at 50 Hz of simulated
    #: time (bilateral.frames): the camera a policy on the emulated arms reads.
    camera: Path | None = None

    def __post_init__(self) -> None:
        if self.baud not in tb.BAUD_RATES.values():
            raise ValueError(f"baud {self.baud}: expected one of {sorted(tb.BAUD_RATES.values())}")
        if not self.positions:
            raise ValueError("positions: give at least one grid position")


def _open_pty() -> tuple[int, str, int]:
    master, slave = os.openpty()
    tty.setraw(slave)
    name = os.ttyname(slave)
    os.set_blocking(master, False)
    return master, name, slave


class EmulatedPair:
    """The world and both buses. :meth:`serve` runs until ``stop()``; ``ports`` names the two
    pseudo-terminals (leader, follower) for ``dynamixel-sdk``."""

    def __init__(self, config: EmulatorConfig | None = None) -> None:
        from robot_model.dynamics import ArmDynamics
        from sim.scene import Scene

        self.config = config or EmulatorConfig()
        self.scene = Scene()
        self.dynamics = ArmDynamics()
        self.buses = [ServoBus(arm, self.config.faults) for arm in (0, 1)]
        self._ptys = [_open_pty() for _ in (0, 1)]
        self.ports = [name for _, name, _ in self._ptys]
        self._parsers = [pr.Parser(), pr.Parser()]
        self._outbox: list[tuple[float, int, int, bytes]] = []  # (due, seq, arm, bytes)
        self._seq = 0
        self._busy_until = [0.0, 0.0]
        self.operator = None
        self.episodes: list[dict] = []
        self.events: list[str] = []
        self.ticks = 0
        self._was_on = False
        self._camera = self._publisher = None
        if self.config.camera is not None:
            from bilateral.frames import FramePublisher
            from sim.render import Camera

            self._camera = Camera(self.scene.model, "policy", 64)
            self._publisher = FramePublisher(self.config.camera)
            self._frame = np.zeros((64, 64, 3), np.uint8)
        self._start_world(reset=False)

    # ------------------------------------------------------------------------------- world
    def _episode(self, k: int) -> tuple[float, int, object]:
        """Position, seed and operator of episode ``k``, planned ahead so that the reset at
        torque-on answers within the host's reply timeout."""
        from bilateral.operator import JointImpedanceOperator
        from bilateral.task import DEMO_VARIATION, plan_demonstration
        from sim.scene import object_xy

        cfg = self.config
        position = cfg.positions[k % len(cfg.positions)]
        seed = cfg.seed + k
        operator = None
        if cfg.operator:
            x, y = object_xy(position, seed if cfg.perturbation else None)
            half = self.scene.config.object_half_size[2]
            plan = plan_demonstration(
                self.dynamics, np.array([x, y, half]), half, np.random.default_rng(seed),
                DEMO_VARIATION,
            )  # fmt: skip
            operator = JointImpedanceOperator(plan)
        return position, seed, operator

    def _start_world(self, reset: bool = True) -> None:
        from bilateral.task import START_POSE

        cfg = self.config
        if reset:
            position, seed, self.operator = self._next
        else:
            position, seed, self.operator = cfg.positions[0], cfg.seed, None
        self.scene.reset(position, START_POSE, START_POSE, seed if cfg.perturbation else None)
        if reset:
            self.episodes.append(
                {
                    "position": position,
                    "seed": seed,
                    "object_pose": self.scene.object_pose().tolist(),
                    "ticks": 0,
                    "lifted": False,
                    "placed": False,
                }
            )
        self._next = self._episode(len(self.episodes))
        self._update_present()
        self._publish_frame()

    def _publish_frame(self) -> None:
        if self._publisher is not None:
            self._camera.render(self.scene.data, out=self._frame)
            self._publisher.publish(self._frame)

    def _update_present(self) -> None:
        q, v = self.scene.true_angles(), self.scene.true_velocities()
        for arm, bus in enumerate(self.buses):
            mount: ArmCalibration = self.config.mount.arms[arm]
            raw_q = mount.counts(q[arm])
            raw_v = np.round(v[arm] / (tb.VELOCITY_UNIT_RAD_S * mount._scale()))
            for j, servo in enumerate(bus.servos.values()):
                servo.set("present_position", int(raw_q[j]))
                servo.set("present_velocity", int(raw_v[j]))
                on = servo.torque_on and not servo.watchdog_expired
                servo.set("present_current", servo.get("goal_current") if on else 0)
                servo.set("realtime_tick", int(self.scene.time * 1e3) % 32768)

    def torque(self) -> np.ndarray:
        """(2, 8) joint torques [Nm] the servos apply now: Goal Current in current mode with
        torque on and the Bus Watchdog not expired; zero otherwise (a limp joint)."""
        out = np.zeros((2, spec.N_JOINTS))
        for arm, bus in enumerate(self.buses):
            units = np.zeros(spec.N_JOINTS)
            for j, servo in enumerate(bus.servos.values()):
                live = servo.torque_on and not servo.watchdog_expired
                if live and servo.get("operating_mode") == tb.CURRENT_MODE:
                    units[j] = servo.get("goal_current")
            out[arm] = self.config.mount.arms[arm].torques(units)
        return out

    def step(self) -> None:
        """One 2 ms physics step under the servos' torques and the operator's hand."""
        scene = self.scene
        hand = None
        if self.operator is not None:
            hand = self.operator.torque(
                scene.time, scene.true_angles()[0], scene.true_velocities()[0]
            )
        scene.step(self.torque(), hand)
        self.ticks += 1
        if self.episodes:
            ep = self.episodes[-1]
            ep["ticks"] += 1
            ep["lifted"] = ep["lifted"] or scene.lifted()
            ep["placed"] = scene.placed()
        for bus in self.buses:
            bus.tick += 1
            self.events += bus.apply_tick_faults()
        self._update_present()
        episode_tick = self.episodes[-1]["ticks"] if self.episodes else self.ticks
        if episode_tick % TICKS_PER_FRAME == 0:
            self._publish_frame()

    def _torque_transition(self) -> None:
        on = any(s.torque_on for bus in self.buses for s in bus.servos.values())
        if on and not self._was_on:
            self._start_world()
        self._was_on = on

    # --------------------------------------------------------------------------------- bus
    def _wire_s(self, n_bytes: int) -> float:
        return 10.0 * n_bytes / self.config.baud

    def _servo_clock(self, now: float) -> float:
        """The servos' clock [s] (their Bus Watchdog's): simulated time in lockstep, else
        wall time."""
        return self.ticks * CONTROL_PERIOD_S if self.config.lockstep else now

    def _receive(self, arm: int, data: bytes, now: float) -> None:
        bus = self.buses[arm]
        for packet in self._parsers[arm].feed(data):
            replies = bus.handle(packet, self._servo_clock(now))
            start = max(now, self._busy_until[arm]) if not self.config.lockstep else now
            due = start + (0.0 if self.config.lockstep else self._wire_s(len(data)))
            for delay, raw in replies:
                if not self.config.lockstep:
                    rdt = bus.servos.get(raw[4], next(iter(bus.servos.values())))
                    due += 2e-6 * rdt.get("return_delay_time") + self._wire_s(len(raw))
                heapq.heappush(self._outbox, (due + delay, self._seq, arm, raw))
                self._seq += 1
            self._busy_until[arm] = due
        self._torque_transition()

    def _flush(self, now: float) -> None:
        while self._outbox and self._outbox[0][0] <= now:
            _, _, arm, raw = heapq.heappop(self._outbox)
            try:
                os.write(self._ptys[arm][0], raw)
            except BlockingIOError:
                self.events.append(f"arm {arm}: reply dropped, the host is not reading")

    def poll(self, timeout_s: float) -> None:
        """Handle what arrived within ``timeout_s``, send what is due, advance physics."""
        now = time.monotonic()
        waits = [timeout_s]
        if self._outbox:
            waits.append(max(0.0, self._outbox[0][0] - now))
        masters = [m for m, _, _ in self._ptys]
        ready, _, _ = select.select(masters, [], [], min(waits))
        now = time.monotonic()
        for arm, (master, _, _) in enumerate(self._ptys):
            if master in ready:
                try:
                    data = os.read(master, 4096)
                except (BlockingIOError, OSError):
                    data = b""
                if data:
                    self._receive(arm, data, now)
        for bus in self.buses:
            for servo in bus.servos.values():
                if servo.check_watchdog(self._servo_clock(now)):
                    self.events.append(
                        f"arm {bus.arm} servo {servo.servo_id}: bus watchdog expired"
                    )
        if self.config.lockstep and all(b.goal_written for b in self.buses):
            for b in self.buses:
                b.goal_written = False
            self.step()
        self._flush(time.monotonic())

    def serve(self, stop) -> None:
        """Serve until ``stop()`` is true: lockstep, or real time on 2 ms deadlines."""
        next_step = time.monotonic() + CONTROL_PERIOD_S
        while not stop():
            if self.config.lockstep:
                self.poll(0.01)
                continue
            self.poll(max(0.0, next_step - time.monotonic()))
            if time.monotonic() >= next_step:
                self.step()
                next_step += CONTROL_PERIOD_S

    def report(self) -> dict:
        """Episodes (position, seed, start pose of the object, ticks, lifted, placed), each
        servo's torque state, bus counters and fault events."""
        return {
            "lockstep": self.config.lockstep,
            "baud": self.config.baud,
            "ticks": self.ticks,
            "episodes": self.episodes,
            "torque_enabled": [
                {str(i): s.torque_on for i, s in bus.servos.items()} for bus in self.buses
            ],
            "hardware_error_status": [
                {str(i): s.get("hardware_error_status") for i, s in bus.servos.items()}
                for bus in self.buses
            ],
            "bus": [
                dict(b.counts, crc_errors=p.crc_errors)
                for b, p in zip(self.buses, self._parsers, strict=True)
            ],
            "events": self.events,
        }

    def close(self) -> None:
        if self._publisher is not None:
            self._publisher.close()
            self._camera.close()
        for master, _, slave in self._ptys:
            for fd in (master, slave):
                try:
                    os.close(fd)
                except OSError:
                    pass
