"""The train stage: ``bilateral-train`` processes, ``--parallel`` at a time, seed-major, with a
wall budget that never leaves a (group, seed) half trained."""

from __future__ import annotations

import json
import os
import subprocess
import time
from pathlib import Path

from tools.research.experiment import ExperimentError
from tools.research.experiment.configs import expected_config, train_command
from tools.research.experiment.protocol import Protocol
from tools.research.experiment.provenance import ROOT, Budget, Manifest, log
from tools.research.experiment.runs import (
    finished_runs,
    is_finished,
    reuse_runs,
    run_dir,
    run_history,
    short_of_tail_average,
    training_jobs,
    training_progress,
)


def stage_train(out: Path, proto: Protocol, manifest: Manifest, budget: Budget) -> list[Path]:
    """Train every (variant, seed) in :func:`training_jobs`'s order, and
    return the finished runs. Once ``budget`` is spent no new (group, seed) is begun (the
    models of one already begun still are); those left are reported and run when the tool is
    started again."""
    jobs = training_jobs(proto)
    if proto.reuse:
        reuse_runs(out, proto, jobs, manifest)
    todo = [j for j in jobs if not is_finished(out, proto, j)]
    for job in todo:
        run = run_dir(out, proto, job)
        if (run / "done.json").exists():
            trained_for = json.loads((run / "config.json").read_text())["train"]["epochs"]
            asked = expected_config(out, proto, *job)["train"]["epochs"]
            log(f"train: {run.name} was trained for {trained_for} epochs; resuming it to {asked}")
    log(f"train: {len(jobs) - len(todo)} of {len(jobs)} trainings done; {len(todo)} to run")
    env = dict(os.environ, OMP_NUM_THREADS=str(proto.threads), MKL_NUM_THREADS=str(proto.threads))
    running: list[tuple[tuple, subprocess.Popen, float]] = []
    # A (group, seed) whose first model has started is finished even past the budget, so a
    # spent budget never leaves a table with some of one seed's models.
    started = {(v.group, s) for v, s in jobs if run_dir(out, proto, (v, s)).exists()}
    t_stage = time.perf_counter()
    while todo or running:
        while (
            todo
            and len(running) < proto.parallel
            and (budget.left_minutes() > 0 or (todo[0][0].group, todo[0][1]) in started)
        ):
            job = todo.pop(0)
            started.add((job[0].group, job[1]))
            run = run_dir(out, proto, job)
            run.mkdir(parents=True, exist_ok=True)
            cmd = train_command(out, proto, *job)
            manifest.command(cmd)
            log(f"train: start {run.name}" + (" (resumed)" if "--resume" in cmd else ""))
            logf = (run / "train.log").open("a")
            proc = subprocess.Popen(cmd, cwd=ROOT, env=env, stdout=logf, stderr=subprocess.STDOUT)
            running.append((job, proc, time.perf_counter()))
        if todo and not running:  # budget spent: leave the rest for the next invocation
            left = [run_dir(out, proto, j).name for j in todo]
            log(f"train: wall budget spent; not started: {left}")
            break
        time.sleep(5)
        for item in list(running):
            job, proc, t0 = item
            if proc.poll() is None:
                continue
            running.remove(item)
            run = run_dir(out, proto, job)
            if proc.returncode != 0:
                for _, other, _ in running:
                    other.terminate()
                raise ExperimentError(
                    f"training {run.name} failed (exit {proc.returncode}); see {run / 'train.log'}"
                )
            history = run_history(run)
            info = {
                "seconds": time.perf_counter() - t0,
                "epochs": len(history),
                "last_val": history[-1]["val_loss"] if history else None,
                "best_val": min(r["val_loss"] for r in history) if history else None,
            }
            (run / "done.json").write_text(json.dumps(info, indent=1) + "\n")
            log(f"train: {run.name} done: {info['epochs']} epochs, val {info['last_val']:.4g}")
            short = short_of_tail_average([run], proto)
            if short:  # said now, not after the other trainings, when the eval stage refuses
                log(f"train: warning: {short}")
        if running and int(time.perf_counter() - t_stage) % 60 < 5:
            states = ", ".join(
                training_progress(
                    run_dir(out, proto, j),
                    expected_config(out, proto, *j)["train"]["epochs"],
                    budget_minutes=(proto.train_minutes or {}).get(j[0].encoder) or 0.0,
                )
                for j, _, _ in running
            )
            log(f"train: {states}")
    manifest.stage("train", time.perf_counter() - t_stage)
    return finished_runs(out, proto)
