"""Velocity Verlet, with velocity-dependent forces evaluated at the half-step velocity:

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

from numba import njit

from .forces import accelerations


@njit(cache=True)
def integrate(x, v, dt, n_steps, m, k, c, rest, kw, cw, X, V, A, W):
    """Advance (x m, v m/s) n_steps of dt s in place, filling X, V, A (N+1, n) and W (N+1,)."""
    n = x.shape[0]
    X[0] = x
    V[0] = v
    W[0] = accelerations(x, v, m, k, c, rest, kw, cw, A[0])
    for j in range(n_steps):
        a = A[j]
        for i in range(n):
            v[i] += 0.5 * dt * a[i]
            x[i] += dt * v[i]
        a = A[j + 1]
        W[j + 1] = accelerations(x, v, m, k, c, rest, kw, cw, a)
        for i in range(n):
            v[i] += 0.5 * dt * a[i]
        X[j + 1] = x
        V[j + 1] = v
