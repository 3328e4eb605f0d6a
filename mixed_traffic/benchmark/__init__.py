"""The benchmark: versioned suites, submissions, sandboxed parallel evaluation, scoring.

    from mixed_traffic.benchmark import evaluate, get_suite, load_submission
    results, timing = evaluate(load_submission("leaderboard/submissions/cruise"), get_suite("v1"), workers=2)

The protocol is written down in ``docs/benchmark.md``.
"""

from mixed_traffic.benchmark.results import read_results, timing_path, write_results
from mixed_traffic.benchmark.runner import TRACKS, evaluate
from mixed_traffic.benchmark.sandbox import Limits
from mixed_traffic.benchmark.scoring import RANKING_RULE, rank_key
from mixed_traffic.benchmark.submission import Submission, SubmissionError, find_submission, load_submission
from mixed_traffic.benchmark.suite import SUITES, Suite, SuiteError, get_suite

__all__ = [
    "RANKING_RULE",
    "SUITES",
    "TRACKS",
    "Limits",
    "Submission",
    "SubmissionError",
    "Suite",
    "SuiteError",
    "evaluate",
    "find_submission",
    "get_suite",
    "load_submission",
    "rank_key",
    "read_results",
    "timing_path",
    "write_results",
]
