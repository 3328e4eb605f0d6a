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
SCORE_COLUMN = ("score", "Driving score", "score")  # first on boards of results with the driving score
HARSH_COLUMN = ("harsh_brakes_per_episode", "Harsh brakes caused / ep", "num3")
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
    "A submission with several checkpoints (one per training seed) plays them in turn, a scenario's "
    "episode i by checkpoint i mod n (results made before the driving score: the episode of env seed s "
    "by checkpoint s mod n); its row above scores them together, this table each alone."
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
    others: tuple[Board, ...] = ()  # the other boards (public seeds, older suites), shown after this one
    held_out: bool = False  # every entry was evaluated on held-out seeds (a round of rounds.toml)

    @property
    def metric(self) -> str:
        """The overall figure that ranks this board: ``score`` where its entries have the driving
        score, else ``failure_ratio`` or ``collision_ratio`` (results made before it)."""
        if any("score" in e.results["overall"] for e in self.entries):
            return "score"
        return "failure_ratio" if self.failures else "collision_ratio"

    @property
    def failures(self) -> bool:
        """Whether its suite counts failures (crashes with a vehicle or the road edge)."""
        from mixed_traffic.benchmark.suite import SUITES

        suite = SUITES.get(self.suite)
        return suite is not None and suite.ranking == "failure"

    @property
    def columns(self) -> tuple[tuple[str, str, str], ...]:
        if self.metric == "score":
            return (SCORE_COLUMN, *((FAILURE_COLUMN,) if self.failures else ()), *COLUMNS, HARSH_COLUMN)
        return (FAILURE_COLUMN, *COLUMNS) if self.metric == "failure_ratio" else COLUMNS

    @property
    def seeds(self) -> str:
        """Which seeds its results were made on, in words."""
        if self.held_out:
            return "held-out seeds (derived from a round's secret key; rounds.toml)"
        return "public development seeds (a policy may know them)"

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
HELD_OUT = ".held-out"  # in the names of results made on held-out seeds


def results_filename(name: str, track: str, suite: str, held_out: bool = False) -> str:
    """``NAME[.SUITE][.held-out][.training].json``; suite v1's files carry no suite: ``NAME.json``,
    ``NAME.training.json``; results on held-out seeds say so: ``NAME.v2.held-out.json``."""
    kept = "" if suite == "v1" else "." + suite
    return f"{name}{kept}{HELD_OUT if held_out else ''}{'' if track == 'deployment' else '.' + track}.json"


def is_held_out(data: dict) -> bool:
    """Whether results were made on held-out seeds (they record the key's SHA-256)."""
    return data.get("seed_key_sha256") is not None


def _held_out_name(path: Path) -> bool:
    return path.name.removesuffix(".json").removesuffix(".training").endswith(HELD_OUT)


def _stem(path: Path) -> str:
    return path.name.removesuffix(".json").removesuffix(".training").removesuffix(HELD_OUT)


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
    same = data["track"] == _track_of(path) and data["suite"] == suite_of(path)
    if name != claimed_name(path) or not same or is_held_out(data) != _held_out_name(path):
        wanted = results_filename(name, data["track"], data["suite"], is_held_out(data))
        seeds = "held-out" if is_held_out(data) else "public-seed"
        return (
            f"holds suite {data['suite']} {seeds} {data['track']} results of {name!r}, "
            f"which go in {wanted} and nowhere else"
        )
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


def round_problem(data: dict, root: str | Path) -> str | None:
    """Why held-out results are not of a round the board knows (``rounds.toml``), or None."""
    if not is_held_out(data):
        return None
    from mixed_traffic.benchmark.rounds import RoundsError, load_rounds

    try:
        rounds = load_rounds(Path(root) / "rounds.toml")
    except RoundsError as error:
        return str(error)
    if not any(r.key_sha256 == data["seed_key_sha256"] for r in rounds):
        return (
            f"made on held-out seeds of a key (sha256 {data['seed_key_sha256'][:12]}...) that no round of "
            f"{Path(root) / 'rounds.toml'} commits to"
        )
    return None


def draft_problem(data: dict) -> str | None:
    """Why results of a draft suite do not go on the board, or None."""
    from mixed_traffic.benchmark.suite import SUITES

    if SUITES[data["suite"]].draft:
        return f"suite {data['suite']} is a draft, not yet frozen: the board takes none of its results"
    return None


def check_file(path: Path, data, root: str | Path) -> str | None:
    """Why a results file does not check out (its figures, its name, its folder, its round, its
    suite's state), or None."""
    return (
        results_problem(data) or identity_problem(path, data, root) or round_problem(data, root) or draft_problem(data)
    )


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
    from mixed_traffic.benchmark.suite import CURRENT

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
            key = (data["submission"]["name"].casefold(), data["track"], data["suite"], is_held_out(data))
            other = holders.setdefault(key, path.name)
            if other != path.name:
                problem = f"a second file claiming {data['submission']['name']!r}: {other} holds it"
        if problem:
            refused.append(f"{path.name}: {problem}")
            continue
        name, suite = data["submission"]["name"], data["suite"]
        (training if data["track"] == "training" else deployment)[(name, suite, is_held_out(data))] = data
    groups = {(suite, held) for _, suite, held in deployment} or {(CURRENT, False)}
    # held-out boards first (the newest suite first), then the public-seed boards, newest first
    ordered = sorted(groups, key=lambda g: (g[1], _suite_order(g[0])), reverse=True)
    boards = []
    for suite, held in ordered:
        entries = []
        for (name, of, held_of), data in deployment.items():
            if (of, held_of) == (suite, held):
                entries.append(Entry(name, data, _training_of(training, name, suite, held)))
        entries.sort(key=lambda e: rank_key(e.results))
        boards.append(Board(suite, tuple(entries), (), held_out=held))
    main = boards[0]
    return Board(main.suite, main.entries, tuple(skipped), tuple(refused), tuple(boards[1:]), main.held_out)


def _training_of(training: dict, name: str, suite: str, held_out: bool) -> dict | None:
    """The training-track results that go with a deployment entry: of a suite with the same
    training track, on held-out seeds where the entry is (else on public seeds)."""
    from mixed_traffic.benchmark.suite import SUITES

    for want in (held_out, False):
        for (n, s, held), data in training.items():
            if n == name and held == want and SUITES[s].training == SUITES[suite].training:
                return data
    return None


def _fmt(value: float | None, kind: str, extra: int = 0) -> str:
    """``value`` as its column shows it; ``extra`` decimals more (see :func:`column_decimals`)."""
    if value is None:
        return "-"
    if kind == "pct":
        return f"{100 * value:.{1 + extra}f}%"
    return f"{value:.{(3 if kind in ('score', 'num3') else 1) + extra}f}"


def ranking_decimals(board: Board) -> dict[str, int]:
    """``{metric: extra decimals}`` for the column the board ranks by, so that two rows ranked apart
    never show the same figure there; the other columns keep their own decimals."""
    kind = next((kind for key, _, kind in board.columns if key == board.metric), "pct")
    return {board.metric: column_decimals([e.results["overall"].get(board.metric) for e in board.entries], kind)}


def column_decimals(values: list[float | None], kind: str, most: int = 2) -> int:
    """The decimals a column needs beyond its own so that rows with different figures never show
    the same text (0.42% and 0.44% would both read 0.4%); at most ``most``."""
    distinct = {v for v in values if v is not None}
    for extra in range(most):
        if len({_fmt(v, kind, extra) for v in distinct}) == len(distinct):
            return extra
    return most


def _training_cell(entry: Entry) -> str:
    if entry.training is None:
        return "-"
    o = entry.training["overall"]
    public = "" if is_held_out(entry.training) else ", public seeds"
    return f"{o['collisions']} / {o['episodes']} ({_fmt(o['collision_ratio'], 'pct')}{public})"


RATIO_NOTES = {
    "score": [
        "Driving score: per episode, the share of the road ahead that the episode allowed (the speed",
        "limit times the time limit, at most the road's end) that the ego covered, 0 for a crash with",
        "a vehicle or the road edge, x 0.6 for each MV-MV collision it was near, x 0.8 for each MV it",
        "forced to brake harder than 3 m/s^2, less up to half for tailgating; mean over episodes, each",
        "scenario weighing the same, with its 95% interval. Failure ratio: episodes ending in a crash.",
        "Results made before the score have none (-) and rank after those that have it.",
    ],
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


def _ci_cell(o: dict, key: str, text: str, kind: str = "pct") -> str:
    if f"{key}_ci95" not in o:
        return text
    low, high = o[f"{key}_ci95"]
    kind = "score" if kind == "score" else "pct"
    return f"{text} [{_fmt(low, kind)}, {_fmt(high, kind)}]"


def _board_markdown(board: Board, heading: str, level: int, preamble: tuple[str, ...] = ()) -> list[str]:
    columns = board.columns
    head = ["Rank", "Submission", *(h for _, h, _ in columns), "Training collisions"]
    lines = [
        "#" * level + " " + heading,
        "",
        f"Suite **{escape_markdown(board.suite)}**, deployment track (greedy policies), {board.seeds}. "
        f"{board.ranking_rule}",
        *RATIO_NOTES[board.metric],
        *preamble,
        "",
        "| " + " | ".join(head) + " |",
        "|" + "---|" * len(head),
    ]
    extra = ranking_decimals(board)
    for rank, e in enumerate(board.entries, start=1):
        o = e.results["overall"]
        cells = [str(rank), escape_markdown(e.name) + ("" if e.sandboxed else f" ({UNSANDBOXED})")]
        for key, _, kind in columns:
            cells.append(_ci_cell(o, key, _fmt(o.get(key), kind, extra.get(key, 0)), kind))
        cells.append(_training_cell(e))
        lines.append("| " + " | ".join(cells) + " |")
    if not all(e.sandboxed for e in board.entries):
        lines += ["", UNSANDBOXED_NOTE]
    label = metric_label(board.metric)
    second = "failure ratio" if board.metric == "score" and board.failures else "mean return"
    lines += ["", "#" * (level + 1) + f" Per scenario: {label} / {second}", ""]
    scenarios = list(board.entries[0].results["scenarios"]) if board.entries else []
    lines.append("| Submission | " + " | ".join(escape_markdown(n) for n in scenarios) + " |")
    lines.append("|---|" + "---|" * len(scenarios))
    for e in board.entries:
        cells = [_scenario_cell(s, board) for s in (e.results["scenarios"][n] for n in scenarios)]
        lines.append(f"| {escape_markdown(e.name)} | " + " | ".join(cells) + " |")
    several = [e for e in board.entries if e.results.get("per_checkpoint")]
    if several:
        lines += ["", "#" * (level + 1) + " Per checkpoint", "", CHECKPOINT_NOTE, ""]
        lines += [f"| Submission | Checkpoint | Episodes | {label.capitalize()} | Mean return |", "|" + "---|" * 5]
        for e in several:
            for checkpoint, o in e.results["per_checkpoint"].items():
                played = o["episodes"] > 0
                ratio = _fmt(o.get(board.metric), "score" if board.metric == "score" else "pct") if played else "-"
                mean = f"{o['mean_return']:.1f}" if played else "-"
                name, file = escape_markdown(e.name), escape_markdown(checkpoint)
                lines.append(f"| {name} | {file} | {o['episodes']} | {ratio} | {mean} |")
    return lines


def metric_label(metric: str) -> str:
    return {"score": "driving score", "failure_ratio": "failure ratio"}.get(metric, "collision ratio")


def _scenario_cell(s: dict, board: Board) -> str:
    if board.metric != "score":
        return f"{_fmt(s[board.metric], 'pct')} / {s['mean_return']:.0f}"
    second = _fmt(s["failure_ratio"], "pct") if board.failures else f"{s['mean_return']:.0f}"
    return f"{_fmt(s.get('score'), 'score')} / {second}"


def markdown(board: Board) -> str:
    preamble = (
        "The protocol, seeds and every metric are defined in `docs/benchmark.md`. Training collisions:",
        "the training-safety track, where the harness trains the learner itself and counts.",
        *(["Results on public seeds, and older suites, follow on their own tables."] if board.others else []),
        "",
        "Generated by `mixed-traffic leaderboard build` from `results/*.json`; do not edit by hand.",
    )
    lines = _board_markdown(board, "Leaderboard", 1, preamble)
    for other in board.others:
        lines += ["", *_board_markdown(other, other_heading(other), 2)]
    return "\n".join(lines) + "\n"


def other_heading(board: Board) -> str:
    """The heading of a board after the main one."""
    seeds = "held-out seeds" if board.held_out else "public seeds"
    return f"Suite {escape_markdown(board.suite)}, {seeds} (its own ranking)"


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


def verify_one(
    path: Path, root: str | Path, workers: int = 1, progress=lambda done, total: None, seed_key=None
) -> str | None:
    """Check a results file (figures, name, the hash of its submission's files), then re-evaluate the
    submission as it was run; None if everything matches, else why not. Held-out results need
    their round's key: ``seed_key``, or the key ``rounds.toml`` publishes for a closed round."""
    from mixed_traffic.benchmark import SuiteError, evaluate, get_suite

    stored, problem = read_checked(path, root)
    if problem:
        return problem
    key, problem = _key_for(stored, root, seed_key)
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
            seed_key=key,
            format=stored["format"],
        )
    except (SubmissionError, SuiteError) as error:
        return str(error)
    difference = first_difference(compared(stored), compared(json.loads(dumps(results))))
    return f"results differ at {difference}" if difference else None


def _key_for(stored: dict, root: str | Path, seed_key):
    """``(key, None)``: the key held-out results were made with (None for public seeds), or ``(None, why)``."""
    if not is_held_out(stored):
        return None, None
    want = stored["seed_key_sha256"]
    if seed_key is None:
        from mixed_traffic.benchmark.rounds import load_rounds
        from mixed_traffic.benchmark.seeds import SeedKey

        published = [r.key for r in load_rounds(Path(root) / "rounds.toml") if r.key_sha256 == want and r.closed]
        if not published:
            return None, f"made on held-out seeds (key sha256 {want[:12]}...): pass its key with --seed-key"
        seed_key = SeedKey.from_file(published[0])
    if seed_key.sha256 != want:
        given = seed_key.sha256[:12]
        return None, f"made with another seed key (sha256 {want[:12]}...) than the one given ({given}...)"
    return seed_key, None
