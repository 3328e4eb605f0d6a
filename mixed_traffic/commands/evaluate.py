"""``mixed-traffic evaluate``: score submissions on a benchmark suite (``docs/benchmark.md``)."""

from __future__ import annotations

import os
import sys
from pathlib import Path

import mixed_traffic
from mixed_traffic.cli import CommandError
from mixed_traffic.commands.values import COUNT, POSITIVE, Whole


def _out_path(out: str, name: str, track: str, batch: bool, suite: str, held_out: bool = False) -> Path:
    """``--out`` itself for one submission and a ``.json`` path; else the leaderboard's file name
    in the folder ``--out``: ``NAME.json`` (suite v1), ``NAME.v2.json``, ``NAME[.v2].training.json``,
    ``NAME.v2.held-out.json`` on held-out seeds."""
    from mixed_traffic.benchmark.leaderboard import results_filename

    if not batch and out.endswith(".json"):
        return Path(out)
    return Path(out) / results_filename(name, track, suite, held_out)


def submissions_root(given: str | None) -> Path:
    """Where submission names are looked up: ``--submissions``; without it ``leaderboard/submissions``
    here, or else the repository's: beside the package (an editable install) or around the
    virtual environment (the README's ``.venv`` in the checkout, a plain install), so the
    baselines' names work from any folder."""
    if given is not None:
        return Path(given)
    here = Path("leaderboard", "submissions")
    if here.is_dir():
        return here
    for repository in (Path(mixed_traffic.__file__).resolve().parents[1], Path(sys.prefix).resolve().parent):
        if (repository / here).is_dir():
            return repository / here
    return here


def read_seed_key(path: str | None, evaluating: bool):
    """The key of ``--seed-key`` (None without one). For an evaluation the key must lie outside
    the package's and the interpreter's folders, which a policy may read."""
    if path is None:
        return None
    from mixed_traffic.benchmark.seeds import SeedKey, SeedKeyError

    if evaluating:
        where = Path(path).resolve()
        for folder in (Path(mixed_traffic.__file__).resolve().parents[1], Path(sys.prefix).resolve()):
            if where.is_relative_to(folder):
                raise CommandError(
                    f"--seed-key {path} lies inside {folder}, parts of which a submitted policy reads; "
                    "keep the key elsewhere"
                )
    try:
        return SeedKey.from_file(path)
    except SeedKeyError as error:
        raise CommandError(str(error)) from None


def summary(results: dict) -> str:
    """A short table of the results: per scenario and overall, score, failure and collision ratios, completion."""
    rows = [(name, s) for name, s in results["scenarios"].items()] + [("overall", results["overall"])]
    width = max(len(name) for name, _ in rows)

    def cell(figures: dict, key: str, pct: bool = True) -> str:
        if key not in figures:
            return "-"
        return f"{100 * figures[key]:.1f}%" if pct else f"{figures[key]:.3f}"

    lines = [f"{'scenario':<{width}}  score  failures  collisions  completion  episodes"]
    for name, figures in rows:
        lines.append(
            f"{name:<{width}}  {cell(figures, 'score', False):>5}  {cell(figures, 'failure_ratio'):>8}  "
            f"{cell(figures, 'collision_ratio'):>10}  {cell(figures, 'completion_ratio'):>10}  {figures['episodes']:>8}"
        )
    return "\n".join(lines)


def _bar(name: str, show: bool):
    from tqdm import tqdm

    bar = tqdm(desc=name, unit="episode", dynamic_ncols=True, disable=not show, file=sys.stderr)

    def progress(done: int, total: int) -> None:
        bar.total = total
        bar.update(done - bar.n)

    return bar, progress


def _journal(out: Path, submission, suite, key, args):
    """The run's journal beside its results (``--resume``: the one a killed run left)."""
    from mixed_traffic.benchmark.journal import Journal, journal_path
    from mixed_traffic.benchmark.runner import RESULTS_FORMAT, git_commit

    run = {
        "submission": submission.name,
        "files_sha256": submission.files_sha256,
        "suite": suite.version,
        "track": args.track,
        "format": RESULTS_FORMAT,
        "seed_key_sha256": None if key is None else key.sha256,
        "scenarios": args.scenarios,
        "episodes": args.episodes,
        "sandboxed": not args.unsandboxed,
        "commit": git_commit(),
    }
    out.parent.mkdir(parents=True, exist_ok=True)
    return Journal(journal_path(out), run, args.resume)


def evaluate_one(target: str, args, batch: bool) -> Path:
    """Evaluate one submission and write its results; a failure raises CommandError."""
    from mixed_traffic.benchmark import (
        Limits,
        SubmissionError,
        SuiteError,
        evaluate,
        find_submission,
        get_suite,
        load_submission,
        timing_path,
        write_results,
    )
    from mixed_traffic.benchmark.journal import JournalError
    from mixed_traffic.benchmark.lockstep import DEFAULT_LOCKSTEP

    try:
        from mixed_traffic.benchmark.suite import CURRENT

        suite = get_suite(args.suite or CURRENT)
        submission = load_submission(find_submission(target, args.submissions), args.submission_mb * 2**20)
        for name in args.scenarios or ():
            suite.scenario(name)
        key = args.seed_key_loaded
        if suite.draft:
            print(f"mixed-traffic: warning: suite {suite.version} is a draft: its files may change", file=sys.stderr)
        out = _out_path(args.out, submission.name, args.track, batch, suite.version, key is not None)
        journal = _journal(out, submission, suite, key, args)
        bar, progress = _bar(submission.name, not args.no_progress)
        try:
            results, timing = evaluate(
                submission,
                suite,
                track=args.track,
                workers=args.workers,
                ray_address=args.ray,
                scenarios=args.scenarios,
                episodes=args.episodes,
                limits=Limits(
                    episode_seconds=args.episode_timeout,
                    memory_mb=args.memory_mb,
                    episode_budget_seconds=args.episode_budget,
                ),
                progress=progress,
                sandboxed=not args.unsandboxed,
                seed_key=key,
                journal=journal,
                lockstep=DEFAULT_LOCKSTEP if args.lockstep is None else args.lockstep,
            )
        except BaseException:
            journal.close()  # kept: --resume continues from it
            raise
        finally:
            bar.close()
    except (SubmissionError, SuiteError, JournalError) as error:
        raise CommandError(str(error)) from None
    except (RuntimeError, OSError, ValueError) as error:  # ray missing or failing; a folder that cannot be read
        raise CommandError(_one_line(error)) from None
    write_results(out, results)
    write_results(timing_path(out), timing)
    journal.finish()
    print(summary(results))
    if key is None:
        print("(public development seeds: a policy may know them; --seed-key FILE plays held-out seeds)")
    return out


def _lockstep(text: str) -> int:
    from mixed_traffic.benchmark.protocol import MAX_SLOTS  # here: the package loads when the option is given

    return Whole(1, MAX_SLOTS)(text)


def _one_line(error: BaseException) -> str:
    lines = str(error).strip().splitlines()
    return lines[0][:300] if lines else type(error).__name__


def _one_per_name(targets: list[str], root: str, max_bytes: int) -> None:
    """Refuse a batch with two submissions of one name (one would overwrite the other's results);
    a submission that does not load fails in its turn."""
    from mixed_traffic.benchmark import SubmissionError, find_submission, load_submission
    from mixed_traffic.benchmark.submission import one_per_name

    loaded = []
    for target in targets:
        try:
            loaded.append(load_submission(find_submission(target, root), max_bytes))
        except (SubmissionError, OSError, ValueError):
            continue
    try:
        one_per_name(loaded)
    except SubmissionError as error:
        raise CommandError(str(error)) from None


def cmd_evaluate(args) -> int:
    args.seed_key_loaded = read_seed_key(args.seed_key, evaluating=True)
    args.submissions = submissions_root(args.submissions)
    batch = len(args.submission) > 1
    if batch and args.out.endswith(".json"):
        raise CommandError("with several submissions, --out is a folder (each gets its results file there)")
    if batch:
        _one_per_name(args.submission, args.submissions, args.submission_mb * 2**20)
    if not args.unsandboxed and args.ray is None:
        from mixed_traffic.benchmark.sandbox import sandbox_problem, sandbox_warning

        if sandbox_problem():
            raise CommandError(
                f"cannot sandbox the submissions' policies: {sandbox_problem()}; "
                "or pass --unsandboxed to run without a sandbox (the results say so)"
            )
        if sandbox_warning():
            print(f"mixed-traffic: warning: {sandbox_warning()}", file=sys.stderr)
    failed = 0
    for target in args.submission:
        try:
            out = evaluate_one(target, args, batch)
        except CommandError as error:
            if not batch:
                raise
            print(f"mixed-traffic: error: {error}", file=sys.stderr)
            failed += 1
            continue
        print(f"{target}: results in {out}")
    return 2 if failed else 0


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "evaluate",
        help="score submissions on a benchmark suite",
        description="Evaluate submissions (names under --submissions, or folders) on a suite; "
        "see docs/benchmark.md. A failing submission is reported and the batch goes on.",
    )
    p.add_argument("submission", nargs="+", help="submission name(s) or folder(s)")
    p.add_argument("--suite", help="suite version: v3 (the default, the current suite), or v2 or v1 (frozen)")
    p.add_argument("--track", choices=["deployment", "training"], default="deployment")
    p.add_argument("--workers", type=COUNT, default=os.cpu_count() or 1, help="worker processes (default: the cores)")
    p.add_argument(
        "--ray", nargs="?", const="", default=None, metavar="ADDRESS", help="run the tasks on Ray (local, or ADDRESS)"
    )
    p.add_argument(
        "--lockstep",
        type=_lockstep,
        metavar="K",
        help="tasks each worker plays side by side, their decisions in one round trip to its policy process "
        "(default 8; 1: one at a time; the results are the same for any K)",
    )
    p.add_argument("--scenarios", nargs="+", metavar="NAME", help="only these scenarios (a quick look)")
    p.add_argument("--episodes", type=COUNT, help="at most N seeds per scenario, N epochs in training (a quick look)")
    p.add_argument("--out", default="results.json", help="results file, or a folder with several submissions")
    p.add_argument(
        "--submissions",
        help="where submission names are looked up (default: leaderboard/submissions here, else the repository's)",
    )
    p.add_argument("--episode-timeout", type=POSITIVE, default=120.0, help="[s] wall clock allowed per episode")
    p.add_argument("--memory-mb", type=COUNT, default=4096, help="[MiB] address space of each policy process")
    p.add_argument(
        "--episode-budget",
        type=POSITIVE,
        default=10.0,
        help="[s] the run's total wall clock per episode it may play (default 10: for 7000 seeds, 70000 s)",
    )
    p.add_argument(
        "--submission-mb",
        type=COUNT,
        default=1024,
        help="[MiB] the most a submission's files may hold together, checkpoints included (default 1024)",
    )
    p.add_argument(
        "--unsandboxed",
        action="store_true",
        help="run the policies without bubblewrap (no filesystem, network or process isolation); results say so",
    )
    p.add_argument(
        "--seed-key",
        metavar="FILE",
        help="play held-out seeds derived from the secret key in FILE (kept outside the repository); "
        "results record its SHA-256, never the key or the seeds (default: the public development seeds)",
    )
    p.add_argument(
        "--resume",
        action="store_true",
        help="continue a killed run from the records it journalled beside --out (NAME.partial.jsonl)",
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_evaluate)
