"""Submissions: ``leaderboard/submissions/NAME/submission.toml`` and the files beside it.

```toml
name = "my-agent"
authors = ["Ada Lovelace"]
description = "One line on what it is."
link = "https://example.org/paper"

[agent]
learner = "safe-ddqn"            # a registered learner (mixed_traffic.learners entry point) ...
checkpoint = "model.pt"          # ... with its weights, a file in this folder (optional),
# checkpoint = ["seed-0.pt", "seed-1.pt", "seed-2.pt"]  # ... or several, played in turn
options = { }                    # keyword arguments for the learner's constructor
# entry_point = "my_agent:MyLearner"   # ... or a Learner subclass in a module of this folder
```

Parsing here only reads the TOML and checks files: submitted code is imported and
weights are loaded in a sandboxed worker (:mod:`mixed_traffic.benchmark.sandbox`),
never in the harness's process. A submission's name is its folder's name (ASCII letters,
digits and ``-``), and :func:`files_sha256` fingerprints the folder's files as loaded, so
results files can be checked against the folder they came from.

Several checkpoints (one per training seed, say) make one submission scored over all of
them: the episode of env seed ``s`` is played by checkpoint ``s mod n``
(:func:`checkpoint_index`), and the results give the figures of each beside the overall
ones (``per_checkpoint``).
"""

from __future__ import annotations

import hashlib
import os
import re
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any
from urllib.parse import urlsplit

TOP_KEYS = {"name", "authors", "description", "link", "agent"}
AGENT_KEYS = {"learner", "checkpoint", "options", "entry_point"}
ENTRY_POINT = re.compile(r"^[A-Za-z_][\w.]*:[A-Za-z_]\w*$")
NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9-]{0,63}")  # ASCII only: no look-alike letters, no paths
NAME_RULE = "1 to 64 ASCII letters, digits or '-', starting with a letter or digit"
LINK_SCHEMES = ("http", "https")
MAX_CHECKPOINTS = 10  # at most the suites' probe: a fixed scenario's probe plays every checkpoint
HASH_SKIPPED = ("__pycache__",)  # folders Python writes beside imported modules (a module.pyc elsewhere counts)


class SubmissionError(ValueError):
    """A submission that cannot be evaluated: missing, malformed, or failing when run."""


@dataclass(frozen=True)
class Submission:
    name: str
    folder: str  # absolute path of the submission's folder
    authors: tuple[str, ...]
    description: str
    link: str
    learner: str | None  # a registered learner's name, or None with an entry point
    entry_point: str | None  # "module:Class" in the folder
    checkpoint: str | tuple[str, ...] | None  # file name inside the folder, or several played in turn
    options: dict = field(default_factory=dict)
    files_sha256: str = ""  # :func:`files_sha256` of the folder when it was loaded

    @property
    def checkpoints(self) -> tuple[str, ...]:
        """The checkpoint file names: none, one, or several played in turn."""
        if not self.checkpoint:
            return ()
        return (self.checkpoint,) if isinstance(self.checkpoint, str) else tuple(self.checkpoint)

    @property
    def checkpoint_path(self) -> Path | None:
        """The one checkpoint's path (None without one, or with several)."""
        return Path(self.folder) / self.checkpoint if isinstance(self.checkpoint, str) and self.checkpoint else None

    def describe(self) -> dict[str, Any]:
        """What results files record about the submission (no absolute paths)."""
        agent: dict[str, Any] = {"learner": self.learner} if self.learner else {"entry_point": self.entry_point}
        if self.checkpoint:
            hashes = [hashlib.sha256((Path(self.folder) / name).read_bytes()).hexdigest() for name in self.checkpoints]
            several = not isinstance(self.checkpoint, str)
            agent["checkpoint"] = list(self.checkpoints) if several else self.checkpoint
            agent["checkpoint_sha256"] = hashes if several else hashes[0]
        if self.options:
            agent["options"] = self.options
        return {
            "name": self.name,
            "authors": list(self.authors),
            "description": self.description,
            "link": self.link,
            "agent": agent,
            "files_sha256": self.files_sha256,
        }


def checkpoint_index(seed: int, count: int) -> int:
    """Which of ``count`` checkpoints plays the episode of env seed ``seed``: ``seed mod count``."""
    return seed % count


def name_problem(name) -> str | None:
    """Why ``name`` cannot name a submission, or None."""
    if not isinstance(name, str) or not NAME.fullmatch(name):
        return f"a submission's name is {NAME_RULE}, got {name!r}"
    return None


def link_problem(link) -> str | None:
    """Why ``link`` cannot be a submission's link ("" or an http(s) address), or None."""
    if not isinstance(link, str):
        return "'link' must be a string"
    if link == "":
        return None
    try:
        parts = urlsplit(link)
    except ValueError:
        parts = None
    printable = link.isprintable() and not any(c.isspace() for c in link)
    if parts is None or parts.scheme.lower() not in LINK_SCHEMES or not parts.netloc or not printable:
        return f"'link' must be empty or an http:// or https:// address, got {link[:80]!r}"
    return None


def files_sha256(folder: str | Path) -> str:
    """SHA-256 of a submission's files: of the lines ``"<sha256 of the file>  <path>\\n"``, one per
    regular file under ``folder`` (relative POSIX paths, sorted; ``__pycache__`` folders left out),
    which is what ``sha256sum`` prints for them. Symbolic links, other special files and
    names with control characters or backslashes raise :class:`SubmissionError`."""
    folder = Path(folder)
    lines = []
    for top, dirs, files in os.walk(folder):
        dirs[:] = [d for d in dirs if d not in HASH_SKIPPED]
        for entry in dirs + files:
            path = Path(top) / entry
            rel = path.relative_to(folder).as_posix()
            if path.is_symlink() or not (path.is_dir() or path.is_file()):
                raise SubmissionError(f"{folder}: {rel!r} is not a plain file or folder (links are not allowed)")
            if not rel.isprintable() or "\\" in rel:
                raise SubmissionError(f"{folder}: file name {rel!r} has a control character or a backslash")
            if path.is_file():
                with open(path, "rb") as handle:
                    lines.append(f"{hashlib.file_digest(handle, 'sha256').hexdigest()}  {rel}\n")
    return hashlib.sha256("".join(sorted(lines, key=lambda line: line[66:])).encode()).hexdigest()


def find_submission(name_or_path: str, root: str | Path = "leaderboard/submissions") -> Path:
    """The folder of a submission given by name (under ``root``) or by path."""
    path = Path(name_or_path)
    if not path.is_dir():
        path = Path(root) / name_or_path
    if not (path / "submission.toml").is_file():
        known = sorted(p.name for p in Path(root).glob("*") if (p / "submission.toml").is_file())
        raise SubmissionError(
            f"no submission {name_or_path!r}: neither it nor {path} holds a submission.toml"
            + (f" (submissions in {root}: {', '.join(known)})" if known else "")
        )
    return path.resolve()


def load_submission(folder: str | Path) -> Submission:
    """Read and check ``folder/submission.toml``; any problem raises one-line :class:`SubmissionError`."""
    folder = Path(folder).resolve()
    source = folder / "submission.toml"
    try:
        data = tomllib.loads(source.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise SubmissionError(f"{source} does not exist") from None
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as error:
        raise SubmissionError(f"{source}: not valid TOML: {error}") from None
    problem = _problem(data, folder)
    if problem:
        raise SubmissionError(f"{source}: {problem}")
    agent = data["agent"]
    return Submission(
        name=data["name"],
        folder=str(folder),
        authors=tuple(data.get("authors", ())),
        description=data.get("description", ""),
        link=data.get("link", ""),
        learner=agent.get("learner"),
        entry_point=agent.get("entry_point"),
        checkpoint=tuple(checkpoint) if isinstance(checkpoint := agent.get("checkpoint"), list) else checkpoint,
        options=dict(agent.get("options", {})),
        files_sha256=files_sha256(folder),
    )


def _problem(data: dict, folder: Path) -> str | None:
    unknown = set(data) - TOP_KEYS
    if unknown:
        return f"unknown key(s) {', '.join(sorted(unknown))}; allowed: {', '.join(sorted(TOP_KEYS))}"
    if name_problem(data.get("name")):
        return f"'name' must be {NAME_RULE}, got {data.get('name')!r}"
    if not isinstance(data.get("authors", []), list) or not all(isinstance(a, str) for a in data.get("authors", [])):
        return "'authors' must be a list of strings"
    if not isinstance(data.get("description", ""), str):
        return "'description' must be a string"
    if link_problem(data.get("link", "")):
        return link_problem(data.get("link", ""))
    agent = data.get("agent")
    if not isinstance(agent, dict):
        return "missing [agent] table (learner = ... or entry_point = ...)"
    problem = _agent_problem(agent, folder)
    if problem is None and data["name"] != folder.name:
        problem = f"'name' is {data['name']!r} but the folder is {folder.name!r}: a submission's name is its folder's"
    return problem


def _agent_problem(agent: dict, folder: Path) -> str | None:
    unknown = set(agent) - AGENT_KEYS
    if unknown:
        return f"unknown key(s) in [agent]: {', '.join(sorted(unknown))}; allowed: {', '.join(sorted(AGENT_KEYS))}"
    if ("learner" in agent) == ("entry_point" in agent):
        return "[agent] needs exactly one of 'learner' (a registered learner) or 'entry_point' ('module:Class')"
    if "learner" in agent and not isinstance(agent["learner"], str):
        return "[agent] 'learner' must be a string"
    entry = agent.get("entry_point")
    if "entry_point" in agent and not (isinstance(entry, str) and ENTRY_POINT.match(entry)):
        return f"[agent] 'entry_point' must look like 'module:Class', got {agent['entry_point']!r}"
    if not isinstance(agent.get("options", {}), dict):
        return "[agent] 'options' must be a table"
    checkpoint = agent.get("checkpoint")
    if checkpoint is None:
        return None
    several = isinstance(checkpoint, list)
    names = checkpoint if several else [checkpoint]
    if not all(isinstance(name, str) and name for name in names):
        return "[agent] 'checkpoint' must be a file name or a list of file names"
    if several and not 2 <= len(names) <= MAX_CHECKPOINTS:
        return f"[agent] a list of checkpoints holds 2 to {MAX_CHECKPOINTS} file names, got {len(names)}"
    if len(set(names)) != len(names):
        return "[agent] the list of checkpoints names a file twice"
    outside = [name for name in names if not (folder / name).resolve().is_relative_to(folder)]
    if outside:
        return f"[agent] checkpoint {outside[0]!r} lies outside the submission's folder"
    missing = [name for name in names if not (folder / name).resolve().is_file()]
    if missing:
        return f"checkpoint {missing[0]!r} is missing from {folder}"
    return None


def one_per_name(submissions: list[Submission]) -> None:
    """Raise :class:`SubmissionError` if two of ``submissions`` share a name (letter case aside):
    their results files would overwrite each other."""
    seen: dict[str, Submission] = {}
    for s in submissions:
        first = seen.setdefault(s.name.casefold(), s)
        if first is not s:
            raise SubmissionError(
                f"two submissions named {s.name!r} in one batch ({first.folder} and {s.folder}); "
                "each name gets one results file"
            )
