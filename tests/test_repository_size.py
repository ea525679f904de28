"""The repository stays small enough to clone: no tracked file over 5 MB outside an allow list,
results/ at most 50 MB, and the checkpoints of the headline cells tracked."""

import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
MAX_FILE_BYTES = 5 * 1024 * 1024
MAX_RESULTS_BYTES = 50 * 1000 * 1000
#: Tracked files allowed over MAX_FILE_BYTES, each with the claim it backs (none today).
ALLOWED_LARGE: dict[str, str] = {}
#: The checkpoints of the headline cells (results/README.md): never listed for removal.
HEADLINE = {
    "results/chunked/models/table-mlp-w-s0.pt",
    "results/lstm64/models/mlp-w-s6-e600.pt",
    "results/lstm64/models/mlp-w-s7-e600.pt",
    "results/lstm64_fresh/models/mlp-w-s16-e600.pt",
    "results/lstm64_fresh/models/mlp-w-s17-e600.pt",
    "results/ss800/models/ss-w-s3-e800.pt",
    "results/ss800/models/ss-w-s4-e800.pt",
    "results/ss800_fresh/models/ss-w-s5-e800.pt",
    "results/ss800_fresh/models/ss-w-s6-e800.pt",
    # the force task's recipe, seed 1 (the tests reproduce its rows; seeds 0 and 2 are whole
    # at c0d31fee, results/wipe_contact/README.md)
    "results/wipe_contact/models/recipe-bilateral-s1.pt",
}


def tracked_files() -> list[str]:
    try:
        done = subprocess.run(["git", "ls-files", "-z"], cwd=ROOT, capture_output=True, check=True)
    except (OSError, subprocess.CalledProcessError):
        pytest.skip("not a git checkout")
    return [p for p in done.stdout.decode().split("\0") if p and (ROOT / p).is_file()]


def test_no_tracked_file_is_over_5_mb_unless_allowed():
    big = [
        p
        for p in tracked_files()
        if (ROOT / p).stat().st_size > MAX_FILE_BYTES and p not in ALLOWED_LARGE
    ]
    assert big == [], f"tracked files over 5 MB (allow one in ALLOWED_LARGE with its claim): {big}"


def test_results_stays_at_most_60_mb():
    files = [p for p in tracked_files() if p.startswith("results/")]
    total = sum((ROOT / p).stat().st_size for p in files)
    assert total <= MAX_RESULTS_BYTES, f"results/ tracks {total / 1e6:.1f} MB (at most 50)"


def test_only_headline_checkpoints_are_tracked_under_results():
    """A checkpoint under results/ is tracked only when a headline cell rests on it; the others
    are read back from the commit the index of results/README.md names."""
    extra = [p for p in tracked_files() if p.startswith("results/") and p.endswith(".pt")]
    assert sorted(set(extra) - HEADLINE) == []


def test_every_headline_checkpoint_is_tracked():
    files = set(tracked_files())
    assert HEADLINE <= files, HEADLINE - files
