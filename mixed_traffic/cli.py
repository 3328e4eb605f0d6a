"""The ``mixed-traffic`` command line: each command lives in ``mixed_traffic/commands/``."""

from __future__ import annotations

import argparse
import importlib
import sys

import mixed_traffic

# Modules of mixed_traffic.commands, in the order --help lists them.
COMMANDS = ["run", "train", "drivers", "drive", "scenarios", "evaluate", "leaderboard"]


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="mixed-traffic",
        description="RL in mixed traffic: a pymunk world where every human-driven vehicle is a regret-model agent.",
    )
    parser.add_argument("--version", action="version", version=f"mixed-traffic {mixed_traffic.__version__}")
    commands = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name in COMMANDS:
        importlib.import_module(f"mixed_traffic.commands.{name}").register(commands)
    return parser


class CommandError(Exception):
    """A failure to report as one line on stderr with a non-zero exit, not a traceback."""


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except (mixed_traffic.ScenarioError, CommandError) as error:
        print(f"mixed-traffic: error: {error}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # python -m mixed_traffic.cli: the commands raise the imported module's errors
    from mixed_traffic.cli import main as installed_main

    sys.exit(installed_main())
