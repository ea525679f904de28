"""tools/research/failure_classes.py on rollout files written here (Pinocchio forward kinematics
of the CRANE-X7): a stall above the table is told apart from a descent, and a stalled command from a
follower that did not follow it."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

pytestmark = pytest.mark.research  # a research tool's test: make test-research

TOOL = Path(__file__).resolve().parents[1] / "tools" / "research" / "failure_classes.py"
#: Shoulder and elbow [rad] with the tool point 0.70 m (upright) and 0.006 m above the table.
HIGH = {}
LOW = {1: -0.9, 3: -1.5}
#: The shoulder tilted by 0.3 rad: the tool point ~20 cm from upright, still far above the table.
LEANING = {1: -0.3}


def _posture(joints: dict) -> np.ndarray:
    features = np.zeros(24)
    for joint, angle in joints.items():
        features[joint] = angle
    return features


def _rollout(
    folder: Path, name: str, follower: dict, command: dict, lifted=False, start: dict | None = None
):
    steps = 20
    features = np.tile(_posture(follower), (steps, 1))
    if start is not None:  # the follower starts there and moves to ``follower`` halfway
        features[: steps // 2, :8] = _posture(start)[:8]
    features[steps // 2 :, 7] = 0.5  # the hand closes halfway
    predictions = np.tile(_posture(command), (steps, 1))
    np.savez(folder / f"{name}.npz", features=features, predictions=predictions)
    (folder / f"{name}.json").write_text(json.dumps({"lifted": lifted}))


def test_classes_and_stalled_commands(tmp_path):
    runs = tmp_path / "run-s0"
    runs.mkdir()
    _rollout(runs, "stalled", HIGH, HIGH)
    _rollout(runs, "not-followed", HIGH, LOW)
    _rollout(runs, "closed-beside", LOW, LOW)
    _rollout(runs, "lifted", LOW, LOW, lifted=True)
    _rollout(runs, "leaned-and-stopped", LEANING, LEANING, start=HIGH)
    out = tmp_path / "counts.json"
    done = subprocess.run(
        [sys.executable, TOOL, runs, "--json", out], capture_output=True, text=True
    )
    assert done.returncode == 0, done.stderr
    counts = json.loads(out.read_text())["run-s0"]
    assert counts == {
        "no descent": 3,
        "no descent: command too": 2,
        "no descent: never left the start": 2,
        "descends and closes, not lifted": 1,
    }


def test_a_folder_without_rollouts_is_an_error(tmp_path):
    done = subprocess.run([sys.executable, TOOL, tmp_path], capture_output=True, text=True)
    assert done.returncode == 2 and str(tmp_path) in done.stderr


def test_an_existing_json_is_not_overwritten(tmp_path):
    runs = tmp_path / "run-s0"
    runs.mkdir()
    _rollout(runs, "stalled", HIGH, HIGH)
    kept = tmp_path / "counts.json"
    kept.write_text("earlier counts")
    done = subprocess.run(
        [sys.executable, TOOL, runs, "--json", kept], capture_output=True, text=True
    )
    assert done.returncode == 2 and str(kept) in done.stderr
    assert kept.read_text() == "earlier counts"


def test_runs_of_one_name_from_two_folders_are_kept_apart(tmp_path):
    first, second = tmp_path / "a" / "ss-w-s0", tmp_path / "b" / "ss-w-s0"
    for folder, follower in ((first, HIGH), (second, LOW)):
        folder.mkdir(parents=True)
        _rollout(folder, "r", follower, follower)
    out = tmp_path / "counts.json"
    done = subprocess.run(
        [sys.executable, TOOL, first, second, "--json", out], capture_output=True, text=True
    )
    assert done.returncode == 0, done.stderr
    counts = json.loads(out.read_text())
    assert counts[str(first)]["no descent"] == 1
    assert counts[str(second)] == {"descends and closes, not lifted": 1}


def _counts_of_failed_rollouts(tmp_path: Path, features_by_name: dict) -> dict:
    """failure_classes' counts of one run of failed rollouts with these follower features."""
    runs = tmp_path / "run-s0"
    runs.mkdir()
    for name, features in features_by_name.items():
        np.savez(runs / f"{name}.npz", features=features, predictions=features)
        (runs / f"{name}.json").write_text(json.dumps({"lifted": False}))
    out = tmp_path / "counts.json"
    done = subprocess.run(
        [sys.executable, TOOL, runs, "--json", out], capture_output=True, text=True
    )
    assert done.returncode == 0, done.stderr
    return json.loads(out.read_text())["run-s0"]


def test_a_close_that_turns_back_is_a_half_close(tmp_path):
    """Low over the table, a gripper that starts closing, opens again by 0.1 rad and only
    then closes is a half-close; one that closes in one sweep, or that re-opens only after
    it has closed, is not (both descend and close)."""
    profiles = {
        "hesitates": [1.14, 1.1, 1.0, 0.95, 1.0, 1.05, 0.8, 0.4, 0.2],
        "one-sweep": [1.14, 1.1, 1.0, 0.8, 0.6, 0.4, 0.2, 0.2, 0.2],
        "opens-after-closing": [1.14, 1.0, 0.6, 0.3, 0.2, 0.4, 0.8, 1.1, 1.1],
    }
    rollouts = {}
    for name, grip in profiles.items():
        rollouts[name] = np.tile(_posture(LOW), (len(grip), 1))
        rollouts[name][:, 7] = grip
    assert _counts_of_failed_rollouts(tmp_path, rollouts) == {
        "descends and closes, not lifted": 3,
        "descends and closes, not lifted: half-close": 1,
    }


def test_a_lift_before_the_fingers_hold_is_counted(tmp_path):
    """Low, then raised above 6 cm: with the gripper still at 0.6 rad it lifted before
    gripping; at 0.22 (a grip on the object) or 0.05 (closed on air) it did not."""
    rollouts = {}
    for name, grip in {"early": 0.6, "gripped": 0.22, "on-air": 0.05}.items():
        features = np.tile(_posture(LOW), (12, 1))
        features[:, 7] = np.linspace(1.14, grip, 12)
        features[6:, 7] = grip
        features[8:, :8] = _posture(HIGH)[:8]  # raised after step 8
        features[8:, 7] = grip
        rollouts[name] = features
    assert _counts_of_failed_rollouts(tmp_path, rollouts) == {
        "descends and closes, not lifted": 3,
        "descends and closes, not lifted: lifted before gripping": 1,
    }
