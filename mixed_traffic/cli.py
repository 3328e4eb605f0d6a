"""The ``mixed-traffic`` command line: each command lives in ``mixed_traffic/commands/``."""

from __future__ import annotations

import argparse
import difflib
import importlib
import sys
from typing import NoReturn

import mixed_traffic

# Modules of mixed_traffic.commands, in the order --help lists them.
COMMANDS = ["run", "train", "drivers", "drive", "scenarios", "evaluate", "leaderboard", "submission"]


class Parser(argparse.ArgumentParser):
    """argparse's parser, whose errors are one line (no usage block): what was wrong, and where the
    command's options are listed. Subcommands' parsers are of this class too."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: error: {message}; see {self.prog} --help\n")

    def unrecognized(self, extra: list[str]) -> NoReturn:
        """Refuse arguments that none of this command's options or positionals takes."""
        options = [s for action in self._actions for s in action.option_strings if s.startswith("--")]
        flags = [word.split("=")[0] for word in extra if word.startswith("-")]
        near = difflib.get_close_matches(flags[0], options, n=1, cutoff=0.75) if flags else []
        hint = f" (did you mean {near[0]}?)" if near else ""
        allowed = f"; its options: {', '.join(o for o in options if o != '--help')}" if options else ""
        self.error(f"unrecognized arguments: {' '.join(extra)}{hint}{allowed}")


def build_parser() -> Parser:
    parser = Parser(
        prog="mixed-traffic",
        description="RL in mixed traffic: a pymunk world where every human-driven vehicle is a regret-model agent.",
    )
    parser.add_argument("--version", action="version", version=f"mixed-traffic {mixed_traffic.__version__}")
    commands = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name in COMMANDS:
        importlib.import_module(f"mixed_traffic.commands.{name}").register(commands)
    return parser


def chosen_parser(parser: argparse.ArgumentParser, args: argparse.Namespace) -> argparse.ArgumentParser:
    """The (sub)command's own parser that ``args`` were read by: the last one down the subcommands."""
    while True:
        group = next((a for a in parser._actions if isinstance(a, argparse._SubParsersAction)), None)
        if group is None or getattr(args, group.dest, None) is None:
            return parser
        parser = group.choices[getattr(args, group.dest)]


class CommandError(Exception):
    """A failure to report as one line on stderr with a non-zero exit, not a traceback."""


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    try:
        args, extra = parser.parse_known_args(argv)
        if extra:  # reported by the subcommand, with its options, not by the top level
            chosen_parser(parser, args).unrecognized(extra)
    except SystemExit as stop:  # a bad argument, --help or --version: its code, as a value to tests too
        return stop.code or 0
    try:
        return args.func(args)
    except (mixed_traffic.ScenarioError, CommandError) as error:
        print(f"mixed-traffic: error: {error}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # python -m mixed_traffic.cli: the commands raise the imported module's errors
    from mixed_traffic.cli import main as installed_main

    sys.exit(installed_main())
