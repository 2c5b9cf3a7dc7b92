"""Stability limits of the reference methods: predicted from each method's one-step
amplification matrix, observed by bisection on the step.

The limit is a property of a linear model, and the seed's wall is one-sided: its spring
acts only in contact, so a step between the limits with and without it stays bounded if
contacts are brief. The study therefore uses two linear versions of the scenario: the
wall bonded (its spring always acting: the largest omega) and the wall out of reach (the
free chain). A wall of another law than Kelvin-Voigt's (Hertz, the Hunt-Crossley family) is
not linear, so its bonded case is a linear spring at the law's largest tangent stiffness
n K d^(n-1), d the penetration that holds the whole kinetic energy (Model.
wall_tangent_stiffness: for n > 1 an upper bound on the tangent the run meets, so the
predicted limit a lower bound on the run's), undamped: the Hunt-Crossley family's damping
chi K d^n delta' vanishes where the penetration peaks. stability.json states it
("bonded_wall").

Predicted: the method's step map on the linear model is affine, z_{j+1} = G(h) z_j + b;
G(h) is read off one step from each unit state, and the limit is the largest h with
spectral radius rho(G(h)) <= 1 + 1e-6 (bisection on h).
Observed: the largest h at which a run of OBSERVE_STEPS steps stays finite with energy
below DIVERGENCE_FACTOR x its initial energy (bisection on h). A mode that grows by a
factor lambda per step grows by lambda^4000: 0.1 % past the semi-implicit Euler limit that
is 10^150. A stable run near its limit shows bounded energy errors of up to about
1 / (1 - omega h / 2), so the factor sits far above them.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np

from crashval import engines
from crashval.reference import (
    METHODS,
    ORDERS,
    STABILITY,
    Model,
    ModelError,
    Trajectory,
    energies,
    natural_frequencies,
)
from crashval.reference.contact import KELVIN_VOIGT
from crashval.reference.integrators import integrate, stability

from .. import forked

OBSERVE_STEPS = 4000
RESOLUTION = 4.5e-8  # relative: the width an observed limit's bisection ends at (25 halvings of [near / 2, 2 near])
EDGE = 5e-6  # relative half-width of the two-run bracket about an engine's expected edge (engine_limit)
DIVERGENCE_FACTOR = 1e6
# The free chain's rigid-body motion is a double eigenvalue 1 of G (a Jordan block), which
# rounding splits by ~sqrt(eps) ~ 1e-8; just past a limit rho - 1 jumps to 0.1 and more.
RHO_TOLERANCE = 1e-6
# Each method's stability class and, where its limit is another's, that method: facts its
# module declares (reference.integrators).
WITH_LIMIT = [m for m, s in STABILITY.items() if s == stability.CONDITIONAL]
GROWING = [m for m, s in STABILITY.items() if s == stability.NONE]
UNCONDITIONAL = [m for m, s in STABILITY.items() if s == stability.UNCONDITIONAL]
PREDICTED_AS = {m: module.STABILITY_AS for m, module in METHODS.items() if hasattr(module, "STABILITY_AS")}
IMPLICIT_TEST_STEP = 1e-3  # s: the implicit methods must run at it without diverging
# G is 2n x 2n, built from 2n + 1 one-step runs and bisected on for every method, so the
# study's time grows faster than n^2 (benchmarks/bench_converge.py prints it up to this size).
MAX_MASSES = 100


def check_size(model: Model) -> None:
    """ModelError naming vehicle.masses for a chain too long for the stability study."""
    if model.n > MAX_MASSES:
        raise ModelError("vehicle.masses", f"{model.n} masses: the stability study bisects on the 2n x 2n one-step "
                         f"matrix of every method, which grows as about n^2 in time; allowed: 1 to {MAX_MASSES} "
                         "masses (crashval run takes up to 1000)")


def linear_cases(model: Model) -> dict[str, Model]:
    """The two linear versions of `model`: wall bonded, and the free chain (wall out of
    reach, the front mass set moving so the chain's modes are excited)."""
    # 1 km: out of reach (the centre of mass moves at speed / n), and near enough that the
    # absolute positions keep their rounding far below the finite differences of G.
    # The occupant's belt is one-sided like the wall and far softer than the chain; the
    # stability limit crashval enforces (reference.stable_step) is the chain's, so is this.
    # Linear: no stack-up contact, and a crush law's segment its elastic slope (the stiffest
    # it has; a yield caps the force, so a run with one can stay bounded past any limit).
    model = dataclasses.replace(model, occupant=None, min_length=None, crush=())
    return {"bonded wall": dataclasses.replace(model, wall_bonded=True, gap=0.0, **linear_wall(model)),
            "free chain": dataclasses.replace(model, gap=1e3, moving="front")}


def linear_wall(model: Model) -> dict[str, Any]:
    """The Model fields of the bonded case's wall (see the module docstring): the scenario's
    own for a Kelvin-Voigt wall, else a linear spring at the law's largest tangent stiffness."""
    if model.wall_law == KELVIN_VOIGT:
        return {}
    return {"wall_law": KELVIN_VOIGT, "wall_stiffness": model.wall_tangent_stiffness, "wall_damping": 0.0,
            "wall_restitution": None, "wall_exponent": 1.0}


def amplification_matrix(model: Model, method: str, h: float) -> np.ndarray:
    """G(h), 2n x 2n, of `method` on the linear `model` (finite differences of one step:
    exact for a linear map, to rounding)."""
    n = model.n
    x, v = model.x0.copy(), np.zeros(n)
    X0, V0, _, _ = integrate(model, method, x, v, 1, h)
    base = np.concatenate([X0[1], V0[1]])
    G = np.empty((2 * n, 2 * n))
    scale = max(model.length, 1.0) * 1e-3
    for j in range(2 * n):
        dz = np.zeros(2 * n)
        dz[j] = scale
        X, V, _, _ = integrate(model, method, x + dz[:n], v + dz[n:], 1, h)
        G[:, j] = (np.concatenate([X[1], V[1]]) - base) / scale
    return G


def spectral_radius(model: Model, method: str, h: float) -> float:
    return float(np.max(np.abs(np.linalg.eigvals(amplification_matrix(model, method, h)))))


def _bisect(stable, lo: float, hi: float, iterations: int = 40) -> float:
    """Largest h in [lo, hi] with stable(h), given stable(lo) and not stable(hi)."""
    for _ in range(iterations):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if stable(mid) else (lo, mid)
    return lo


def predicted_limit(model: Model, method: str, omega_max: float) -> float | None:
    """Largest stable h, s, from rho(G(h)) <= 1 + tolerance; None if none is found below
    100 / omega_max (unconditionally stable)."""
    stable = lambda h: spectral_radius(model, method, h) <= 1 + RHO_TOLERANCE  # noqa: E731
    hi = 0.5 / omega_max
    while stable(hi):
        hi *= 2
        if hi > 100 / omega_max:
            return None
    return _bisect(stable, hi / 2 if stable(hi / 2) else 1e-9 / omega_max, hi)


def predicted(model: Model, method: str, omega_max: float) -> float | None:
    """`method`'s predicted limit, s, as the study predicts it: through the method its module
    names in STABILITY_AS where it has one (PREDICTED_AS), else its own rho(G(h)) <= 1."""
    return predicted_limit(model, PREDICTED_AS.get(method, method), omega_max)


def runs_bounded(model: Model, method: str, h: float, steps: int = OBSERVE_STEPS) -> bool:
    """Whether `steps` steps of h stay finite with energy below DIVERGENCE_FACTOR x the start's."""
    with np.errstate(all="ignore"):  # a diverging run overflows: that is what is being looked for
        X, V, A, W = integrate(model, method, model.x0, model.v0, steps, h)
        return _bounded(model, Trajectory(t=np.arange(steps + 1) * h, x=X, v=V, a=A, wall_force=W,
                                          engine="stability"))


def _bounded(model: Model, traj: Trajectory) -> bool:
    """Finite, with mechanical energy below DIVERGENCE_FACTOR x its first sample's."""
    if not (np.isfinite(traj.x).all() and np.isfinite(traj.v).all()):
        return False
    e = energies(model, traj)
    mechanical = e.kinetic + e.spring + e.wall
    return bool(np.max(mechanical) <= DIVERGENCE_FACTOR * mechanical[0])


def observed_limit(model: Model, method: str, near: float) -> float:
    """Largest h, s, that runs bounded, to RESOLUTION x `near` (its predicted limit): by
    bisection in [near / 1.001, 1.001 near] (the observed edges sit within 0.03 % of the
    predicted: 16 halvings), or where that holds no edge, in [near / 2, 2 near]."""
    def bounded(h: float) -> bool:
        return runs_bounded(model, method, h)

    lo, hi = near / 1.001, 1.001 * near
    if not bounded(lo) or bounded(hi):
        lo, hi = near / 2, 2 * near
        if not bounded(lo) or bounded(hi):
            raise RuntimeError(f"{method}: no stability edge between {lo:.3g} and {hi:.3g} s")
    return _bisect(bounded, lo, hi, iterations=max(0, math.ceil(math.log2((hi - lo) / (RESOLUTION * near)))))


def engine_bounded(model: Model, run_name: str, h: float, steps: int = OBSERVE_STEPS) -> bool:
    """runs_bounded for an engine's run: `steps` steps of h, the engine's own trajectory."""
    m = dataclasses.replace(model, step=h, duration=steps * h)
    with np.errstate(all="ignore"):
        return _bounded(m, engines.run(m, run_name))


def engine_limit(model: Model, run_name: str, near: float, start: float | None = None) -> tuple[float | None, str]:
    """(the largest h, s, at which the engine's run stays bounded, or None; why none).
    `start`: where its edge is expected, the observed limit of the reference method its
    variant names, which an engine with that method's edge shares to rounding: bounded at
    start / (1 + EDGE) and not at start x (1 + EDGE), that is its edge, to 2 EDGE, in two
    runs. Else by bisection from a bracket of +-2 % about `near` (its method's predicted
    limit), widened by 2x at a time up to [near / 4, 4 near]. Bracketed narrowly, 12
    halvings give the edge to 1e-5 of it, at a twentieth of the reference's bisection's runs."""
    if start is not None and engine_bounded(model, run_name, start / (1 + EDGE)) \
            and not engine_bounded(model, run_name, start * (1 + EDGE)):
        return start / (1 + EDGE), ""
    lo, hi = 0.98 * near, 1.02 * near
    while not engine_bounded(model, run_name, lo):
        lo, hi = lo / 2, lo
        if lo < near / 4:
            return None, f"unbounded at every step tried, down to {hi:.4g} s"
    while engine_bounded(model, run_name, hi):
        lo, hi = hi, hi * 2
        if hi > 4 * near:
            return None, f"bounded at every step tried, up to {lo:.4g} s"
    return _bisect(lambda h: engine_bounded(model, run_name, h), lo, hi, iterations=12), ""


def growth_per_step(model: Model, method: str, steps: list[float]) -> list[dict[str, float]]:
    """rho(G(h)) - 1 at each h: the relative growth per step of the fastest-growing mode."""
    return [{"step_s": h, "growth_per_step": spectral_radius(model, method, h) - 1} for h in steps]


def study(model: Model, runs: list[str] | None = None) -> dict[str, Any]:
    """stability.json's content: frequencies, and per linear case and method the predicted
    and observed limits (s), their ratio, or the growth per step / the implicit check, and
    each engine run's observed limit (engines.stability_runs; with `runs`, those among
    them: `converge --runs reference` bisects no engine). The cases are
    independent: the first is studied in a forked child (comparisons.forked)."""
    named = None if runs is None else {engines.canonical(r) for r in runs}
    engine_runs = [n for n in engines.stability_runs() if named is None or n in named]
    out: dict[str, Any] = {"omega_max_rad_per_s": float(natural_frequencies(model)[-1]),
                           "omega_max_without_wall_rad_per_s": float(natural_frequencies(model, wall=False)[-1]),
                           "observe_steps": OBSERVE_STEPS, "divergence_factor": DIVERGENCE_FACTOR, "cases": {}}
    cases = list(linear_cases(model).items())
    with forked.Child(lambda: _case(model, *cases[0], engine_runs), fork=len(cases) > 1) as child:
        rest = {case: _case(model, case, m, engine_runs) for case, m in cases[1:]}
        out["cases"] = {cases[0][0]: child.result(), **rest}
    out["nominal_orders"] = ORDERS
    bonded = linear_cases(model)["bonded wall"]
    out["bonded_wall"] = {"law": KELVIN_VOIGT, "stiffness_N_per_m": bonded.wall_stiffness,
                          "damping_N_s_per_m": bonded.wall_damping, "scenario_law": model.wall_law,
                          "as": "the scenario's wall" if model.wall_law == KELVIN_VOIGT else
                          f"{model.wall_law}'s tangent stiffness n K d^(n-1) at d, the penetration holding the whole "
                          "kinetic energy, undamped (" + (
                              "the largest tangent the run meets: its predicted limit a lower bound on the run's)"
                              if model.wall_exponent >= 1 else "for n < 1 the tangent is infinite at first touch: no "
                              "step is stable there in this sense, and this is the tangent at d alone)")}
    return out


def _case(model: Model, case: str, m: Model, engine_runs: list[str]) -> dict[str, Any]:
    """stability.json's entry for one linear case `m` of `model`, the engine runs `engine_runs`."""
    omega = float(natural_frequencies(m, wall=case == "bonded wall")[-1])
    if omega == 0:  # one free mass: no spring, no mode to go unstable
        return {"omega_max_rad_per_s": 0.0, "methods": {},
                "note": "a single free mass has no oscillating mode: every method is stable"}
    rows: dict[str, Any] = {}
    for method in WITH_LIMIT:
        limit = predicted(m, method, omega)
        observed = observed_limit(m, method, limit)
        rows[method] = {"predicted_s": limit, "observed_s": observed, "omega_h_at_limit": omega * limit,
                        "observed_over_predicted": observed / limit,
                        "predicted_as": PREDICTED_AS.get(method, method)}
    for method in GROWING:
        rows[method] = {"growth": growth_per_step(m, method, [model.step * 10**k for k in range(0, 4)])}
    for method in UNCONDITIONAL:
        rows[method] = {"predicted_s": predicted_limit(m, method, omega),
                        "bounded_at_s": IMPLICIT_TEST_STEP,
                        "bounded": runs_bounded(m, method, IMPLICIT_TEST_STEP),
                        "spectral_radius_at": spectral_radius(m, method, IMPLICIT_TEST_STEP)}
    return {"omega_max_rad_per_s": omega, "methods": rows, "engines": _engine_rows(m, rows, omega, engine_runs)}


def _engine_rows(m: Model, rows: dict[str, Any], omega: float, engine_runs: list[str]) -> dict[str, Any]:
    """Each engine run's observed limit on the case `m`, beside the predicted limit of the
    reference method its variant names (stability_as), or why it has none."""
    out: dict[str, Any] = {}
    for name in engine_runs:
        method = engines.variant_of(name).stability_as
        predicted = rows[method]["predicted_s"] if method in rows else predicted_limit(m, method, omega)
        try:
            observed, why = engine_limit(m, name, predicted, rows.get(method, {}).get("observed_s"))
        except NotImplementedError as exc:
            out[name] = {"unsupported": str(exc), "predicted_as": method}
            continue
        except Exception as exc:  # an engine's failure is a row of the study, as in a run's results
            out[name] = {"failed": f"{type(exc).__name__}: {exc}", "predicted_as": method}
            continue
        if observed is None:
            out[name] = {"predicted_s": predicted, "predicted_as": method,
                         "note": f"no stability edge within 4x of {method}'s limit: {why}"}
            continue
        out[name] = {"predicted_s": predicted, "observed_s": observed, "omega_h_at_limit": omega * predicted,
                     "observed_over_predicted": observed / predicted, "predicted_as": method}
    return out
