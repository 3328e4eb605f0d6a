"""The leaderboard: ``leaderboard/results/*.json`` -> ``README.md`` and ``index.html``; verification.

Only complete deployment results go on the board (a narrowed run is a quick look, not a
score), one table per suite: the newest suite first (ranked by its failure ratio), each older
suite on its own table after it. Results files are named for the submission, the suite (none
for v1) and the track: ``NAME.json`` and ``NAME.training.json`` hold suite v1's,
``NAME.v2.json`` suite v2's. A submission's training-track results, when present, add its
measured training collisions to every suite whose training track is the one they ran. Before
anything is written, every results file is checked: its figures against its own records
(:func:`~mixed_traffic.benchmark.results.results_problem`), its name against its file name
and its submission folder, and the folder's files against the hash it records; one bad
file and nothing is written (:class:`Refused`). The page (:mod:`.page`) is one static file: the data,
a sortable table, the per-scenario breakdown and the plot of the ranking ratio against mean
return (inline SVG) are all inside it, and it fetches nothing.
"""

from __future__ import annotations

import html
import json
import re
from dataclasses import dataclass
from pathlib import Path

from mixed_traffic.benchmark.results import ResultsError, dumps, first_difference, read_results, results_problem
from mixed_traffic.benchmark.scoring import rank_key, ranking_rule
from mixed_traffic.benchmark.submission import SubmissionError, link_problem, load_submission

PROVENANCE_KEYS = ("commit", "package_version", "environment")  # differ between checkouts and machines, not evaluations
FAILURE_COLUMN = ("failure_ratio", "Failure ratio", "pct")  # first on the boards of suites ranked by it
COLUMNS = (  # (key in overall, heading, format)
    ("collision_ratio", "Collision ratio", "pct"),
    ("off_road_ratio", "Off-road", "pct"),
    ("completion_ratio", "Completion", "pct"),
    ("mean_return", "Mean return", "num"),
    ("mean_speed", "Mean speed (m/s)", "num"),
    ("headway_violation_rate", "Headway violations", "pct"),
    ("mv_collisions_per_episode", "MV collisions / ep", "num3"),
    ("ego_caused_mv_collisions_per_episode", "Ego-caused MV collisions / ep", "num3"),
)


CHECKPOINT_NOTE = (
    "A submission with several checkpoints (one per training seed) plays them in turn, the episode "
    "of env seed s by checkpoint s mod n; its row above scores them together, this table each alone."
)
UNSANDBOXED = "unsandboxed"
UNSANDBOXED_NOTE = (
    "unsandboxed: evaluated with `--unsandboxed`, the policy outside the sandbox, where nothing kept it "
    "from the env or from its own score."
)


@dataclass(frozen=True)
class Entry:
    name: str
    results: dict
    training: dict | None  # the training-track results, if any

    @property
    def sandboxed(self) -> bool:
        """False if either track's results were evaluated without the sandbox."""
        return all(r.get("sandboxed", True) for r in (self.results, self.training) if r is not None)


@dataclass(frozen=True)
class Board:
    suite: str
    entries: tuple[Entry, ...]  # in rank order
    skipped: tuple[str, ...]  # "file: why" for results left off the board
    refused: tuple[str, ...] = ()  # "file: why" for results that do not check out; build writes nothing
    others: tuple[Board, ...] = ()  # the older suites' boards, newest first, shown after this one

    @property
    def metric(self) -> str:
        """The overall figure that ranks this board: ``failure_ratio`` or ``collision_ratio``."""
        from mixed_traffic.benchmark.suite import SUITES

        suite = SUITES.get(self.suite)
        return "failure_ratio" if suite is not None and suite.ranking == "failure" else "collision_ratio"

    @property
    def columns(self) -> tuple[tuple[str, str, str], ...]:
        return (FAILURE_COLUMN, *COLUMNS) if self.metric == "failure_ratio" else COLUMNS

    @property
    def ranking_rule(self) -> str:
        return ranking_rule(self.metric)


class Refused(ValueError):
    """Results files that do not check out; ``problems`` holds one line per file."""

    def __init__(self, problems: tuple[str, ...]):
        super().__init__(f"{len(problems)} results file(s) refused: {problems[0]}")
        self.problems = problems


def is_timing(path: Path) -> bool:
    return path.name.endswith(".timing.json")


SUITE_SUFFIX = re.compile(r"\.(v[0-9]+)$")  # a submission name has no dot: NAME.v2 is NAME, suite v2


def results_filename(name: str, track: str, suite: str) -> str:
    """``NAME[.SUITE][.training].json``; suite v1's files carry no suite: ``NAME.json``, ``NAME.training.json``."""
    return f"{name}{'' if suite == 'v1' else '.' + suite}{'' if track == 'deployment' else '.' + track}.json"


def _stem(path: Path) -> str:
    return path.name.removesuffix(".json").removesuffix(".training")


def claimed_name(path: Path) -> str:
    """The submission name a results file's name stands for: ``NAME.json``, ``NAME.training.json``,
    ``NAME.v2.json``."""
    return SUITE_SUFFIX.sub("", _stem(path))


def suite_of(path: Path) -> str:
    """The suite a results file's name stands for: ``v1`` unless it names one (``NAME.v2.json``)."""
    found = SUITE_SUFFIX.search(_stem(path))
    return found.group(1) if found else "v1"


def _track_of(path: Path) -> str:
    return "training" if path.name.endswith(".training.json") else "deployment"


def identity_problem(path: Path, data: dict, root: str | Path) -> str | None:
    """Why the results ``data`` (read from ``path``) are not those of the submission they name, as it is
    now in ``root/submissions``: the file's name, the track, the folder and the hash of its files."""
    name = data["submission"]["name"]
    if name != claimed_name(path) or data["track"] != _track_of(path) or data["suite"] != suite_of(path):
        wanted = results_filename(name, data["track"], data["suite"])
        return f"holds suite {data['suite']} {data['track']} results of {name!r}, which go in {wanted} and nowhere else"
    folder = Path(root) / "submissions" / name
    try:
        now = load_submission(folder).files_sha256  # its name is its folder's, or it raises
    except SubmissionError as error:
        return f"its submission folder does not check out: {error}"
    recorded = data["submission"]["files_sha256"]
    if now != recorded:
        return (
            f"the files of {folder} are not those evaluated (files_sha256 {recorded[:12]}..., "
            f"the folder now {now[:12]}...): evaluate it again"
        )
    return None


def check_file(path: Path, data, root: str | Path) -> str | None:
    """Why a results file does not check out (its figures, its name, its folder), or None."""
    return results_problem(data) or identity_problem(path, data, root)


def read_checked(path: Path, root: str | Path) -> tuple[dict | None, str | None]:
    """``(results, None)`` for a file that checks out, else ``(None, why not)``."""
    try:
        data = read_results(path)
    except (OSError, UnicodeDecodeError, json.JSONDecodeError, ResultsError) as error:
        return None, f"unreadable ({error})"
    problem = check_file(path, data, root)
    return (None, problem) if problem else (data, None)


def _suite_order(version: str) -> tuple[int, str]:
    digits = version[1:]
    return (int(digits), version) if version.startswith("v") and digits.isdigit() else (-1, version)


def load_board(root: str | Path = "leaderboard") -> Board:
    """The board of the newest suite with results (or of the current suite, empty), the older
    suites' boards in its ``others``; ``skipped`` and ``refused`` of every file on the main board."""
    from mixed_traffic.benchmark.suite import CURRENT, SUITES

    results_dir = Path(root) / "results"
    deployment, training, skipped, refused = {}, {}, [], []
    holders: dict[tuple[str, str, str], str] = {}  # (name, track, suite), case aside -> the file that holds it
    for path in sorted(results_dir.glob("*.json")):
        if is_timing(path):
            continue
        try:
            data = read_results(path)
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as error:
            skipped.append(f"{path.name}: unreadable ({error})")
            continue
        except ResultsError as error:
            refused.append(f"{path.name}: {error}")
            continue
        problem = check_file(path, data, root)
        if problem is None and not data["complete"]:
            skipped.append(f"{path.name}: narrowed run (--scenarios/--episodes), not a full-suite result")
            continue
        if problem is None:
            key = (data["submission"]["name"].casefold(), data["track"], data["suite"])
            other = holders.setdefault(key, path.name)
            if other != path.name:
                problem = f"a second file claiming {data['submission']['name']!r}: {other} holds it"
        if problem:
            refused.append(f"{path.name}: {problem}")
            continue
        name, suite = data["submission"]["name"], data["suite"]
        (training if data["track"] == "training" else deployment)[(name, suite)] = data
    suites = sorted({suite for _, suite in deployment} or {CURRENT}, key=_suite_order, reverse=True)
    boards = []
    for suite in suites:
        entries = []
        for (name, of), data in deployment.items():
            if of == suite:
                trained = [
                    d for (n, s), d in training.items() if n == name and SUITES[s].training == SUITES[suite].training
                ]
                entries.append(Entry(name, data, trained[0] if trained else None))
        entries.sort(key=lambda e: rank_key(e.results))
        boards.append(Board(suite, tuple(entries), ()))
    return Board(boards[0].suite, boards[0].entries, tuple(skipped), tuple(refused), tuple(boards[1:]))


def _fmt(value: float, kind: str) -> str:
    if kind == "pct":
        return f"{100 * value:.1f}%"
    return f"{value:.3f}" if kind == "num3" else f"{value:.1f}"


def _training_cell(entry: Entry) -> str:
    if entry.training is None:
        return "-"
    o = entry.training["overall"]
    return f"{o['collisions']} / {o['episodes']} ({_fmt(o['collision_ratio'], 'pct')})"


RATIO_NOTES = {
    "failure_ratio": [
        "Failure ratio: episodes ending in a crash, with a vehicle or the road edge / episodes, with its",
        "95% interval; leaving the road counts as a crash, so no policy ranks higher by leaving it",
        "sooner. Collision ratio: those ending in a collision with a vehicle, beside it.",
    ],
    "collision_ratio": [
        "Collision ratio: episodes ending in an ego collision / episodes, with its 95% interval.",
        "An episode ends at its first collision or off-road, so a policy that leaves the road early",
        "(random) seldom collides: read the collision ratio beside the off-road and completion ratios.",
    ],
}


def _ci_cell(o: dict, key: str, text: str) -> str:
    if f"{key}_ci95" not in o:
        return text
    low, high = o[f"{key}_ci95"]
    return f"{text} [{_fmt(low, 'pct')}, {_fmt(high, 'pct')}]"


def _board_markdown(board: Board, heading: str, level: int, preamble: tuple[str, ...] = ()) -> list[str]:
    columns = board.columns
    head = ["Rank", "Submission", *(h for _, h, _ in columns), "Training collisions"]
    lines = [
        "#" * level + " " + heading,
        "",
        f"Suite **{escape_markdown(board.suite)}**, deployment track (greedy policies). {board.ranking_rule}",
        *RATIO_NOTES[board.metric],
        *preamble,
        "",
        "| " + " | ".join(head) + " |",
        "|" + "---|" * len(head),
    ]
    for rank, e in enumerate(board.entries, start=1):
        o = e.results["overall"]
        cells = [str(rank), escape_markdown(e.name) + ("" if e.sandboxed else f" ({UNSANDBOXED})")]
        for key, _, kind in columns:
            cells.append(_ci_cell(o, key, _fmt(o[key], kind)))
        cells.append(_training_cell(e))
        lines.append("| " + " | ".join(cells) + " |")
    if not all(e.sandboxed for e in board.entries):
        lines += ["", UNSANDBOXED_NOTE]
    label = "failure ratio" if board.metric == "failure_ratio" else "collision ratio"
    lines += ["", "#" * (level + 1) + f" Per scenario: {label} / mean return", ""]
    scenarios = list(board.entries[0].results["scenarios"]) if board.entries else []
    lines.append("| Submission | " + " | ".join(escape_markdown(n) for n in scenarios) + " |")
    lines.append("|---|" + "---|" * len(scenarios))
    for e in board.entries:
        cells = [
            f"{_fmt(s[board.metric], 'pct')} / {s['mean_return']:.0f}"
            for s in (e.results["scenarios"][n] for n in scenarios)
        ]
        lines.append(f"| {escape_markdown(e.name)} | " + " | ".join(cells) + " |")
    several = [e for e in board.entries if e.results.get("per_checkpoint")]
    if several:
        lines += ["", "#" * (level + 1) + " Per checkpoint", "", CHECKPOINT_NOTE, ""]
        lines += [f"| Submission | Checkpoint | Episodes | {label.capitalize()} | Mean return |", "|" + "---|" * 5]
        for e in several:
            for checkpoint, o in e.results["per_checkpoint"].items():
                played = o["episodes"] > 0
                ratio = _fmt(o[board.metric], "pct") if played else "-"
                mean = f"{o['mean_return']:.1f}" if played else "-"
                name, file = escape_markdown(e.name), escape_markdown(checkpoint)
                lines.append(f"| {name} | {file} | {o['episodes']} | {ratio} | {mean} |")
    return lines


def markdown(board: Board) -> str:
    preamble = (
        "The protocol, seeds and every metric are defined in `docs/benchmark.md`. Training collisions:",
        "the training-safety track, where the harness trains the learner itself and counts.",
        *(["Older suites, each frozen, follow on their own tables."] if board.others else []),
        "",
        "Generated by `mixed-traffic leaderboard build` from `results/*.json`; do not edit by hand.",
    )
    lines = _board_markdown(board, "Leaderboard", 1, preamble)
    for other in board.others:
        lines += ["", *_board_markdown(other, f"Suite {escape_markdown(other.suite)} (frozen; its own ranking)", 2)]
    return "\n".join(lines) + "\n"


def compared(results: dict) -> dict:
    """The part of a results file that re-evaluating must reproduce exactly."""
    return {k: v for k, v in results.items() if k not in PROVENANCE_KEYS}


def escape(text) -> str:
    """``text`` safe in HTML text and in a quoted attribute."""
    return html.escape(str(text), quote=True)


MARKDOWN_SPECIAL = re.compile(r"([\\`*_{}\[\]()<>#+!|~&])")


def escape_markdown(text) -> str:
    """``text`` safe in a Markdown table cell: one line, markup characters backslash-escaped
    (CommonMark renders ``\\X`` as ``X`` for punctuation), so no link, image, HTML or cell break."""
    flat = "".join(c if c.isprintable() else " " for c in str(text))
    return MARKDOWN_SPECIAL.sub(r"\\\1", flat)


def safe_link(link) -> str | None:
    """``link`` if it is an http(s) address, else None (results that check out never hold another)."""
    return link if link and link_problem(link) is None else None


def _claims(path: Path) -> str | None:
    """The submission name inside a results file, if it can be read."""
    try:
        data = read_results(path)
        name = data["submission"]["name"]
    except (OSError, UnicodeDecodeError, ValueError, KeyError, TypeError):
        return None
    return name if isinstance(name, str) else None


def stored_results(root: str | Path, names: list[str] | None = None, track: str | None = None) -> list[Path]:
    """The results files under ``root/results`` of both tracks or of ``track`` ("deployment":
    ``NAME.json``, "training": ``NAME.training.json``); with ``names``, every file that is named
    for one of them or names one of them inside."""
    paths = [p for p in sorted((Path(root) / "results").glob("*.json")) if not is_timing(p)]
    if track is not None:
        paths = [p for p in paths if _track_of(p) == track]
    if names:
        wanted = set(names)
        found = set()
        chosen = []
        for p in paths:
            claims = {claimed_name(p), _claims(p)} & wanted
            if claims:
                chosen.append(p)
                found |= claims
        paths = chosen
        missing = wanted - found
        if missing:
            kind = f"{track} results" if track else "results"
            raise SubmissionError(f"no stored {kind} for {', '.join(sorted(missing))} in {Path(root) / 'results'}")
    return paths


def verify_one(path: Path, root: str | Path, workers: int = 1, progress=lambda done, total: None) -> str | None:
    """Check a results file (figures, name, the hash of its submission's files), then re-evaluate the
    submission as it was run; None if everything matches, else why not."""
    from mixed_traffic.benchmark import SuiteError, evaluate, get_suite

    stored, problem = read_checked(path, root)
    if problem:
        return problem
    narrowed = stored["narrowed"] or {}
    try:
        submission = load_submission(Path(root) / "submissions" / stored["submission"]["name"])
        results, _ = evaluate(
            submission,
            get_suite(stored["suite"]),
            track=stored["track"],
            workers=workers,
            scenarios=narrowed.get("scenarios"),
            episodes=narrowed.get("episodes"),
            progress=progress,
        )
    except (SubmissionError, SuiteError) as error:
        return str(error)
    difference = first_difference(compared(stored), compared(json.loads(dumps(results))))
    return f"results differ at {difference}" if difference else None
