"""Work and precision of the error-controlled runs: each adaptive variant swept over its
relative tolerances (engines.Variant.rtols), its error against the truth beside its force
evaluations and wall time, on the scenario and on its contact-free version; the
reference's pairs also with their contacts left unlocated (-noevents), so the page can show
what locating the kinks buys. Plus where one run's steps go over time.

Errors are as the convergence study's (convergence.history_errors and the peak force's
relative error), against the exact solution for a linear model, else against the
event-located DOP853 solve (reference.continuous, rtol 1e-11: errors below about 1e-10 are
its own).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import numpy as np

from crashval import engines
from crashval.reference import Model, compute, solve
from crashval.reference.integrators import adaptive_run

from .. import forked
from .convergence import contact_free, history_errors

STEPS_RUN = "dopri5-rtol1e-08"  # whose steps the step-size figure shows


def runs(among: list[str] | None = None) -> dict[str, list[str]]:
    """Per curve (a run name without its tolerance), the run names over its tolerances: of
    every engine, or of the engines `among` names runs of."""
    out: dict[str, list[str]] = {}
    wanted = None if among is None else {engines.parse(engines.canonical(n))[0].name for n in among}
    for name, engine in engines.registry().items():
        if wanted is not None and name not in wanted:
            continue
        for v in engine.variants:
            if not v.rtols:
                continue
            out[f"{name}:{v.name}"] = [f"{name}:{v.name}-rtol{r:g}" for r in v.rtols]
            if name == "reference":  # the same pair with its kinks straddled
                out[f"{name}:{v.name}-noevents"] = [f"{name}:{v.name}-rtol{r:g}-noevents" for r in v.rtols]
    return out


def _truth(model: Model):
    return solve(model, "exact" if model.is_linear else "continuous")


def _curve(model: Model, truth, peak: float | None, names: list[str],
           tell: Callable[[str], None]) -> dict[str, Any] | None:
    rows: dict[str, list] = {k: [] for k in ("rtols", "steps", "rejected", "evaluations", "wall_time_s",
                                             "peak_force_error", "wall_force_max", "displacement_max")}
    if names and names[0].startswith("reference:"):
        engines.run(model, names[0])  # numba's first load from its cache is not the method's time
    for name in names:
        start = time.perf_counter()
        try:
            traj = engines.run(model, name)
        except NotImplementedError as exc:
            tell(f"  {name}: UNSUPPORTED ({exc})")
            return None
        wall = time.perf_counter() - start
        s = traj.settings
        errors = history_errors(model, traj, truth)
        got = compute(model, traj)["peak_contact_force_kN"]
        rows["rtols"].append(s.get("rtol", s.get("relativeTolerance")))
        rows["steps"].append(s["steps"])
        rows["rejected"].append(s["rejected_steps"])
        rows["evaluations"].append(s["function_evaluations"])
        rows["wall_time_s"].append(wall)
        rows["peak_force_error"].append(abs(got / peak - 1) if peak else None)
        rows["wall_force_max"].append(errors["wall_force_max"])
        rows["displacement_max"].append(errors["displacement_max"])
        tell(f"  {name}: {wall:.3f} s, {s['function_evaluations']} evaluations")
    return rows


def _case(model: Model, truth, curves: dict[str, list[str]], tell: Callable[[str], None]) -> dict[str, Any]:
    peak = compute(model, truth)["peak_contact_force_kN"]
    done = {label: _curve(model, truth, peak, names, tell) for label, names in curves.items()}
    return {label: rows for label, rows in done.items() if rows is not None}


def steps_taken(model: Model, truth, method: str = STEPS_RUN) -> dict[str, Any]:
    """Where `method`'s accepted steps go: their ends and sizes (s), and the contact
    intervals of `truth` (where the wall pushes), for the step-size figure."""
    done = adaptive_run(model, method)
    pushing = np.concatenate(([False], truth.wall_force > 0, [False]))
    bounds = np.flatnonzero(np.diff(pushing.astype(int)))  # starts and ends of the runs of contact
    bounds = np.minimum(bounds, len(truth.t) - 1)
    return {"run": f"reference:{method}", "t": done.step_t.tolist(), "h": done.step_h.tolist(),
            "contact": [[float(truth.t[a]), float(truth.t[b])] for a, b in zip(bounds[0::2], bounds[1::2])],
            "kinks_located": done.located, "rejected": done.rejected}


def study(model: Model, progress: Callable[[str], None] = lambda s: None,
          among: list[str] | None = None) -> dict[str, Any]:
    """The work-precision study of the adaptive curves (runs(among)) on `model` ("scenario")
    and on its contact-free version, and the step-size record of STEPS_RUN on `model`. The
    engines' curves run in a forked child (their steps hold the GIL) while the reference's
    run here."""
    truth_kind = "exact" if model.is_linear else "continuous"
    if model.has_crush:  # a pair cannot keep elastic-plastic sets (reference.integrators.adaptive)
        return {"truth": truth_kind, "cases": {"scenario": {}, "contact-free": {}}, "steps_taken": None}
    curves = runs(among)
    ours = {k: v for k, v in curves.items() if k.startswith("reference:")}
    theirs = {k: v for k, v in curves.items() if k not in ours}
    # Each truth once, before the fork: the child's curves use the same (a continuous solve
    # of a non-linear model takes seconds).
    cases = {"scenario": (model, _truth(model)), "contact-free": (free := contact_free(model), _truth(free))}

    def engines_part(tell):
        return {case: _case(m, truth, theirs, tell) for case, (m, truth) in cases.items()}

    with forked.Child(forked.telling(engines_part), fork=bool(theirs)) as child:
        mine = {case: _case(m, truth, ours, progress) for case, (m, truth) in cases.items()}
        there, lines = child.result()
    for line in lines:
        progress(line)
    return {"truth": truth_kind, "cases": {case: {**mine[case], **there[case]} for case in cases},
            "steps_taken": steps_taken(model, cases["scenario"][1])}
