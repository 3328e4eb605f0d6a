import time

import pytest

from mixed_traffic.common.jobs import RayUnavailable, run_jobs


def slow_square(x, delay):
    time.sleep(delay)
    return x * x


def fails_on_three(x):
    if x == 3:
        raise ValueError("three")
    return x


def test_results_come_back_in_job_order_whatever_order_they_finish_in():
    finished = []
    jobs = [(1, 0.3), (2, 0.0), (3, 0.1)]
    assert run_jobs(slow_square, jobs, workers=3, on_done=lambda i, r: finished.append(i)) == [1, 4, 9]
    assert sorted(finished) == [0, 1, 2] and finished[-1] == 0  # the slow first job came back last


def test_the_first_failing_job_raises_its_error():
    with pytest.raises(ValueError, match="three"):
        run_jobs(fails_on_three, [(1,), (3,), (4,)], workers=2)


def test_ray_without_ray_installed_is_a_clear_error(monkeypatch):
    import sys

    monkeypatch.setitem(sys.modules, "ray", None)
    with pytest.raises(RayUnavailable, match=r"mixed-traffic\[ray\]"):
        run_jobs(slow_square, [(1, 0.0)], ray_address=True)
