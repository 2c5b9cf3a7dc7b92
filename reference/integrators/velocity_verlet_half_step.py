"""Velocity Verlet as Exudyn implements it: velocity-dependent forces at the half-step velocity,

    v_{j+1/2} = v_j + a_j dt/2;   x_{j+1} = x_j + v_{j+1/2} dt
    a_{j+1} = F(x_{j+1}, v_{j+1/2}) / m;   v_{j+1} = v_{j+1/2} + a_{j+1} dt/2

This is the scheme of Exudyn's VelocityVerlet solver. Second order for forces of position
alone; with dampers the force uses the half-step velocity, not v_{j+1}, and the method
drops to first order (measured on a contact-free chain: halving dt divides the energy
error by 4.00 undamped, by 2.00 damped). Its positions are
those of semi-implicit Euler started from a half-step-shifted velocity: equal to the
seed's when a_0 = 0 (the whole vehicle at one speed), not when it isn't (`moving = "front"`
with damping). Its velocities sit half a step from semi-implicit Euler's.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from ..crush import commit
from ..model import damping_matrix
from . import stability
from .forces import accelerations, commit_impacts, parameters, record

ORDER = 1  # nominal, on smooth damped models
STABILITY = stability.CONDITIONAL
EVALUATIONS = 1  # one force evaluation a step
# Its limit is predicted as semi-implicit-euler's: it carries its last acceleration from step to step,
# so the one-step map of (x, v) read off it is not its amplification matrix.
STABILITY_AS = "semi-implicit-euler"


@njit(cache=True)
def integrate(x, v, dt, n_steps, m, k, c, rest, kw, cw, bonded, crush, belt, contact, X, V, A, W):
    """Advance (x m, v m/s) n_steps of dt s in place, filling X, V, A (N+1, n) and W (N+1,)."""
    n = x.shape[0]
    record(0, x, v, m, k, c, rest, kw, cw, bonded, crush, belt, contact, X, V, A, W)
    for j in range(n_steps):
        commit(x, k, rest, crush)  # the permanent sets, once a step, from its start
        commit_impacts(x, v, rest, bonded, contact)  # and the impacts' speeds
        a = A[j]
        for i in range(n):
            v[i] += 0.5 * dt * a[i]
            x[i] += dt * v[i]
        a = A[j + 1]
        W[j + 1] = accelerations(x, v, m, k, c, rest, kw, cw, bonded, crush, belt, contact, a)
        for i in range(n):
            v[i] += 0.5 * dt * a[i]
        X[j + 1] = x
        V[j + 1] = v


def staggered_start(model) -> np.ndarray:
    """Initial velocity, m/s, from which velocity Verlet's positions are semi-implicit Euler's
    (started from model.v0) exactly: v0 + D with (I - dt/2 M^-1 C) D = dt/2 a_0, where C is
    the damping matrix and a_0 = F(x_0, v_0) / m. A verification device (it puts the two
    methods on one grid), not a physical initial condition.
    """
    if model.occupant is not None:
        raise ValueError("the staggered start is for the chain alone (no occupant)")
    n, dt = model.n, model.step
    a0 = np.empty(n)
    accelerations(model.x0, model.v0, *parameters(model), a0)
    C = damping_matrix(model, wall=False)  # at t = 0 the penetration is -gap <= 0: the wall does not act
    shift = np.linalg.solve(np.eye(n) - dt / 2 * C / model.mass[:, None], dt / 2 * a0)
    return model.v0 + shift
