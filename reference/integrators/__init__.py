"""Fixed-step integrators of the reference, one module each behind `solve`.

Each module provides a compiled `integrate(x, v, dt, n_steps, *parameters, X, V, A, W)`
that fills the histories; `solve` allocates them and wraps them in a Trajectory.
"""

from __future__ import annotations

import numba
import numpy as np

from ..model import Model
from ..trajectory import Trajectory
from . import semi_implicit_euler, velocity_verlet
from .forces import parameters
from .velocity_verlet import staggered_start

METHODS = {"semi-implicit-euler": semi_implicit_euler, "velocity-verlet": velocity_verlet}
DEFAULT_METHOD = "semi-implicit-euler"


def solve(model: Model, method: str = DEFAULT_METHOD) -> Trajectory:
    """Integrate `model` over its duration with its fixed step; every step is recorded."""
    if method not in METHODS:
        raise ValueError(f"method: unknown {method!r}; allowed: {', '.join(METHODS)}")
    n, steps = model.n, model.n_steps
    X, V, A = (np.empty((steps + 1, n)) for _ in range(3))
    W = np.empty(steps + 1)
    METHODS[method].integrate(model.x0.copy(), model.v0.copy(), model.step, steps,
                              *parameters(model), X, V, A, W)
    return Trajectory(t=np.arange(steps + 1) * model.step, x=X, v=V, a=A, wall_force=W,
                      engine="reference", variant="" if method == DEFAULT_METHOD else method,
                      versions={"numba": numba.__version__, "numpy": np.__version__},
                      settings={"method": method, "dt": model.step})
