import json

import pytest

from mixed_traffic.benchmark.suite import CURRENT
from mixed_traffic.cli import main


def evaluate(submissions, tmp_path, *names, extra=()):
    out = tmp_path / ("out" if len(names) > 1 else "results.json")
    argv = ["evaluate", *names, "--submissions", str(submissions), "--scenarios", "paper-two-lane"]
    return main([*argv, "--episodes", "2", "--workers", "1", "--no-progress", "--out", str(out), *extra]), out


def one_error_line(capsys) -> str:
    lines = [line for line in capsys.readouterr().err.splitlines() if line.startswith("mixed-traffic: error:")]
    assert len(lines) == 1
    return lines[0]


def test_a_good_submission_writes_results_and_timing_apart(submissions, tmp_path):
    code, out = evaluate(submissions, tmp_path, "cruise")
    assert code == 0
    results = json.loads(out.read_text())
    assert results["submission"]["name"] == "cruise" and results["suite"] == CURRENT  # the current suite
    assert "failure_ratio" in results["overall"]
    assert "wall_seconds" in json.loads((tmp_path / "results.timing.json").read_text())
    assert not list(tmp_path.glob(".*.tmp"))


def test_a_folder_gets_each_suites_results_under_the_leaderboards_names(submissions, tmp_path):
    for suite in ("v1", "v2"):
        assert evaluate(submissions, tmp_path, "cruise", "random", extra=("--suite", suite))[0] == 0
    names = sorted(p.name for p in (tmp_path / "out").iterdir())
    assert names == [f"{n}{s}{t}.json" for n in ("cruise", "random") for s in ("", ".v2") for t in ("", ".timing")]
    assert json.loads((tmp_path / "out" / "random.json").read_text())["suite"] == "v1"


def test_an_unknown_suite_is_one_line(submissions, tmp_path, capsys):
    assert evaluate(submissions, tmp_path, "cruise", extra=("--suite", "v9"))[0] == 2
    assert "unknown suite 'v9'; suites: v1, v2" in one_error_line(capsys)


@pytest.mark.parametrize(
    "name, message",
    [("nobody", "no submission 'nobody'"), ("raises", "the policy broke"), ("invalid", "returned 42")],
)
def test_a_failing_submission_exits_2_with_one_line(submissions, tmp_path, capsys, name, message):
    code, out = evaluate(submissions, tmp_path, name)
    assert code == 2 and message in one_error_line(capsys) and not out.exists()


def test_a_malformed_toml_and_a_missing_checkpoint_are_one_line_each(submissions, tmp_path, capsys):
    (submissions / "cruise" / "submission.toml").write_text("name = [")
    assert evaluate(submissions, tmp_path, "cruise")[0] == 2
    assert "not valid TOML" in one_error_line(capsys)
    missing = 'name = "c"\n[agent]\nlearner = "ddqn"\ncheckpoint = "m.pt"\n'
    (submissions / "cruise" / "submission.toml").write_text(missing)
    assert evaluate(submissions, tmp_path, "cruise")[0] == 2
    assert "checkpoint 'm.pt' is missing" in one_error_line(capsys)


def test_a_batch_goes_on_past_a_failed_submission(submissions, tmp_path, capsys):
    code, out = evaluate(submissions, tmp_path, "raises", "steady", "nobody")
    assert code == 2
    errors = [line for line in capsys.readouterr().err.splitlines() if line.startswith("mixed-traffic: error:")]
    assert len(errors) == 2
    assert sorted(p.name for p in out.glob("*.json")) == [f"steady.{CURRENT}.json", f"steady.{CURRENT}.timing.json"]


def test_ray_without_ray_installed_is_a_clear_error(submissions, tmp_path, capsys, monkeypatch):
    import sys

    monkeypatch.setitem(sys.modules, "ray", None)  # import ray -> ImportError
    code, _ = evaluate(submissions, tmp_path, "cruise", extra=("--ray",))
    assert code == 2 and "mixed-traffic[ray]" in one_error_line(capsys)
