"""The reference as an engine: each of its methods a variant, so every run goes through the
same door. Its default is the seed's semi-implicit Euler, which every comparison is against."""

from __future__ import annotations

from dataclasses import dataclass

from crashval.reference import DEFAULT_METHOD, METHODS, ORDERS, Model, Trajectory, check_method, family, solve
from crashval.reference.integrators import ADAPTIVE

from .base import ANOTHER_METHOD, UNDER_CONTROL, Engine, Variant, another_method
from .base import SAME_EQUATIONS as _SEED


@dataclass(frozen=True)
class ReferenceSettings:
    """method: a key of reference.METHODS, generalized-alpha-rhoR, an adaptive method
    (dopri5 or bs32 with its tolerances, reference.integrators.adaptive), or "exact"."""

    method: str = DEFAULT_METHOD


def settings(variant: str) -> ReferenceSettings:
    return ReferenceSettings(method=check_method(variant or DEFAULT_METHOD))


def run(model: Model, config: ReferenceSettings) -> Trajectory:
    return solve(model, config.method)


def _lookup(variant: str) -> str:
    return "" if variant in ("", DEFAULT_METHOD) else family(variant)


ENGINE = Engine(
    "reference",
    (Variant("", ORDERS[DEFAULT_METHOD], _SEED, default=True, smooth=True),)
    + tuple(Variant(m, ORDERS[m], ANOTHER_METHOD, another_method, smooth=True) for m in METHODS if m != DEFAULT_METHOD)
    # Adaptive: their error is rtol's, not the step's, so the step sweep leaves them out
    # (study False); the work-precision study (comparisons.studies.adaptive) sweeps rtol.
    + tuple(Variant(p, module.ORDER, UNDER_CONTROL, another_method, study=False) for p, module in ADAPTIVE.items())
    + (Variant("exact", None, ANOTHER_METHOD, another_method, study=False),),
    settings, run, _lookup)
