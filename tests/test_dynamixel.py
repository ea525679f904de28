"""The hardware path: ROBOTIS's dynamixel-sdk talking Protocol 2.0 over pseudo-terminals to
this project's emulated servos, which the MuJoCo scene drives.

The emulator runs in a thread (unit checks) or as the ``bilateral-dynamixel serve`` process
(the commands); lockstep throughout, so the figures do not depend on the machine's load."""

import json
import random
import signal
import subprocess
import sys
import threading
import time
from contextlib import contextmanager

import dynamixel_sdk as sdk
import numpy as np
import pytest

from bilateral.dynamixel import protocol as pr
from bilateral.dynamixel import table as tb
from bilateral.dynamixel.backend import DynamixelArms, DynamixelConfig, DynamixelError, shutdown
from bilateral.dynamixel.calibration import ArmCalibration, Calibration, CalibrationError
from bilateral.dynamixel.emulator import EmulatedPair, EmulatorConfig
from bilateral.dynamixel.servo import Fault
from bilateral.session import BilateralSession
from bilateral.task import START_POSE
from controllers.params import ControllerParams
from controllers.safety import SERVO_COMMUNICATION, SERVO_HARDWARE_ERROR
from robot_model import spec

PY = sys.executable


@contextmanager
def served(config: EmulatorConfig):
    """An emulated pair served from a thread for the block's length."""
    emu = EmulatedPair(config)
    stop = threading.Event()
    thread = threading.Thread(target=emu.serve, args=(stop.is_set,), daemon=True)
    thread.start()
    try:
        yield emu
    finally:
        stop.set()
        thread.join(2.0)
        emu.close()


@pytest.fixture
def emulator(request):
    """An emulated pair served from a thread; ``request.param``: EmulatorConfig kwargs."""
    with served(EmulatorConfig(lockstep=True, **getattr(request, "param", {}))) as emu:
        yield emu


def open_port(name: str):
    port = sdk.PortHandler(name)
    assert port.openPort() and port.setBaudRate(4_000_000)
    return port, sdk.PacketHandler(2.0)


# ------------------------------------------------------------------------------ framing
def test_crc_and_stuffing_agree_with_the_sdk():
    ph = sdk.PacketHandler(2.0)
    rng = random.Random(1)
    for _ in range(200):
        n = rng.randrange(0, 40)
        data = bytes(rng.choice([0xFF, 0xFD, rng.randrange(256)]) for _ in range(n))
        assert pr.crc16(data) == ph.updateCRC(0, list(data), len(data))
        length = n + 3
        raw = [0xFF, 0xFF, 0xFD, 0, 5, length & 0xFF, length >> 8, pr.WRITE, *data, 0, 0]
        assert bytes(ph.addStuffing(raw)[:-2]) == pr.build(5, pr.WRITE, data)[:-2]
        assert pr.Parser().feed(pr.build(5, pr.WRITE, data))[0].params == data


def test_the_parser_drops_garbage_and_bad_crcs_and_keeps_what_follows():
    good = pr.build(3, pr.PING)
    bad = bytearray(pr.build(4, pr.PING))
    bad[-1] ^= 0xFF
    parser = pr.Parser()
    packets = parser.feed(b"\x00\x13" + bytes(bad) + good[:5]) + parser.feed(good[5:])
    assert [p.servo_id for p in packets] == [3]
    assert parser.crc_errors == 1 and parser.garbage == 2


# ------------------------------------------------------------------------- control table
def test_the_control_table_rules_reach_the_sdk(emulator):
    port, ph = open_port(emulator.ports[1])
    assert ph.ping(port, 3) == (tb.XM540, sdk.COMM_SUCCESS, 0)
    assert ph.read1ByteTxRx(port, 9, 9)[0] == 250  # Return Delay Time default: 500 us
    assert ph.write1ByteTxRx(port, 9, 9, 0) == (sdk.COMM_SUCCESS, 0)
    assert ph.write2ByteTxRx(port, 9, 132, 5)[1] == tb.ERR_ACCESS  # read-only
    assert ph.write1ByteTxRx(port, 9, 8, 9)[1] == tb.ERR_DATA_RANGE  # no such baud rate
    assert ph.write1ByteTxRx(port, 9, 64, 1) == (sdk.COMM_SUCCESS, 0)
    assert ph.write1ByteTxRx(port, 9, 11, 0)[1] == tb.ERR_ACCESS  # EEPROM with torque on
    assert ph.write2ByteTxRx(port, 9, 102, 1194)[1] == tb.ERR_DATA_LIMIT  # over Current Limit
    assert ph.write2ByteTxRx(port, 9, 102, (-1193) & 0xFFFF) == (sdk.COMM_SUCCESS, 0)
    found, comm = ph.broadcastPing(port)
    assert comm == sdk.COMM_SUCCESS and sorted(found) == list(tb.SERVO_IDS)
    bulk = sdk.GroupBulkRead(port, ph)
    for i in tb.SERVO_IDS:
        bulk.addParam(i, *tb.HEALTH_BLOCK)
    assert bulk.txRxPacket() == sdk.COMM_SUCCESS and bulk.getData(2, 146, 1) == 30
    reader = sdk.GroupSyncRead(port, ph, *tb.PRESENT_BLOCK)
    for i in tb.SERVO_IDS:
        reader.addParam(i)
    assert reader.txRxPacket() == sdk.COMM_SUCCESS
    slow = [reader.getData(i, 132, 4) for i in tb.SERVO_IDS]
    assert reader.fastSyncRead() == sdk.COMM_SUCCESS
    assert [reader.getData(i, 132, 4) for i in tb.SERVO_IDS] == slow
    expected = np.round(START_POSE / (2 * np.pi / 4096)) + 2048
    assert slow == expected.astype(int).tolist()


# ------------------------------------------------------------------------------ teleop
def run_teleop(emu, seconds: float, **config):
    arms = DynamixelArms(DynamixelConfig(ports=tuple(emu.ports), lockstep=True, **config))
    arms.open()
    session = BilateralSession(arms=arms, params=ControllerParams.preset("hardware"))
    session.reset()
    trips = []
    for k in range(int(seconds / 0.002)):
        session.tick()
        for e in session.controller.safety.events[len(trips) :]:
            trips.append((k, e.arm, e.reason))
    return arms, session, trips


def test_teleoperated_pick_and_place_through_the_emulator_succeeds(emulator):
    arms, session, trips = run_teleop(emulator, 9.5)
    shutdown(session)
    episode = emulator.episodes[-1]
    assert episode["lifted"] and episode["placed"]
    assert trips == []
    assert arms.counts["missed_reads"] <= 5  # the thread shares the interpreter
    assert not any(s.torque_on for bus in emulator.buses for s in bus.servos.values())


FAULT_AT = 400


@pytest.mark.parametrize(
    ("kind", "ticks", "reason", "max_ticks_to_trip"),
    [
        ("drop", 2, None, None),  # repeated reading, no trip
        ("drop", 20, SERVO_COMMUNICATION, 5),  # more than 3 missed ticks
        ("bad_crc", 20, SERVO_COMMUNICATION, 5),
        ("silent", 1, SERVO_COMMUNICATION, 5),
        ("late", 2, None, None),
        ("stray", 3, None, None),  # another read's late answer first: skipped, not decoded
        ("error_field", 2, None, None),  # "Result Fail" with garbage data: a missed read
        ("overload", 1, SERVO_HARDWARE_ERROR, 2),  # the alert bit of the next reply
        ("brownout", 1, SERVO_HARDWARE_ERROR, 51),  # found by the torque-enable status read
        ("watchdog", 1, SERVO_HARDWARE_ERROR, 3),  # goals refused: no current read back
    ],
)
def test_each_injected_fault_gives_its_documented_reaction(kind, ticks, reason, max_ticks_to_trip):
    fault = Fault(kind, 1, 5, FAULT_AT, ticks)
    with served(EmulatorConfig(lockstep=True, faults=(fault,), operator=False)) as emu:
        arms, session, trips = run_teleop(emu, 1.2)
        follower = [(k, r) for k, arm, r in trips if arm == 1]
        if reason is None:
            assert follower == []
            assert not session.controller.safety.tripped.any()
        else:
            assert follower and follower[0][1] == reason, follower
            assert 0 <= follower[0][0] - FAULT_AT <= max_ticks_to_trip, follower
            assert [arm for _, arm, _ in trips] == [1]  # the leader keeps going
        if kind == "stray":  # on a loaded machine a late reply makes a stray of its own
            assert arms.counts["stray_replies"] >= emu.buses[1].counts["stray"] >= 2
        if kind == "watchdog":  # cleared and armed again: the hold reaches the elbow
            assert arms.counts["watchdogs_cleared"] == 1
            assert emu.buses[1].servos[5].get("bus_watchdog") == arms.config.bus_watchdog_units
            fell = abs(emu.scene.true_angles()[1, 3] - START_POSE[3])
            assert fell < 0.02, fell  # before: 0.888 rad, the hold's current refused
        if kind == "error_field":  # (one of them may time out on a loaded machine)
            assert emu.buses[1].counts["error_field"] >= 2 and arms.counts["error_replies"] >= 1
        if kind == "overload":
            port, ph = arms.ports[1], arms.ph
            assert arms.hardware_errors == {(1, 5): tb.HW_OVERLOAD}
            assert (
                ph.write1ByteTxRx(port, 5, 64, 1)[1] == tb.ALERT_BIT | tb.ERR_ACCESS
            )  # reboot first
            arms.reboot(1, 5)
            assert emu.buses[1].servos[5].torque_on
            assert emu.buses[1].servos[5].get("hardware_error_status") == 0
        if kind == "silent":  # it cannot confirm its torque off: named, the other 15 are off
            with pytest.raises(DynamixelError, match="not confirmed on follower servo 5:"):
                shutdown(session)
            assert arms.report()["torque_not_off"] == ["follower servo 5"]
            others = [s for bus in emu.buses for s in bus.servos.values() if not s.silent]
            assert len(others) == 15 and not any(s.torque_on for s in others)
        else:
            shutdown(session)


@pytest.mark.parametrize(("arm", "servo_id", "offset_counts"),
                         [(1, 2, 196), (0, 2, 196), (1, 3, 651_898), (0, 6, -651_898)])  # fmt: skip
def test_a_glitched_status_packet_moves_no_arm(arm, servo_id, offset_counts):
    """Valid status packets (CRC, ID, length) whose Present Position is 0.3 or 1000 rad off:
    before, the safe state held the phantom and both arms moved about 0.31 rad toward
    it (the 1000 rad one pushed at the full clip)."""
    from controllers.safety import IMPLAUSIBLE_MEASUREMENT, POSITION_LIMIT

    # three physics ticks: the host reads at least one of them (a reply of this interpreter's
    # emulator thread can miss its tick)
    fault = Fault("glitch", arm, servo_id, FAULT_AT + 7, 3, offset_counts=offset_counts)
    with served(EmulatorConfig(lockstep=True, faults=(fault,), operator=False)) as emu:
        arms, session, trips = run_teleop(emu, 0.4 + FAULT_AT * 0.002)
        assert emu.buses[arm].counts["glitched"] >= 1
        joint = tb.SERVO_IDS.index(servo_id)
        # refused as a measurement; one beyond the joint limits trips the backend's own check
        # first, in the same tick
        reason = IMPLAUSIBLE_MEASUREMENT if abs(offset_counts) < 1000 else POSITION_LIMIT
        assert [(a, r) for _, a, r in trips] == [(arm, reason)], trips
        assert session.controller.safety.events[0].joints == (joint,)
        assert session.controller.safety.counts[IMPLAUSIBLE_MEASUREMENT] >= 1
        moved = np.abs(emu.scene.true_angles() - START_POSE)[:, :7].max()
        assert moved < 0.01, moved
        shutdown(session)


@pytest.mark.parametrize("reseed", [True, False])
def test_after_a_reboot_the_hold_is_where_the_arm_sagged_to_not_where_it_tripped(reseed):
    """An overload cuts the elbow's torque and the arm sags; rebooting the servo gives it
    torque again. Through BilateralSession.reboot the hold starts where the arm is; holding
    the trip pose instead (the backend's reboot alone) pulls at the full clip at once."""
    from robot_model.dynamics import ArmDynamics

    fault = Fault("overload", 1, 5, 100, 1)
    with served(EmulatorConfig(lockstep=True, faults=(fault,), operator=False)) as emu:
        arms, session, trips = run_teleop(emu, 0.8)  # 300 ticks of sagging after the trip
        assert trips and trips[0][1:] == (1, SERVO_HARDWARE_ERROR)
        sagged = session.controller.theta[1, 3]
        assert abs(sagged - START_POSE[3]) > 0.05  # the elbow fell with its torque off
        if reseed:
            session.reboot(1, 5)
        else:
            arms.reboot(1, 5)
        tau = session.tick()[1, 3]
        gravity = ArmDynamics().gravity(session.controller.theta[1])[3]
        if reseed:
            assert abs(tau - gravity) < 0.3, (tau, gravity)
        else:
            assert abs(tau) == pytest.approx(spec.TORQUE_CLIP[3])
        assert session.controller.safety.tripped[1]  # still held until a person re-arms
        shutdown(session)


@pytest.mark.parametrize("emulator", [{"operator": False}], indirect=True)
def test_in_lockstep_a_host_stall_does_not_expire_the_servos_watchdog(emulator):
    """Lockstep counts simulated time, the servos' Bus Watchdog included: a host that stalls
    for 0.3 s of wall time (three watchdog periods; a loaded machine does that) between two
    ticks finds every servo as it left it."""
    arms = DynamixelArms(DynamixelConfig(ports=tuple(emulator.ports), lockstep=True))
    arms.open()
    session = BilateralSession(arms=arms, params=ControllerParams.preset("hardware"))
    session.reset()
    for k in range(120):
        if k == 60:
            time.sleep(0.3)
        session.tick()
    assert session.controller.safety.events == []
    assert not any("watchdog" in e for e in emulator.events)
    assert arms.status_faults == {}
    shutdown(session)


@pytest.mark.parametrize("emulator", [{"operator": False}], indirect=True)
@pytest.mark.parametrize(("arm", "call"), [(1, "read"), (1, "write"), (0, "read"), (0, "write")])
def test_a_serial_exception_in_a_tick_still_ends_with_torque_off_everywhere(emulator, arm, call):
    """pyserial raising mid-transfer leaves the SDK's port busy for good (its flag is set in
    txPacket and cleared at the end of rxPacket): every later read and torque-off write was
    refused, and the follower kept torque on at its gravity currents."""
    import serial

    arms = DynamixelArms(DynamixelConfig(ports=tuple(emulator.ports), lockstep=True))
    arms.open()
    session = BilateralSession(arms=arms, params=ControllerParams.preset("hardware"))
    session.reset()
    for _ in range(100):
        session.tick()
    ser = arms.ports[arm].ser
    original = getattr(ser, call)

    def fails_once(*args, **kwargs):
        setattr(ser, call, original)
        raise serial.SerialException("device reports readiness to read but returned no data")

    setattr(ser, call, fails_once)
    with pytest.raises(serial.SerialException):
        for _ in range(3):
            session.tick()
    shutdown(session)
    servos = [s for bus in emulator.buses for s in bus.servos.values()]
    assert len(servos) == 16 and not any(s.torque_on for s in servos)
    assert arms.torque_not_off == [] and arms.report()["torque_not_off"] == []


@pytest.mark.parametrize("emulator", [{"operator": False}], indirect=True)
def test_a_replay_stopped_midway_holds_for_half_a_second_before_torque_off(emulator, small_dataset):
    from bilateral.drive import HOLD_S
    from bilateral.replay import replay_on_arms
    from bilateral.storage import list_episodes, read_episode

    episode = read_episode(list_episodes(small_dataset / "episodes")[0], images=False)
    arms = DynamixelArms(DynamixelConfig(ports=tuple(emulator.ports), lockstep=True))
    polls = []

    def stop():  # SIGINT after 100 ticks of the replay
        polls.append(arms.counts["reads"])
        return len(polls) > 100

    assert replay_on_arms(episode, arms, stop=stop) is None
    hold_ticks = (arms.counts["reads"] - polls[-1]) // 2  # a read of each arm per tick
    assert hold_ticks >= HOLD_S / 0.002  # before: torque off at once (0 ticks)
    assert not any(s.torque_on for bus in emulator.buses for s in bus.servos.values())


def test_a_host_stall_on_the_wall_clock_puts_both_arms_into_their_safe_state():
    """On the real 2 ms clock a 90 ms stall of the host (44 deadlines) left the servos on their
    last goal current with no loop closed, and nothing tripped. The host keeps the wall clock;
    the emulated servos answer in lockstep (at once: a thread of this interpreter could not
    keep real time on a loaded machine)."""
    from controllers.safety import HOST_STALL

    with served(EmulatorConfig(lockstep=True, operator=False)) as emu:
        # the SDK's 16 ms reply timeout of lockstep: this interpreter's emulator thread can
        # answer late on a loaded machine (a late tick is a stall, which the test allows)
        config = DynamixelConfig(ports=tuple(emu.ports), lockstep=False, latency_timer_ms=16.0)
        arms = DynamixelArms(config)
        arms.open()
        session = BilateralSession(arms=arms, params=ControllerParams.preset("hardware"))
        session.reset()
        for k in range(60):
            if k == 40:
                time.sleep(0.09)
            session.tick()
        stalls = [s for s in arms.report()["stalls"] if s["deadlines_missed"] >= 40]
        assert stalls, arms.report()["stalls"]
        tripped = {
            e.arm: e.tick for e in session.controller.safety.events if e.reason == HOST_STALL
        }
        # both arms, at the tick after the stall (an earlier stall of a loaded machine may
        # have tripped them already: then at that one)
        assert set(tripped) == {0, 1} and max(tripped.values()) <= 41, tripped
        shutdown(session)


def test_the_open_sequence_refuses_a_start_pose_outside_the_limits(emulator):
    mount = Calibration()
    mount.arms[1].offsets_counts[3] = 2048 + 1400  # joint 3 reads about 2.1 rad too far
    arms = DynamixelArms(
        DynamixelConfig(ports=tuple(emulator.ports), lockstep=True, calibration=mount)
    )
    with pytest.raises(DynamixelError, match=r"follower joint 3 .* outside"):
        arms.open()
    assert not any(s.torque_on for bus in emulator.buses for s in bus.servos.values())
    assert all(s.get("return_delay_time") == 0 for s in emulator.buses[0].servos.values())


# ----------------------------------------------------------------------------- commands
def serve(tmp_path, *extra):
    ports_file = tmp_path / "ports.json"
    ports_file.unlink(missing_ok=True)
    proc = subprocess.Popen(
        [PY, "-m", "bilateral.dynamixel.cli", "serve", "--lockstep", "--ports-file",
         str(ports_file), "--report", str(tmp_path / "report.json"), *extra],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
    )  # fmt: skip
    for _ in range(300):
        if ports_file.exists():
            return proc, json.loads(ports_file.read_text())["ports"]
        time.sleep(0.05)
    proc.kill()
    raise AssertionError(proc.stdout.read().decode())


def stop_server(proc, tmp_path) -> dict:
    proc.send_signal(signal.SIGTERM)
    proc.wait(10)
    return json.loads((tmp_path / "report.json").read_text())


def test_collect_on_the_emulated_arms_gives_an_episode_that_replay_reproduces(tmp_path):
    camera = tmp_path / "camera"
    proc, ports = serve(tmp_path, "--camera", str(camera))
    try:
        done = subprocess.run(
            [PY, "-m", "bilateral.collect", "--backend", "dynamixel", "--ports", *ports,
             "--lockstep", "--positions", "2", "--per-position", "1", "--seconds", "9.5",
             "--camera", str(camera), "--out", str(tmp_path / "demos")],
            capture_output=True, text=True, timeout=300,
        )  # fmt: skip
    finally:
        report = stop_server(proc, tmp_path)
    assert done.returncode == 0, done.stderr
    assert report["episodes"][0]["lifted"] and report["episodes"][0]["placed"]
    assert not any(v for arm in report["torque_enabled"] for v in arm.values())
    episode = tmp_path / "demos" / "episodes" / "episode_00000.h5"
    out = tmp_path / "replay.json"
    done = subprocess.run(
        [PY, "-m", "bilateral.replay", str(episode), "--json", str(out)],
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    rep = json.loads(out.read_text())
    from bilateral.storage import read_episode, read_episode_attrs

    attrs = read_episode_attrs(episode)
    images = read_episode(episode).images
    assert images.shape[0] == 475 and images[-1].mean() > 20  # the emulator's camera, not black
    assert np.abs(images[0].astype(int) - images[-1]).mean() > 1  # the scene changed
    assert rep["max_rms_theta_diff_rad"] < 0.01, (attrs["safety"], attrs["backend_report"])
    assert rep["replayed"] == {"lifted": True, "placed": True}
    assert rep["outcome_reproduced"] is None  # the real arms record no outcome
    # The same episode replayed on the emulated follower, through the hardware path.
    proc, ports = serve(tmp_path, "--no-operator")
    try:
        done = subprocess.run(
            [PY, "-m", "bilateral.replay", str(episode), "--backend", "dynamixel", "--ports",
             *ports, "--lockstep", "--json", str(tmp_path / "replay_hw.json")],
            capture_output=True, text=True, timeout=300,
        )  # fmt: skip
    finally:
        report = stop_server(proc, tmp_path)
    assert done.returncode == 0, done.stderr
    rep = json.loads((tmp_path / "replay_hw.json").read_text())
    assert rep["max_rms_theta_diff_rad"] < 0.01 and rep["replayed"] is None
    assert report["episodes"][0]["lifted"] and report["episodes"][0]["placed"]
    assert not any(v for arm in report["torque_enabled"] for v in arm.values())


def test_sigterm_mid_run_leaves_torque_off_on_every_emulated_servo(tmp_path):
    proc, ports = serve(tmp_path)
    try:
        collector = subprocess.Popen(
            [PY, "-m", "bilateral.collect", "--backend", "dynamixel", "--ports", *ports,
             "--lockstep", "--positions", "2", "--per-position", "1", "--seconds", "60",
             "--out", str(tmp_path / "demos")],
            stdout=subprocess.PIPE, stderr=subprocess.PIPE,
        )  # fmt: skip
        time.sleep(4.0)
        collector.send_signal(signal.SIGTERM)
        assert collector.wait(60) == 130
    finally:
        report = stop_server(proc, tmp_path)
    assert report["ticks"] > 500  # it was running, and held after the signal
    assert not any(v for arm in report["torque_enabled"] for v in arm.values())
    assert not list((tmp_path / "demos" / "episodes").glob("*.h5"))


def test_calibration_round_trip_through_the_emulator(tmp_path):
    rng = np.random.default_rng(3)
    mount = Calibration(
        tuple(ArmCalibration(rng.integers(1500, 2600, 8), rng.choice([-1, 1], 8)) for _ in (0, 1))
    )
    mount.save(tmp_path / "mount.toml")
    base = Calibration(tuple(ArmCalibration(directions=a.directions) for a in mount.arms))
    base.save(tmp_path / "base.toml")
    proc, ports = serve(tmp_path, "--mount", str(tmp_path / "mount.toml"), "--no-operator")
    try:
        done = subprocess.run(
            [PY, "-m", "bilateral.dynamixel.cli", "calibrate", "--ports", *ports,
             "--base", str(tmp_path / "base.toml"), "--out", str(tmp_path / "cal.toml")],
            capture_output=True, text=True, timeout=60,
        )  # fmt: skip
        assert done.returncode == 0, done.stderr
        found = Calibration.load(tmp_path / "cal.toml")
        for arm in (0, 1):
            assert (
                np.abs(found.arms[arm].offsets_counts - mount.arms[arm].offsets_counts).max() <= 1
            )
        arms = DynamixelArms(DynamixelConfig(ports=tuple(ports), lockstep=True, calibration=found))
        arms.open()
        assert np.abs(arms.theta - START_POSE).max() <= 2 * np.pi / 4096 * 1.01
        arms.close()
    finally:
        stop_server(proc, tmp_path)


def test_bad_calibration_files_and_options_are_clear_errors(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("[leader]\ndirections = [1, 1, 1, 2, 1, 1, 1, 1]\n[follower]\n")
    with pytest.raises(CalibrationError, match=r"bad.toml: \[leader\] directions"):
        Calibration.load(bad)
    done = subprocess.run(
        [PY, "-m", "bilateral.collect", "--backend", "dynamixel", "--out", str(tmp_path / "o")],
        capture_output=True, text=True,
    )  # fmt: skip
    assert done.returncode == 2 and "--ports" in done.stderr
    done = subprocess.run(
        [PY, "-m", "bilateral.collect", "--backend", "dynamixel", "--ports", "/dev/null", "/x",
         "--calibration", str(bad), "--out", str(tmp_path / "o")],
        capture_output=True, text=True,
    )  # fmt: skip
    assert done.returncode == 2 and "bad.toml" in done.stderr
    with pytest.raises(ValueError, match="fault kind"):
        Fault("melt", 0, 2, 0)


def test_bulk_write_reaches_each_servo_and_a_hot_servo_trips_its_arm(emulator):
    port, ph = open_port(emulator.ports[0])
    bulk = sdk.GroupBulkWrite(port, ph)
    bulk.addParam(4, 65, 1, [1])  # LED of servo 4
    bulk.addParam(6, 9, 1, [7])  # Return Delay Time of servo 6
    assert bulk.txPacket() == sdk.COMM_SUCCESS
    time.sleep(0.05)
    assert emulator.buses[0].servos[4].get("led") == 1
    assert emulator.buses[0].servos[6].get("return_delay_time") == 7
    port.closePort()
    arms, session, trips = run_teleop(emulator, 0.2)
    emulator.buses[0].servos[7].set("present_temperature", 75)  # over the 70 C limit
    for _ in range(8 * 50 + 1):
        session.tick()
    shutdown(session)
    events = [(e.arm, e.reason) for e in session.controller.safety.events]
    assert (0, "servo temperature or voltage out of range") in events
    assert arms.health[(0, 7)][1] == 75.0


def test_the_real_time_emulator_answers_no_sooner_than_the_wire_allows():
    with served(EmulatorConfig(lockstep=False, baud=1_000_000, operator=False)) as emu:
        port, ph = open_port(emu.ports[0])
        port.setBaudRate(1_000_000)
        reader = sdk.GroupSyncRead(port, ph, *tb.PRESENT_BLOCK)
        for i in tb.SERVO_IDS:
            reader.addParam(i)
        ph.write1ByteTxRx(port, 2, 9, 0)
        took = []
        for _ in range(5):
            start = time.perf_counter()
            assert reader.txRxPacket() == sdk.COMM_SUCCESS
            took.append(time.perf_counter() - start)
        # request 22 bytes, eight replies of 21, 10 bits a byte at 1 Mbps, plus servo 3-9's
        # default 500 us Return Delay Time each
        wire = 10 * (22 + 8 * 21) / 1e6 + 7 * 500e-6
        assert min(took) >= wire


def test_the_deadline_clock_counts_an_overrun_and_skips_the_deadlines_it_lost():
    from bilateral.dynamixel.clock import DeadlineClock

    clock = DeadlineClock()
    clock.start()
    start = time.perf_counter()
    for _ in range(5):
        clock.wait()
    assert time.perf_counter() - start >= 5 * 0.002 - 1e-4  # absolute deadlines
    time.sleep(0.009)  # lose four deadlines
    clock.wait()
    assert clock.overruns >= 1 and clock.missed >= 3


def test_a_policy_drives_the_emulated_follower_from_the_emulated_camera(tmp_path):
    """bilateral-run --backend dynamixel: the chunked fixture policy, frames from the
    emulator's policy camera through a frame file, the emulator's world says the outcome."""
    from tests.fixtures import CHUNKED_CHECKPOINT

    camera = tmp_path / "camera"
    proc, ports = serve(tmp_path, "--no-operator", "--camera", str(camera))
    try:
        done = subprocess.run(
            [PY, "-m", "learning.autonomous", "--backend", "dynamixel", "--ports", *ports,
             "--lockstep", "--camera", str(camera), "--policy", str(CHUNKED_CHECKPOINT),
             "--position", "2", "--json", str(tmp_path / "run.json")],
            capture_output=True, text=True, timeout=300,
        )  # fmt: skip
    finally:
        report = stop_server(proc, tmp_path)
    assert done.returncode == 0, done.stderr
    run = json.loads((tmp_path / "run.json").read_text())
    assert run["policy_steps"] > 400 and run["camera"]["error"] is None
    assert [e["reason"] for e in run["controller_events"]["events"]] == ["emergency stop"]
    assert report["episodes"][0]["lifted"] and report["episodes"][0]["placed"]
    assert not any(v for arm in report["torque_enabled"] for v in arm.values())
    done = subprocess.run(
        [PY, "-m", "learning.autonomous", "--backend", "dynamixel", "--ports", *ports,
         "--policy", str(CHUNKED_CHECKPOINT), "--position", "2"],
        capture_output=True, text=True,
    )  # fmt: skip
    assert done.returncode == 2 and "--camera" in done.stderr


def test_frame_files_give_whole_frames_and_a_stalled_camera_is_an_error(tmp_path):
    from bilateral.frames import FrameError, FramePublisher, SharedFrameCamera

    path = tmp_path / "frames"
    publisher = FramePublisher(path)
    publisher.publish(np.full((64, 64, 3), 7, np.uint8))
    camera = SharedFrameCamera(path, stale_after=3)
    out = np.zeros((64, 64, 3), np.uint8)
    assert camera.read(out) == 2 and (out == 7).all()
    publisher.publish(np.full((64, 64, 3), 9, np.uint8))
    assert camera.read(out) == 4 and (out == 9).all()
    camera.read(out)
    camera.read(out)
    with pytest.raises(FrameError, match="no new frame for 3 reads"):
        camera.read(out)
    with pytest.raises(ValueError, match="64 x 64 x 3"):
        publisher.publish(np.zeros((32, 32, 3), np.uint8))
    (tmp_path / "junk").write_bytes(b"x" * 100)
    with pytest.raises(FrameError, match="junk: 100 bytes, not a frame file"):
        SharedFrameCamera(tmp_path / "junk")
    with pytest.raises(FrameError, match="cannot open"):
        SharedFrameCamera(tmp_path / "missing")


def test_negative_raw_positions_decode_signed():
    """A mount whose joint 3 reads below raw 0 at the start pose (-1.92 rad from offset 100):
    an unsigned decode would read about 4.3e9 counts and the open would refuse the pose."""
    mount = Calibration()
    mount.arms[1].offsets_counts[3] = 100
    with served(EmulatorConfig(lockstep=True, operator=False, mount=mount)) as emu:
        assert emu.buses[1].servos[5].get("present_position") < 0
        arms = DynamixelArms(DynamixelConfig(ports=tuple(emu.ports), lockstep=True,
                                             calibration=mount))  # fmt: skip
        arms.open()
        assert np.abs(arms.theta - START_POSE).max() <= 2 * np.pi / 4096 * 1.01
        arms.close()
