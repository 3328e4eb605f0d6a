"""The same task grid on Ray (``pip install "mixed-traffic[ray]"``), locally or on a cluster.

Each Ray task runs its grid task in a one-worker :class:`SandboxPool` on the node it lands
on: a trusted worker with the env and the submission's policy in its sandboxed process, so
the protocol, the sandbox, the limits and the failure handling are those of a local run,
and the records, merged in task order, are the same bytes. Every node needs bubblewrap
(or the run is unsandboxed everywhere).
"""

from __future__ import annotations

from mixed_traffic.benchmark.sandbox import Limits, SandboxPool, SandboxUnavailable, Task
from mixed_traffic.benchmark.submission import Submission, SubmissionError
from mixed_traffic.common.jobs import RayUnavailable, run_jobs

__all__ = ["RayUnavailable", "run_on_ray"]


def _run_one(submission: Submission, task: Task, limits: Limits, sandboxed: bool = True) -> tuple[str, object]:
    try:
        with SandboxPool(submission, 1, limits, sandboxed) as pool:
            return "ok", pool.run([task])[0]
    except (SubmissionError, SandboxUnavailable) as error:
        return "error", str(error)


def run_on_ray(
    submission: Submission, tasks: list[Task], limits: Limits, address, on_record, sandboxed: bool = True
) -> list[list[dict]]:
    def done(_, result) -> None:
        status, payload = result
        if status == "error":
            raise SubmissionError(payload)  # run_jobs cancels the other tasks
        for record in payload:
            on_record(record)

    jobs = [(submission, task, limits, sandboxed) for task in tasks]
    results = run_jobs(_run_one, jobs, ray_address=address or True, on_done=done)
    return [payload for _, payload in results]
