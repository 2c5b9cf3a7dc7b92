"""How a run or a sweep's variant ended."""

from __future__ import annotations

from enum import Enum


class Status(str, Enum):
    """Only OK runs and variants have metrics; the others are never printed as results."""

    OK = "ok"
    DIVERGED = "diverged"  # energy left DIVERGENCE_ENERGY_FACTOR x KE_0, or not finite
    UNSTABLE = "unstable"  # above the stability limit, bounded only by the one-sided wall
    UNSUPPORTED = "unsupported"  # the engine cannot express a feature of the model
    FAILED = "failed"  # the engine raised
    INVALID = "invalid"  # a sweep's variant the model refuses (a parameter outside its range)

    def __str__(self) -> str:
        return self.value
