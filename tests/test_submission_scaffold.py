"""``mixed-traffic submission new | check``, and the walk-through of docs/benchmark.md run as written."""

import json
import re
import shlex
from pathlib import Path

import pytest

from mixed_traffic.benchmark.sandbox import sandbox_problem
from mixed_traffic.benchmark.submission import load_submission
from mixed_traffic.cli import main

ROOT = Path(__file__).resolve().parents[1]
UNSANDBOXED = ["--unsandboxed"] if sandbox_problem() else []  # as the walk-through says where bwrap cannot run


def walk_through() -> list[list[str]]:
    """The command lines of docs/benchmark.md's "Your first submission", comments left out."""
    text = (ROOT / "docs" / "benchmark.md").read_text(encoding="utf-8")
    section = text.split("## Your first submission", 1)[1].split("\n## ", 1)[0]
    (block,) = re.findall(r"```bash\n(.*?)```", section, re.DOTALL)
    return [shlex.split(line, comments=True) for line in block.splitlines() if line.strip()]


def test_the_walk_through_runs_as_written(tmp_path, monkeypatch, capsys):
    # guards: a newcomer had to read the source to write a submission: no scaffold, no check
    monkeypatch.chdir(tmp_path)
    new, check, evaluate = walk_through()
    assert new[:3] == ["mixed-traffic", "submission", "new"] and check[:3] == ["mixed-traffic", "submission", "check"]
    assert main(new[1:]) == 0
    folder = tmp_path / new[3]
    assert sorted(p.name for p in folder.iterdir()) == ["README.md", "policy.py", "submission.toml"]
    submission = load_submission(folder)
    assert submission.name == new[3] and submission.entry_point == "policy:Policy"
    capsys.readouterr()

    assert main([*check[1:], *UNSANDBOXED]) == 0
    out = capsys.readouterr().out
    assert "submission.toml is valid" in out and "ok, it plays" in out

    assert evaluate[:2] == ["mixed-traffic", "evaluate"]
    assert main([*evaluate[1:], *UNSANDBOXED]) == 0
    results = json.loads((tmp_path / evaluate[evaluate.index("--out") + 1]).read_text())
    assert results["submission"]["name"] == new[3] and results["overall"]["episodes"] == 5
    assert "overall" in capsys.readouterr().out  # the summary table


def test_the_readme_states_the_contract(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(["submission", "new", "contract"]) == 0
    readme = (tmp_path / "contract" / "README.md").read_text()
    assert "# contract" in readme and "${name}" not in readme
    for promise in ("Policy(scenario, seed=S, **options)", "3 * lateral + longitudinal", "lanes[0]", "bubblewrap"):
        assert promise in readme


def test_check_fails_a_policy_that_answers_an_invalid_action_in_one_line(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert main(["submission", "new", "broken"]) == 0
    policy = tmp_path / "broken" / "policy.py"
    policy.write_text(policy.read_text().replace("return action_index(KEEP, longitudinal)", "return 42"))
    capsys.readouterr()
    assert main(["submission", "check", "broken", *UNSANDBOXED]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "paper-two-lane" in err[0] and "42" in err[0]


@pytest.mark.parametrize(
    "argv, message",
    [
        (["submission", "new", "two words"], "a submission's name is 1 to 64 ASCII letters"),
        (["submission", "new", "taken"], "already exists"),
        (["submission", "new", "x", "--into", "nowhere"], "--into nowhere: no such folder"),
        (["submission", "check", "nobody"], "no submission 'nobody'"),
        (["submission", "check", "taken", "--scenario", "nowhere"], "nowhere"),
    ],
)
def test_bad_input_is_one_line(tmp_path, monkeypatch, capsys, argv, message):
    monkeypatch.chdir(tmp_path)
    assert main(["submission", "new", "taken"]) == 0
    capsys.readouterr()
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0]


def test_baseline_names_resolve_from_any_folder(tmp_path, monkeypatch):
    # guards: evaluate cruise failed outside the repository's root (--submissions was relative)
    from mixed_traffic.commands.evaluate import submissions_root

    monkeypatch.chdir(tmp_path)
    assert (submissions_root(None) / "cruise" / "submission.toml").is_file()
    assert submissions_root("elsewhere") == Path("elsewhere")
    (tmp_path / "leaderboard" / "submissions").mkdir(parents=True)  # a checkout's own folder comes first
    assert submissions_root(None) == Path("leaderboard", "submissions")


def test_baseline_names_resolve_from_a_plain_install_in_the_checkouts_venv(tmp_path, monkeypatch):
    # guards: after the README's quick start (a plain install into the checkout's .venv) the package
    # lies in site-packages, away from the repository's leaderboard/submissions
    import sys

    import mixed_traffic
    from mixed_traffic.commands.evaluate import submissions_root

    checkout = Path(__file__).resolve().parents[1]
    site = tmp_path / "venv" / "lib" / "python3.11" / "site-packages" / "mixed_traffic" / "__init__.py"
    monkeypatch.setattr(mixed_traffic, "__file__", str(site))
    monkeypatch.setattr(sys, "prefix", str(checkout / ".venv"))
    monkeypatch.chdir(tmp_path)
    assert submissions_root(None) == checkout / "leaderboard" / "submissions"
