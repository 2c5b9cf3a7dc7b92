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

Adaptive methods (.adaptive: ADAPTIVE, their names and settings; run by .embedded): dopri5
and bs32, error-controlled with their contacts located, named PAIR[-rtolR][-atolA][-noevents].
"""

from __future__ import annotations

import numba
import numpy as np

from ..continuous import solve_continuous
from ..crush import COUNT_T
from ..exact import solve_exact
from ..model import Model
from ..trajectory import Trajectory
from . import (
    forward_euler,
    generalized_alpha,
    newmark,
    rk4,
    semi_implicit_euler,
    stability,
    velocity_verlet,
    velocity_verlet_half_step,
)
from .adaptive import (
    ADAPTIVE,
    ATOL_PER_RTOL,
    DEFAULT_RTOL,
    RTOL_RANGE,
    AdaptiveMethod,
    adaptive,
    adaptive_run,
    adaptive_trajectory,
    checked_rtol,
    with_tolerances,
)
from .forces import initial_state, parameters
from .velocity_verlet_half_step import staggered_start

__all__ = ["ADAPTIVE", "ATOL_PER_RTOL", "AdaptiveMethod", "CONTINUOUS", "DEFAULT_RTOL", "RTOL_RANGE", "adaptive",
           "adaptive_run", "checked_rtol", "with_tolerances",
           "DEFAULT_METHOD", "EVALUATIONS", "EXACT", "METHODS", "ORDERS", "STABILITY",
           "check_method", "family", "initial_state",
           "integrate", "method_names", "parameters", "solve", "stability", "staggered_start"]

METHODS = {"semi-implicit-euler": semi_implicit_euler, "forward-euler": forward_euler,
           "velocity-verlet": velocity_verlet, "velocity-verlet-half-step": velocity_verlet_half_step,
           "rk4": rk4, "newmark": newmark, "generalized-alpha": generalized_alpha}
DEFAULT_METHOD = "semi-implicit-euler"
ORDERS = {name: module.ORDER for name, module in METHODS.items()}
EVALUATIONS = {name: module.EVALUATIONS for name, module in METHODS.items()}  # force evaluations a step (None: implicit)
STABILITY = {name: module.STABILITY for name, module in METHODS.items()}
_RHO = "generalized-alpha-rho"
EXACT = "exact"  # not an integrator: reference.exact, sampled at the model's step
CONTINUOUS = "continuous"  # not a fixed-step integrator: reference.continuous (DOP853, events located)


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
        return adaptive_trajectory(model, found)
    X, V, A, W = integrate(model, method, *initial_state(model), model.n_steps, model.step)
    n = model.n
    occupant = {} if model.occupant is None else {"occupant_x": X[:, n], "occupant_v": V[:, n], "occupant_a": A[:, n]}
    return Trajectory(t=np.arange(model.n_steps + 1) * model.step, x=X[:, :n], v=V[:, :n], a=A[:, :n],
                      wall_force=W, **occupant,
                      engine="reference", variant="" if method == DEFAULT_METHOD else method,
                      versions={"numba": numba.__version__, "numpy": np.__version__},
                      settings={"method": method, "dt": model.step})

