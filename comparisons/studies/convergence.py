"""Step sweeps against the exact solution: errors, observed order, Grid Convergence Index.

For each run (a reference method or an engine setting) and each step h, the run's metrics
and histories are compared with the exact solution sampled on the same grid, so an error
is the method's alone, not the sampling's. A model without an exact solution (crush laws,
an occupant's one-sided belt) is studied by self-convergence instead (truth "consecutive"):
the "error" at step h_i is the change from the next finer step h_{i-1}, histories compared
on the coarser grid; for a method of order p it is C h_{i-1}^p (r^p - 1), so the ratio of
two of them gives p as errors against a truth do (Roache 1998, Verification and
Validation in Computational Science and Engineering, ch. 5).

Observed order: p = log(e(h2) / e(h1)) / log(h2 / h1) over the two finest steps, and a
least-squares slope over all. GCI: Celik et al.'s (2008), comparisons.gci (shared with the
validation uncertainty), from the three finest steps.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from crashval import engines
from crashval.reference import DEFINITIONS, Model, Trajectory, compute, solve
from crashval.reference.model import natural_frequencies

from .. import forked
from ..gci import gci
from ..verify import ratings
from ..verify.verdict import ASYMPTOTIC

HISTORIES = ("wall_force_max", "wall_force_rms", "displacement_max", "displacement_rms")
# Default steps: in the fixed-step methods' asymptotic range, omega_max h from about 0.01 to
# OMEGA_H_MAX = 0.1 (omega_max the model's highest undamped natural frequency): STEPS steps,
# each twice the last, the scenario's step times powers of two. Coarser, the leading error
# term no longer dominates (issue 28: up to omega_max h = 1.8 a contact-free chain showed
# orders 1.11 and 0.757 for first-order methods, 1.02 and 0.94 below 0.1); much finer, RK4's
# error meets rounding.
OMEGA_H_MAX = 0.1
STEPS = 4


def default_steps(model: Model, wall: bool = True) -> list[float]:
    """STEPS steps, s, finest first, each twice the last: the coarsest the largest of the
    scenario's step times a power of two with omega_max h <= OMEGA_H_MAX (omega_max with the
    wall's tangent stiffness when `wall`: natural_frequencies), halved further as far as
    needed to fit in the duration; without a natural frequency (a chain of one free mass)
    from the scenario's step up."""
    omega = float(natural_frequencies(model, wall)[-1])
    coarsest = model.step * 2.0 ** (STEPS - 1)
    if omega > 0:
        coarsest = model.step * 2.0 ** math.floor(math.log2(OMEGA_H_MAX / (omega * model.step)))
    while coarsest > model.duration * (1 + 1e-12):
        coarsest /= 2
    return [coarsest / 2**k for k in reversed(range(STEPS))]


def omega_h(model: Model, steps: list[float], wall: bool = True) -> list[float]:
    """omega_max h of each step (natural_frequencies; the wall as in default_steps)."""
    omega = float(natural_frequencies(model, wall)[-1])
    return [omega * h for h in steps]


def contact_free(model: Model) -> Model:
    """The scenario without contact: the front mass set moving (so the chain's modes are
    excited) with the wall out of its reach for the duration, everything else as given:
    smooth, so every method should show its nominal order. The gap is no larger than that:
    absolute positions far from 0 would raise the rounding floor the errors must clear."""
    gap = 2 * model.speed * model.duration + 1.0
    return dataclasses.replace(model, gap=gap, moving="front", name=f"{model.name}-contact-free")


def history_errors(model: Model, traj: Trajectory, exact: Trajectory) -> dict[str, float]:
    """Max and RMS error of the wall force (over the exact peak force) and of the
    displacements of every mass (over the exact largest displacement); dimensionless."""
    force = ratings.errors(exact.wall_force, traj.wall_force)
    displacement = ratings.errors(exact.x - model.x0, traj.x - model.x0)
    return {"wall_force_max": force["max_error"], "wall_force_rms": force["rms_error"],
            "displacement_max": displacement["max_error"], "displacement_rms": displacement["rms_error"]}


# An observed order is in the asymptotic range when the next coarser pair of steps gives the
# same one within ASYMPTOTIC (the leading error term dominates both: Roache, Verification and
# Validation in Computational Science and Engineering, 1998, ch. 5): the verdict's own, which
# asks the same of the reference's orders before its Richardson check.


def observed_order(steps: list[float], errors: list[float]) -> dict[str, Any]:
    """Order from the two finest steps, the least-squares slope over all, each consecutive
    pair's order (finest first), and whether the finest is asymptotic: the next pair's within
    ASYMPTOTIC, and the error falling (order > ASYMPTOTIC: a flat error is no convergence).
    None where an error is zero or not finite (no order to see)."""
    e, h = np.asarray(errors, dtype=float), np.asarray(steps, dtype=float)
    good = np.isfinite(e) & (e > 0)
    pairs = [float(np.log(e[i + 1] / e[i]) / np.log(h[i + 1] / h[i])) if good[i] and good[i + 1] else None
             for i in range(len(e) - 1)]
    finest = pairs[0] if pairs else None
    fit = float(np.polyfit(np.log(h[good]), np.log(e[good]), 1)[0]) if good.sum() >= 2 else None
    asymptotic = (None if finest is None or len(pairs) < 2 or pairs[1] is None
                  else bool(finest > ASYMPTOTIC and abs(finest - pairs[1]) <= ASYMPTOTIC))
    return {"order": finest, "order_fit": fit, "pair_orders": pairs, "asymptotic": asymptotic}


def finer_steps(steps: list[float], factor: int = 4) -> list[float]:
    """The study's steps `factor` times finer (finest first): where an order that was not
    asymptotic may become so, unless an error floor (rounding, a model difference, the
    grid's sampling of a peak) holds it; the study says which it cannot tell."""
    return [h / factor for h in steps]


def error_floor(steps: list[float], errors: list[float | None]) -> float | None:
    """The step (s) below which the errors stop falling: the finest step whose next finer
    step's error is no smaller (steps finest first); None while they fall all the way. Below
    it something other than the step sets the error: rounding (a float32 engine's
    positions, or absolute positions large against a step's increment)."""
    floor = None
    for i in range(len(steps) - 1, 0, -1):  # coarse to fine
        coarse, fine = errors[i], errors[i - 1]
        if coarse is None or fine is None or not (np.isfinite(coarse) and np.isfinite(fine)):
            continue
        if fine >= coarse:
            floor = steps[i]
            break
    return floor


def truth_of(model: Model) -> str:
    """"exact" (errors against reference.exact) or "consecutive" (self-convergence: the
    model has no exact solution)."""
    return "exact" if model.is_linear else "consecutive"


def on_common_grid(fine: Trajectory, coarse: Trajectory) -> tuple[Trajectory, Trajectory]:
    """`fine` at `coarse`'s sample times (every r-th sample: check_steps makes each step a
    whole multiple of the finer one), both cut to the samples they share."""
    r = round((coarse.t[1] - coarse.t[0]) / (fine.t[1] - fine.t[0])) if len(coarse.t) > 1 else 1
    n = min(len(coarse.t), len(fine.t[::r]))

    def cut(traj: Trajectory, every: int) -> Trajectory:
        return dataclasses.replace(traj, t=traj.t[::every][:n], x=traj.x[::every][:n], v=traj.v[::every][:n],
                                   a=traj.a[::every][:n], wall_force=traj.wall_force[::every][:n])
    return cut(fine, r), cut(coarse, 1)


def sweep(model: Model, runs: list[str], steps: list[float],
          progress: Callable[[str], None] = lambda s: None,
          keep: dict[str, Trajectory] | None = None, unsupported: dict[str, str] | None = None) -> dict[str, Any]:
    """The convergence study: per run name, the steps, wall times, and per metric and
    history the values, the truth's values (None in self-convergence), errors, observed
    order and GCI. If `keep` is a dict, each run's trajectory at the finest step is put in
    it; a run the engine cannot make (NotImplementedError) is left out, its reason put in
    `unsupported`.

    Every other run goes to a forked child (comparisons.forked; the engines' steps hold
    the GIL), the rest and the truth run here meanwhile; each run's wall time is its own
    process's, one run a core. A progress line is numbered by the run's place in the study;
    the child's are told when it is done."""
    steps = sorted(steps)
    total = len(runs) * len(steps)

    def each(names: list[str], tell: Callable[[str], None]) -> dict[str, tuple[list | None, str | None]]:
        return {name: _runs(model, name, steps, runs.index(name) * len(steps), total, tell) for name in names}

    # numba's first load from its cache costs about 0.5 s in a process, whichever function:
    # paid here, before the fork, not inside a timed run (the work-precision figure's).
    coarsest = dataclasses.replace(model, step=steps[-1])
    compute(coarsest, solve(coarsest))
    theirs, mine = runs[0::2], runs[1::2]
    with forked.Child(forked.telling(lambda tell: each(theirs, tell)), fork=len(runs) > 1) as child:
        truth = truth_of(model)
        exact: dict[float, tuple[Trajectory | None, dict[str, float | None]]] = {}
        for h in steps:
            m = dataclasses.replace(model, step=h)
            traj = solve(m, "exact") if truth == "exact" else None
            exact[h] = (traj, compute(m, traj) if traj is not None else dict.fromkeys(DEFINITIONS))
        done = each(mine, progress)
        done_there, lines = child.result()
    for line in lines:
        progress(line)
    done |= done_there
    out: dict[str, Any] = {}
    for name in runs:
        rows, why = done[name]
        if rows is None:
            if unsupported is not None:
                unsupported[name] = why
            continue
        if keep is not None:
            keep[name] = rows[0][2]
        out[name] = _entry(steps, rows, exact, truth)
    return out


def _runs(model: Model, name: str, steps: list[float], before: int, total: int,
          tell: Callable[[str], None]) -> tuple[list | None, str | None]:
    """(rows of (wall time s, metrics, trajectory, model) per step, None), or (None, why)
    when the engine cannot make the run; `before` runs of the study's `total` precede it."""
    rows = []
    try:
        for k, h in enumerate(steps):
            m = dataclasses.replace(model, step=h)
            start = time.perf_counter()
            traj = engines.run(m, name)
            wall = time.perf_counter() - start
            tell(f"[{before + k + 1}/{total}] {name} dt={h:.3g} s: {wall:.3f} s")
            rows.append((wall, compute(m, traj), traj, m))
    except NotImplementedError as exc:
        tell(f"  {name}: UNSUPPORTED ({exc})")
        return None, str(exc)
    return rows, None


def _entry(steps: list[float], rows: list, exact: dict, truth: str) -> dict[str, Any]:
    """One run's errors, orders and GCI from its rows (wall time, metrics, trajectory, model)."""
    first = 0 if truth == "exact" else 1  # self-convergence has no error at the finest step
    entry: dict[str, Any] = {"steps": steps, "wall_time_s": [r[0] for r in rows], "truth": truth, "metrics": {},
                             "histories": {}}
    for key in DEFINITIONS:
        values = [r[1][key] for r in rows]
        truths = [exact[h][1][key] for h in steps] if truth == "exact" else [None] + values[:-1]
        if None in values or None in truths[first:]:  # an optional metric not defined here
            entry["metrics"][key] = {"values": values, "exact": truths, "errors": None, "order": None,
                                     "order_fit": None, "gci": {"p": None, "note": "not defined"}}
            continue
        errors = [None] * first + [abs(v - t) / abs(t) if t else abs(v - t)
                                   for v, t in zip(values[first:], truths[first:])]
        entry["metrics"][key] = {"values": values, "exact": truths if truth == "exact" else [None] * len(steps),
                                 "errors": errors, "error_kind": "relative" if all(truths[first:]) else "absolute",
                                 **observed_order(steps[first:], errors[first:]), "gci": gci(steps, values)}
    if truth == "exact":
        histories = [history_errors(m, traj, exact[h][0]) for (_, _, traj, m), h in zip(rows, steps)]
    else:
        pairs = [on_common_grid(rows[i - 1][2], rows[i][2]) for i in range(1, len(rows))]
        histories = [None] + [history_errors(rows[i][3], coarse, fine) for i, (fine, coarse) in enumerate(pairs, 1)]
    for key in HISTORIES:
        errors = [h[key] if h else None for h in histories]
        entry["histories"][key] = {"errors": errors, **observed_order(steps[first:], errors[first:]),
                                   "floor_step": error_floor(steps[first:], errors[first:])}
    return entry
