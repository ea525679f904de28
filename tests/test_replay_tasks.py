"""bilateral-replay of a task other than pick-and-place: the episode's task sets the scene
up (the wipe's pad at its recorded height and place), the replay goes through the one loop,
and the task's outcome is compared."""

import json

import h5py
import pytest

from bilateral.replay import main as replay_main
from bilateral.storage import list_episodes
from bilateral.tasks.wipe.collect import collect_wipe


@pytest.fixture(scope="module")
def wipe_episode(tmp_path_factory):
    out = tmp_path_factory.mktemp("wipe")
    summary = collect_wipe(out, (0.02,), 1, 0, seed=3, progress=False)
    assert summary["episodes"][0]["success"]
    return list_episodes(out / "episodes")[0]


def test_a_wipe_replays_on_its_pad_and_wipes_again(wipe_episode, tmp_path, capsys):
    report = tmp_path / "replay.json"
    assert replay_main([str(wipe_episode), "--task", "wipe", "--json", str(report)]) == 0
    rep = json.loads(report.read_text())
    assert rep["recorded"] == rep["replayed"] == {"wiped": True}
    assert rep["outcome_reproduced"] is True
    # the same scene and commands: the follower retraces the recording (the pad in place;
    # without it the hand would sink 2 cm lower and tau^res differ by far more)
    assert rep["max_rms_theta_diff_rad"] < 0.01 and rep["max_rms_tau_res_diff_Nm"] < 0.1
    assert "reproduced" in capsys.readouterr().out


def test_a_replay_refuses_an_episode_of_another_task_or_without_a_replay(
    wipe_episode, tmp_path, capsys
):
    assert replay_main([str(wipe_episode), "--task", "pick-place"]) == 2
    assert "recorded for --task wipe, not pick-place" in capsys.readouterr().err
    moved = tmp_path / "episode.h5"
    moved.write_bytes(wipe_episode.read_bytes())
    with h5py.File(moved, "a") as f:
        f.attrs["task"] = "reach"
    assert replay_main([str(moved)]) == 2
    assert "unknown task 'reach'" in capsys.readouterr().err
    with h5py.File(moved, "a") as f:
        f.attrs["task"] = "wipe"
        del f.attrs["pad_height_m"]
    assert replay_main([str(moved)]) == 2
    assert "pad_height_m" in capsys.readouterr().err
