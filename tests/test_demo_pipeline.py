"""learning/pipeline.py, the stages of ``make demo``, end to end at the smallest size: real
collection (MuJoCo), training, evaluation rollouts, attribution, video and report."""

from __future__ import annotations

import json

import numpy as np

from learning.pipeline import PipelineConfig, run_pipeline


def test_demo_trains_its_epochs_and_reports_every_stage(tmp_path):
    cfg = PipelineConfig(
        positions=(2.0,),
        per_position=3,  # two training demonstrations (20 sequences) and one validation
        val_per_position=1,
        preset="smoke",  # its own default is 3 epochs: the demo's count must win
        train_epochs=2,
        eval_positions=(2.0,),
        eval_trials=1,
        workers=1,
        chunked_preset="smoke",
        chunked_epochs=2,
    )
    out = tmp_path / "demo"
    said = []
    report = run_pipeline(out, cfg, log=said.append)
    text = report.read_text()
    counters = [line.split("]")[0] + "]" for line in said if line.startswith("[")]
    assert counters == [f"[{k}/6]" for k in range(1, 7)]  # one count of the stages
    log = (out / "run" / "log.csv").read_text().strip().splitlines()
    assert len(log) == 1 + 2  # header + the two epochs
    assert ": 2 epochs in " in text and "trained 2 epochs (checkpoint `best`)" in text
    summary = json.loads((out / "data" / "summary.json").read_text())
    assert summary["total"]["episodes"] == 3
    assert "| CNN + MLP | w/ |" in text and "Lifted, over 1 rollouts each: " in text
    assert "| chunked transformer, CNN + MLP | w/ |" in text  # both families in one table
    assert "Chunked transformer (`smoke` preset" in text and ": 2 epochs x 64 samples" in text
    chunked_log = (out / "run_chunked" / "log.csv").read_text().strip().splitlines()
    assert len(chunked_log) == 1 + 2
    success = json.loads((out / "eval" / "success.json").read_text())
    lstm, chunked = success["models"].values()
    assert lstm["label"]["family"] == "lstm" and chunked["label"]["family"] == "chunked"
    assert len(lstm["rollouts"]) == len(chunked["rollouts"]) == 1 and success["positions"] == [2.0]
    matrix = np.load(out / "attribution.npy")
    assert matrix.ndim == 2 and matrix.shape[1] >= 56 and np.isfinite(matrix).all()
    assert (out / "autonomous.mp4").stat().st_size > 1000
    assert (out / "autonomous_chunked.mp4").stat().st_size > 1000
    times = json.loads((out / "timings.json").read_text())
    assert set(times) == {"collect", "train", "train_chunked", "evaluate", "attribution", "video"}
    assert all(t > 0 for t in times.values())


def test_demo_refuses_a_bad_length_before_writing_anything(tmp_path):
    import subprocess
    import sys
    from pathlib import Path

    tool = Path(__file__).resolve().parents[1] / "tools" / "demo.py"
    for flags, message in (
        (["--epochs", "0"], "--epochs: expected a positive number of epochs, got 0"),
        (["--train-minutes", "-1"], "--train-minutes: expected a positive number, got -1"),
    ):
        result = subprocess.run(
            [sys.executable, str(tool), "--out", str(tmp_path), *flags],
            capture_output=True,
            text=True,
        )
        assert result.returncode == 2 and message in result.stderr
    assert list(tmp_path.iterdir()) == []
