"""One change on the teaching page: its controls, the model they make, the run and what the
page shows of it (metrics, energy balance, the figures' columns), as plain JSON.

A run that diverges is reported as "diverged at t = ... (limit ...)", with the step against
the limit, and no metric (a run that is not a result has none): its histories are drawn up to
the divergence, where its energy first passes DIVERGENCE_ENERGY_FACTOR x KE_0. Every run is
drawn against its truth (teach.truth: exact or continuous) with its error, run - truth.
"""

from __future__ import annotations

import base64
import dataclasses
import functools
import math
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from crashval import engines
from crashval.reference import (
    DIVERGENCE_ENERGY_FACTOR,
    METHODS,
    Model,
    ModelError,
    Trajectory,
    compute,
    divergence,
    energies,
    natural_frequencies,
    solve,
    stable_step,
)
from crashval.reference.contact import KELVIN_VOIGT, LAWS
from crashval.reference.crush import scaled
from crashval.reference.integrators import ADAPTIVE, adaptive
from crashval.reference.integrators import stability as classes

from ..render.figures import keep
from ..render.summary import verdict_cell
from ..studies.stability import linear_cases, predicted
from ..verify.compare import compare
from .truth import Truth, truth

STEP_RANGE = (1e-7, 1e-1)  # s: the slider's ends (a run over 0.15 s at 1e-7 s is 1.5e6 steps)
ENGINE_STEPS = 150_000  # an engine's run at most (PyBullet: 9 s); the reference's take milliseconds
# Any run's samples at most: steps x (t, x, v, a of each mass, the wall force) float64 values,
# 640 MB. The seed at the slider's 1e-7 s holds 7.05e7 (1.5e6 steps x 47); a 2.4 s scenario
# there took 28.6 s and 5.5 GB, holding the page's lock.
MAX_VALUES = 8e7
FACTOR_RANGE = (0.01, 100.0)  # on the scenario's stiffness and damping
SPEED_RANGE = (0.5, 40.0)  # m/s
EXPONENT = 1.5  # the non-linear laws' n on the page (Hertz's)
SHOWN = ("peak_contact_force_kN", "peak_contact_force_time_s", "max_front_penetration_mm", "max_crush_mm",
         "peak_deceleration_g", "energy_absorbed_pct", "energy_balance_error_pct", "coefficient_of_restitution")
TRUTH_SAMPLES = 20_000  # the truth (exact: a Python loop a sample) at most; a finer run is held at every k-th
POINTS = 400  # bins of the run: each keeps the front mass's and the wall force's extremes (no peak is lost)


def methods() -> list[str]:
    """The reference's methods on the page: every fixed-step one, and the adaptive pairs."""
    return [*METHODS, *ADAPTIVE]


def runs() -> list[str]:
    """The engines on the page: the reference (with the page's method), each engine's
    default run, and the variants taught besides (engines.taught_runs)."""
    return ["reference", *(n for n in engines.taught_runs() if n != "reference")]


@dataclass(frozen=True)
class Controls:
    """The page's controls: step (s), method (the reference's), engine (a run name),
    stiffness and damping (factors on the scenario's), speed (m/s), law (the wall's) and
    restitution (of a damped law)."""

    step: float
    method: str = "semi-implicit-euler"
    engine: str = "reference"
    stiffness: float = 1.0
    damping: float = 1.0
    speed: float | None = None
    law: str = KELVIN_VOIGT
    restitution: float = 0.5


def stacked_limit(model: Model) -> float | None:
    """Semi-implicit Euler's limit, s, once the stack-up contacts act (their linear stiffness
    added to every segment's: the stiffest state the chain can reach), or None without a
    linear stack-up. reference.stable_step leaves them out (a guard outside the working range),
    yet a run near that limit that crushes a segment onto its stack-up diverges at this one.
    A crush law's stiffest slope is its elastic one, its spring's: the linear chain bounds it."""
    law = model.stackup_contact
    if model.min_length is None or law.law != KELVIN_VOIGT or not law.stiffness:
        return None
    return stable_step(dataclasses.replace(model, stiffness=tuple(k + law.stiffness for k in model.stiffness),
                                           crush=()))


def _number(query: dict[str, str], key: str, low: float, high: float, default: float | None) -> float | None:
    if key not in query or query[key] == "":
        return default
    try:
        value = float(query[key])
    except ValueError:
        value = math.nan
    if not low <= value <= high:
        raise ModelError(key, f"{query[key]!r}: allowed {low:g} to {high:g}")
    return value


def parse(query: dict[str, str], model: Model) -> Controls:
    """Controls from the page's query (one value per key); ModelError naming the field and
    its allowed range for a value outside it."""
    method, engine, law = query.get("method", "semi-implicit-euler"), query.get("engine", "reference"), \
        query.get("law", KELVIN_VOIGT)
    if method not in methods():
        raise ModelError("method", f"{method!r}: allowed {', '.join(methods())}")
    if engine not in runs():
        raise ModelError("engine", f"{engine!r}: allowed {', '.join(runs())}")
    if law not in LAWS:
        raise ModelError("law", f"{law!r}: allowed {', '.join(LAWS)}")
    step = _number(query, "step", *STEP_RANGE, model.step)
    per_step = 3 * model.n + 2
    if model.duration / step * per_step > MAX_VALUES:
        raise ModelError("step", f"{step:g} s is {model.duration / step:.3g} steps of {model.n} masses: allowed "
                         f"{max(STEP_RANGE[0], model.duration * per_step / MAX_VALUES):.3g} to {STEP_RANGE[1]:g} s "
                         f"on this scenario (at most {MAX_VALUES:.0e} sampled values a run)")
    if engine != "reference" and model.duration / step > ENGINE_STEPS:
        raise ModelError("step", f"{step:g} s is {model.duration / step:.0f} steps for {engine}: allowed "
                         f"{model.duration / ENGINE_STEPS:.3g} to {STEP_RANGE[1]:g} s with an engine "
                         f"(at most {ENGINE_STEPS} steps; the reference takes any)")
    return Controls(step=step, method=method, engine=engine,
                    stiffness=_number(query, "stiffness", *FACTOR_RANGE, 1.0),
                    damping=_number(query, "damping", 0.0, FACTOR_RANGE[1], 1.0),
                    speed=_number(query, "speed", *SPEED_RANGE, model.speed), law=law,
                    restitution=_number(query, "restitution", 0.05, 1.0, 0.5))


def variant(model: Model, c: Controls) -> Model:
    """The scenario with the page's changes. The stiffness factor scales each spring, and a
    crush law's whole curve with it (every force at the same deflection: its elastic slope
    must be its spring's). A wall law other than Kelvin-Voigt has n = 1.5 and
    K = k_w p_ref^(1 - n), p_ref = v sqrt(m_0 / k_w) (the front mass's undamped penetration on
    the linear wall), so both give the same force at that penetration."""
    speed = model.speed if c.speed is None else c.speed
    f = c.stiffness
    changed = dataclasses.replace(model, step=c.step, speed=speed, stiffness=tuple(k * f for k in model.stiffness),
                                  damping=tuple(d * c.damping for d in model.damping),
                                  crush=tuple(None if law is None else scaled(law, elastic=f, yield_=f, hardening=f)
                                              for law in model.crush))
    if c.law == KELVIN_VOIGT:
        return changed
    n = EXPONENT
    p_ref = speed * math.sqrt(model.masses[0] / model.wall_stiffness)
    return dataclasses.replace(changed, wall_law=c.law, wall_exponent=n, wall_damping=0.0,
                               wall_stiffness=model.wall_stiffness * p_ref ** (1 - n),
                               wall_restitution=None if c.law == "hertz" else c.restitution)


@functools.lru_cache(maxsize=256)
def limit(model: Model, method: str) -> tuple[float | None, str]:
    """(the method's step limit on the model with its wall bonded, s, or None; a sentence).
    Kept per model and method: RK4's bisection on rho(G(h)) costs 0.2 s, ten of its runs."""
    if adaptive(method) is not None:
        return None, "none: error control chooses the step (the slider sets the output's sampling)"
    kind = METHODS[method].STABILITY
    if kind == classes.UNCONDITIONAL:
        return None, "none: unconditionally stable"
    if kind == classes.NONE:
        return None, "none: grows at every step on an undamped mode"
    if method == "semi-implicit-euler":
        return stable_step(model), "2 / omega_max"
    bonded = linear_cases(model)["bonded wall"]
    omega = float(natural_frequencies(bonded)[-1])
    if omega == 0:  # one free mass: no mode to go unstable
        return None, "none: a single free mass has no oscillating mode"
    return predicted(bonded, method, omega), "rho(G(h)) = 1 on the bonded-wall model (crashval stability)"


def columns(model: Model, traj, e, sel: np.ndarray | None = None, true: Truth | None = None,
            diff: np.ndarray | None = None) -> dict[str, dict[str, str]]:
    """Each figure's source columns (plots.SOURCES) of the samples `sel` (all by default),
    thinned to POINTS bins, each column the base64 of its float32 values. "truth" (the front
    mass's displacement, mm, and the wall force, kN) and "error" (`diff`, difference(traj,
    sel, true), in mm) are empty without a truth, which is sampled at traj.t[sel]."""
    sel = np.arange(len(traj.t)) if sel is None else sel
    u = traj.x[sel] - model.x0
    err = None if diff is None else 1e3 * diff
    series = [u[:, 0], traj.wall_force[sel]] + ([] if err is None else [err.min(axis=1), err.max(axis=1)])
    kept = keep(*series, bins=POINTS)  # the error's extremes kept too: its drawn peak is its maximum
    idx = sel[kept]
    t, x, v = traj.t[idx], traj.x[idx], traj.v[idx]

    def per_mass(values):
        return {"t": t, **{f"m{i}": values[:, i] for i in range(model.n)}}

    out = {"displacement": per_mass(1e3 * (x - model.x0)), "velocity": per_mass(v), "position": per_mass(x),
           "energy": {"t": t, "kinetic": 1e-3 * e.kinetic[idx], "stored": 1e-3 * (e.spring + e.wall)[idx],
                      "dissipated": 1e-3 * (e.damper_work + e.plastic_work)[idx]},
           "force": {"t": t, "force": 1e-3 * traj.wall_force[idx], "crush": 1e3 * (model.length - (x[:, -1] - x[:, 0]))},
           "phase": {"p": -1e3 * x[:, 0], "v": v[:, 0]}}
    empty = np.empty(0)
    if err is None:
        out["truth"] = {"t": empty, "front": empty, "force": empty}
        out["error"] = {"t": empty, **{f"m{i}": empty for i in range(model.n)}}
    else:
        ref = true.trajectory
        out["truth"] = {"t": t, "front": 1e3 * (ref.x[kept, 0] - model.x0[0]), "force": 1e-3 * ref.wall_force[kept]}
        out["error"] = {"t": t, **{f"m{i}": err[kept, i] for i in range(model.n)}}
    # Base64 of little-endian float32: seven digits, more than a pixel shows; the page reads each
    # as a Float32Array, where a JSON list of floats cost 50 ms a change to format.
    return {name: {k: base64.b64encode(np.asarray(v, dtype="<f4").tobytes()).decode("ascii") for k, v in cols.items()}
            for name, cols in out.items()}


def drawn(traj: Trajectory, when: float | None) -> np.ndarray:
    """The samples the page draws and holds against the truth: all of them, or those up to a
    divergence at `when` (its own sample too, while it is a number); every k-th (and the last)
    where there are more than TRUTH_SAMPLES."""
    upto = len(traj.t)
    if when is not None:
        upto = int(np.searchsorted(traj.t, when))
        upto += bool(upto < len(traj.t) and np.isfinite(traj.x[upto]).all() and np.isfinite(traj.v[upto]).all())
        upto = max(upto, 1)
    stride = -(-upto // TRUTH_SAMPLES)
    sel = np.arange(0, upto, stride)
    return sel if sel[-1] == upto - 1 else np.append(sel, upto - 1)


def difference(traj: Trajectory, sel: np.ndarray, true: Truth) -> np.ndarray | None:
    """The run's error at the samples `sel`: run - truth of every displacement, m (samples x
    masses), or None without a truth. The error figure and its maximum both read this one."""
    return None if true.trajectory is None else traj.x[sel] - true.trajectory.x


def error_of(traj: Trajectory, sel: np.ndarray, true: Truth, diff: np.ndarray | None) -> dict[str, Any]:
    """The truth's kind, and the largest |`diff`| (difference(traj, sel, true)) of any mass:
    mm, its time (s), its mass (0 at the wall) and the samples' stride ("every": 1 is each
    one); or why there is none."""
    if diff is None:
        return {"kind": "", "reason": true.reason}
    err = np.abs(diff)
    j, i = np.unravel_index(int(np.argmax(err)), err.shape)
    every = int(sel[1] - sel[0]) if len(sel) > 1 else 1
    return {"kind": true.kind, "max_mm": float(err[j, i]) * 1e3, "at_s": float(traj.t[sel[j]]), "mass": int(i),
            "every": every}


@functools.lru_cache(maxsize=2)
def _timed_run(model: Model, name: str) -> tuple[Trajectory, float]:
    """(the run, its seconds). An engine's run takes no method, so the page's method control
    (which moves the shown step limit alone) does not repeat it: its last two are kept (at
    most ENGINE_STEPS steps each). The reference's, any number of steps, are not."""
    start = time.perf_counter()
    traj = engines.run(model, name)
    return traj, time.perf_counter() - start


def lesson(model: Model, c: Controls) -> dict[str, Any]:
    """Run the page's controls on `model`: status "ok" with metrics, energy balance, the
    figures' columns and the error against the truth; "diverged" with its time, the step
    against the limit, and the columns and error up to the divergence (no metric); "failed"
    with why."""
    m = variant(model, c)
    bound, how = limit(dataclasses.replace(m, step=model.step), c.method)  # the same for any step: kept once
    said_limit = "none" if bound is None else f"{bound:.4g} s"
    out: dict[str, Any] = {"step": c.step, "limit": bound, "limit_how": how, "engine": c.engine, "method": c.method}
    name = f"reference:{c.method}" if c.engine == "reference" else c.engine
    try:
        traj, out["seconds"] = _timed_run(m, name) if c.engine != "reference" else _timed_run.__wrapped__(m, name)
    except (NotImplementedError, RuntimeError, ValueError, FloatingPointError) as exc:
        return {**out, "status": "failed", "message": f"{name} could not run this: {exc}"}
    with np.errstate(all="ignore"):
        when, _ = divergence(m, traj)
        e = energies(m, traj)
    sel = drawn(traj, when)
    true = truth(m, traj.t[sel])
    with np.errstate(all="ignore"):
        diff = difference(traj, sel, true)
        shown = {"columns": columns(m, traj, e, sel, true, diff), "error": error_of(traj, sel, true, diff),
                 "divergence": when}
    # An engine's run differs from the truth by its step and by what it builds its own way (a
    # native contact law, another formulation): the page says the error is not the step's alone.
    shown["error"]["engine"] = c.engine != "reference"
    if when is not None:
        stacked = stacked_limit(m) if bound is not None else None
        also = f"; {stacked:.4g} s once a segment is crushed onto its stack-up" if stacked and c.step > stacked else ""
        why = (f"the step {c.step:.4g} s is {c.step / bound:.3g} x the limit" if bound is not None
               else f"the limit is {how}")
        return {**out, **shown, "status": "diverged",
                "message": f"diverged at t = {when:.4g} s (limit {said_limit}{also}): {why}; KE + PE passed "
                           f"{DIVERGENCE_ENERGY_FACTOR:g} x KE_0 there, and the histories are drawn up to it"}
    metrics = compute(m, traj, SHOWN)
    ke0 = e.kinetic[0]
    balance = {"initial kinetic energy (kJ)": 1e-3 * ke0, "final kinetic energy (kJ)": 1e-3 * e.kinetic[-1],
               "stored at the end (kJ)": 1e-3 * (e.spring[-1] + e.wall[-1]),
               "dissipated (kJ)": 1e-3 * (e.damper_work[-1] + e.plastic_work[-1]),
               "largest balance error (% of KE_0)": float(np.max(np.abs(e.total - ke0)) / ke0 * 100)}
    verdict = _verdict(m, name, traj) if c.engine != "reference" else None
    against = (f"; against the reference: {verdict['state']}, peak force {verdict['cells']['peak_contact_force_kN']}"
               if verdict else "")
    return {**out, **shown, "status": "ok", "message": f"{name} at dt = {c.step:.4g} s (limit {said_limit}): "
            f"{out['seconds'] * 1e3:.0f} ms{against}", "metrics": {k: metrics[k] for k in SHOWN},
            "balance": balance, "verdict": verdict}


def _verdict(model: Model, name: str, traj: Trajectory) -> dict[str, Any]:
    """An engine's run against the reference at the same step, as `crashval run` gives it: its
    state and each shown metric's cell (measured, predicted, residual and bound)."""
    ref_traj = solve(model)
    found = compare(model, name, compute(model, ref_traj), compute(model, traj), ref_traj, traj)
    state = ("unexplained" if any(not e.ok for e in found.values())
             else "explained" if any(e.word == "explained" for e in found.values()) else "identical")
    return {"state": state, "cells": {k: verdict_cell(found[k]) for k in SHOWN}}
