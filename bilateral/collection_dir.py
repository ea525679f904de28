"""A collection directory: its lock (one live collector at a time), the figures of each
episode, and summary.json over every finished episode. Shared by the simulated collection
(bilateral.collect) and the real arms' (bilateral.collect_hardware)."""

from __future__ import annotations

import os
import sys
from contextlib import contextmanager
from pathlib import Path

import numpy as np

from bilateral.recorder import EpisodeRecorder
from bilateral.storage import EpisodeError, list_episodes, read_episode_attrs
from robot_model import spec
from robot_model.timing import CONTROL_RATE_HZ

CONTROLLED = np.array([j for j in range(spec.N_JOINTS) if j != spec.LOCKED_JOINT])
SUMMARY_FIELDS = (
    "position",
    "split",
    "seed",
    "success_lifted",
    "success_placed",
    "duration_s",
    "rms_position_error_rad",
    "rms_force_sum_Nm",
)


def episode_metrics(rec: EpisodeRecorder, lifted: bool, placed: bool) -> dict:
    """The per-episode figures of summary.json."""
    n = rec.n
    theta, tau_res = rec.theta[:n], rec.tau_res[:n]
    err = theta[:, 0, CONTROLLED] - theta[:, 1, CONTROLLED]
    force = tau_res[:, 0, CONTROLLED] + tau_res[:, 1, CONTROLLED]
    return {
        "success_lifted": bool(lifted),
        "success_placed": bool(placed),
        "duration_s": round(n / CONTROL_RATE_HZ, 3),
        "rms_position_error_rad": float(np.sqrt(np.mean(err**2))),
        "rms_force_sum_Nm": float(np.sqrt(np.mean(force**2))),
    }


def summarise(directory: Path) -> dict:
    """summary.json content from every finished episode in ``directory/episodes``; an episode
    that cannot be read is warned about and listed under ``unreadable`` (its file and why)."""
    episodes, flows, detours, unreadable = [], set(), set(), []
    for path in list_episodes(directory / "episodes"):
        try:
            attrs = read_episode_attrs(path)
        except EpisodeError as exc:
            print(f"warning: {exc}; left out of the summary", file=sys.stderr)
            unreadable.append({"file": f"episodes/{path.name}", "error": str(exc)})
            continue
        row = {"file": f"episodes/{path.name}"}
        for key in SUMMARY_FIELDS:
            row[key] = attrs.get("object_position" if key == "position" else key)
        flows.add(str(attrs.get("flow_through", "")))
        probability = float(attrs.get("detour_probability", 0.0))
        if probability > 0.0:
            detours.add(probability)
            row["detour_m"] = float(attrs["detour_m"])
        episodes.append(row)
    by_position = {}
    for row in episodes:
        stats = by_position.setdefault(
            str(row["position"]), {"episodes": 0, "lifted": 0, "placed": 0}
        )
        stats["episodes"] += 1
        stats["lifted"] += int(bool(row["success_lifted"]))
        stats["placed"] += int(bool(row["success_placed"]))
    for stats in by_position.values():
        stats["lift_rate"] = stats["lifted"] / stats["episodes"]
        stats["place_rate"] = stats["placed"] / stats["episodes"]
    # Only datasets of the flowing or detouring operator name it: older summaries stay as they
    # were.
    operator = {"operator": {"flow_through": sorted(flows)}} if flows - {""} or detours else {}
    if detours:
        operator["operator"]["detour_probability"] = sorted(detours)
        operator["operator"]["detoured"] = sum(1 for r in episodes if r.get("detour_m", 0.0))
    return {
        **operator,
        "episodes": episodes,
        **({"unreadable": unreadable} if unreadable else {}),
        "by_position": by_position,
        "total": {
            "episodes": len(episodes),
            "lifted": sum(int(bool(r["success_lifted"])) for r in episodes),
            "placed": sum(int(bool(r["success_placed"])) for r in episodes),
        },
    }


class CollectorBusy(RuntimeError):
    """Another live collector writes to the same directory."""


@contextmanager
def collector_lock(out: Path):
    """``OUT/.collect.lock``, locked (``flock``) for the collection and holding this process's
    pid: a second collector on the same directory is refused (CollectorBusy) while the first
    runs. The operating system releases the lock when its holder ends, however it ends, so a
    lock file left by a killed collector is simply taken; two collectors started together can
    never both hold it (a pid written into the file was read as stale while still empty)."""
    import fcntl

    out.mkdir(parents=True, exist_ok=True)
    lock = out / ".collect.lock"
    while True:
        fd = os.open(lock, os.O_CREAT | os.O_RDWR, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            other = os.pread(fd, 32, 0).decode(errors="replace").strip() or "unknown"
            os.close(fd)
            raise CollectorBusy(
                f"{out} is being collected into by process {other} ({lock}); wait for it "
                "or collect into another directory"
            ) from None
        try:
            current = os.stat(lock).st_ino == os.fstat(fd).st_ino
        except FileNotFoundError:
            current = False
        if current:
            break
        os.close(fd)  # its last holder removed that file meanwhile: lock the new one
    os.ftruncate(fd, 0)
    os.pwrite(fd, str(os.getpid()).encode(), 0)
    try:
        yield
    finally:
        lock.unlink(missing_ok=True)  # still locked: a waiting collector opens a new file
        os.close(fd)
