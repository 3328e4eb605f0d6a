"""The same task grid on Ray (``pip install "mixed-traffic[ray]"``), locally or on a cluster.

Each Ray task runs its grid task in a one-worker :class:`SandboxPool` on the node it lands
on, so the limits and the failure handling are those of a local run, and the records,
merged in task order, are the same bytes.
"""

from __future__ import annotations

from mixed_traffic.benchmark.sandbox import Limits, SandboxPool, Task
from mixed_traffic.benchmark.submission import Submission, SubmissionError


class RayUnavailable(RuntimeError):
    """``--ray`` asked for, but ray is not installed."""


def _run_one(submission: Submission, task: Task, limits: Limits) -> tuple[str, object]:
    try:
        with SandboxPool(submission, 1, limits) as pool:
            return "ok", pool.run([task])[0]
    except SubmissionError as error:
        return "error", str(error)


def run_on_ray(submission: Submission, tasks: list[Task], limits: Limits, address, on_record) -> list[list[dict]]:
    try:
        import ray
    except ImportError:
        raise RayUnavailable('--ray needs ray: pip install "mixed-traffic[ray]"') from None
    if not tasks:
        return []
    if not ray.is_initialized():
        ray.init(address=address if isinstance(address, str) and address else None, log_to_driver=False)
    remote = ray.remote(num_cpus=1, max_retries=0)(_run_one)
    refs = [remote.remote(submission, task, limits) for task in tasks]
    index = {ref: i for i, ref in enumerate(refs)}
    results: list[list[dict] | None] = [None] * len(tasks)
    pending = list(refs)
    while pending:
        done, pending = ray.wait(pending, num_returns=1)
        status, payload = ray.get(done[0])
        if status == "error":
            for ref in pending:
                ray.cancel(ref, force=True)
            raise SubmissionError(payload)
        results[index[done[0]]] = payload
        for record in payload:
            on_record(record)
    return results
