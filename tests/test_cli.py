import json
import subprocess
import sys
import zipfile
from pathlib import Path

from mixed_traffic.cli import main


def test_run_prints_one_outcome_per_episode(capsys):
    assert main(["run", "--episodes", "3", "--seed", "5", "--json"]) == 0
    records = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    assert [r["seed"] for r in records] == [5, 6, 7]
    for r in records:
        assert r["outcome"] in {"off-road", "reached the end", "time limit"} or r["outcome"].startswith("collision")
        assert r["decisions"] > 0


def test_cruise_reaches_the_end(capsys):
    assert main(["run", "--episodes", "1", "--policy", "cruise"]) == 0
    assert "reached the end" in capsys.readouterr().out


def test_unknown_scenario_is_one_clear_line(capsys):
    assert main(["run", "--scenario", "nope"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "unknown scenario 'nope'" in err[0]


def test_help_lists_the_commands():
    out = subprocess.run([sys.executable, "-m", "mixed_traffic.cli", "--help"], capture_output=True, text=True)
    assert out.returncode == 0 and "run" in out.stdout


def test_wheel_ships_the_builtin_scenarios(tmp_path):
    subprocess.run(
        [sys.executable, "-m", "pip", "wheel", ".", "--no-deps", "--no-build-isolation", "-q", "-w", str(tmp_path)],
        check=True,
        capture_output=True,
    )
    (wheel,) = tmp_path.glob("mixed_traffic-*.whl")
    names = zipfile.ZipFile(wheel).namelist()
    assert "mixed_traffic/_scenarios/paper-two-lane.toml" in names
    for template in ("policy.py", "submission.toml", "README.md"):  # what `submission new` writes
        assert f"mixed_traffic/commands/templates/submission/{template}" in names
    # every module of the package, the baselines under the package's own name and nothing else at the top
    root = Path(__file__).resolve().parents[1]
    modules = {p.relative_to(root).as_posix() for p in (root / "mixed_traffic").rglob("*.py")}
    modules |= {f"mixed_traffic/agents/{p.name}" for p in (root / "agents").glob("*.py")}
    assert modules <= set(names), sorted(modules - set(names))
    assert {name.split("/")[0] for name in names if "/" in name} <= {
        "mixed_traffic",
        *{n.split("/")[0] for n in names if ".dist-info/" in n},
    }
