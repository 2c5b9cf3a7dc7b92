"""Forward (explicit) Euler:

    a_j = F(x_j, v_j) / m;   x_{j+1} = x_j + v_j dt;   v_{j+1} = v_j + a_j dt

First order. Its amplification factor on an undamped mode is sqrt(1 + (w dt)^2) > 1, so it
gains energy at every step size: no sharp stability limit, a growth rate per step instead.
"""

from __future__ import annotations

from numba import njit

from ..crush import commit
from . import stability
from .forces import accelerations, commit_impacts, record

ORDER = 1  # nominal, on smooth damped models
STABILITY = stability.NONE
EVALUATIONS = 1  # one force evaluation a step


@njit(cache=True)
def integrate(x, v, dt, n_steps, m, k, c, rest, kw, cw, bonded, crush, belt, contact, X, V, A, W):
    """Advance (x m, v m/s) n_steps of dt s in place, filling X, V, A (N+1, n) and W (N+1,)."""
    n = x.shape[0]
    for j in range(n_steps):
        commit(x, k, rest, crush)  # the permanent sets, once a step, from its start
        commit_impacts(x, v, rest, bonded, contact)  # and the impacts' speeds
        # The sample is stored inline, not through `record`: the call costs 2x (1.4 -> 3.0 ms).
        X[j] = x
        V[j] = v
        a = A[j]
        W[j] = accelerations(x, v, m, k, c, rest, kw, cw, bonded, crush, belt, contact, a)
        for i in range(n):
            x[i] += v[i] * dt
            v[i] += a[i] * dt
    record(n_steps, x, v, m, k, c, rest, kw, cw, bonded, crush, belt, contact, X, V, A, W)
