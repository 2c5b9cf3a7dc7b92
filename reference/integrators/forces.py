"""Forces of the chain and the wall, compiled; shared by every integrator."""

from __future__ import annotations

import numpy as np
from numba import njit

from ..model import Model


@njit(cache=True, fastmath=False)
def accelerations(x, v, m, k, c, rest, kw, cw, a):
    """Write accelerations (m/s^2) of state (x m, v m/s) into `a`; return the wall force, N.

    Spring i joins masses i and i+1: f = k_i (x_{i+1} - x_i - rest_i) + c_i (v_{i+1} - v_i),
    +f on mass i, -f on mass i+1. Wall on mass 0: F = k_w p - c_w v_0 for p = -x_0 > 0,
    clamped at >= 0 (a wall only pushes).
    """
    n = x.shape[0]
    for i in range(n):
        a[i] = 0.0
    for i in range(n - 1):
        f = k[i] * (x[i + 1] - x[i] - rest[i]) + c[i] * (v[i + 1] - v[i])
        a[i] += f
        a[i + 1] -= f
    wall = 0.0
    p = -x[0]
    if p > 0.0:
        wall = kw * p - cw * v[0]
        if wall < 0.0:
            wall = 0.0
    a[0] += wall
    for i in range(n):
        a[i] /= m[i]
    return wall


def parameters(model: Model) -> tuple[np.ndarray, ...]:
    """The arrays and scalars `accelerations` takes after (x, v), in its order."""
    return (model.mass, np.asarray(model.stiffness, dtype=float), np.asarray(model.damping, dtype=float),
            model.rest_lengths, float(model.wall_stiffness), float(model.wall_damping))
