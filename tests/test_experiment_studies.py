"""The experiment tool's studies are TOML data (tools/research/studies): what they load to, and
bad study files as errors that name the file and the field."""

import pytest

from tools.research.experiment import ExperimentError
from tools.research.experiment.studies import STUDIES, load_study

pytestmark = pytest.mark.research  # a research tool's test: make test-research


def test_table1_is_the_papers_four_models():
    table = {v.name: (v.encoder, v.each) for v in STUDIES["table1"]}
    assert table == {
        "mlp-wo": ("mlp", False),
        "mlp-w": ("mlp", True),
        "ss-wo": ("spatial-softmax", False),
        "ss-w": ("spatial-softmax", True),
    }
    assert {v.group for v in STUDIES["table1"]} == {"table1"}  # one budget unit: whole seeds


def test_a_variants_fields_reach_the_training_configuration():
    """The open questions' masks and fields, as bilateral-train's TOML tables."""
    by_name = {v.name: v for v in STUDIES["open-questions"]}
    second_half = by_name["mlp-second-half"].overrides(6)
    assert second_half == {"model": {"feature_mask": [False] * 3 + [True] * 3 + [False]}}
    future = by_name["mlp-second-half-future"].overrides(4)
    assert future["model"]["future_steps"] == (10, 25, 50, 100)
    assert future["model"]["feature_mask"] == [False, False, True, True, False]
    assert by_name["mlp-w-noise-x2"].overrides(6) == {"train": {"input_noise_var": 0.04}}
    assert hash(by_name["mlp-w-future"])  # frozen and hashable: lists became tuples


@pytest.mark.parametrize(
    "text, message",
    [
        ('[[variant]]\nname = "a"\nencoder = "mlp"\neach = true\ncolour = 1\n', "unknown fields"),
        ('[[variant]]\nname = "a"\nencoder = "cnn"\neach = true\n', "encoder 'cnn'"),
        ('[[variant]]\nname = "a"\nencoder = "mlp"\neach = 1\n', "each = 1"),
        ('[[variant]]\nname = "a"\nencoder = "mlp"\n', "missing 'each'"),
        ('[[variant]]\nname = "a"\nencoder = "mlp"\neach = true\nmask = "odd"\n', "mask 'odd'"),
        ('[[variant]]\nname = "a"\nencoder = "mlp"\neach = true\n' * 2, "distinct names"),
        ("variant = [", "study.toml"),
    ],
)
def test_a_bad_study_file_names_itself_and_the_field(tmp_path, text, message):
    path = tmp_path / "study.toml"
    path.write_text(text)
    with pytest.raises(ExperimentError, match="study.toml") as caught:
        load_study(path)
    assert message in str(caught.value)


def test_an_experiment_folder_in_use_is_refused_and_a_dead_lock_taken_over(tmp_path, capsys):
    import subprocess
    import sys

    from tools.research.experiment.cli import main

    holder = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(30)"])
    try:
        (tmp_path / ".lock").write_text(str(holder.pid))
        assert main(["--out", str(tmp_path), "--stages", "report"]) == 2
        assert f"in use by process {holder.pid}" in capsys.readouterr().err
    finally:
        holder.kill()
        holder.wait()
    assert main(["--out", str(tmp_path), "--stages", "report"]) == 2  # the lock is taken over
    assert "no run is trained for this protocol" in capsys.readouterr().err
    assert not (tmp_path / ".lock").exists()
