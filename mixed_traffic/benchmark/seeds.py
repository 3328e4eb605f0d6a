"""Evaluation seeds: public development seeds, or held-out seeds derived from a secret key.

Without a key a suite plays its published seeds (:mod:`~mixed_traffic.benchmark.suite`):
anyone can know them, so a policy may recognise an episode and replay it. With a key
(``evaluate --seed-key FILE``) every env seed is ``HMAC-SHA256(key, label)`` cut to 63
bits, the label naming the suite, the scenario (or the training track) and the episode's
index; nobody without the key can tell them. Results record the key's SHA-256, a
commitment, never the key nor the seeds; once the key is published anyone can derive the
seeds and verify (``leaderboard verify --seed-key FILE``).
"""

from __future__ import annotations

import hashlib
import hmac
import os
import secrets
import stat
from pathlib import Path

MIN_KEY_BYTES = 16  # a key shorter than this could be guessed
MAX_KEY_BYTES = 4096
SEED_BITS = 63  # env seeds are non-negative int64s


class SeedKeyError(ValueError):
    """A key file that cannot be a seed key."""


class SeedKey:
    """The secret of one evaluation round."""

    def __init__(self, secret: bytes):
        if not MIN_KEY_BYTES <= len(secret) <= MAX_KEY_BYTES:
            raise SeedKeyError(f"a seed key holds {MIN_KEY_BYTES} to {MAX_KEY_BYTES} bytes, this one {len(secret)}")
        self._secret = secret

    @classmethod
    def from_file(cls, path: str | os.PathLike) -> SeedKey:
        """The key in ``path``: its bytes, surrounding whitespace left out. Only a regular file is
        read (a pipe or a device would block or never end)."""
        try:
            if not stat.S_ISREG(os.stat(path).st_mode):
                raise SeedKeyError(f"the seed key {path} is not a regular file")
            with open(path, "rb") as handle:
                secret = handle.read(MAX_KEY_BYTES + 1).strip()
        except OSError as error:
            raise SeedKeyError(f"cannot read the seed key {path}: {error.strerror or error}") from None
        try:
            return cls(secret)
        except SeedKeyError as error:
            raise SeedKeyError(f"{path}: {error}") from None

    @property
    def sha256(self) -> str:
        """The commitment results record: the key's SHA-256, in hex."""
        return hashlib.sha256(self._secret).hexdigest()

    def seed(self, *label: object) -> int:
        """The seed of ``label`` (its parts joined by ``/``): HMAC-SHA256 of the key, cut to 63 bits."""
        text = "/".join(str(part) for part in ("mixed-traffic", *label))
        digest = hmac.new(self._secret, text.encode(), hashlib.sha256).digest()
        return int.from_bytes(digest[:8], "big") >> (64 - SEED_BITS)

    def __repr__(self) -> str:  # never the secret
        return f"SeedKey(sha256={self.sha256[:12]}...)"


def new_key_file(path: str | os.PathLike) -> SeedKey:
    """Write a fresh random key (32 bytes, hex) to ``path``, readable by its owner only; never
    overwrites a file."""
    secret = secrets.token_hex(32).encode()
    path = Path(path)
    try:
        fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    except FileExistsError:
        raise SeedKeyError(f"{path} exists; a key is never overwritten") from None
    except OSError as error:
        raise SeedKeyError(f"cannot write {path}: {error.strerror or error}") from None
    with os.fdopen(fd, "wb") as handle:
        handle.write(secret + b"\n")
    return SeedKey(secret)
