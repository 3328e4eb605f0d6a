"""Results files: deterministic bytes (lists of numbers and words on one line), written atomically,
read strictly, and checked against themselves.

:func:`results_problem` is what ``leaderboard build`` asks of every complete results file
before it goes on the board: every value has its type, the seeds are the suite's, the
number of seeds played follows the suite's stopping rule, and every figure equals the one
recomputed from the per-episode records (deployment) or the per-epoch outcomes and returns
(training). It cannot tell whether the records are what the policy does: only
``leaderboard verify``, which plays the episodes again, can.
"""

from __future__ import annotations

import json
import math
import os
import re
import stat
from pathlib import Path

from mixed_traffic.common.fileio import atomic_write

OUTCOMES = ("collision", "off-road", "reached-end", "time-limit")
TOP_KEYS = ("format", "suite", "track", "complete", "narrowed", "package_version", "commit", "submission")
SUBMISSION_KEYS = ("name", "authors", "description", "link", "agent", "files_sha256")
SHA256 = re.compile(r"[0-9a-f]{64}")
UNRECORDED_IN_TRAINING = (  # figures of the training track without per-epoch records to recompute them from
    "mean_speed",
    "headway_violation_rate",
    "mv_collisions_per_episode",
    "ego_caused_mv_collisions_per_episode",
)


class ResultsError(ValueError):
    """A results file that cannot be read as one (a duplicated key, a number that is not finite)."""


def dumps(value, indent: int = 0) -> str:
    """JSON with nested objects indented and lists of scalars kept on one line."""
    pad = "  " * (indent + 1)
    if isinstance(value, dict) and value:
        items = [f"{pad}{json.dumps(str(k))}: {dumps(v, indent + 1)}" for k, v in value.items()]
        return "{\n" + ",\n".join(items) + "\n" + "  " * indent + "}"
    if isinstance(value, list) and any(isinstance(v, (dict, list)) and v for v in value):
        return "[\n" + ",\n".join(pad + dumps(v, indent + 1) for v in value) + "\n" + "  " * indent + "]"
    return json.dumps(value, separators=(", ", ": "), allow_nan=False)


def write_results(path: str | os.PathLike, results: dict) -> None:
    text = dumps(results) + "\n"
    atomic_write(path, lambda handle: handle.write(text.encode()))


def _unique_keys(pairs: list[tuple[str, object]]) -> dict:
    result = dict(pairs)
    if len(result) != len(pairs):  # linear: the first key seen twice, found with a set
        seen: set[str] = set()
        key = next(k for k, _ in pairs if k in seen or seen.add(k))
        raise ResultsError(f"key {key[:80]!r} appears twice in one object")
    return result


def _finite(text: str) -> float:
    value = float(text)
    if not math.isfinite(value):
        raise ResultsError(f"number {text} is out of range")
    return value


def _integer(text: str) -> int:
    if len(text.lstrip("-")) > 18:  # beyond any seed or count, and int64
        raise ResultsError(f"integer {text[:20]}... has {len(text)} digits")
    return int(text)


def _no_constant(name: str):
    raise ResultsError(f"{name} is not a number results files hold")


STRICT = dict(object_pairs_hook=_unique_keys, parse_float=_finite, parse_int=_integer, parse_constant=_no_constant)


MAX_RESULTS_BYTES = 32 * 2**20  # [bytes] the largest results file read (a whole suite's is well under 1 MiB)


def read_results(path: str | os.PathLike) -> dict:
    """The JSON of a results file. Raises ``json.JSONDecodeError`` for text that is not JSON and
    :class:`ResultsError` for a file that is not a plain file, one of over
    :data:`MAX_RESULTS_BYTES`, a duplicated key, ``NaN`` / ``Infinity``, a number out of range
    (an integer of more than 18 digits) or absurd nesting. Parsing takes time linear in the size."""
    fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | os.O_CLOEXEC)  # a pipe must not block the reader
    with os.fdopen(fd, "rb") as handle:
        if not stat.S_ISREG(os.fstat(fd).st_mode):
            raise ResultsError("not a plain file")
        data = handle.read(MAX_RESULTS_BYTES + 1)
    if len(data) > MAX_RESULTS_BYTES:
        raise ResultsError(f"over {MAX_RESULTS_BYTES // 2**20} MiB, larger than any suite's results")
    text = data.decode("utf-8")
    try:
        return json.loads(text, **STRICT)
    except RecursionError:
        raise ResultsError("nested too deeply to be results") from None


def timing_path(path: str | os.PathLike) -> Path:
    """Where a results file's wall times go: ``NAME.timing.json`` beside ``NAME.json``."""
    path = Path(path)
    return path.with_name(path.stem + ".timing.json")


def first_difference(a, b, path: str = "") -> str | None:
    """Where two JSON values first differ (a key path), or None. ``1``, ``1.0`` and ``true`` differ."""
    if isinstance(a, dict) and isinstance(b, dict):
        for key in list(a) + [k for k in b if k not in a]:
            if key not in a or key not in b:
                return f"{path}.{key} (present in only one)"
            found = first_difference(a[key], b[key], f"{path}.{key}")
            if found:
                return found
        return None
    if isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            return f"{path} (length {len(a)} vs {len(b)})"
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            found = first_difference(x, y, f"{path}[{i}]")
            if found:
                return found
        return None
    return None if type(a) is type(b) and a == b else f"{path}: stored {dumps(a)[:60]}, now {dumps(b)[:60]}"


class _Bad(Exception):
    """One problem found while checking a results file (caught by :func:`results_problem`)."""


def _is_int(v) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def _is_number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _is_str(v) -> bool:
    return isinstance(v, str)


def _is_str_list(v) -> bool:
    return isinstance(v, list) and all(isinstance(x, str) for x in v)


def _is_count(v) -> bool:
    return _is_int(v) and v >= 0


def _is_fraction(v) -> bool:
    return _is_number(v) and 0 <= v <= 1


RECORD_TYPES = {  # episode_records column -> (check, what it must be)
    "seed": (_is_int, "an integer"),
    "episode": (_is_count, "a count"),
    "outcome": (lambda v: v in OUTCOMES, f"one of {', '.join(OUTCOMES)}"),
    "return": (_is_number, "a number"),
    "steps": (_is_count, "a count"),
    "mean_speed": (_is_number, "a number"),
    "progress": (_is_number, "a number"),
    "headway_violations": (_is_count, "a count"),
    "mv_collisions": (_is_count, "a count"),
    "ego_caused_mv_collisions": (_is_count, "a count"),
    "collided_with": (lambda v: v is None or _is_str_list(v), "null or a list of vehicle names"),
    "fingerprint": (lambda v: isinstance(v, str) and re.fullmatch(r"[0-9a-f]{16}", v) is not None, "16 hex digits"),
    "distance": (_is_number, "a number"),
    "allowed": (lambda v: _is_number(v) and v >= 0, "a number, at least 0"),
    "harsh_brakes": (_is_count, "a count"),
    "score": (_is_fraction, "a number in [0, 1]"),
}


def _need(ok: bool, where: str, what: str, value=None) -> None:
    if not ok:
        shown = "" if value is None else f", got {dumps(value)[:40]}"
        raise _Bad(f"{where} must be {what}{shown}")


def _table(value, where: str, keys) -> dict:
    _need(isinstance(value, dict), where, "an object", value)
    missing = [k for k in keys if k not in value]
    extra = [k for k in value if k not in keys]
    if missing or extra:
        parts = [f"lacks {', '.join(missing)}"] if missing else []
        parts += [f"has unknown {', '.join(extra)}"] if extra else []
        told = "; ".join(parts)
        raise _Bad(f"{where} {told} (keys: {', '.join(keys)})")
    return value


def _same(stored, recomputed, where: str) -> None:
    difference = first_difference(stored, recomputed, where)
    if difference:
        raise _Bad(f"figures disagree with the episode records at {difference.replace('now', 'recomputed')}")


def _is_sha256(v) -> bool:
    return isinstance(v, str) and SHA256.fullmatch(v) is not None


def _is_names(v) -> bool:  # several checkpoints
    return _is_str_list(v) and len(v) >= 2 and len(set(v)) == len(v)


AGENT_TYPES = {
    "learner": (_is_str, "a string"),
    "entry_point": (_is_str, "a string"),
    "checkpoint": (lambda v: _is_str(v) or _is_names(v), "a string or a list of 2 or more distinct strings"),
    "checkpoint_sha256": (
        lambda v: _is_sha256(v) or (isinstance(v, list) and all(map(_is_sha256, v))),
        "64 hex digits, or a list of them",
    ),
    "options": (lambda v: isinstance(v, dict), "an object"),
}


def _submission(value) -> None:
    from mixed_traffic.benchmark.submission import link_problem, name_problem

    _need(isinstance(value, dict), "submission", "an object", value)
    _need("files_sha256" in value, "submission.files_sha256", "present (`mixed-traffic leaderboard hash NAME --write`)")
    _table(value, "submission", SUBMISSION_KEYS)
    for problem in (name_problem(value["name"]), link_problem(value["link"])):
        if problem:
            raise _Bad(f"submission: {problem}")
    _need(_is_str_list(value["authors"]), "submission.authors", "a list of strings", value["authors"])
    _need(_is_str(value["description"]), "submission.description", "a string", value["description"])
    _need(_is_sha256(value["files_sha256"]), "submission.files_sha256", "64 hex digits", value["files_sha256"])
    agent = value["agent"]
    _need(isinstance(agent, dict), "submission.agent", "an object", agent)
    _need(("learner" in agent) != ("entry_point" in agent), "submission.agent", "one of learner and entry_point")
    for key, v in agent.items():
        _need(key in AGENT_TYPES, f"submission.agent.{key}", f"one of {', '.join(AGENT_TYPES)}")
        check, what = AGENT_TYPES[key]
        _need(check(v), f"submission.agent.{key}", what, v)
    names, hashes = agent.get("checkpoint"), agent.get("checkpoint_sha256")
    one = names is None or isinstance(names, str)
    fits = hashes is None if names is None else (isinstance(hashes, str) if one else len(hashes or "") == len(names))
    _need(fits, "submission.agent.checkpoint_sha256", "one hash per checkpoint", hashes)


def checkpoint_names(data: dict) -> list[str]:
    """The checkpoints a results file's submission plays in turn (empty unless it has several)."""
    names = data["submission"]["agent"].get("checkpoint")
    return names if isinstance(names, list) else []


def _records(value, where: str, format: int) -> list[dict]:
    from mixed_traffic.benchmark.driving import episode_score
    from mixed_traffic.benchmark.scoring import episode_columns

    columns = episode_columns(format)
    _table(value, where, columns)
    lengths = set()
    for column in columns:
        cells = value[column]
        _need(isinstance(cells, list), f"{where}.{column}", "a list")
        check, what = RECORD_TYPES[column]
        for i, cell in enumerate(cells):
            _need(check(cell), f"{where}.{column}[{i}]", what, cell)
        lengths.add(len(cells))
    _need(len(lengths) == 1 and 0 not in lengths, where, "columns of one length, at least 1")
    rows = [dict(zip(columns, row, strict=True)) for row in zip(*value.values(), strict=True)]
    for i, r in enumerate(rows):
        _need(r["headway_violations"] <= r["steps"], f"{where}.headway_violations[{i}]", "at most steps")
        _need(r["ego_caused_mv_collisions"] <= r["mv_collisions"], f"{where}.ego_caused_mv_collisions[{i}]", "<= mv")
        if format != 1:
            _need(r["episode"] == i, f"{where}.episode[{i}]", f"{i}, the episodes in order")
            _same(r["score"], episode_score(r), f"{where}.score[{i}]")
    return rows


def seeds_by_rule(collided: list[bool], available: int, suite) -> int | None:
    """How many seeds a scenario with distinct episodes plays under ``suite``'s stopping rule,
    given which of its episodes count in the suite's ranking ratio (``suite.failed``), in seed
    order; None if ``collided`` is too short to tell."""
    from mixed_traffic.benchmark.stats import wilson

    n = min(suite.probe_episodes, available)
    while n < available:
        if n < suite.min_episodes:
            more = min(suite.min_episodes, available) - n
        else:
            if n > len(collided):
                return None
            low, high = wilson(sum(collided[:n]), n)
            more = min(suite.step_episodes, available - n) if (high - low) / 2 > suite.target_half_width else 0
        if more == 0:
            break
        n += more
    return n


def _narrowing(data, suite) -> tuple[list[str] | None, int | None]:
    """The ``--scenarios`` and ``--episodes`` of a run, checked (None, None: complete)."""
    complete, narrowed = data["complete"], data["narrowed"]
    _need(isinstance(complete, bool), "complete", "true or false", complete)
    if complete:
        _need(narrowed is None, "narrowed", "null in complete results", narrowed)
        return None, None
    _table(narrowed, "narrowed", ("scenarios", "episodes"))
    names, episodes = narrowed["scenarios"], narrowed["episodes"]
    known = names is None or (_is_str_list(names) and names and set(names) <= set(suite.names))
    _need(known and len(set(names or ())) == len(names or ()), "narrowed.scenarios", "null or suite scenarios", names)
    _need(episodes is None or (_is_int(episodes) and episodes >= 1), "narrowed.episodes", "null or >= 1", episodes)
    _need(names is not None or episodes is not None, "narrowed", "scenarios or episodes where complete is false")
    return names, episodes


def _deployment_scenario(name: str, value, suite, episodes: int | None, format: int) -> None:
    from mixed_traffic.benchmark.scoring import score_scenario
    from mixed_traffic.scenarios import load_template

    where = f"scenarios.{name}"
    _need(isinstance(value, dict), where, "an object", value)
    keys = ("seeds", "seeds_played", "deterministic", "episode_records")
    for key in keys if format == 1 else keys[1:]:
        _need(key in value, f"{where}.{key}", "present")
    played, deterministic = value["seeds_played"], value["deterministic"]
    _need(_is_int(played), f"{where}.seeds_played", "an integer", played)
    _need(isinstance(deterministic, bool), f"{where}.deterministic", "true or false", deterministic)
    available = suite.scenario(name).seeds(episodes)
    if format == 1:
        seeds = value["seeds"]
        _need(isinstance(seeds, list) and all(_is_int(s) for s in seeds), f"{where}.seeds", "a list of integers")
        if seeds != available[: len(seeds)] or played != len(seeds):
            raise _Bad(f"{where}.seeds are not the first seeds_played ({played}) seeds of suite {suite.version}")
    else:  # format 2 keeps no seeds: episode i plays the i-th seed, public or derived from the key
        _need(1 <= played <= len(available), f"{where}.seeds_played", f"1 to {len(available)}", played)
    rows = _records(value["episode_records"], f"{where}.episode_records", format)
    figures = score_scenario(rows, played, deterministic, failures=suite.ranking == "failure", format=format)
    _same(value, {"seeds": seeds, **figures} if format == 1 else figures, where)
    if deterministic:
        if load_template(suite.source(name)).is_random or played != suite.probe_episodes or len(rows) != 1:
            raise _Bad(f"{where} claims one distinct episode; only a fixed scenario's probe can say so")
        if format == 1:
            _need(rows[0]["seed"] == seeds[0], f"{where}.episode_records.seed", "the first seed")
    else:
        if format == 1:
            _need([r["seed"] for r in rows] == seeds, f"{where}.episode_records.seed", "the seeds played, in order")
        _need(len(rows) == played, f"{where}.episode_records", f"one record per seed played ({played})")
        probe = {r["fingerprint"] for r in rows[: suite.probe_episodes]}
        if not load_template(suite.source(name)).is_random and len(rows) >= suite.probe_episodes and len(probe) == 1:
            raise _Bad(f"{where}: its probe gave one episode {suite.probe_episodes} times, so it is deterministic")
        expected = seeds_by_rule([suite.failed(r) for r in rows], len(available), suite)
        if expected != len(rows):
            raise _Bad(
                f"{where} played {len(rows)} seeds; suite {suite.version}'s stopping rule plays "
                f"{'more' if expected is None else expected}"
            )


def _training_body(data, suite, episodes: int | None, format: int) -> None:
    from mixed_traffic.benchmark.scoring import score_scenario
    from mixed_traffic.learning.training import train_seed

    track = suite.training
    epochs = track.epochs if episodes is None else min(episodes, track.epochs)
    training = _table(data.get("training"), "training", ("scenario", "epochs", "seeds", "per_seed"))
    expected = {"scenario": track.scenario, "epochs": epochs, "seeds": list(track.seeds)}
    for key, want in expected.items():
        _need(first_difference(training[key], want) is None, f"training.{key}", f"{dumps(want)} in {suite.version}")
    per_seed = _table(training["per_seed"], "training.per_seed", [str(s) for s in track.seeds])
    rows = []
    for s, run in per_seed.items():
        where = f"training.per_seed.{s}"
        _table(run, where, ("collisions", "off_roads", "outcome", "return"))
        for key, (check, what) in (("outcome", RECORD_TYPES["outcome"]), ("return", RECORD_TYPES["return"])):
            cells = run[key]
            _need(isinstance(cells, list) and len(cells) == epochs, f"{where}.{key}", f"{epochs} values")
            for i, cell in enumerate(cells):
                _need(check(cell), f"{where}.{key}[{i}]", what, cell)
        _same(run["collisions"], run["outcome"].count("collision"), f"{where}.collisions")
        _same(run["off_roads"], run["outcome"].count("off-road"), f"{where}.off_roads")
        seeds = [train_seed(int(s), e) if format == 1 else 0 for e in range(epochs)]
        for x, o, r in zip(seeds, run["outcome"], run["return"], strict=True):
            rows.append({"seed": x, "outcome": o, "return": r})
    scenarios = _table(data["scenarios"], "scenarios", (track.scenario,))
    stored = scenarios[track.scenario]
    where = f"scenarios.{track.scenario}"
    filler = dict.fromkeys(RECORD_TYPES, 0)  # the columns training results do not keep
    recomputed = score_scenario([{**filler, **r} for r in rows], len(rows), False, format=1)
    recomputed.pop("episode_records")
    if format == 1:
        recomputed = {"seeds": [r["seed"] for r in rows], **recomputed}
    _table(stored, where, recomputed)
    for key in UNRECORDED_IN_TRAINING:
        _need(_is_number(stored[key]) and stored[key] >= 0, f"{where}.{key}", "a number, at least 0", stored[key])
        recomputed[key] = stored[key]
    _same(stored, recomputed, where)


def results_problem(data) -> str | None:
    """Why the results ``data`` are not what the harness would have written, or None."""
    from mixed_traffic.benchmark.scoring import score_overall, score_per_checkpoint
    from mixed_traffic.benchmark.suite import SUITES

    try:
        _need(isinstance(data, dict), "a results file", "a JSON object")
        for key in TOP_KEYS:
            _need(key in data, key, "present")
        if data.get("format") == 1:
            _need("seed_key_sha256" not in data, "seed_key_sha256", "absent from format 1 (it has no held-out seeds)")
        _need(data["format"] in (1, 2) and _is_int(data["format"]), "format", "1 or 2", data["format"])
        format = data["format"]
        if format != 1:
            key = data.get("seed_key_sha256", "absent")
            _need(key is None or _is_sha256(key), "seed_key_sha256", "null (public seeds) or 64 hex digits", key)
        _need(_is_str(data["suite"]) and data["suite"] in SUITES, "suite", f"one of {', '.join(SUITES)}", data["suite"])
        _need(data["track"] in ("deployment", "training"), "track", "deployment or training", data["track"])
        for key in ("package_version", "commit"):
            _need(_is_str(data[key]), key, "a string", data[key])
        if "environment" in data:  # what it ran with (mixed_traffic.common.provenance); older results lack it
            environment = data["environment"]
            _need(isinstance(environment, dict), "environment", "an object", environment)
            lock = environment.get("lock_sha256")
            _need(lock is None or _is_sha256(lock), "environment.lock_sha256", "64 hex digits or null", lock)
        if "sandboxed" in data:  # only runs with --unsandboxed say so
            _need(data["sandboxed"] is False, "sandboxed", "false where present", data["sandboxed"])
        _submission(data["submission"])
        suite = SUITES[data["suite"]]
        names, episodes = _narrowing(data, suite)
        if data["track"] == "training":
            _training_body(data, suite, episodes, format)
        else:
            _need("training" not in data, "training", "absent from deployment results")
            scenarios = _table(data.get("scenarios"), "scenarios", names or suite.names)
            for name, value in scenarios.items():
                _deployment_scenario(name, value, suite, episodes, format)
        overall = data.get("overall")
        _need(isinstance(overall, dict), "overall", "an object", overall)
        _same(overall, score_overall(data["scenarios"]), "overall")
        several = checkpoint_names(data) if data["track"] == "deployment" else []
        if several:
            _need("per_checkpoint" in data, "per_checkpoint", "present where the submission plays several")
            _same(data["per_checkpoint"], score_per_checkpoint(data["scenarios"], several), "per_checkpoint")
        else:
            _need("per_checkpoint" not in data, "per_checkpoint", "absent unless a submission plays several")
    except _Bad as bad:
        return str(bad)
    return None
