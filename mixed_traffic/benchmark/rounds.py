"""Evaluation rounds: which held-out seed keys the board trusts (``leaderboard/rounds.toml``).

A round is one secret key (:mod:`~mixed_traffic.benchmark.seeds`). While it is open the
maintainer alone holds the key and evaluates submissions under it; ``rounds.toml`` holds
only its commitment, the key's SHA-256, so that the board shows those results and no
others made on held-out seeds. When the round closes the key is published beside the file
and named there, and anyone can verify every result of the round::

    [[round]]
    name = "1"
    key_sha256 = "<64 hex digits>"
    key = "keys/round-1.key"   # once the round has closed: the published key, relative to this file
"""

from __future__ import annotations

import re
import tomllib
from dataclasses import dataclass
from pathlib import Path

from mixed_traffic.benchmark.seeds import SeedKey, SeedKeyError

SHA256 = re.compile(r"[0-9a-f]{64}")
ROUND_KEYS = ("name", "key_sha256", "key")


class RoundsError(ValueError):
    """A rounds file that cannot be read, or a published key that is not the one committed to."""


@dataclass(frozen=True)
class Round:
    name: str
    key_sha256: str  # the commitment
    key: Path | None = None  # the published key, once the round has closed

    @property
    def closed(self) -> bool:
        return self.key is not None


def load_rounds(path: str | Path) -> tuple[Round, ...]:
    """The rounds of ``path``; none where the file does not exist."""
    path = Path(path)
    if not path.exists():
        return ()
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as error:
        raise RoundsError(f"{path}: unreadable ({error})") from None
    rounds = []
    for i, table in enumerate(data.get("round", [])):
        where = f"{path}: round {i + 1}"
        if not isinstance(table, dict) or set(table) - set(ROUND_KEYS) or not {"name", "key_sha256"} <= set(table):
            raise RoundsError(f"{where} needs name and key_sha256 (and key once closed), nothing else")
        if not isinstance(table["key_sha256"], str) or not SHA256.fullmatch(table["key_sha256"]):
            raise RoundsError(f"{where}: key_sha256 must be 64 lowercase hex digits")
        key = None
        if "key" in table:
            key = path.parent / str(table["key"])
            try:
                published = SeedKey.from_file(key)
            except SeedKeyError as error:
                raise RoundsError(f"{where}: {error}") from None
            if published.sha256 != table["key_sha256"]:
                raise RoundsError(f"{where}: the published key {key} is not the one its key_sha256 commits to")
        rounds.append(Round(str(table["name"]), table["key_sha256"], key))
    if len({r.name for r in rounds}) != len(rounds):
        raise RoundsError(f"{path}: two rounds share a name")
    return tuple(rounds)
