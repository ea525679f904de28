"""Evaluation of the force task (``bilateral-eval --task wipe``): a policy at the pad's heights
x trials, in parallel, resumable.

Each rollout is :func:`learning.wipe_rollout.run_wipe_policy` at one height with the seed
``robot_model.seeds.wipe_trial_seed(seed, height index, trial)`` (seed 0: the evaluation of
every record in results/; seed 1: the closed-loop validation seeds). ``OUT/success.json``
holds the summary per height and every rollout's row; ``OUT/rollouts/`` each rollout's row
with its force trace (what the report's plot reads), ``OUT/success.md`` the table.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from bilateral.storage import write_json_atomic
from bilateral.tasks.wipe.operator import TARGET_FORCE_N
from learning.executors import run_local, run_ray
from robot_model import seeds
from sim.wipe import EVAL_HEIGHTS, force_height_slope, height_index

#: A rollout whose peak normal force stays under this never touched the pad [N].
UNTOUCHED_PEAK_N = 0.5
#: Row keys kept out of success.json (in the per-rollout cache only).
_CACHE_ONLY = ("force_n_every_10_ticks", "checkpoint_sha256")


class SettingsMismatch(ValueError):
    """A cached rollout of ``--resume`` was run with other settings than this evaluation."""


def rollout_name(index: int, trial: int) -> str:
    """``h03_t1.json``; a height below the grid is ``hm01``."""
    return f"h{index:02d}_t{trial}.json" if index >= 0 else f"hm{-index:02d}_t{trial}.json"


def _pad(stiffness: float | None):
    from sim.wipe import WipePad

    return WipePad() if stiffness is None else WipePad(stiffness_n_per_m=stiffness)


_POLICIES: dict = {}


def _one(job) -> dict:
    import torch

    from learning.runner import load_policy
    from learning.wipe_rollout import run_wipe_policy

    torch.set_num_threads(1)
    policy_path, height, seed, horizon_scale, stiffness = job
    if policy_path not in _POLICIES:  # once per worker process
        _POLICIES[policy_path] = load_policy(policy_path)
    policy, state = _POLICIES[policy_path]
    return run_wipe_policy(
        policy, state, height, seed, pad=_pad(stiffness), horizon_scale=horizon_scale
    )


def _one_remote(job, checkpoints: dict) -> dict:
    """A Ray task's rollout: the checkpoint from the object store's bytes (learning.evaluate's
    ``_remote_rollout`` writes this worker's copy), the row returned for the driver to write."""
    from learning.evaluate import worker_copy

    policy_path = job[0]
    local = worker_copy(policy_path, checkpoints.get(policy_path))
    return _one((str(local), *job[1:]))


def evaluate_heights_cm(policy: Path, heights_cm, *args, **kwargs) -> dict:
    """:func:`evaluate_wipe` with the heights in cm (the ``--task wipe`` grid of the command
    lines)."""
    return evaluate_wipe(policy, tuple(round(h * 0.01, 6) for h in heights_cm), *args, **kwargs)


def evaluate_wipe(
    policy: Path,
    heights_m=EVAL_HEIGHTS,
    trials: int = 5,
    out: Path = Path("eval"),
    workers: int = 1,
    seed: int = 0,
    progress: bool = True,
    resume: bool = False,
    stop=None,
    stiffness: float | None = None,
    horizon_scale: float = 1.0,
    executor: str = "local",
    address: str | None = None,
) -> dict:
    """``policy`` at each of ``heights_m`` [m] x ``trials``; writes ``out/success.json`` and
    ``out/success.md``. With ``resume`` a rollout already in ``out/rollouts/`` is read back
    (SettingsMismatch if it was run with another seed, horizon, stiffness or checkpoint);
    ``stop()`` true ends it early with learning.evaluate.Interrupted."""
    from tqdm import tqdm

    from learning.ensemble import policy_digest, policy_state
    from learning.evaluate import Interrupted

    policy_state(policy)  # fail early on a bad checkpoint or ensemble file
    rollout_dir = out / "rollouts"
    rollout_dir.mkdir(parents=True, exist_ok=True)
    stiffness_n_per_m = _pad(stiffness).stiffness_n_per_m
    digest = policy_digest(policy)
    jobs, rows = [], []
    for height in heights_m:
        i = height_index(height)
        for t in range(trials):
            path = rollout_dir / rollout_name(i, t)
            trial_seed = seeds.wipe_trial_seed(seed, i, t)
            if resume and path.exists():
                row = json.loads(path.read_text())
                ran = {
                    "--horizon-scale": (row.get("horizon_scale", 1.0), horizon_scale),
                    "--stiffness": (row.get("pad_stiffness_n_per_m", 1000.0), stiffness_n_per_m),
                    "--seed": (row["seed"], trial_seed),
                    "--policy": (row.get("checkpoint_sha256", digest), digest),
                }
                for flag, (then, now) in ran.items():
                    if then != now:
                        raise SettingsMismatch(
                            f"{path} was run with another {flag} ({then}, not {now}): choose "
                            "another --out"
                        )
                rows.append(row)
            else:
                jobs.append((path, (str(policy), height, trial_seed, horizon_scale, stiffness)))
    bar = tqdm(total=len(jobs), desc="wipe eval", disable=not progress)

    def store(i: int, row: dict) -> dict:  # written as it arrives: --resume continues
        row = {**row, "checkpoint_sha256": digest}
        write_json_atomic(jobs[i][0], row)
        return row

    def interrupted() -> Interrupted:
        return Interrupted(getattr(stop, "signal_name", "stop"))

    specs = [job for _, job in jobs]
    try:
        if executor == "ray":
            checkpoints = (
                {str(policy): Path(policy).read_bytes()} if Path(policy).suffix == ".pt" else {}
            )
            rows += run_ray(_one_remote, specs, workers, bar, stop, interrupted, address,
                            shared=checkpoints, on_result=store)  # fmt: skip
        else:
            rows += run_local(_one, specs, workers, bar, stop, interrupted, on_result=store)
    finally:
        bar.close()
    summary = summarise(rows, trials, heights_m)
    table = sorted(
        ({k: v for k, v in r.items() if k not in _CACHE_ONLY} for r in rows),
        key=lambda r: (r["height_m"], r["seed"]),
    )
    report = {
        "policy": str(policy),
        "seeds": "validation" if seed == 1 else f"evaluation seed {seed}",
        "horizon_scale": horizon_scale,
        "pad_stiffness_n_per_m": stiffness_n_per_m,
        **summary,
        "rollouts": table,
    }
    write_json_atomic(out / "success.json", report)
    (out / "success.md").write_text(markdown_table({f"{Path(policy).name} ({out.name})": report}))
    return report


def _mean(rows: list[dict], key: str, digits: int) -> float:
    return round(float(np.mean([r[key] for r in rows])), digits) if rows else float("nan")


def summarise(rows: list[dict], trials: int, heights_m=EVAL_HEIGHTS) -> dict:
    """Success per height (cm keys, ``+1.5``), the success rate, the force-height slope."""
    by_height = {}
    for height in heights_m:
        cell = [r for r in rows if abs(r["height_m"] - height) < 1e-9]
        by_height[f"{height * 100:+.1f}"] = {
            "success": sum(r["success"] for r in cell),
            "trials": len(cell),
            "mean_stroke_force_n": _mean(cell, "mean_stroke_force_n", 3),
            "rms_force_error_n": _mean(cell, "rms_force_error_n", 3),
            "no_contact_fraction": _mean(cell, "no_contact_fraction", 4),
            "peak_force_n": round(float(max(r["peak_force_n"] for r in cell)), 3),
        }
    slope = force_height_slope(
        [float(h) / 100 for h in by_height], [c["mean_stroke_force_n"] for c in by_height.values()]
    )
    return {
        "trials_per_height": trials,
        "success_rate": sum(r["success"] for r in rows) / max(1, len(rows)),
        "force_height_slope_n_per_cm": round(slope, 4),
        "by_height": by_height,
    }


def failure_figures(rows: list[dict]) -> str:
    """Over an evaluation's rollouts: mean ink erased, rollouts over 3 F*, rollouts that never
    touch, mean RMS force error [N], mean share of the stroke without contact (table cells)."""
    over = sum(r["peak_force_n"] > 3 * TARGET_FORCE_N for r in rows)
    untouched = sum(r["peak_force_n"] < UNTOUCHED_PEAK_N for r in rows)
    mean = {k: np.mean([r[k] for r in rows])
            for k in ("erased_fraction", "rms_force_error_n", "no_contact_fraction")}  # fmt: skip
    return (
        f"{mean['erased_fraction']:.2f} | {over} | {untouched} | "
        f"{mean['rms_force_error_n']:.1f} | {mean['no_contact_fraction']:.2f}"
    )


def markdown_table(reports: dict[str, dict]) -> str:
    """Success [%] per height of each named evaluation (``success.json`` as a dict), its mean
    and force-height slope; below, the failure figures (:func:`failure_figures`)."""
    heights = sorted({float(h) for r in reports.values() for h in r["by_height"]})
    columns = [f"{h:+.1f}" for h in heights]
    lines = ["| policy (seed) | " + " | ".join(columns) + " | mean | slope [N/cm] |",
             "|---" * (len(columns) + 3) + "|"]  # fmt: skip
    figures = ["", "| policy (seed) | ink erased (mean) | rollouts over 3 F* | rollouts never "
               f"touching (peak < {UNTOUCHED_PEAK_N} N) | RMS force error [N] | stroke without "
               "contact |", "|---|---|---|---|---|---|"]  # fmt: skip
    for name, report in reports.items():
        cells = []
        for column in columns:
            cell = report["by_height"].get(column)
            rate = None if cell is None else 100 * cell["success"] / max(1, cell["trials"])
            cells.append("-" if rate is None else f"{rate:.0f}")
        lines.append(f"| {name} | " + " | ".join(cells)
                     + f" | {100 * report['success_rate']:.1f} | "
                     f"{report['force_height_slope_n_per_cm']:+.2f} |")  # fmt: skip
        figures.append(f"| {name} | " + failure_figures(report["rollouts"]) + " |")
    return "\n".join(lines + figures) + "\n"
