"""Argument types of the commands' numeric options: a bad value is one line naming what is allowed.

``type=int`` would answer ``invalid int value: 'three'`` and let ``-3`` through to fail later;
these say the range and refuse out-of-range values while the arguments are read.
"""

from __future__ import annotations

import argparse
import math
from dataclasses import dataclass


@dataclass(frozen=True)
class Whole:
    """A whole number of at least ``minimum`` (and at most ``maximum``, where one is given)."""

    minimum: int = 0
    maximum: int | None = None

    def __call__(self, text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            value = None
        if self.maximum is not None and (value is None or not self.minimum <= value <= self.maximum):
            raise argparse.ArgumentTypeError(
                f"must be a whole number from {self.minimum} to {self.maximum}, got {text!r}"
            )
        if value is None or value < self.minimum:
            raise argparse.ArgumentTypeError(f"must be a whole number of at least {self.minimum}, got {text!r}")
        return value


@dataclass(frozen=True)
class Real:
    """A finite number of at least ``minimum`` (above it, with ``strict``)."""

    minimum: float = 0.0
    strict: bool = False

    def __call__(self, text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            value = math.nan
        low_enough = value <= self.minimum if self.strict else value < self.minimum
        if not math.isfinite(value) or low_enough:
            bound = f"above {self.minimum:g}" if self.strict else f"of at least {self.minimum:g}"
            raise argparse.ArgumentTypeError(f"must be a finite number {bound}, got {text!r}")
        return value


SEED = Whole(0)  # numpy's generators take no negative seed
COUNT = Whole(1)  # episodes, epochs, workers, threads ...
POSITIVE = Real(0.0, strict=True)  # durations, speeds, lengths
