"""Independent jobs (a picklable function and its arguments each) on local processes or on Ray.

The benchmark's evaluation (:mod:`~mixed_traffic.benchmark.runner`, through
:mod:`~mixed_traffic.benchmark.ray_runner`) and ``reproduce``'s training runs both go
through :func:`run_jobs`: ``ray_address=None`` runs them in a local process pool of
``workers`` processes; ``True`` (or ``""``) on a local Ray, a string on the Ray cluster at
that address (``pip install "mixed-traffic[ray]"``). Results come back in job order,
whatever order the jobs finished in; ``on_done(i, result)`` is called as each finishes.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from typing import Any


class RayUnavailable(RuntimeError):
    """``--ray`` asked for, but ray is not installed."""


def ray_module(address: str | bool):
    """The ``ray`` module, initialised for ``address`` (True or "": a local Ray)."""
    try:
        import ray
    except ImportError:
        raise RayUnavailable('--ray needs ray: pip install "mixed-traffic[ray]"') from None
    if not ray.is_initialized():
        ray.init(address=address if isinstance(address, str) and address else None, log_to_driver=False)
    return ray


def run_jobs(
    function: Callable[..., Any],
    jobs: Sequence[tuple],
    workers: int = 1,
    ray_address: str | bool | None = None,
    on_done: Callable[[int, Any], None] = lambda i, result: None,
    poll_seconds: float | None = None,
    on_poll: Callable[[], None] = lambda: None,
) -> list[Any]:
    """``[function(*job) for job in jobs]``, in parallel; the first job to raise stops the rest.

    ``on_poll`` is called every ``poll_seconds`` while jobs run (a progress bar's refresh).
    """
    if not jobs:
        return []
    results: list[Any] = [None] * len(jobs)
    if ray_address is not None:
        ray = ray_module(ray_address)
        remote = ray.remote(num_cpus=1, max_retries=0)(function)
        refs = [remote.remote(*job) for job in jobs]
        index = {ref: i for i, ref in enumerate(refs)}
        pending = list(refs)
        try:
            while pending:
                done, pending = ray.wait(pending, num_returns=1, timeout=poll_seconds)
                on_poll()
                for ref in done:
                    results[index[ref]] = ray.get(ref)
                    on_done(index[ref], results[index[ref]])
        finally:
            for ref in pending:
                ray.cancel(ref, force=True)
        return results
    with ProcessPoolExecutor(max_workers=max(1, min(workers, len(jobs)))) as pool:
        futures = {pool.submit(function, *job): i for i, job in enumerate(jobs)}
        pending = set(futures)
        try:
            while pending:
                done, pending = wait(pending, timeout=poll_seconds, return_when=FIRST_COMPLETED)
                on_poll()
                for future in done:
                    results[futures[future]] = future.result()
                    on_done(futures[future], results[futures[future]])
        finally:
            for future in pending:
                future.cancel()
    return results
