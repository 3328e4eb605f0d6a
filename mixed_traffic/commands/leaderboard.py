"""``mixed-traffic leaderboard build | verify | hash``: the board from the stored results, their check,
and the hash of a submission's files."""

from __future__ import annotations

import os
import sys
from pathlib import Path

from mixed_traffic.cli import CommandError
from mixed_traffic.commands.values import COUNT


def cmd_build(args) -> int:
    from mixed_traffic.benchmark.leaderboard import Refused, build

    try:
        board = build(args.root)
    except Refused as refused:
        for line in refused.problems:
            print(f"mixed-traffic: error: {line}", file=sys.stderr)
        count = len(refused.problems)
        print(f"mixed-traffic: error: {count} results file(s) refused, nothing written", file=sys.stderr)
        return 2
    for line in board.skipped:
        print(f"skipped {line}", file=sys.stderr)
    tables = "; ".join(
        f"suite {b.suite} {'held-out' if b.held_out else 'public'} seeds: {len(b.entries)}"
        for b in (board, *board.others)
    )
    print(f"submissions on the board ({tables}): {args.root}/README.md, {args.root}/index.html")
    return 0


def cmd_new_key(args) -> int:
    """Write a fresh seed key for a round; print its commitment for rounds.toml."""
    from mixed_traffic.benchmark.seeds import SeedKeyError, new_key_file

    try:
        key = new_key_file(args.file)
    except SeedKeyError as error:
        raise CommandError(str(error)) from None
    print(f"{args.file}: a new seed key; its commitment (key_sha256 in rounds.toml): {key.sha256}")
    return 0


def cmd_verify(args) -> int:
    from tqdm import tqdm

    from mixed_traffic.benchmark import SubmissionError
    from mixed_traffic.benchmark.leaderboard import stored_results, verify_one
    from mixed_traffic.commands.evaluate import read_seed_key

    key = read_seed_key(args.seed_key, evaluating=False)

    try:
        paths = stored_results(args.root, args.names, args.track)
    except SubmissionError as error:
        raise CommandError(str(error)) from None
    if not paths:
        raise CommandError(f"no {args.track + ' ' if args.track else ''}results to verify in {args.root}/results")
    for line in _lock_lines():
        print(line, file=sys.stderr if line.startswith("mixed-traffic: warning") else sys.stdout)
    failed = 0
    for path in paths:
        _warn_about_lock(path)
        bar = tqdm(desc=path.stem, unit="episode", dynamic_ncols=True, disable=args.no_progress, file=sys.stderr)

        def progress(done, total, bar=bar):
            bar.total = total
            bar.update(done - bar.n)

        try:
            problem = verify_one(path, args.root, workers=args.workers, progress=progress, seed_key=key)
        finally:
            bar.close()
        if problem:
            failed += 1
            print(f"mixed-traffic: error: {path.name}: {problem}", file=sys.stderr)
        else:
            print(f"{path.name}: reproduced exactly")
    return 2 if failed else 0


def _lock_lines() -> list[str]:
    """Which lock verify runs under, and a warning where the installed versions differ from it."""
    from mixed_traffic.common import provenance

    lock = provenance.lock_sha256()
    if lock is None:
        return ["mixed-traffic: warning: no lock (requirements/lock.txt) in this install: versions unchecked"]
    lines = [f"verifying under the lock requirements/lock.txt (sha256 {lock[:12]})"]
    differences = provenance.lock_differences()
    if differences:
        named = ", ".join(f"{n} {d['installed']} (lock: {d['locked']})" for n, d in differences.items())
        lines.append(f"mixed-traffic: warning: installed versions differ from the lock: {named}; results may differ")
    return lines


def _warn_about_lock(path: Path) -> None:
    """Warn where a results file was made under another lock than the one installed."""
    import json

    from mixed_traffic.common import provenance

    try:
        recorded = json.loads(path.read_text(encoding="utf-8")).get("environment", {}).get("lock_sha256")
    except (OSError, ValueError, AttributeError):
        return  # verify_one says what is wrong with the file
    if recorded is None:
        print(f"mixed-traffic: warning: {path.name} records no lock (made before results recorded it)", file=sys.stderr)
    elif recorded != provenance.lock_sha256():
        print(
            f"mixed-traffic: warning: {path.name} was made under another lock (sha256 {recorded[:12]})", file=sys.stderr
        )


def cmd_hash(args) -> int:
    """Print the hash of submissions' files; with ``--write``, record it in their results files that
    lack it (results written before results recorded it). A file whose hash differs is never rewritten."""
    from mixed_traffic.benchmark import SubmissionError, read_results, write_results
    from mixed_traffic.benchmark.leaderboard import claimed_name, stored_results
    from mixed_traffic.benchmark.results import ResultsError
    from mixed_traffic.benchmark.submission import load_submission

    root = Path(args.root)
    try:
        names = args.names or sorted({claimed_name(p) for p in stored_results(root)})
        hashes = {name: load_submission(root / "submissions" / name).files_sha256 for name in names}
        paths = stored_results(root, names) if args.write else []
    except SubmissionError as error:
        raise CommandError(str(error)) from None
    for name, sha in hashes.items():
        print(f"{sha}  {name}")
    failed = 0
    for path in paths:
        try:
            data = read_results(path)
            submission = data["submission"]
            stored = submission.get("files_sha256")
            name = submission["name"]
        except (OSError, ValueError, ResultsError, KeyError, TypeError, AttributeError) as error:
            print(f"mixed-traffic: error: {path.name}: unreadable ({error})", file=sys.stderr)
            failed += 1
            continue
        if name != claimed_name(path) or name not in hashes:
            print(f"mixed-traffic: error: {path.name}: holds results of {name!r}, not written", file=sys.stderr)
            failed += 1
        elif stored is None:
            submission["files_sha256"] = hashes[name]
            write_results(path, data)
            print(f"{path.name}: files_sha256 recorded")
        elif stored != hashes[name]:
            print(
                f"mixed-traffic: error: {path.name}: records files_sha256 {stored[:12]}..., the folder has "
                f"{hashes[name][:12]}...: its files changed since it was evaluated; evaluate it again",
                file=sys.stderr,
            )
            failed += 1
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
    v.add_argument("--workers", type=COUNT, default=os.cpu_count() or 1, help="worker processes (default: the cores)")
    v.add_argument(
        "--seed-key",
        metavar="FILE",
        help="the key that held-out results were made with (default: the key rounds.toml publishes, if any)",
    )
    v.add_argument("--no-progress", action="store_true", help="no progress bar")
    v.set_defaults(func=cmd_verify)
    k = commands.add_parser("new-key", help="write a fresh secret seed key for an evaluation round")
    k.add_argument("file", help="where to write it (never overwritten; keep it outside the repository)")
    k.set_defaults(func=cmd_new_key)
    h = commands.add_parser(
        "hash",
        help="the SHA-256 of submissions' files (results record it); --write adds it to results lacking it",
    )
    h.add_argument("names", nargs="*", help="submission names (default: every one with stored results)")
    h.add_argument("--root", default="leaderboard", help="the leaderboard folder (default: leaderboard)")
    h.add_argument("--write", action="store_true", help="record it in the results files of these that lack it")
    h.set_defaults(func=cmd_hash)
