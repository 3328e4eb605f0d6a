"""Every subcommand answers bad arguments with one line on stderr, exit 2, no usage block and no
traceback: an unknown flag, a wrong type and an out-of-range value for each numeric option.

The subcommands and their options are read from the parser, so a new command or option is
walked without this file changing."""

import argparse
import subprocess
import sys

import pytest

from mixed_traffic.cli import build_parser, main
from mixed_traffic.commands.values import Real, Whole


def leaves(parser: argparse.ArgumentParser, path: tuple[str, ...] = ()):
    """(command words, parser) of every runnable subcommand."""
    groups = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    if not groups:
        yield path, parser
        return
    for name, sub in groups[0].choices.items():
        yield from leaves(sub, (*path, name))


def required_args(parser: argparse.ArgumentParser) -> list[str]:
    """Placeholder values for the required positionals and options, so that only the bad one fails."""
    args = []
    for action in parser._actions:
        if action.option_strings and action.required:
            args += [action.option_strings[0], "placeholder"]
        elif not action.option_strings and not isinstance(action, argparse._SubParsersAction):
            args.append("placeholder")
    return args


LEAVES = list(leaves(build_parser()))
NUMERIC = [
    (path, action) for path, parser in LEAVES for action in parser._actions if isinstance(action.type, (Whole, Real))
]


def one_line_refusal(capsys, argv: list[str]) -> str:
    assert main(argv) == 2, argv
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1, (argv, captured.err)
    assert "usage:" not in captured.err and "Traceback" not in captured.err
    return lines[0]


def test_the_walk_covers_every_command():
    names = {" ".join(path) for path, _ in LEAVES}
    assert {"run", "train", "evaluate", "drive", "submission new", "submission check", "leaderboard verify"} <= names
    assert len(NUMERIC) >= 20


@pytest.mark.parametrize("path, parser", LEAVES, ids=[" ".join(p) for p, _ in LEAVES])
def test_an_unknown_flag_is_one_line_naming_the_flag_and_the_options(capsys, path, parser):
    # guards: argparse's unrecognized-argument error came from the top level, with its usage
    line = one_line_refusal(capsys, [*path, *required_args(parser), "--no-such-flag", "3"])
    assert line.startswith(f"mixed-traffic {' '.join(path)}: error: unrecognized arguments: --no-such-flag 3")
    assert f"see mixed-traffic {' '.join(path)} --help" in line


@pytest.mark.parametrize("path, action", NUMERIC, ids=[f"{' '.join(p)} {a.dest}" for p, a in NUMERIC])
def test_a_wrong_type_and_an_out_of_range_value_are_one_line_naming_the_range(capsys, path, action):
    # guards: type=int let "-3" through and answered "three" with the whole usage block
    parser = dict(LEAVES)[path]
    flag = action.option_strings[0]
    too_low = action.type.minimum if isinstance(action.type, Real) and action.type.strict else action.type.minimum - 1
    for value in ("three", str(too_low)):
        line = one_line_refusal(capsys, [*path, *required_args(parser), flag, value])
        assert f"argument {flag}" in line and "must be a" in line and f"got {value!r}" in line


@pytest.mark.parametrize("real", [Real(0.0), Real(0.0, strict=True)])
def test_reals_refuse_what_is_not_a_finite_number(real):
    for text in ("nan", "inf", "-inf", "1e400"):
        with pytest.raises(argparse.ArgumentTypeError):
            real(text)
    assert real("0.5") == 0.5


def test_a_close_miss_is_named(capsys):
    line = one_line_refusal(capsys, ["run", "--episdes", "3"])
    assert "did you mean --episodes?" in line and "--scenario" in line


def test_a_missing_scenario_file_is_bad_input(capsys, tmp_path):
    # guards: validate answered a file that is not there with two lines and exit 1
    line = one_line_refusal(capsys, ["scenarios", "validate", str(tmp_path / "nothere.toml")])
    assert "nothere.toml' does not exist" in line


@pytest.mark.parametrize(
    "argv",
    [
        ["scenarios", "validate", "nothere.toml"],
        ["run", "--episdes", "3"],
        ["run", "--episodes", "three"],
        ["train", "--epochs", "-3"],
        ["evaluate", "cruise", "--workers", "zero"],
    ],
)
def test_the_installed_command_answers_in_one_line(tmp_path, argv):
    out = subprocess.run(
        [sys.executable, "-m", "mixed_traffic.cli", *argv], capture_output=True, text=True, cwd=tmp_path, timeout=120
    )
    assert out.returncode == 2 and len(out.stderr.strip().splitlines()) == 1, out.stderr
    assert out.stdout == ""
