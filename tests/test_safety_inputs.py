"""Bounds on every command channel, safety limits that only a specification can loosen, storage
limits, crash-safe writes and the command-line checks of the link options."""

import json
import os
import shutil
import subprocess
import sys

import h5py
import numpy as np
import pytest

from bilateral.collect import (
    CollectorBusy,
    check_operator,
    collect,
    collector_lock,
    run_demonstration,
    summarise,
)
from bilateral.recorder import EpisodeRecorder
from bilateral.session import BilateralSession
from bilateral.storage import MAX_WRITE_ATTEMPTS, list_episodes, next_index, write_json_atomic
from controllers.hybrid import HybridController
from controllers.params import ControllerParams, ParameterError
from controllers.safety import (
    EMERGENCY_STOP,
    FORCE_COMMAND,
    GUARD_SHARE,
    VELOCITY_COMMAND,
    CommandGuard,
)
from robot_model import spec
from tests.fixtures import LSTM_CHECKPOINT

READY = np.array([0.0, -0.3, 0.0, -1.6, 0.0, -0.8, 0.0, 0.3])


def _controller():
    ctl = HybridController(ControllerParams.preset("simulation"))
    ctl.reset(READY[None])
    ctl.observe(READY[None])
    return ctl


def test_a_velocity_command_over_the_limit_trips_instead_of_saturating():
    """One finite omega command of 30 rad/s used to drive joint 1 to its 8.47 Nm clip."""
    ctl = _controller()
    omega = np.zeros((1, 8))
    omega[0, 1] = 30.0
    tau = ctl.control(READY[None], omega, np.zeros((1, 8)))
    assert ctl.safety.tripped[0]
    assert [(e.reason, e.joints) for e in ctl.safety.events] == [(VELOCITY_COMMAND, (1,))]
    assert abs(tau[0, 1]) < 0.5 * spec.TORQUE_CLIP[1]  # the hold, not the clip
    within = _controller()
    omega[0, 1] = 0.99 * within.params.velocity_limit[1]
    within.control(READY[None], omega, np.zeros((1, 8)))
    assert not within.safety.tripped.any()


def test_a_force_command_over_twice_the_clip_trips():
    ctl = _controller()
    force = np.zeros((1, 8))
    force[0, 0] = -30.0
    ctl.control(READY[None], np.zeros((1, 8)), force)
    assert [(e.reason, e.joints) for e in ctl.safety.events] == [(FORCE_COMMAND, (0,))]
    below = _controller()
    force[0, 0] = -1.9 * spec.TORQUE_CLIP[0]
    below.control(READY[None], np.zeros((1, 8)), force)
    assert not below.safety.tripped.any()


def test_the_command_guard_stays_under_the_rated_speed_and_the_trip_limits():
    params = ControllerParams.preset("simulation")
    guard = CommandGuard(
        spec.LOWER_LIMIT, spec.UPPER_LIMIT, params.velocity_limit, params.torque_clip, 0.1
    )
    guard.reset(READY)
    theta, omega, tau = guard(READY + 1.0, np.full(8, 100.0), np.full(8, -100.0))
    step = theta - READY
    rated = params.velocity_limit * 0.02  # one 20 ms policy period at the rated speed
    np.testing.assert_allclose(step, np.minimum(rated, 0.1))  # 0.096 rad on the arm joints
    assert step[2] == pytest.approx(0.04)  # the locked joint's 2 rad/s
    np.testing.assert_allclose(omega, GUARD_SHARE * params.velocity_limit)
    np.testing.assert_allclose(tau, -GUARD_SHARE * params.torque_clip)
    assert guard.counts == {
        "command jump (rate-limited)": 1,
        "command velocity/torque saturated": 1,
    }


@pytest.mark.parametrize(
    "field, value, message",
    [
        ("torque_clip", [1e6] * 8, "looser than the specification"),
        ("velocity_limit", [9.0] * 8, "looser than the specification"),
        ("max_command_step", 0.5, "looser than 0.12"),
        ("soft_limit_margin", 0.001, "looser than 0.02"),
        ("Ts", 0.001, "the control period is 0.002"),
        ("Ts", True, "Ts must be a positive number"),
        ("rfob_gravity", "false", "rfob_gravity must be true or false"),
        ("Kp", [True] * 8, "Kp .* must be numbers"),
        ("safe_damping", True, "safe_damping must be a positive number"),
        ("discretisation", 3, "discretisation must be text"),
        ("Kp", [1e9] * 8, r"Kp .* is over the bound 22500 at joints \[0, 1, 2, 3, 4, 5, 6, 7\]"),
        ("Kd", [80.0] * 7 + [1e7], r"Kd .* is over the bound 500 at joints \[7\]"),
        ("Kf", [1e6] * 8, "Kf .* is over the bound 2 "),
        ("g", [60.0] * 7 + [400.0], "g .* is over the bound 300 at joints"),
        ("safe_damping", 1e9, "safe_damping = 1000000000.0 is over the bound 100"),
    ],
)
def test_safety_limits_can_be_tightened_never_loosened(field, value, message):
    data = ControllerParams.preset("simulation").to_dict() | {field: value}
    with pytest.raises(ParameterError, match=message):
        ControllerParams.from_dict(data, "episode.h5: controller_params")


def test_every_preset_lies_within_the_gain_bounds():
    from controllers.params import GAIN_BOUNDS, PRESETS

    for name in PRESETS:
        params = ControllerParams.preset(name)
        for field, bound in GAIN_BOUNDS.items():
            assert getattr(params, field).max() <= 0.8 * bound, (name, field)


def test_tighter_limits_are_accepted():
    data = ControllerParams.preset("simulation").to_dict()
    data["torque_clip"] = list(0.5 * np.array(data["torque_clip"]))
    data["max_command_step"] = 0.05
    data["soft_limit_margin"] = 0.1
    params = ControllerParams.from_dict(data)
    assert params.torque_clip[1] == pytest.approx(0.5 * spec.TORQUE_CLIP[1])


def test_replay_of_a_tampered_episode_exits_2_naming_the_field(small_dataset, tmp_path):
    episode = list_episodes(small_dataset / "episodes")[0]
    tampered = tmp_path / "episode_00000.h5"
    shutil.copy(episode, tampered)
    with h5py.File(tampered, "a") as f:
        lines = str(f.attrs["controller_params"]).splitlines()
        loose = [
            "torque_clip = [" + ", ".join(["1000000.0"] * 8) + "]"
            if line.startswith("torque_clip =")
            else line
            for line in lines
        ]
        assert loose != lines
        f.attrs["controller_params"] = "\n".join(loose) + "\n"
    report = tmp_path / "r.json"
    replay = [sys.executable, "-m", "bilateral.replay", str(tampered), "--json", str(report)]
    done = subprocess.run(replay, capture_output=True, text=True)
    assert done.returncode == 2, done.stderr
    assert "torque_clip" in done.stderr and "looser than the specification" in done.stderr
    assert "Traceback" not in done.stderr and not report.exists()


def test_episode_numbers_past_99999_are_listed_and_the_next_write_succeeds(tmp_path):
    episodes = tmp_path / "episodes"
    episodes.mkdir()
    for n in (99_998, 99_999, 100_000):
        (episodes / f"episode_{n:05d}.h5").write_bytes(b"")
    assert [p.name for p in list_episodes(episodes)][-1] == "episode_100000.h5"
    assert next_index(episodes) == 100_001
    (episodes / "episode_9.h5").write_bytes(b"")  # 4 digits: not an episode name
    assert len(list_episodes(episodes)) == 3


def test_a_write_gives_up_after_a_bounded_number_of_attempts(tmp_path, monkeypatch, small_dataset):
    """When other writers take every free name, the writer stops instead of looping forever."""
    import bilateral.storage as storage

    episode = storage.read_episode(list_episodes(small_dataset / "episodes")[0])
    calls = []

    def taken(src, dst):  # another writer takes the name first, every time
        calls.append(dst)
        raise FileExistsError(dst)

    monkeypatch.setattr(storage.os, "link", taken)
    with pytest.raises(OSError, match=f"no free episode name in {MAX_WRITE_ATTEMPTS} attempts"):
        storage.write_episode(tmp_path / "episodes", episode)
    assert len(calls) == MAX_WRITE_ATTEMPTS
    assert not list((tmp_path / "episodes").iterdir())  # no partial file left behind


HOLD_LOCK = (
    "import sys, time; from pathlib import Path; from bilateral.collect import collector_lock\n"
    "with collector_lock(Path(sys.argv[1])):\n    print('held', flush=True); time.sleep(30)"
)


def test_a_second_collector_on_the_same_directory_is_refused(tmp_path):
    holder = subprocess.Popen(
        [sys.executable, "-c", HOLD_LOCK, str(tmp_path)], stdout=subprocess.PIPE, text=True
    )
    try:
        assert holder.stdout.readline().strip() == "held"
        with pytest.raises(CollectorBusy, match=str(holder.pid)):
            collect(tmp_path, [2.0], 1, 0, progress=False)
        cli = subprocess.run(
            [sys.executable, "-m", "bilateral.collect", "--out", str(tmp_path), "--positions",
             "2", "--per-position", "1", "--val-per-position", "0", "--no-progress"],
            capture_output=True, text=True,
        )  # fmt: skip
        assert cli.returncode == 2 and "being collected into by process" in cli.stderr
        assert not (tmp_path / "episodes").exists() or not list_episodes(tmp_path / "episodes")
    finally:
        holder.kill()
        holder.wait()
    with collector_lock(tmp_path):  # the holder is gone: its lock is taken over
        assert (tmp_path / ".collect.lock").read_text() == str(os.getpid())
    assert not (tmp_path / ".collect.lock").exists()
    (tmp_path / ".collect.lock").write_text("")  # an empty file locked by no one is no lock
    with collector_lock(tmp_path):
        assert (tmp_path / ".collect.lock").read_text() == str(os.getpid())


RACE = (
    "import sys, time; from pathlib import Path\n"
    "from bilateral.collection_dir import CollectorBusy, collector_lock\n"
    "start = float(sys.argv[2])\n"
    "while time.time() < start: pass\n"
    "try:\n"
    "    with collector_lock(Path(sys.argv[1])):\n"
    "        print('held', flush=True); time.sleep(3.0)\n"
    "except CollectorBusy:\n"
    "    print('busy', flush=True)\n"
)


def test_collectors_started_together_never_both_hold_the_lock(tmp_path):
    """Before, 4 collectors started together held the lock at once in 6 of 8 rounds (one read
    another's file while it was still empty, took it for stale and removed it)."""
    import time

    for round_ in range(2):
        out = tmp_path / f"round{round_}"
        start = f"{time.time() + 2.0:.3f}"  # all spin until then; the holder keeps it 3 s
        procs = [
            subprocess.Popen(
                [sys.executable, "-c", RACE, str(out), start], stdout=subprocess.PIPE, text=True
            )  # fmt: skip
            for _ in range(4)
        ]
        results = sorted(p.communicate(timeout=60)[0].strip() for p in procs)
        assert results == ["busy", "busy", "busy", "held"], (round_, results)


def test_a_truncated_episode_is_listed_as_unreadable_not_a_crash(small_dataset, tmp_path):
    out = tmp_path / "data"
    shutil.copytree(small_dataset, out)
    victim = list_episodes(out / "episodes")[1]
    victim.write_bytes(victim.read_bytes()[:1000])
    check_operator(out, ())  # does not raise on the unreadable file
    summary = summarise(out)
    assert summary["total"]["episodes"] == 2
    assert [u["file"] for u in summary["unreadable"]] == [f"episodes/{victim.name}"]
    assert victim.name in summary["unreadable"][0]["error"]


def test_a_stop_signal_puts_both_arms_into_their_safe_state():
    session = BilateralSession()
    result = run_demonstration(session, None, EpisodeRecorder(100), 2.0, 0, stop=lambda: True)
    assert result is None
    assert session.controller.safety.tripped.all()
    assert {e.reason for e in session.controller.safety.events} == {EMERGENCY_STOP}


def test_json_reports_are_written_whole(tmp_path):
    path = tmp_path / "r.json"
    write_json_atomic(path, {"a": 1})
    with pytest.raises(TypeError):
        write_json_atomic(path, {"a": object()})  # not JSON: the old file stays
    assert json.loads(path.read_text()) == {"a": 1}
    assert [p.name for p in tmp_path.iterdir()] == ["r.json"]


def test_checkpoints_are_saved_through_a_temporary_file_of_their_own(tmp_path):
    import torch

    from learning.checkpoint import save_checkpoint_state

    state = torch.load(LSTM_CHECKPOINT, weights_only=False)
    target = tmp_path / "last.pt"
    save_checkpoint_state(target, state)
    save_checkpoint_state(target, state)  # over an existing one
    assert [p.name for p in tmp_path.iterdir()] == ["last.pt"]
    assert torch.load(target, weights_only=False)["config"] == state["config"]


def test_a_torn_rollout_record_is_run_again_on_resume(tmp_path):
    from learning.evaluate import evaluate

    out = tmp_path / "eval"
    first = evaluate([LSTM_CHECKPOINT], [1.0], 1, out, 1, 0, progress=False)
    record = next((out / "rollouts").rglob("*.json"))
    whole = json.loads(record.read_text())
    record.write_text(record.read_text()[:40])  # a crash in the middle of the write
    again = evaluate([LSTM_CHECKPOINT], [1.0], 1, out, 1, 0, progress=False, resume=True)
    assert json.loads(record.read_text())["lifted"] == whole["lifted"]
    assert again["models"].keys() == first["models"].keys()


RUN = ["--policy", str(LSTM_CHECKPOINT), "--position", "2"]


@pytest.mark.parametrize(
    "flags, message",
    [
        (["--watchdog-ms", "-5"], "--watchdog-ms -5.0: expected > 0 ms"),
        (["--watchdog-ms", "1e9"], "--watchdog-ms 1000000000.0: expected a finite number"),
        (["--watchdog-ms", "inf"], "--watchdog-ms inf: expected a finite number"),
        (["--delay-ms", "nan"], "--delay-ms nan: expected a finite number"),
        (["--jitter-ms", "inf"], "--jitter-ms inf: expected a finite number"),
        (["--outage", "1", "nan"], "--outage 1.0 nan: expected a finite start"),
        (["--link", "can", "--classic", "--watchdog-ms", "2"], "at least two link periods (8 ms"),
        (["--seed", "-1"], "--seed -1: expected >= 0"),
        (["--session-id", "300"], "--session-id 300: expected 0..255"),
        (["--link", "can", "--interpolate"], "--interpolate ramps the command in process"),
        (["--loss", "100"], "--loss 100.0: expected a percentage"),
    ],
)
def test_bad_link_options_exit_2_naming_the_flag(flags, message, capsys, tmp_path):
    from learning.autonomous import main

    with pytest.raises(SystemExit) as exited:
        main([*RUN, "--json", str(tmp_path / "r.json"), *flags])
    assert exited.value.code == 2
    err = capsys.readouterr().err
    assert message in err, err
    assert not (tmp_path / "r.json").exists()


def test_an_evaluation_refuses_unbounded_workers_and_negative_seeds(capsys, tmp_path):
    from learning.evaluate import main

    for flags, message in ((["--workers", "1000"], "--workers between 1 and 64"),
                           (["--seed", "-3"], "--seed -3: expected >= 0")):  # fmt: skip
        with pytest.raises(SystemExit) as exited:
            main(["--policy", str(LSTM_CHECKPOINT), "--out", str(tmp_path / "e"), *flags])
        assert exited.value.code == 2 and message in capsys.readouterr().err


def test_interpolation_over_a_link_is_refused_in_the_api_too():
    from bilateral.acceptance import AUTONOMOUS
    from bilateral.link import LocalLink
    from learning.autonomous import run_policy
    from learning.runner import load_policy

    policy, state = load_policy(LSTM_CHECKPOINT)
    with pytest.raises(ValueError, match="over a link"):
        run_policy(policy, state, 2.0, interpolate=True, link=LocalLink(allowed=AUTONOMOUS))


def test_collect_bounds_the_number_of_demonstrations(tmp_path):
    cli = subprocess.run(
        [sys.executable, "-m", "bilateral.collect", "--out", str(tmp_path / "d"),
         "--per-position", "1000000"],
        capture_output=True, text=True,
    )  # fmt: skip
    assert cli.returncode == 2 and "--per-position must be between 1 and 1000" in cli.stderr
