"""Where an evaluation's rollouts run: this machine's processes (``--executor local``, the
default) or a Ray cluster (``--executor ray``, the ``cluster`` extra).

Both take the same jobs and give their results in job order, so a table is the same bytes
whichever ran it and however many workers finished in whatever order. On Ray each rollout is
a task of one CPU that Ray retries (up to :data:`RAY_RETRIES` times) when its worker dies, so
a killed worker costs that rollout's time, never a row; the checkpoint goes to the object
store once and every task reads it from there, so the workers need no shared path for it
(an ensemble file's members are read from their paths). docs/cluster.md says how to run one.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable, Sequence

EXECUTORS = ("local", "ray")
#: How often Ray runs a rollout again whose worker died (a system failure, not an error).
RAY_RETRIES = 3
CLUSTER_EXTRA = "pip install -e '.[cluster]' (make setup installs it)"


class ExecutorError(RuntimeError):
    """The executor cannot run: Ray missing, or the cluster unreachable."""


def add_executor_arguments(parser: argparse.ArgumentParser) -> None:
    group = parser.add_argument_group("executor (where the rollouts run)")
    group.add_argument(
        "--executor",
        choices=EXECUTORS,
        default="local",
        help="local: processes on this machine (default); ray: tasks on a Ray cluster "
        "(docs/cluster.md; the same table, byte for byte)",
    )
    group.add_argument(
        "--address",
        help="--executor ray: the cluster (auto: the one `ray start` runs here; "
        "ray://HOST:PORT; default: a local cluster of --workers CPUs started for this run)",
    )


def check_executor_arguments(parser: argparse.ArgumentParser, args) -> None:
    """Exit 2 on ``--address`` without Ray, or ``--executor ray`` where Ray is missing."""
    if args.address is not None and args.executor != "ray":
        parser.error("--address is for --executor ray")
    if args.executor == "ray":
        try:
            import ray  # noqa: F401
        except ImportError:
            parser.error(f"--executor ray needs Ray, the 'cluster' extra: {CLUSTER_EXTRA}")


def ignore_sigint() -> None:
    """A worker's initializer: the parent decides on SIGINT; a worker finishes its rollout."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)


def run_local(
    fn: Callable, jobs: Sequence, workers: int, bar, stop, interrupted, on_result=None
) -> list:
    """``fn(job)`` for every job, in ``workers`` spawned processes (1: in this one); results in
    job order. ``on_result(i, result) -> result`` sees each result in this process as it
    arrives (the driver writes it there). ``stop()`` true cancels what has not started and
    raises ``interrupted()``."""
    keep = on_result or (lambda _i, result: result)
    if workers <= 1:
        results = []
        for i, job in enumerate(jobs):
            if stop is not None and stop():
                raise interrupted()
            results.append(keep(i, fn(job)))
            bar.update()
        return results
    import multiprocessing as mp
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait

    results: list = [None] * len(jobs)
    ctx = mp.get_context("spawn")
    with ProcessPoolExecutor(workers, mp_context=ctx, initializer=ignore_sigint) as pool:
        futures = {pool.submit(fn, job): i for i, job in enumerate(jobs)}
        pending = set(futures)
        while pending:
            done, pending = wait(pending, timeout=0.5, return_when=FIRST_COMPLETED)
            for future in done:
                i = futures[future]
                results[i] = keep(i, future.result())
                bar.update()
            if stop is not None and stop():
                for future in pending:
                    future.cancel()
                raise interrupted()
    return results


def run_ray(
    fn: Callable,
    jobs: Sequence,
    workers: int,
    bar,
    stop,
    interrupted,
    address: str | None = None,
    shared=None,
    on_result=None,
) -> list:
    """``fn(job, shared)`` for every job as Ray tasks of one CPU each, ``shared`` put in the
    object store once; results in job order, ``on_result`` as :func:`run_local`'s. Without
    ``address`` a local cluster of ``workers`` CPUs is started and shut down here."""
    keep = on_result or (lambda _i, result: result)
    try:
        import ray
    except ImportError:
        raise ExecutorError(f"--executor ray needs Ray: {CLUSTER_EXTRA}") from None
    started = False
    if not ray.is_initialized():
        try:
            ray.init(
                address=address,
                num_cpus=max(1, workers) if address is None else None,
                include_dashboard=False,
                log_to_driver=False,
                configure_logging=False,
            )
        except (ConnectionError, RuntimeError, ValueError) as exc:
            raise ExecutorError(f"--address {address}: no Ray cluster there ({exc})") from exc
        started = True
    try:
        remote = ray.remote(num_cpus=1, max_retries=RAY_RETRIES)(fn)
        shared_ref = ray.put(shared)
        refs = [remote.remote(job, shared_ref) for job in jobs]
        index = {ref: i for i, ref in enumerate(refs)}
        results: list = [None] * len(jobs)
        pending = list(refs)
        while pending:
            done, pending = ray.wait(pending, num_returns=1, timeout=0.5)
            for ref in done:
                i = index[ref]
                results[i] = keep(i, ray.get(ref))
                bar.update()
            if stop is not None and stop():
                for ref in pending:
                    ray.cancel(ref, force=True)
                raise interrupted()
        return results
    finally:
        if started:
            ray.shutdown()
