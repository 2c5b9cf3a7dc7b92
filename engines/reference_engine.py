"""The reference as an engine: each of its methods a variant, so every run goes through the
same door. Its default is the seed's semi-implicit Euler, which every comparison is against."""

from __future__ import annotations

from dataclasses import dataclass

from crashval.reference import DEFAULT_METHOD, METHODS, ORDERS, Model, Trajectory, check_method, family, solve
from crashval.reference.integrators import ADAPTIVE

from .base import ANOTHER_METHOD, DISSIPATIVE_METHOD, UNDER_CONTROL, Engine, Variant, another_method
from .base import SAME_EQUATIONS as _SEED


@dataclass(frozen=True)
class ReferenceSettings:
    """method: a key of reference.METHODS, generalized-alpha-rhoR, an adaptive method
    (dopri5 or bs32 with its tolerances, reference.integrators.adaptive), or "exact"."""

    method: str = DEFAULT_METHOD


# The work-precision study's tolerances: down to where each pair's error meets rounding on the
# seed (dopri5 near 1e-11), bs32 stopped sooner (1e5 steps at 1e-10).
RTOLS = {"dopri5": (1e-4, 1e-5, 1e-6, 1e-7, 1e-8, 1e-9, 1e-10), "bs32": (1e-3, 1e-4, 1e-5, 1e-6, 1e-7, 1e-8)}


def settings(variant: str) -> ReferenceSettings:
    return ReferenceSettings(method=check_method(variant or DEFAULT_METHOD))


def run(model: Model, config: ReferenceSettings) -> Trajectory:
    return solve(model, config.method)


def _lookup(variant: str) -> str:
    return "" if variant in ("", DEFAULT_METHOD) else family(variant)


ENGINE = Engine(
    "reference",
    (Variant("", ORDERS[DEFAULT_METHOD], _SEED, default=True, smooth=True),)
    + tuple(Variant(m, ORDERS[m], DISSIPATIVE_METHOD if getattr(METHODS[m], "NUMERICAL_DISSIPATION", False)
                    else ANOTHER_METHOD, another_method, smooth=True) for m in METHODS if m != DEFAULT_METHOD)
    # Adaptive: their error is rtol's, not the step's, so the step sweep leaves them out
    # (study False); the work-precision study (comparisons.studies.adaptive) sweeps rtol.
    + tuple(Variant(p, module.ORDER, UNDER_CONTROL, another_method, study=False, rtols=RTOLS[p])
            for p, module in ADAPTIVE.items())
    + (Variant("exact", None, ANOTHER_METHOD, another_method, study=False),),
    settings, run, _lookup)
