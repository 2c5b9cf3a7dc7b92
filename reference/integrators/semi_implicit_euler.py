"""Semi-implicit (symplectic) Euler, the seed's method.

    a_j = F(x_j, v_j) / m;   v_{j+1} = v_j + a_j dt;   x_{j+1} = x_j + v_{j+1} dt

First order; for the undamped linear chain stable for dt < 2 / omega_max.
"""

from __future__ import annotations

from numba import njit

from ..crush import commit
from . import stability
from .forces import accelerations, record

ORDER = 1  # nominal, on smooth damped models
STABILITY = stability.CONDITIONAL


@njit(cache=True)
def integrate(x, v, dt, n_steps, m, k, c, rest, kw, cw, bonded, crush, belt, X, V, A, W):
    """Advance (x m, v m/s) n_steps of dt s in place, filling X, V, A (N+1, n) and W (N+1,)."""
    n = x.shape[0]
    for j in range(n_steps):
        commit(x, k, rest, crush)  # the permanent sets, once a step, from its start
        # The sample is stored inline, not through `record`: the call costs 2x (1.4 -> 3.0 ms).
        X[j] = x
        V[j] = v
        a = A[j]
        W[j] = accelerations(x, v, m, k, c, rest, kw, cw, bonded, crush, belt, a)
        for i in range(n):
            v[i] += a[i] * dt
            x[i] += v[i] * dt
    record(n_steps, x, v, m, k, c, rest, kw, cw, bonded, crush, belt, X, V, A, W)
