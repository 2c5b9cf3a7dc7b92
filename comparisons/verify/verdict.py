"""The verdict on one metric of one run: identical, explained or unexplained.

Every engine variant states the cause of its difference from the reference (engines.Basis).
Per metric, with r the reference's value, v the run's and p the cause's prediction (the
reference's reproduction of the run, computed by the reference), the verdict makes one of
three checks, named on every cell:

reproduction (an IDENTICAL basis, p = r, or a MECHANISM basis): the residual v - p within
    the reproduction's own error,

        |v - p| <= bound = (rounding + basis.reproduction + own(settings)) x scale,
        rounding = ROUNDING_PER_STEP x max(n_steps, 1000) x eps x sqrt(m_max / m_min)  (eps = 2.2e-16);

    times (the peak force's) within half a sample, dt/2: the same sample. The bound does not
    depend on p - r, so a run that lost its mechanism (v = r) misses by |p - r|, one whose
    difference changed sign (v = 2r - p) by 2|p - r|.
richardson (a DISCRETISATION basis, another method for the same continuous model, of order
    >= 2, on a metric whose reference error is asymptotic): p = R = 2 m(dt/2) - m(dt), the
    Richardson extrapolation of the reference (first order) to the continuous solution, and

        |v - R| <= |R - r| / closer + U + (rounding + own(settings)) x scale,
        U = |R - R'|, R' = 2 m(dt/4) - m(dt/2)   (the estimate's own uncertainty),

    that is the run removed at least 1 - 1/closer (basis.closer) of the reference's discretisation error:
    the variant's own error at dt is not estimated (that needs its run at a second step,
    `crashval converge`), so it is bounded by that fraction, stated with its measurement.
    A run that computed the reference's sequence instead (v = r) misses by |R - r|.
band (a DISCRETISATION basis otherwise: a first-order method, whose own error is as large as
    the reference's; a time, quantised to samples; a metric whose observed order from dt,
    dt/2, dt/4 is not 1 within ASYMPTOTIC; a basis whose closer is None): |v - r| <= 2 |R - r| + U + (rounding + own) x
    scale + (dt/2 for a time). A band, said so on the cell: it cannot tell a lost method.

Then `identical` if |v - r| <= rounding x scale (dt/2 for a time), else `explained` if the
check holds, else `unexplained`. scale is the larger of |r|, |p| and the metric's natural
scale for the model (SCALES: a percentage of KE_0 against 100, a length against the car's,
a speed against the impact speed, ...): rounding in a sum is relative to its largest terms.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from dataclasses import dataclass
from enum import Enum

import numpy as np

from crashval import engines
from crashval.reference import DEFINITIONS, Model, ModelError, compute, natural_frequencies, solve
from crashval.reference.model import STANDARD_GRAVITY

EPS = float(np.finfo(float).eps)
# Each step rounds a coordinate through at most this many float64 operations of the
# magnitude of its largest term (the neighbours' spring and damper forces, the wall's, the
# velocity and position updates); N steps add at most linearly. A chain of unequal masses
# carries a heavy mass's force scale onto a light one: sqrt(m_max / m_min), the frequency
# ratio that spread gives. Measured (every preset, every engine's exact reproduction): the
# residual at most 0.18 of this bound (camry-2018-ncap's front deceleration, MuJoCo's
# contact solve; its mass ratio's factor is 57, so without it the bound would be exceeded
# 10 times over); every other default run at most 0.04.
ROUNDING_PER_STEP = 8
# A run of few steps is held to this many steps' rounding: a metric's own sums reach further
# than its steps (the CFC 60 filter's memory is about fs / f_c = 170 samples at 10 kHz, its
# padding more), and an engine's step is itself many operations (Bullet's two-step seed:
# the front deceleration's residual 150 eps of its scale, 75 a step).
ROUNDING_MIN_STEPS = 1000
FLOOR_ABS = 1e-9  # in the metric's unit: a metric of 0 whose natural scale is 0 (a force, a g)
TIME_METRICS = ("peak_contact_force_time_s",)
ASYMPTOTIC = 0.25  # |observed order - 1| from m(dt), m(dt/2), m(dt/4) for Richardson to apply


class State(str, Enum):
    """A metric's verdict (and a run's: its worst metric's)."""

    IDENTICAL = "identical"  # within rounding of the reference
    EXPLAINED = "explained"  # differs, by the predicted difference within its reproduction's bound
    UNEXPLAINED = "unexplained"  # fails

    def __str__(self) -> str:
        return self.value


REPRODUCTION, RICHARDSON, BAND = "reproduction", "richardson", "band"


@dataclass(frozen=True)
class Verdict:
    """One metric's verdict: state, the check made (REPRODUCTION, RICHARDSON, BAND), the
    prediction p (None where none could be made), the bound on |v - p| (on |v - r| for a
    band) and the words of that bound."""

    state: State
    check: str
    predicted: float | None
    bound: float
    bound_basis: str


def rounding(model: Model) -> float:
    """The relative rounding bound of a run of `model`: ROUNDING_PER_STEP x max(n_steps,
    ROUNDING_MIN_STEPS) x eps x sqrt(m_max / m_min)."""
    masses = np.asarray(model.masses, dtype=float)
    steps = max(model.n_steps, ROUNDING_MIN_STEPS)
    return ROUNDING_PER_STEP * steps * EPS * float(np.sqrt(masses.max() / masses.min()))


def natural_scale(key: str, model: Model) -> float:
    """The magnitude a metric's rounding is relative to, in its unit, for `model`: a
    percentage of KE_0 against 100, an energy against KE_0, a length against the car's, a
    speed against the impact speed, an impulse against the momentum, a force against the
    wall's half-sine peak v0 sqrt(k_w m_0), an acceleration against v0 omega_max (the largest a
    mode of the chain and wall takes at the impact speed). A metric of a run where nothing
    happens (no contact: its peaks rounding's noise) is held to these, not to itself."""
    unit = DEFINITIONS[key][0]
    mass = float(np.sum(model.masses))
    if unit == "kN":
        return model.speed * math.sqrt(model.wall_stiffness * float(model.masses[0])) / 1e3
    if unit == "g":
        return model.speed * _omega_max(model) / STANDARD_GRAVITY
    return {"%": 100.0, "kJ": 0.5 * mass * model.speed ** 2 / 1e3, "m/s": model.speed, "N s": mass * model.speed,
            "mm": 1e3 * model.length, "-": 1.0}.get(unit, 0.0)


@functools.lru_cache(maxsize=64)
def _omega_max(model: Model) -> float:  # an eigenproblem of the chain's size: once a model, not once a metric
    return float(natural_frequencies(model)[-1])


def scale(key: str, model: Model, *values: float | None) -> float:
    return max([abs(v) for v in values if v is not None] + [natural_scale(key, model), FLOOR_ABS])


def richardson_levels(model: Model) -> tuple[dict, dict]:
    """The reference's metrics at dt/2 and dt/4 (ModelError where dt/4 takes more samples than a
    history may hold)."""
    half, quarter = (dataclasses.replace(model, step=model.step / f) for f in (2, 4))
    return compute(half, solve(half)), compute(quarter, solve(quarter))


def _asymptotic(m0: float, m1: float, m2: float, floor: float) -> bool:
    d1, d2 = m0 - m1, m1 - m2
    if abs(d2) <= floor or abs(d1) <= floor or d1 * d2 <= 0:
        return False
    return abs(math.log2(d1 / d2) - 1.0) <= ASYMPTOTIC


def metric_verdict(key: str, model: Model, basis: engines.Basis, order: int | None, ref: dict[str, float | None],
                   v: float, p: float | None, levels: tuple[dict, dict] | None, own: float) -> Verdict:
    """The verdict on metric `key`: reference r = ref[key], run v, prediction p (None: none
    could be made; r itself for an identical basis), under `basis` for a variant of nominal `order` with the
    relative error `own` its settings allow; `levels` the reference's metrics at dt/2 and dt/4
    (a discretisation basis)."""
    time, r = key in TIME_METRICS, ref[key]
    rnd = rounding(model)
    s = scale(key, model, r, p)
    same = model.step / 2 if time else rnd * s
    if p is None:
        state = State.IDENTICAL if abs(v - r) <= same else State.UNEXPLAINED
        return Verdict(state, REPRODUCTION, None, same, "no prediction could be made: identical or unexplained")
    if basis.kind != engines.DISCRETISATION:
        extra = basis.reproduction + own
        bound = model.step / 2 if time else (rnd + extra) * s
        words = ("the same sample (dt/2)" if time else
                 f"rounding {rnd:.1e}" + (f" + {basis.reproduction_why} {basis.reproduction:.1e}" if basis.reproduction
                                          else "") + (f" + its settings' {own:.1e}" if own else "")
                 + f", of {s:.4g}")
        ok, check = abs(v - p) <= bound, REPRODUCTION
    else:
        half, quarter = (levels[0].get(key), levels[1].get(key)) if levels else (None, None)
        u = abs(p - (2 * quarter - half)) if half is not None and quarter is not None else abs(p - r)
        floor = (rnd + own) * s
        closer = basis.closer
        richardson = (order is None or order >= 2) and closer is not None and not time and half is not None \
            and quarter is not None and _asymptotic(r, half, quarter, 10 * rnd * s)
        if richardson:
            bound = abs(p - r) / closer + u + floor
            words = (f"|R - r| / {closer:g} + U {u:.2e} + rounding" + (f" + rtol's {own:.1e}" if own else "")
                     + f": the run removes >= {1 - 1 / closer:.0%} of the reference's error")
            ok, check = abs(v - p) <= bound, RICHARDSON
        else:
            bound = 2 * abs(p - r) + u + floor + (model.step / 2 if time else 0.0)
            why = ("a time, quantised to samples" if time else "a first-order method" if order == 1
                   else "the method's own error is not small beside the reference's" if closer is None
                   else "the reference's error is not asymptotic here")
            words = f"band 2 |R - r| + U {u:.2e} + rounding about r ({why})"
            ok, check = abs(v - r) <= bound, BAND
    if not ok:
        state = State.UNEXPLAINED
    elif abs(v - r) <= same:
        state = State.IDENTICAL
    else:
        state = State.EXPLAINED
    return Verdict(state, check, p, bound, words)


def levels_for(model: Model, basis: engines.Basis) -> tuple[dict, dict] | None:
    """The reference at dt/2 and dt/4 for a discretisation basis (None otherwise, or where the
    histories would be too long)."""
    if basis.kind != engines.DISCRETISATION:
        return None
    try:
        return richardson_levels(model)
    except ModelError:
        return None
