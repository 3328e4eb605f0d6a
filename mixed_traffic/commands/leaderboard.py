"""``mixed-traffic leaderboard build | verify``: the board from the stored results, and their check."""

from __future__ import annotations

import os
import sys

from mixed_traffic.cli import CommandError


def cmd_build(args) -> int:
    from mixed_traffic.leaderboard import build

    board = build(args.root)
    for line in board.skipped:
        print(f"skipped {line}", file=sys.stderr)
    print(f"{len(board.entries)} submissions on the board: {args.root}/README.md, {args.root}/index.html")
    return 0


def cmd_verify(args) -> int:
    from tqdm import tqdm

    from mixed_traffic.benchmark import SubmissionError
    from mixed_traffic.leaderboard import stored_results, verify_one

    try:
        paths = stored_results(args.root, args.names, args.track)
    except SubmissionError as error:
        raise CommandError(str(error)) from None
    if not paths:
        raise CommandError(f"no {args.track + ' ' if args.track else ''}results to verify in {args.root}/results")
    failed = 0
    for path in paths:
        bar = tqdm(desc=path.stem, unit="episode", dynamic_ncols=True, disable=args.no_progress, file=sys.stderr)

        def progress(done, total, bar=bar):
            bar.total = total
            bar.update(done - bar.n)

        try:
            problem = verify_one(path, args.root, workers=args.workers, progress=progress)
        finally:
            bar.close()
        if problem:
            failed += 1
            print(f"mixed-traffic: error: {path.name}: {problem}", file=sys.stderr)
        else:
            print(f"{path.name}: reproduced exactly")
    return 2 if failed else 0


def register(subparsers) -> None:
    p = subparsers.add_parser("leaderboard", help="build the leaderboard, or verify its stored results")
    commands = p.add_subparsers(dest="leaderboard_command", required=True, metavar="ACTION")
    b = commands.add_parser("build", help="results/*.json -> README.md and index.html")
    b.add_argument("--root", default="leaderboard", help="the leaderboard folder (default: leaderboard)")
    b.set_defaults(func=cmd_build)
    v = commands.add_parser("verify", help="re-evaluate submissions; fail where stored results differ")
    v.add_argument("names", nargs="*", help="submission names (default: every stored result)")
    v.add_argument("--root", default="leaderboard", help="the leaderboard folder (default: leaderboard)")
    v.add_argument(
        "--track",
        choices=("deployment", "training"),
        help="only this track's results (default: both; the training track retrains, as long as a reproduction)",
    )
    v.add_argument("--workers", type=int, default=os.cpu_count() or 1, help="worker processes (default: the cores)")
    v.add_argument("--no-progress", action="store_true", help="no progress bar")
    v.set_defaults(func=cmd_verify)
