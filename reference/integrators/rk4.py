"""Classical fourth-order Runge-Kutta on z = (x, v), z' = (v, F(x, v) / m).

Fourth order while the force is smooth; the wall's kink at contact costs accuracy at each
contact change. Stable on an undamped mode for w dt < 2 sqrt(2).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from ..crush import commit
from . import stability
from .forces import accelerations, commit_impacts, record

ORDER = 4  # nominal, on smooth damped models
STABILITY = stability.CONDITIONAL
EVALUATIONS = 4  # four force evaluations a step


@njit(cache=True)
def integrate(x, v, dt, n_steps, m, k, c, rest, kw, cw, bonded, crush, belt, contact, X, V, A, W):
    """Advance (x m, v m/s) n_steps of dt s in place, filling X, V, A (N+1, n) and W (N+1,)."""
    n = x.shape[0]
    xs, vs = np.empty(n), np.empty(n)
    a2, a3, a4 = np.empty(n), np.empty(n), np.empty(n)
    v2, v3 = np.empty(n), np.empty(n)
    h2 = dt / 2
    for j in range(n_steps):
        commit(x, k, rest, crush)  # the permanent sets, once a step, from its start
        commit_impacts(x, v, rest, bonded, contact)  # and the impacts' speeds
        # The sample is stored inline, not through `record`: the call costs 2x (1.4 -> 3.0 ms).
        X[j] = x
        V[j] = v
        a1 = A[j]
        W[j] = accelerations(x, v, m, k, c, rest, kw, cw, bonded, crush, belt, contact, a1)
        for i in range(n):
            xs[i] = x[i] + h2 * v[i]
            vs[i] = v[i] + h2 * a1[i]
        accelerations(xs, vs, m, k, c, rest, kw, cw, bonded, crush, belt, contact, a2)
        v2[:] = vs
        for i in range(n):
            xs[i] = x[i] + h2 * v2[i]
            vs[i] = v[i] + h2 * a2[i]
        accelerations(xs, vs, m, k, c, rest, kw, cw, bonded, crush, belt, contact, a3)
        v3[:] = vs
        for i in range(n):
            xs[i] = x[i] + dt * v3[i]
            vs[i] = v[i] + dt * a3[i]
        accelerations(xs, vs, m, k, c, rest, kw, cw, bonded, crush, belt, contact, a4)
        for i in range(n):
            x[i] += dt / 6 * (v[i] + 2 * v2[i] + 2 * v3[i] + vs[i])
            v[i] += dt / 6 * (a1[i] + 2 * a2[i] + 2 * a3[i] + a4[i])
    record(n_steps, x, v, m, k, c, rest, kw, cw, bonded, crush, belt, contact, X, V, A, W)
