"""The benchmarks' result files: an existing --json is refused before any benchmark work (exit
2, the file named, its bytes kept), --force replaces it, and a failed write keeps the old one."""

from __future__ import annotations

import importlib
import json

import pytest

from tools.bench.bench_output import write_result

pytestmark = pytest.mark.research  # a research tool's test: make test-research

# Each benchmark with the cheapest arguments it accepts; bench_train's data need not exist,
# since the check comes before anything is loaded.
BENCHMARKS = [
    ("tools.bench.bench_sim", ["--seconds", "0.01"]),
    ("tools.bench.bench_controllers", ["--seconds", "0.01"]),
    ("tools.bench.bench_collect", ["--episodes", "1"]),
    ("tools.bench.bench_policy", ["--preset", "smoke"]),
    ("tools.bench.bench_link", ["--max-delay-ms", "0", "--step-ms", "5"]),
    ("tools.bench.bench_train", ["--data", "no-such-dataset", "--no-baseline"]),
    ("tools.bench.bench_lstm_shape", ["--shapes", "2x3", "--hidden", "96", "--repeats", "1"]),
    ("tools.bench.bench_dynamixel", ["--ticks", "100"]),
    ("tools.bench.bench_executors", ["--rollouts", "2"]),
]


@pytest.mark.parametrize("module, args", BENCHMARKS, ids=[m for m, _ in BENCHMARKS])
def test_existing_result_is_refused_before_the_benchmark(tmp_path, capsys, module, args):
    main = importlib.import_module(module).main
    out = tmp_path / "result.json"
    out.write_text('{"earlier": 1}\n')
    with pytest.raises(SystemExit) as exc:
        main([*args, "--json", str(out)])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert str(out) in err and "--force" in err
    assert out.read_text() == '{"earlier": 1}\n'


def test_a_folder_is_refused_even_with_force(tmp_path, capsys):
    main = importlib.import_module("tools.bench.bench_sim").main
    with pytest.raises(SystemExit) as exc:
        main(["--seconds", "0.01", "--json", str(tmp_path), "--force"])
    assert exc.value.code == 2
    assert "is a folder" in capsys.readouterr().err


def test_force_replaces_with_a_measured_result(tmp_path):
    main = importlib.import_module("tools.bench.bench_controllers").main
    out = tmp_path / "nested" / "controllers.json"
    out.parent.mkdir()
    out.write_text("{}\n")
    assert main(["--seconds", "0.05", "--json", str(out), "--force"]) == 0
    result = json.loads(out.read_text())
    assert result["simulated_s"] == pytest.approx(0.05)
    assert result["controller_us_per_tick"] > 0 and result["bilateral_realtime_factor"] > 0


def test_a_failed_write_keeps_the_old_file_and_leaves_no_temporary(tmp_path):
    out = tmp_path / "r.json"
    out.write_text('{"kept": true}\n')
    with pytest.raises(TypeError):
        write_result(out, {"not json": object()})
    assert out.read_text() == '{"kept": true}\n'
    assert [p.name for p in tmp_path.iterdir()] == ["r.json"]
    write_result(out, {"a": 1.5})
    assert json.loads(out.read_text()) == {"a": 1.5}
    assert [p.name for p in tmp_path.iterdir()] == ["r.json"]


def test_lstm_shape_bench_reports_every_case_against_the_first(tmp_path):
    """Shapes at the preset's width, then the other widths at the first shape; s/epoch is the
    step's time scaled to --epoch-sequence-steps, the speed-up relative to the first case."""
    main = importlib.import_module("tools.bench.bench_lstm_shape").main
    out = tmp_path / "lstm.json"
    args = ["--shapes", "2x6", "3x4", "--hidden", "96", "8", "--repeats", "1"]
    assert main([*args, "--epoch-sequence-steps", "120", "--json", str(out)]) == 0
    result = json.loads(out.read_text())
    shapes = [(c["hidden"], c["batch"], c["steps"]) for c in result["cases"]]
    assert shapes == [(96, 2, 6), (96, 3, 4), (8, 2, 6)]
    for case in result["cases"]:
        assert case["s_per_epoch"] == pytest.approx(case["s_per_step"] * 120 / 12)
        first = result["cases"][0]["s_per_epoch"]
        assert case["speedup"] == pytest.approx(first / case["s_per_epoch"])
    assert result["lstm_layers"] == 6 and result["torch_threads"] == 1
