"""Velocity Verlet, second order with dampers too: the damper force is taken at both ends
of the step (trapezoidal), which makes the velocity update implicit and linear:

    x_{j+1} = x_j + v_j dt + a_j dt^2 / 2
    (M + dt/2 C) v_{j+1} = M (v_j + a_j dt / 2) + dt/2 F_x(x_{j+1})

C is the damping matrix (the wall's damper too while in contact) and F_x the forces of
position alone: one tridiagonal solve per step, bordered by the occupant's belt if there is
one. A Hunt-Crossley-family wall, K p^n (1 + chi p'), is a spring K p^n and a damper
K p^n chi, linear in the velocity: its damper joins C at x_{j+1}. The stack-up contacts'
dampers are taken at v_j (first order in them alone). A wall only pushes and a belt only
pulls: where the solved velocity would make one's force negative, it is taken out of the
step and the step solved again. Without dampers this is the textbook velocity Verlet.
(Exudyn's VelocityVerlet takes the damper at the half-step velocity instead, and is first
order with dampers: see velocity_verlet_half_step.)
"""

from __future__ import annotations

import numpy as np
from numba import njit

from ..crush import commit
from . import stability
from .forces import (
    CODE,
    WALL,
    accelerations,
    belt_spring,
    belt_taut,
    chain_matrix,
    chi,
    commit_impacts,
    contact_force,
    in_contact,
    record,
    solve_bordered,
    stackup,
)

ORDER = 2  # nominal, on smooth damped models
STABILITY = stability.CONDITIONAL
EVALUATIONS = 1  # one force evaluation a step (the end's, reused as the next start's)


@njit(cache=True)
def integrate(x, v, dt, n_steps, m, k, c, rest, kw, cw, bonded, crush, belt, contact, X, V, A, W):
    """Advance (x m, v m/s) n_steps of dt s in place, filling X, V, A (N+1, n) and W (N+1,)."""
    n = x.shape[0]
    zero = np.zeros(n)
    fx, rhs, sd, sd0 = np.empty(n), np.empty(n), np.zeros(n), np.zeros(n)
    diag, off = np.empty(n), np.empty(max(n - 1, 1))
    anchor = 0  # the occupant's belt's anchor, if there is one
    if belt is not None:
        anchor = int(belt[0])
    record(0, x, v, m, k, c, rest, kw, cw, bonded, crush, belt, contact, X, V, A, W)
    for j in range(n_steps):
        commit(x, k, rest, crush)  # the permanent sets, once a step, from its start
        commit_impacts(x, v, rest, bonded, contact)  # and the impacts' speeds
        a = A[j]
        for i in range(n):
            x[i] += dt * v[i] + 0.5 * dt * dt * a[i]
            rhs[i] = m[i] * (v[i] + 0.5 * dt * a[i])
        accelerations(x, zero, m, k, c, rest, kw, 0.0, bonded, crush, belt, contact, fx)  # position forces only
        for i in range(n):
            rhs[i] += 0.5 * dt * m[i] * fx[i]
        if contact is not None:  # the stack-up dampers at v_j: F(x_{j+1}, v_j) - F(x_{j+1}, 0)
            for i in range(n):
                sd[i], sd0[i] = 0.0, 0.0
            stackup(x, v, rest, contact, sd)
            stackup(x, zero, rest, contact, sd0)
            for i in range(n):
                rhs[i] += 0.5 * dt * (sd[i] - sd0[i])
        kwall, cwall = kw, cw  # the wall as a spring k p^n and a damper
        if contact is not None and contact[WALL, CODE] != 0.0 and not bonded:
            kwall, cwall = 0.0, 0.0
            if x[0] < 0.0:
                spring = contact_force(contact[WALL], -x[0], 0.0)  # K p^n
                kwall = spring / -x[0]
                if contact[WALL, CODE] >= 2.0:  # chi of the impact (of v_j's closing speed at an onset)
                    cwall = spring * chi(contact[WALL], -v[0])
        wall_on = in_contact(x, bonded) and cwall > 0.0
        belt_on = belt_taut(x, zero, belt)
        # The belt's damper joins the implicit solve when the belt is past its slack (its
        # spring part is among the position forces above), the wall's while in contact.
        # Both are held (a wall only pushes, a belt only pulls): where the new velocity
        # would make one's total force negative, that element acts not at all, so its
        # spring part leaves the right-hand side and its damper the matrix, and the step is
        # solved again (the active set settles in one or two passes).
        for _ in range(3):
            border = chain_matrix(1.0, 0.0, 0.5 * dt, m, k, c, kwall, cwall, wall_on, diag, off, belt, belt_on)
            solve_bordered(off, diag, rhs, v, anchor, border)
            wall_off = wall_on and not bonded and kwall * -x[0] - cwall * v[0] < 0.0
            belt_off = belt_on and not belt_taut(x, v, belt)
            if not (wall_off or belt_off):
                break
            if wall_off:
                wall_on = False
                rhs[0] -= 0.5 * dt * kwall * -x[0]
            if belt_off:
                belt_on = False
                spring = belt_spring(x, belt)
                rhs[n - 1] -= 0.5 * dt * spring
                rhs[anchor] += 0.5 * dt * spring
        W[j + 1] = accelerations(x, v, m, k, c, rest, kw, cw, bonded, crush, belt, contact, A[j + 1])
        X[j + 1] = x
        V[j + 1] = v
