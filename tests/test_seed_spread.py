"""tools/research/seed_spread.py: success pooled over training seeds from bilateral-eval tables."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from tools.research import seed_spread

pytestmark = pytest.mark.research  # a research tool's test: make test-research

ROOT = Path(__file__).resolve().parents[1]
POSITIONS = [-0.5, 0.0, 0.5, 1.0]


def write_table(path: Path, runs: dict[str, list[int]], positions=POSITIONS, trials=5) -> Path:
    """A success.json as bilateral-eval writes it: runs maps a checkpoint path to the number of
    lifted trials per position."""
    models = {}
    for checkpoint, lifted in runs.items():
        per_position = {
            f"{p:g}": {
                "trials": [k < n for k in range(trials)],
                "success_rate": n / trials,
                "placed_rate": 0.0,
            }
            for p, n in zip(positions, lifted, strict=True)
        }
        models[checkpoint] = {
            "label": {"path": checkpoint},
            "positions": per_position,
            "total": sum(lifted) / (trials * len(positions)),
            "rollouts": [],
        }
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps({"positions": positions, "trials": trials, "models": models}))
    return path


def test_seeds_from_two_tables_pool_into_one_row_per_model(tmp_path):
    first = write_table(
        tmp_path / "a/success.json",
        {"x/runs/mlp-w-s0/average.pt": [5, 5, 5, 5], "x/runs/mlp-w-s1/average.pt": [1, 2, 3, 4]},
    )
    second = write_table(tmp_path / "b/success.json", {"y/runs/mlp-w-s2/average.pt": [0, 5, 5, 2]})
    assert seed_spread.main([str(first), str(second), "--out", str(tmp_path / "s")]) == 0
    record = json.loads((tmp_path / "s.json").read_text())
    row = record["models"]["mlp-w"]
    totals = np.array([20, 10, 12]) / 20
    assert row["seeds"] == [0, 1, 2]
    assert row["mean"] == pytest.approx(totals.mean())
    assert row["sd"] == pytest.approx(totals.std(ddof=1))
    assert (row["min"], row["max"]) == pytest.approx((0.5, 1.0))
    assert row["position_mean"] == pytest.approx([6 / 15, 12 / 15, 13 / 15, 11 / 15])
    assert row["position_min"] == pytest.approx([0.0, 0.4, 0.6, 0.4])
    # Seed 0 alone meets the goal; the mean (70 %) does not.
    assert row["seeds_meeting_goal"] == [0] and row["goal_on_mean"] is False
    md = (tmp_path / "s.md").read_text()
    assert "| mlp-w | 0, 1, 2 | 100.0 / 50.0 / 60.0 | 70.0 |" in md
    assert (tmp_path / "s.png").stat().st_size > 0


def test_the_goal_needs_every_position_not_only_the_mean(tmp_path):
    # 95 % overall but one position at 40 %: missed; the thresholds come from the options.
    table = write_table(
        tmp_path / "success.json",
        {"r/ss-w-s0/average.pt": [5, 5, 5, 5, 5, 5, 5, 5, 5, 2]},
        positions=[float(p) for p in range(10)],
    )
    args = [str(table), "--out", str(tmp_path / "s")]
    assert seed_spread.main(args) == 0
    assert json.loads((tmp_path / "s.json").read_text())["models"]["ss-w"]["goal_on_mean"] is False
    assert seed_spread.main([*args, "--force", "--goal-position", "0.4"]) == 0
    assert json.loads((tmp_path / "s.json").read_text())["models"]["ss-w"]["goal_on_mean"] is True


def test_the_baseline_gives_paired_differences_per_seed(tmp_path):
    new = write_table(
        tmp_path / "new/success.json",
        {"r/ss-w-s0/a.pt": [5, 5, 0, 0], "r/ss-w-s1/a.pt": [5, 5, 5, 0], "r/ss-w-s2/a.pt": [5] * 4},
    )
    old = write_table(
        tmp_path / "old/success.json",
        {
            "q/ss-w-s0/a.pt": [5, 0, 0, 0],
            "q/ss-w-s1/a.pt": [5, 5, 5, 5],
            "q/mlp-w-s0/a.pt": [0] * 4,
        },
    )
    out = tmp_path / "s"
    assert seed_spread.main([str(new), "--baseline", str(old), "--out", str(out)]) == 0
    paired = json.loads(out.with_suffix(".json").read_text())["paired"]
    # Seed 2 has no baseline and mlp-w no new run: only ss-w seeds 0 and 1 are paired.
    assert list(paired) == ["ss-w"]
    assert paired["ss-w"]["seeds"] == [0, 1]
    assert paired["ss-w"]["difference"] == pytest.approx({"0": 0.25, "1": -0.25})
    assert paired["ss-w"]["mean"] == pytest.approx(0.0)
    assert "| ss-w | 0, 1 | +25.0 / -25.0 | +0.0 |" in out.with_suffix(".md").read_text()


@pytest.mark.parametrize(
    "case, message",
    [
        ("duplicate", "is already in"),
        ("no_seed", "cannot tell the training seed"),
        ("other_protocol", "pool only tables of one protocol"),
        ("not_a_table", "not a bilateral-eval success.json"),
        ("missing", "no such file"),
    ],
)
def test_tables_that_cannot_be_pooled_exit_2_and_name_the_file(tmp_path, capsys, case, message):
    first = write_table(tmp_path / "a/success.json", {"r/mlp-w-s0/average.pt": [5, 5, 5, 5]})
    second = tmp_path / "b/success.json"
    if case == "duplicate":
        write_table(second, {"elsewhere/mlp-w-s0/average.pt": [0, 0, 0, 0]})
    elif case == "no_seed":
        write_table(second, {"r/my_model/average.pt": [0, 0, 0, 0]})
    elif case == "other_protocol":
        write_table(second, {"r/mlp-w-s1/average.pt": [0, 0, 0]}, positions=[0.0, 1.0, 2.0])
    elif case == "not_a_table":
        second.parent.mkdir(parents=True)
        second.write_text(json.dumps({"runs": []}))
    assert seed_spread.main([str(first), str(second), "--out", str(tmp_path / "s")]) == 2
    err = capsys.readouterr().err
    assert message in err and str(second) in err
    assert not (tmp_path / "s.md").exists()


def test_existing_outputs_are_kept_without_force(tmp_path, capsys):
    table = write_table(tmp_path / "success.json", {"r/mlp-w-s0/average.pt": [5, 5, 5, 5]})
    (tmp_path / "s.md").write_text("earlier")
    assert seed_spread.main([str(table), "--out", str(tmp_path / "s")]) == 2
    assert "pass --force" in capsys.readouterr().err
    assert (tmp_path / "s.md").read_text() == "earlier"


def test_the_tool_runs_as_a_script_from_a_checkout(tmp_path):
    table = write_table(tmp_path / "success.json", {"r/mlp-w-s0/average.pt": [5, 5, 5, 5]})
    done = subprocess.run(
        [
            sys.executable,
            str(ROOT / "tools/research/seed_spread.py"),
            str(table),
            "--out",
            str(tmp_path / "s"),
        ],
        cwd=tmp_path,
        capture_output=True,
        text=True,
    )
    assert done.returncode == 0, done.stderr
    assert "| mlp-w | 0 | 100.0 | 100.0 | - |" in (tmp_path / "s.md").read_text()


def test_committed_checkpoint_names_give_model_and_seed():
    assert seed_spread.run_identity("results/lstm64/models/mlp-w-s6-e600.pt") == ("mlp-w", 6)
    assert seed_spread.run_identity("runs/x/runs/ss-wo-s5/average.pt") == ("ss-wo", 5)
    # An ensemble names no training seed: it cannot be pooled as one.
    with pytest.raises(seed_spread.SpreadError, match="training seed"):
        seed_spread.run_identity("results/ss800_fresh/models/ss-w-e800-x4.toml")


def test_paper_table_matches_the_grid_and_its_own_totals():
    from learning.evaluate import PAPER_TABLE1, PAPER_TABLE1_POSITIONS
    from sim import GRID_POSITIONS

    assert PAPER_TABLE1_POSITIONS == GRID_POSITIONS
    for key, row in PAPER_TABLE1.items():
        assert len(row) == len(GRID_POSITIONS) + 1, key
        mean = np.mean(row[:-1])
        if key == ("mlp", False):
            # The paper's CNN+MLP w/o cells sum to 15 of 55 (27.3 %); it prints 29.1 (16 of 55).
            assert mean == pytest.approx(300 / 11) and row[-1] == 29.1
        else:
            assert mean == pytest.approx(row[-1], abs=0.05), key


def test_paper_rows_sit_beside_the_pooled_models(tmp_path):
    from learning.evaluate import PAPER_TABLE1, PAPER_TABLE1_POSITIONS

    positions = list(PAPER_TABLE1_POSITIONS)
    table = write_table(
        tmp_path / "a/success.json",
        {
            "m/mlp-w-s6-e600.pt": [5] * 10 + [0],
            "m/mlp-w-s7-e600.pt": [4] * 11,
            "m/other-s1-e10.pt": [1] * 11,
        },
        positions=positions,
    )
    out = tmp_path / "cells"
    assert seed_spread.main([str(table), "--paper", "--out", str(out)]) == 0
    record = json.loads(out.with_suffix(".json").read_text())
    paper = record["paper"]
    assert set(paper) == {"mlp-w"}  # "other" has no row in the paper's table
    assert paper["mlp-w"]["position"] == pytest.approx(
        [v / 100 for v in PAPER_TABLE1["mlp", True][:-1]]
    )
    assert paper["mlp-w"]["total"] == pytest.approx(0.80)
    text = out.with_suffix(".md").read_text()
    assert "| mlp-w, paper | 100 | 60 | 100 | 100 | 100 | 80 | 100 | 100 | 80 | 60 | 0 |" in text
    assert "| 80.0 |" in text and out.with_suffix(".png").stat().st_size > 10_000
    # The same tables without --paper carry no paper column.
    plain = tmp_path / "plain"
    assert seed_spread.main([str(table), "--out", str(plain)]) == 0
    assert json.loads(plain.with_suffix(".json").read_text())["paper"] is None
    plain_text = plain.with_suffix(".md").read_text()
    assert " paper |" not in plain_text and ", paper |" not in plain_text


def test_paper_without_a_paper_model_is_refused(tmp_path, capsys):
    table = write_table(tmp_path / "a/success.json", {"m/other-s1/average.pt": [1, 2, 3, 4]})
    assert seed_spread.main([str(table), "--paper", "--out", str(tmp_path / "s")]) == 2
    assert "--paper: no model named mlp-wo" in capsys.readouterr().err
    assert not (tmp_path / "s.md").exists()
