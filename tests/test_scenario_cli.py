import json
import tomllib
from pathlib import Path

import numpy as np
import pytest

import mixed_traffic
from mixed_traffic.cli import main
from mixed_traffic.scenarios import builtin_folder, builtin_names, load_scenario

ROOT = Path(__file__).resolve().parents[1]


def test_list_names_every_builtin_with_its_description(capsys):
    assert main(["scenarios", "list", "--json"]) == 0
    entries = json.loads(capsys.readouterr().out)
    assert [e["name"] for e in entries] == builtin_names()
    assert all(e["description"] for e in entries)
    assert main(["scenarios", "list"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert len(lines) == len(entries) and lines[0].split()[0] == entries[0]["name"]


def test_validate_passes_the_library_and_reports_every_problem_of_a_bad_file(capsys, write_scenario):
    files = [str(builtin_folder() / f"{name}.toml") for name in builtin_names()]
    assert main(["scenarios", "validate", *files]) == 0
    assert capsys.readouterr().out.count(": ok (") == len(files)
    bad = write_scenario('schema = 2\nname = "b"\n[road]\nlength = -1.0\nlanes = 2\n[ego]\nlane = 0\nx = 1.0\n')
    assert main(["scenarios", "validate", files[0], bad]) == 1
    err = capsys.readouterr().err.splitlines()
    assert err[0].startswith(f"{bad}: road.length: got -1.0, expected a number > 0 and <= 100000 (m)")
    assert err[0].endswith("(line 4)")
    assert any(line.startswith(f"{bad}: ego.speed: missing") for line in err)
    assert err[-1] == "1 of 2 files have problems"


def test_show_prints_the_seeded_draw_as_a_file_that_loads_to_the_same_episode(capsys, tmp_path):
    assert main(["scenarios", "show", "paper-random", "--seed", "4"]) == 0
    path = tmp_path / "shown.toml"
    path.write_text(capsys.readouterr().out)
    env = mixed_traffic.parallel_env("paper-random")
    env.reset(seed=4)
    assert load_scenario(path) == env.scenario
    assert main(["scenarios", "show", "dense-highway", "--json"]) == 0
    shown = json.loads(capsys.readouterr().out)
    assert len(shown["mvs"]) == 24 and shown["inflow"][0]["speed"] == {"uniform": [20.0, 22.0]}


def test_show_of_a_fixed_scenario_is_its_file_with_the_defaults(capsys):
    assert main(["scenarios", "show", "paper-two-lane"]) == 0
    shown = tomllib.loads(capsys.readouterr().out)
    assert shown["reward"]["w_s"] == 2000.0 and shown["mvs"][0]["name"] == "green"
    assert shown["episode"]["dt"] == 0.1 and shown["road"]["lane_width"] == 3.5


def test_render_writes_a_png_of_the_start_and_a_gif_of_an_episode(tmp_path, capsys):
    from PIL import Image

    png, gif = tmp_path / "start.png", tmp_path / "run.gif"
    assert main(["scenarios", "render", "lane-drop", "--out", str(png), "--seed", "2"]) == 0
    assert main(["scenarios", "render", "paper-two-lane", "--out", str(gif), "--max-steps", "12"]) == 0
    picture = np.asarray(Image.open(png).convert("RGB"))
    assert picture.shape[1] == 960 and len(np.unique(picture.reshape(-1, 3), axis=0)) > 3
    assert main(["scenarios", "render", "lane-drop", "--out", str(png), "--view", "ego"]) == 0
    strip = np.asarray(Image.open(png)).shape[0]
    assert picture.shape[0] == 5 * strip  # the whole 500 m road: five strips of 120 m
    animation = Image.open(gif)
    assert animation.n_frames == 13
    assert "13 frames" in capsys.readouterr().out


def test_render_refuses_other_formats_in_one_line(capsys, tmp_path):
    assert main(["scenarios", "render", "paper-two-lane", "--out", str(tmp_path / "x.mp4")]) == 2
    assert len(capsys.readouterr().err.strip().splitlines()) == 1


def test_schema_prints_a_json_schema(capsys):
    assert main(["scenarios", "schema"]) == 0
    schema = json.loads(capsys.readouterr().out)
    assert set(schema["required"]) == {"schema", "name", "road", "ego"}


@pytest.mark.parametrize("folder", ["mixed_traffic/scenarios", "scenarios/profiles"])
def test_the_package_ships_the_scenario_code_and_the_profiles(folder):
    config = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    if folder == "mixed_traffic/scenarios":
        assert "mixed_traffic.scenarios" in config["packages"]
    else:
        assert "profiles/*.toml" in config["package-data"]["mixed_traffic._scenarios"]
        assert {"cautious.toml", "average.toml", "aggressive.toml"} <= {p.name for p in (ROOT / folder).iterdir()}
