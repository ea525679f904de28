"""bilateral-select: choosing a trained policy by closed-loop validation rollouts."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

from learning.selection import rank_candidates, rollout_names
from tests.fixtures import LSTM_CHECKPOINT, rollout

ROOT = Path(__file__).resolve().parents[1]


def _report(outcomes: dict[str, list[tuple[bool, bool]]]) -> dict:
    """A report laid out as bilateral-eval writes it: per path, (lifted, placed) per rollout."""
    return {
        "positions": [2.0],
        "trials": 4,
        "models": {
            path: {"rollouts": [{"lifted": lifted, "placed": placed} for lifted, placed in rows]}
            for path, rows in outcomes.items()
        },
    }


def test_ranking_is_lifted_then_placed_then_seed_in_any_order():
    outcomes = {
        "a.pt": [(True, False), (True, False), (False, False), (False, False)],  # 2 lifted
        "b.pt": [(True, True), (True, False), (False, False), (False, False)],  # 2, 1 placed
        "c.pt": [(True, True), (True, False), (False, False), (False, False)],  # as b
        "d.pt": [(True, False), (True, True), (True, False), (False, False)],  # 3 lifted
    }
    seeds = {"a.pt": 0, "b.pt": 5, "c.pt": 2, "d.pt": 9}
    expected = ["d.pt", "c.pt", "b.pt", "a.pt"]
    for order in (list(outcomes), list(reversed(outcomes))):
        rows = rank_candidates(_report({k: outcomes[k] for k in order}), seeds)
        assert [r["path"] for r in rows] == expected
        assert [r["rank"] for r in rows] == [1, 2, 3, 4]
    best = rank_candidates(_report(outcomes), seeds)[0]
    assert (best["lifted"], best["placed"], best["rollouts"]) == (3, 1, 4)
    assert best["success"] == pytest.approx(0.75)
    # A candidate without a recorded seed loses a full tie to one with a seed.
    rows = rank_candidates(_report({"x.pt": outcomes["b.pt"], "y.pt": outcomes["c.pt"]}),
                           {"x.pt": None, "y.pt": 7})  # fmt: skip
    assert rows[0]["path"] == "y.pt"


def test_ranking_refuses_unequal_or_empty_validation():
    with pytest.raises(ValueError, match="different numbers of rollouts"):
        rank_candidates(_report({"a.pt": [(True, True)], "b.pt": [(True, True), (False, False)]}))
    with pytest.raises(ValueError, match="b.pt: no validation rollouts"):
        rank_candidates(_report({"a.pt": [(True, True)], "b.pt": []}))


def test_rollout_folder_names_are_distinct():
    assert rollout_names([Path("m/a.pt"), Path("m/b.pt")]) == ["a", "b"]
    runs = [Path("runs/ss-w-s0/average.pt"), Path("runs/ss-w-s1/average.pt")]
    assert rollout_names(runs) == ["ss-w-s0_average", "ss-w-s1_average"]
    same = [Path("x/r/average.pt"), Path("y/r/average.pt")]
    assert rollout_names(same) == ["0_r_average", "1_r_average"]


def _zero_weight_copy(path: Path) -> Path:
    """The checkpoint with every weight zeroed: its command is the demonstrations' mean."""
    import torch

    state = torch.load(LSTM_CHECKPOINT, weights_only=False)
    state["model"] = {k: torch.zeros_like(v) for k, v in state["model"].items()}
    torch.save(state, path)
    return path


def test_select_picks_the_checkpoint_that_lifts_in_real_rollouts(tmp_path):
    """The fixture checkpoint lifted the object at position 1 in every trial of its committed
    evaluation (seed 0); a copy of it with zeroed weights cannot. Validation there (real MuJoCo
    rollouts) must pick the trained one, whatever the order."""
    assert rollout("lstm-ss-wo-s1", "p+1.0_t1")["lifted"]  # the premise, committed
    models = tmp_path / "models"
    models.mkdir()
    trained = models / "trained.pt"
    trained.write_bytes(LSTM_CHECKPOINT.read_bytes())
    zeroed = _zero_weight_copy(models / "zeroed.pt")
    out = tmp_path / "select"
    args = [sys.executable, "-m", "learning.selection", "--policy", str(zeroed),
            str(trained), "--positions", "1", "--trials", "1", "--seed", "0",
            "--out", str(out), "--no-progress"]  # fmt: skip
    done = subprocess.run(args, capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    selection = json.loads((out / "selection.json").read_text())
    assert Path(selection["selected"]).name == "trained.pt"
    assert done.stdout.strip().splitlines()[-1] == selection["selected"]
    ranking = {Path(r["path"]).name: r for r in selection["ranking"]}
    assert ranking["trained.pt"]["lifted"] == 1 and ranking["zeroed.pt"]["lifted"] == 0
    assert ranking["trained.pt"]["seed"] == 1  # the training seed, from the checkpoint
    assert (out / "success.json").exists() and (out / "rollouts" / "trained").is_dir()
    # Nothing on disk is overwritten without --force; --resume reuses the rollouts.
    before = (out / "selection.json").read_bytes()
    refused = subprocess.run(args, capture_output=True, text=True)
    assert refused.returncode == 2 and "--force" in refused.stderr
    assert (out / "selection.json").read_bytes() == before
    assert subprocess.run(args + ["--resume"], capture_output=True).returncode == 0


@pytest.mark.parametrize(
    "extra, message",
    [
        (["--policy", "{a}"], "at least two"),
        (["--policy", "{a}", "{a}"], "given twice"),
        (["--policy", "{a}", "{missing}"], "missing.pt"),
        (["--policy", "{a}", "{b}", "--positions", "9"], "--positions"),
        (["--policy", "{a}", "{b}", "--trials", "0"], "--trials"),
    ],
)
def test_select_bad_input_exits_2_and_names_it(tmp_path, capsys, extra, message):
    from learning.selection import main

    names = {"a": LSTM_CHECKPOINT, "b": _zero_weight_copy(tmp_path / "zeroed.pt"),
             "missing": tmp_path / "missing.pt"}  # fmt: skip
    argv = [a.format(**{k: str(v) for k, v in names.items()}) for a in extra]
    try:
        code = main(["--out", str(tmp_path / "o"), "--no-progress", *argv])
    except SystemExit as exc:  # argparse's errors
        code = exc.code
    assert code == 2
    assert message in capsys.readouterr().err
    assert not (tmp_path / "o" / "selection.json").exists()
