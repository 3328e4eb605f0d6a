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
# lockstep = false               # its tasks one at a time in a policy process (state kept outside the learner)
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
import posixpath
import re
import stat
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any
from urllib.parse import urlsplit

TOP_KEYS = {"name", "authors", "description", "link", "agent"}
AGENT_KEYS = {"learner", "checkpoint", "options", "entry_point", "lockstep"}
ENTRY_POINT = re.compile(r"^[A-Za-z_][\w.]*:[A-Za-z_]\w*$")
NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9-]{0,63}")  # ASCII only: no look-alike letters, no paths
NAME_RULE = "1 to 64 ASCII letters, digits or '-', starting with a letter or digit"
LINK_SCHEMES = ("http", "https")
MAX_CHECKPOINTS = 10  # at most the suites' probe: a fixed scenario's probe plays every checkpoint
HASH_SKIPPED = ("__pycache__",)  # folders Python writes beside imported modules (a module.pyc elsewhere counts)
MAX_SUBMISSION_MB = 1024  # [MiB] the most a folder's files may hold together, checkpoints included (--submission-mb)
MAX_FILES = 10_000  # files and folders in one submission
MAX_PATH = 1024  # [characters] of a file's path inside its folder
MAX_TOML_BYTES = 2**20  # [bytes] of submission.toml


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
    checkpoint_sha256: tuple[str, ...] = ()  # of each checkpoint, in order, as hashed when the folder was loaded
    lockstep: bool = True  # False: its policy process plays one task at a time (evaluate's --lockstep 1)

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
            hashes = list(self.checkpoint_sha256)
            several = not isinstance(self.checkpoint, str)
            agent["checkpoint"] = list(self.checkpoints) if several else self.checkpoint
            agent["checkpoint_sha256"] = hashes if several else hashes[0]
        if self.options:
            agent["options"] = self.options
        if not self.lockstep:
            agent["lockstep"] = False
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


def files_sha256(folder: str | Path, max_bytes: int = MAX_SUBMISSION_MB * 2**20) -> str:
    """SHA-256 of a submission's files: of the lines ``"<sha256 of the file>  <path>\\n"``, one per
    regular file under ``folder`` (relative POSIX paths, sorted; ``__pycache__`` folders left out),
    which is what ``sha256sum`` prints for them. Anything :func:`folder_files` refuses raises
    :class:`SubmissionError`."""
    return _combined(folder_files(folder, max_bytes))


def _combined(hashes: dict[str, str]) -> str:
    lines = sorted(f"{sha}  {rel}\n" for rel, sha in hashes.items())
    return hashlib.sha256("".join(sorted(lines, key=lambda line: line[66:])).encode()).hexdigest()


def folder_files(folder: str | Path, max_bytes: int = MAX_SUBMISSION_MB * 2**20) -> dict[str, str]:
    """``{relative POSIX path: sha256}`` of every regular file under ``folder``, each read as a stream.

    Nothing is followed: a symbolic link anywhere, a device, pipe or socket, a name with a
    control character or a backslash, a path of over :data:`MAX_PATH` characters, more than
    :data:`MAX_FILES` entries, files holding more than ``max_bytes`` together, or a file or
    folder that cannot be read each raise :class:`SubmissionError` (one line)."""
    folder = str(folder)
    hashes, total, count, todo = {}, 0, 0, [""]
    while todo:
        here = todo.pop()
        try:
            with os.scandir(os.path.join(folder, here)) as listing:
                entries = sorted(listing, key=lambda entry: entry.name)
        except OSError as error:
            raise SubmissionError(f"{folder}: cannot list {here or '.'!r}: {error.strerror}") from None
        for entry in entries:
            rel = f"{here}/{entry.name}" if here else entry.name
            if not rel.isprintable() or "\\" in rel:
                raise SubmissionError(f"{folder}: file name {rel[:120]!r} has a control character or a backslash")
            if len(rel) > MAX_PATH:
                raise SubmissionError(f"{folder}: the path {rel[:60]!r}... is over {MAX_PATH} characters")
            count += 1
            if count > MAX_FILES:
                raise SubmissionError(f"{folder}: more than {MAX_FILES} files and folders")
            try:
                info = entry.stat(follow_symlinks=False)
            except OSError as error:
                raise SubmissionError(f"{folder}: cannot read {rel!r}: {error.strerror}") from None
            if stat.S_ISDIR(info.st_mode):
                if entry.name not in HASH_SKIPPED:
                    todo.append(rel)
                continue
            if not stat.S_ISREG(info.st_mode):
                raise SubmissionError(f"{folder}: {rel!r} is not a plain file or folder (links are not allowed)")
            total += info.st_size
            if total > max_bytes:
                raise SubmissionError(
                    f"{folder}: its files hold more than {max_bytes / 2**20:g} MiB (the most a submission may hold)"
                )
            sha, size = _file_sha256(os.path.join(folder, rel), folder, rel, info.st_size)
            if size != info.st_size:
                raise SubmissionError(f"{folder}: {rel!r} changed while it was read")
            hashes[rel] = sha
    return hashes


def _file_sha256(path: str, folder: str, rel: str, most: int) -> tuple[str, int]:
    """(sha256, bytes) of a regular file, opened without following a link or blocking on a pipe;
    reading stops past ``most`` bytes (a file that grew since it was listed)."""
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NOFOLLOW | os.O_NONBLOCK | os.O_CLOEXEC)
    except OSError as error:
        raise SubmissionError(f"{folder}: cannot read {rel!r}: {error.strerror}") from None
    with os.fdopen(fd, "rb") as handle:
        if not stat.S_ISREG(os.fstat(fd).st_mode):
            raise SubmissionError(f"{folder}: {rel!r} is not a plain file or folder (links are not allowed)")
        digest, size = hashlib.sha256(), 0
        try:
            while size <= most and (chunk := handle.read(2**20)):
                digest.update(chunk)
                size += len(chunk)
        except OSError as error:
            raise SubmissionError(f"{folder}: cannot read {rel!r}: {error.strerror}") from None
        return digest.hexdigest(), size


def find_submission(name_or_path: str, root: str | Path = "leaderboard/submissions") -> Path:
    """The folder of a submission given by name (under ``root``) or by path."""
    try:
        path = Path(name_or_path)
        if not path.is_dir():
            path = Path(root) / name_or_path
        found = (path / "submission.toml").is_file()
        linked = path.is_symlink()
    except (OSError, ValueError):  # a NUL, a name too long for the filesystem
        raise SubmissionError(f"no submission {name_or_path[:80]!r}: not a name or folder that can be read") from None
    if linked:
        raise SubmissionError(f"{path} is a symbolic link, not a submission's folder")
    if not found:
        known = sorted(p.name for p in Path(root).glob("*") if (p / "submission.toml").is_file())
        raise SubmissionError(
            f"no submission {name_or_path!r}: neither it nor {path} holds a submission.toml"
            + (f" (submissions in {root}: {', '.join(known)})" if known else "")
        )
    return path.resolve()


def load_submission(folder: str | Path, max_bytes: int = MAX_SUBMISSION_MB * 2**20) -> Submission:
    """Read and check ``folder/submission.toml`` and the files beside it; any problem raises one-line
    :class:`SubmissionError`. The files are walked (and hashed) first, without following links, so
    that nothing the folder holds is opened as anything but a plain file of at most ``max_bytes``."""
    try:
        folder = Path(folder)
        if folder.is_symlink():
            raise SubmissionError(f"{folder} is a symbolic link, not a submission's folder")
        folder = folder.resolve()
    except (OSError, ValueError) as error:
        raise SubmissionError(f"{str(folder)[:200]!r} is not a folder that can be read: {error}") from None
    source = folder / "submission.toml"
    if not os.path.lexists(source):
        raise SubmissionError(f"{source} does not exist")
    hashes = folder_files(folder, max_bytes)
    if "submission.toml" not in hashes:
        raise SubmissionError(f"{source} is not a plain file")
    try:
        with os.fdopen(os.open(source, os.O_RDONLY | os.O_NOFOLLOW | os.O_NONBLOCK | os.O_CLOEXEC), "rb") as handle:
            text = handle.read(MAX_TOML_BYTES + 1)  # a link or pipe put there since the walk fails, never blocks
        if len(text) > MAX_TOML_BYTES:
            raise SubmissionError(f"{source}: over {MAX_TOML_BYTES} bytes")
        data = tomllib.loads(text.decode("utf-8"))
    except OSError as error:
        raise SubmissionError(f"{source}: cannot read it: {error.strerror}") from None
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as error:
        raise SubmissionError(f"{source}: not valid TOML: {error}") from None
    problem = _problem(data, folder, hashes)
    if problem:
        raise SubmissionError(f"{source}: {problem}")
    agent = data["agent"]
    checkpoint = agent.get("checkpoint")
    checkpoints = checkpoint if isinstance(checkpoint, list) else [checkpoint] if checkpoint else []
    return Submission(
        name=data["name"],
        folder=str(folder),
        authors=tuple(data.get("authors", ())),
        description=data.get("description", ""),
        link=data.get("link", ""),
        learner=agent.get("learner"),
        entry_point=agent.get("entry_point"),
        checkpoint=tuple(checkpoint) if isinstance(checkpoint, list) else checkpoint,
        options=dict(agent.get("options", {})),
        files_sha256=_combined(hashes),
        checkpoint_sha256=tuple(hashes[posixpath.normpath(name)] for name in checkpoints),
        lockstep=agent.get("lockstep", True),
    )


def _problem(data: dict, folder: Path, files: dict[str, str]) -> str | None:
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
    problem = _agent_problem(agent, folder, files)
    if problem is None and data["name"] != folder.name:
        problem = f"'name' is {data['name']!r} but the folder is {folder.name!r}: a submission's name is its folder's"
    return problem


def _agent_problem(agent: dict, folder: Path, files: dict[str, str]) -> str | None:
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
    if not isinstance(agent.get("lockstep", True), bool):
        return "[agent] 'lockstep' must be true or false"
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
    # Names are looked up among the files walked, never opened: no path of the submitter's reaches the filesystem
    outside = [name for name in names if name.startswith("/") or posixpath.normpath(name).startswith("..")]
    if outside:
        return f"[agent] checkpoint {outside[0][:80]!r} lies outside the submission's folder"
    missing = [name for name in names if posixpath.normpath(name) not in files]
    if missing:
        return f"checkpoint {missing[0][:80]!r} is missing from {folder} (a checkpoint is a plain file of the folder)"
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
