"""Submissions: ``leaderboard/submissions/NAME/submission.toml`` and the files beside it.

```toml
name = "my-agent"
authors = ["Ada Lovelace"]
description = "One line on what it is."
link = "https://example.org/paper"

[agent]
learner = "safe-ddqn"            # a registered learner (mixed_traffic.learners entry point) ...
checkpoint = "model.pt"          # ... with its weights, a file in this folder (optional)
options = { }                    # keyword arguments for the learner's constructor
# entry_point = "my_agent:MyLearner"   # ... or a Learner subclass in a module of this folder
```

Parsing here only reads the TOML and checks files: submitted code is imported and
weights are loaded in a sandboxed worker (:mod:`mixed_traffic.benchmark.sandbox`),
never in the harness's process.
"""

from __future__ import annotations

import hashlib
import re
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

TOP_KEYS = {"name", "authors", "description", "link", "agent"}
AGENT_KEYS = {"learner", "checkpoint", "options", "entry_point"}
ENTRY_POINT = re.compile(r"^[A-Za-z_][\w.]*:[A-Za-z_]\w*$")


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
    checkpoint: str | None  # file name inside the folder
    options: dict = field(default_factory=dict)

    @property
    def checkpoint_path(self) -> Path | None:
        return Path(self.folder) / self.checkpoint if self.checkpoint else None

    def describe(self) -> dict[str, Any]:
        """What results files record about the submission (no absolute paths)."""
        agent: dict[str, Any] = {"learner": self.learner} if self.learner else {"entry_point": self.entry_point}
        if self.checkpoint:
            agent["checkpoint"] = self.checkpoint
            agent["checkpoint_sha256"] = hashlib.sha256(self.checkpoint_path.read_bytes()).hexdigest()
        if self.options:
            agent["options"] = self.options
        return {
            "name": self.name,
            "authors": list(self.authors),
            "description": self.description,
            "link": self.link,
            "agent": agent,
        }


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
        checkpoint=agent.get("checkpoint"),
        options=dict(agent.get("options", {})),
    )


def _problem(data: dict, folder: Path) -> str | None:
    unknown = set(data) - TOP_KEYS
    if unknown:
        return f"unknown key(s) {', '.join(sorted(unknown))}; allowed: {', '.join(sorted(TOP_KEYS))}"
    if not isinstance(data.get("name"), str) or not re.fullmatch(r"[\w.-]+", data["name"]):
        return "'name' must be a string of letters, digits, '.', '_' or '-'"
    if not isinstance(data.get("authors", []), list) or not all(isinstance(a, str) for a in data.get("authors", [])):
        return "'authors' must be a list of strings"
    for key in ("description", "link"):
        if not isinstance(data.get(key, ""), str):
            return f"'{key}' must be a string"
    agent = data.get("agent")
    if not isinstance(agent, dict):
        return "missing [agent] table (learner = ... or entry_point = ...)"
    return _agent_problem(agent, folder)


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
    if checkpoint is not None:
        if not isinstance(checkpoint, str):
            return "[agent] 'checkpoint' must be a file name"
        path = (folder / checkpoint).resolve()
        if not path.is_relative_to(folder):
            return f"[agent] checkpoint {checkpoint!r} lies outside the submission's folder"
        if not path.is_file():
            return f"checkpoint {checkpoint!r} is missing from {folder}"
    return None
