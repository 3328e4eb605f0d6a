"""The same task grid on Ray (``pip install "mixed-traffic[ray]"``), locally or on a cluster.

Each Ray task runs its grid task in a one-worker :class:`SandboxPool` on the node it lands
on, so the limits and the failure handling are those of a local run, and the records,
merged in task order, are the same bytes.
"""

from __future__ import annotations

from mixed_traffic.benchmark.jobs import RayUnavailable, run_jobs
from mixed_traffic.benchmark.sandbox import Limits, SandboxPool, Task
from mixed_traffic.benchmark.submission import Submission, SubmissionError

__all__ = ["RayUnavailable", "run_on_ray"]


def _run_one(submission: Submission, task: Task, limits: Limits) -> tuple[str, object]:
    try:
        with SandboxPool(submission, 1, limits) as pool:
            return "ok", pool.run([task])[0]
    except SubmissionError as error:
        return "error", str(error)


def run_on_ray(submission: Submission, tasks: list[Task], limits: Limits, address, on_record) -> list[list[dict]]:
    def done(_, result) -> None:
        status, payload = result
        if status == "error":
            raise SubmissionError(payload)  # run_jobs cancels the other tasks
        for record in payload:
            on_record(record)

    results = run_jobs(
        _run_one, [(submission, task, limits) for task in tasks], ray_address=address or True, on_done=done
    )
    return [payload for _, payload in results]
