"""``mixed-traffic submission new | check``: a submission folder to start from, and its check.

mixed-traffic submission new NAME [--into FOLDER]     # FOLDER/NAME: policy.py, submission.toml, README.md
mixed-traffic submission check NAME|FOLDER [--scenario NAME] [--unsandboxed]
"""

from __future__ import annotations

import string
from importlib import resources
from pathlib import Path

from mixed_traffic.cli import CommandError

TEMPLATE = ("policy.py", "submission.toml", "README.md")  # files of templates/submission/, ${name} filled in


def cmd_new(args) -> int:
    from mixed_traffic.benchmark.submission import name_problem

    if name_problem(args.name):
        raise CommandError(name_problem(args.name))
    if not Path(args.into).is_dir():
        raise CommandError(f"--into {args.into}: no such folder")
    folder = Path(args.into) / args.name
    if folder.exists():
        raise CommandError(f"{folder} already exists; choose another name or --into folder")
    folder.mkdir()
    source = resources.files("mixed_traffic.commands").joinpath("templates", "submission")
    for name in TEMPLATE:
        text = source.joinpath(name).read_text(encoding="utf-8")
        (folder / name).write_text(string.Template(text).safe_substitute(name=args.name), encoding="utf-8")
    print(f"{folder}: {', '.join(TEMPLATE)}; edit policy.py, then: mixed-traffic submission check {folder}")
    return 0


def cmd_check(args) -> int:
    """Load the submission as evaluate does, then play one episode of one scenario of the suite."""
    from mixed_traffic.benchmark import Limits, SubmissionError, SuiteError, evaluate, get_suite, load_submission
    from mixed_traffic.benchmark.sandbox import sandbox_problem
    from mixed_traffic.benchmark.submission import find_submission
    from mixed_traffic.benchmark.suite import CURRENT
    from mixed_traffic.commands.evaluate import submissions_root

    try:
        submission = load_submission(find_submission(args.submission, submissions_root(None)))
        suite = get_suite(CURRENT)
        suite.scenario(args.scenario)
    except (SubmissionError, SuiteError) as error:
        raise CommandError(str(error)) from None
    agent = submission.learner or submission.entry_point
    print(f"{submission.name}: submission.toml is valid ({agent}); playing one episode of {args.scenario}")
    if not args.unsandboxed and sandbox_problem():
        raise CommandError(f"cannot sandbox the policy: {sandbox_problem()}; or pass --unsandboxed")
    try:
        results, _ = evaluate(
            submission,
            suite,
            scenarios=[args.scenario],
            episodes=1,
            limits=Limits(episode_seconds=args.episode_timeout),
            sandboxed=not args.unsandboxed,
        )
    except SubmissionError as error:
        raise CommandError(str(error)) from None
    records = results["scenarios"][args.scenario]["episode_records"]
    print(
        f"{submission.name}: ok, it plays: {args.scenario}'s first episode ended {records['outcome'][0]}, "
        f"driving score {records['score'][0]:.3f}, progress {records['progress'][0]:.0%}, "
        f"{records['steps'][0]} decisions"
    )
    return 0


def register(commands) -> None:
    from mixed_traffic.commands.values import POSITIVE

    group = commands.add_parser("submission", help="start a submission from a template, and check it")
    sub = group.add_subparsers(dest="submission_command", required=True, metavar="ACTION")

    p = sub.add_parser(
        "new",
        help="write a submission folder: a commented policy, submission.toml, a README with the contract",
    )
    p.add_argument("name", help="the submission's name, also its folder's: ASCII letters, digits and '-'")
    p.add_argument("--into", default=".", metavar="FOLDER", help="where to make the folder (default: here)")
    p.set_defaults(func=cmd_new)

    p = sub.add_parser("check", help="validate a submission and play one episode with it, as evaluate would")
    p.add_argument("submission", help="a submission's folder, or a name under leaderboard/submissions")
    p.add_argument("--scenario", default="paper-two-lane", help="the suite's scenario to play (default: %(default)s)")
    p.add_argument("--episode-timeout", type=POSITIVE, default=120.0, help="[s] wall clock allowed (default: 120)")
    p.add_argument("--unsandboxed", action="store_true", help="run the policy without bubblewrap")
    p.set_defaults(func=cmd_check)
