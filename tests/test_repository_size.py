"""The repository stays small enough to clone: no tracked file over 5 MB outside an allow list,
and results/ under 60 MB apart from what is listed for removal (tests/data)."""

import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
MAX_FILE_BYTES = 5 * 1024 * 1024
MAX_RESULTS_BYTES = 60 * 1024 * 1024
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
}


def tracked_files() -> list[str]:
    try:
        done = subprocess.run(["git", "ls-files", "-z"], cwd=ROOT, capture_output=True, check=True)
    except (OSError, subprocess.CalledProcessError):
        pytest.skip("not a git checkout")
    return [p for p in done.stdout.decode().split("\0") if p and (ROOT / p).is_file()]


def pending_removal() -> list[str]:
    text = (ROOT / "tests" / "data" / "results_pending_removal.txt").read_text()
    return [line for line in text.splitlines() if line and not line.startswith("#")]


def is_pending(path: str, pending: list[str]) -> bool:
    return any(path == p or (p.endswith("/") and path.startswith(p)) for p in pending)


def test_no_tracked_file_is_over_5_mb_unless_allowed_or_listed_for_removal():
    pending = pending_removal()
    big = [
        p
        for p in tracked_files()
        if (ROOT / p).stat().st_size > MAX_FILE_BYTES
        and p not in ALLOWED_LARGE
        and not is_pending(p, pending)
    ]
    assert big == [], f"tracked files over 5 MB (allow one in ALLOWED_LARGE with its claim): {big}"


def test_results_stays_under_60_mb_apart_from_what_is_listed_for_removal():
    pending = pending_removal()
    files = [p for p in tracked_files() if p.startswith("results/")]
    kept = sum((ROOT / p).stat().st_size for p in files if not is_pending(p, pending))
    assert kept <= MAX_RESULTS_BYTES, f"results/ tracks {kept / 2**20:.1f} MB (at most 60)"


def test_the_removal_list_names_tracked_non_headline_paths_only():
    files = set(tracked_files())
    for entry in pending_removal():
        assert entry.startswith("results/"), entry
        if entry.endswith("/"):
            inside = [p for p in files if p.startswith(entry)]
            assert inside, f"{entry} is no longer tracked: remove its line"
            assert not HEADLINE & set(inside), f"{entry} holds a headline checkpoint"
        else:
            assert entry in files, f"{entry} is no longer tracked: remove its line"
            assert entry not in HEADLINE, f"{entry} is a headline checkpoint"


def test_every_headline_checkpoint_is_tracked():
    files = set(tracked_files())
    assert HEADLINE <= files, HEADLINE - files
