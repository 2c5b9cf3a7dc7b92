"""Fixed-step integrators of the reference, one module each behind `solve`.

Each module provides a compiled `integrate(x, v, dt, n_steps, *parameters, X, V, A, W)`
that fills the histories, and declares its facts: ORDER (nominal, on smooth damped
models), STABILITY (a class of .stability) and, where its limit is another method's,
STABILITY_AS. `solve` allocates the histories and wraps them in a Trajectory.
Method names: semi-implicit-euler (the seed's), forward-euler, velocity-verlet,
velocity-verlet-half-step (Exudyn's scheme), rk4, newmark, generalized-alpha
(rho_inf 0.9) and generalized-alpha-rhoR for another rho_inf R in [0, 1]; and "exact", the
exact solution (reference.exact) sampled at the same times; and "continuous", the
event-located DOP853 solve (reference.continuous), the truth where no exact solution exists.

Adaptive methods (ADAPTIVE, run by .embedded): dopri5 (Dormand-Prince 5(4)) and bs32
(Bogacki-Shampine 3(2)), error-controlled with their contacts located; a name
PAIR[-rtolR][-atolA][-noevents] sets the tolerances (default rtol DEFAULT_RTOL, atol
ATOL_PER_RTOL x rtol, in m and m/s) and turns location off. The model's step samples their
output (dense output); it does not limit their steps.
"""

from __future__ import annotations

import dataclasses
import math
import re
from dataclasses import dataclass

import numba
import numpy as np

from ..continuous import solve_continuous
from ..crush import COUNT_T
from ..exact import solve_exact
from ..model import Model, ModelError
from ..trajectory import Trajectory
from . import (
    bs32,
    dopri5,
    embedded,
    forward_euler,
    generalized_alpha,
    newmark,
    rk4,
    semi_implicit_euler,
    stability,
    velocity_verlet,
    velocity_verlet_half_step,
)
from .forces import initial_state, parameters
from .velocity_verlet_half_step import staggered_start

__all__ = ["ADAPTIVE", "AdaptiveMethod", "CONTINUOUS", "adaptive", "adaptive_run", "with_tolerances",
           "DEFAULT_METHOD", "EVALUATIONS", "EXACT", "METHODS", "ORDERS", "STABILITY", "check_method", "family", "initial_state",
           "integrate", "method_names", "parameters", "solve", "stability", "staggered_start"]

METHODS = {"semi-implicit-euler": semi_implicit_euler, "forward-euler": forward_euler,
           "velocity-verlet": velocity_verlet, "velocity-verlet-half-step": velocity_verlet_half_step,
           "rk4": rk4, "newmark": newmark, "generalized-alpha": generalized_alpha}
DEFAULT_METHOD = "semi-implicit-euler"
ORDERS = {name: module.ORDER for name, module in METHODS.items()}
EVALUATIONS = {name: module.EVALUATIONS for name, module in METHODS.items()}  # force evaluations a step (None: implicit)
STABILITY = {name: module.STABILITY for name, module in METHODS.items()}
ADAPTIVE = {"dopri5": dopri5, "bs32": bs32}
DEFAULT_RTOL = 1e-6
ATOL_PER_RTOL = 1e-3  # atol = 1e-3 rtol (m, m/s): the relative test governs but near a zero crossing
RTOL_RANGE = (1e-13, 1e-2)  # below 1e-13 the error estimate is rounding; above 1e-2 it is not an estimate
_RHO = "generalized-alpha-rho"
_ADAPTIVE_NAME = re.compile(r"^[a-z0-9]+(?:-rtol(?P<rtol>[0-9.eE+-]+?))?(?:-atol(?P<atol>[0-9.eE+-]+?))?"
                            r"(?P<noevents>-noevents)?$")
EXACT = "exact"  # not an integrator: reference.exact, sampled at the model's step
CONTINUOUS = "continuous"  # not a fixed-step integrator: reference.continuous (DOP853, events located)


@dataclass(frozen=True)
class AdaptiveMethod:
    """An adaptive method's settings: pair (a key of ADAPTIVE), rtol, atol (m, m/s), locate
    (the contacts' kinks located)."""

    pair: str
    rtol: float = DEFAULT_RTOL
    atol: float | None = None
    locate: bool = True

    @property
    def tolerance(self) -> float:
        return float(f"{ATOL_PER_RTOL * self.rtol:.15g}") if self.atol is None else self.atol

    @property
    def name(self) -> str:
        """The canonical method name: PAIR[-rtolR][-atolA][-noevents]."""
        return (self.pair + ("" if self.rtol == DEFAULT_RTOL else f"-rtol{self.rtol:g}")
                + ("" if self.atol is None else f"-atol{self.atol:g}") + ("" if self.locate else "-noevents"))


def adaptive(method: str) -> AdaptiveMethod | None:
    """The AdaptiveMethod a name stands for, None if it is not an adaptive method's;
    ValueError naming the allowed range for a tolerance outside it."""
    pair = method.split("-")[0]
    if pair not in ADAPTIVE:
        return None
    found = _ADAPTIVE_NAME.match(method)
    try:
        values = {} if found is None else {key: float(v) for key, v in found.groupdict().items() if key != "noevents"
                                            and v is not None}
    except ValueError:
        found = None
    if found is None:
        raise ValueError(f"method {method!r}: an adaptive method is PAIR[-rtolR][-atolA][-noevents], "
                         f"PAIR one of {', '.join(ADAPTIVE)}")
    if found["noevents"]:
        values["locate"] = False
    low, high = RTOL_RANGE
    if not low <= values.get("rtol", DEFAULT_RTOL) <= high:
        raise ValueError(f"method {method!r}: rtol must be in [{low:g}, {high:g}]")
    if not values.get("atol", 1.0) > 0.0:
        raise ValueError(f"method {method!r}: atol must be > 0 (m, m/s)")
    return AdaptiveMethod(pair, **values)


def with_tolerances(method: str, rtol: float | None = None, atol: float | None = None) -> str:
    """`method` with `rtol`, `atol` set (an adaptive method's canonical name); ValueError if
    either is given for a fixed-step method or is out of range."""
    found = adaptive(method)
    if rtol is None and atol is None:
        return method
    if found is None:
        raise ValueError(f"rtol and atol set an adaptive method's error control ({', '.join(ADAPTIVE)}); "
                         f"{method!r} takes fixed steps (time.step)")
    low, high = RTOL_RANGE
    if rtol is not None and not low <= rtol <= high:
        raise ValueError(f"rtol {rtol!r}: allowed {low:g} to {high:g}")
    if atol is not None and not 0.0 < atol < math.inf:
        raise ValueError(f"atol {atol!r}: allowed a finite number > 0 (m, m/s)")
    given = dataclasses.replace(found, **{k: v for k, v in (("rtol", rtol), ("atol", atol)) if v is not None})
    return adaptive(given.name).name  # checked as a name is


def method_names() -> list[str]:
    """Every method name `solve` accepts (a generalized-alpha-rhoR stands for any R)."""
    return list(METHODS) + [f"{_RHO}R", *(f"{p}[-rtolR][-atolA][-noevents]" for p in ADAPTIVE), EXACT, CONTINUOUS]


def check_method(method: str) -> str:
    """`method` if `solve` accepts it; ValueError naming the allowed ones otherwise."""
    if method in METHODS or method in (EXACT, CONTINUOUS) or adaptive(method) is not None:
        return method
    if method.startswith(_RHO):
        try:
            rho = float(method[len(_RHO):])
        except ValueError:
            rho = -1.0
        if 0.0 <= rho <= 1.0:
            return method
        raise ValueError(f"method {method!r}: rho_inf must be a number in [0, 1]")
    raise ValueError(f"unknown method {method!r}; allowed: {', '.join(method_names())}")


def family(method: str) -> str:
    """The METHODS or ADAPTIVE key whose module integrates `method` (generalized-alpha-rhoR:
    generalized-alpha; dopri5-rtol1e-08: dopri5)."""
    if method.startswith(_RHO):
        return "generalized-alpha"
    found = adaptive(method)
    return method if found is None else found.pair


def adaptive_run(model: Model, method: str | AdaptiveMethod, times: np.ndarray | None = None) -> embedded.AdaptiveRun:
    """`model` by an adaptive method (a name or an AdaptiveMethod), sampled at `times` (s,
    default the model's step grid), with the controller's counts and steps."""
    found = adaptive(method) if isinstance(method, str) else method
    if found is None:
        raise ValueError(f"{method!r} is not an adaptive method: {', '.join(ADAPTIVE)}")
    if model.has_crush:
        raise ModelError("crush", "an adaptive method cannot keep elastic-plastic springs' sets (a rejected step "
                         "would have committed them): use a fixed-step method")
    if times is None:
        times = np.arange(model.n_steps + 1) * model.step
    x, v = initial_state(model)
    return embedded.run(ADAPTIVE[found.pair], parameters(model), x, v, np.asarray(times, dtype=float), found.rtol,
                        found.tolerance, found.locate)


def integrate(model: Model, method: str, x: np.ndarray, v: np.ndarray, steps: int, dt: float):
    """Run `method` from (x m, v m/s) for `steps` steps of dt s; return (X, V, A, W)."""
    check_method(method)
    n = x.shape[0]
    X, V, A = (np.empty((steps + 1, n)) for _ in range(3))
    W = np.empty(steps + 1)
    args = (x.copy(), v.copy(), dt, steps, *parameters(model), X, V, A, W)
    if method.startswith(_RHO):
        generalized_alpha.integrate(*args, rho_inf=float(method[len(_RHO):]))
    else:
        module = METHODS[method]
        crush = args[11]
        split = getattr(module, "TENSION_SPLIT", False) and crush is not None and np.any(crush[:, COUNT_T] > 0)
        module.integrate(*args, **({"tension_laws": crush} if split else {}))
    return X, V, A, W


def solve(model: Model, method: str = DEFAULT_METHOD) -> Trajectory:
    """Integrate `model` over its duration with its fixed step; every step is recorded.
    `method = "exact"` gives the exact solution sampled at the same times."""
    if method == EXACT:
        return solve_exact(model)
    if method == CONTINUOUS:
        return solve_continuous(model)
    if (found := adaptive(method)) is not None:
        return _adaptive_trajectory(model, found)
    X, V, A, W = integrate(model, method, *initial_state(model), model.n_steps, model.step)
    n = model.n
    occupant = {} if model.occupant is None else {"occupant_x": X[:, n], "occupant_v": V[:, n], "occupant_a": A[:, n]}
    return Trajectory(t=np.arange(model.n_steps + 1) * model.step, x=X[:, :n], v=V[:, :n], a=A[:, :n],
                      wall_force=W, **occupant,
                      engine="reference", variant="" if method == DEFAULT_METHOD else method,
                      versions={"numba": numba.__version__, "numpy": np.__version__},
                      settings={"method": method, "dt": model.step})


def _adaptive_trajectory(model: Model, method: AdaptiveMethod) -> Trajectory:
    done = adaptive_run(model, method)
    n = model.n
    occupant = {} if model.occupant is None else {"occupant_x": done.X[:, n], "occupant_v": done.V[:, n],
                                                  "occupant_a": done.A[:, n]}
    h = done.step_h
    return Trajectory(t=np.arange(model.n_steps + 1) * model.step, x=done.X[:, :n], v=done.V[:, :n], a=done.A[:, :n],
                      wall_force=done.W, **occupant, engine="reference", variant=method.name,
                      versions={"numba": numba.__version__, "numpy": np.__version__},
                      settings={"method": method.name, "dt": model.step, "rtol": method.rtol, "atol": method.tolerance,
                                "events_located": method.locate, "steps": done.accepted, "rejected_steps": done.rejected,
                                "function_evaluations": done.evaluations, "kinks_located": done.located,
                                "smallest_step": float(h.min()), "largest_step": float(h.max())})
