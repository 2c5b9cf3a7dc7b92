"""The generalized-alpha family, written once: Newmark's average acceleration is its
alpha_m = alpha_f = 0 member.

Chung & Hulbert (1993), with the force weighted between the step's ends:
    (1 - a_m) M a_{j+1} + a_m M a_j = (1 - a_f) F(x_{j+1}, v_{j+1}) + a_f F(x_j, v_j)
    x_{j+1} = x_j + dt v_j + dt^2 ((1/2 - beta) a_j + beta a_{j+1})
    v_{j+1} = v_j + dt ((1 - gamma) a_j + gamma a_{j+1})
Solved for a_{j+1} by Newton's method. The forces are linear but for the wall's kink, so
Newton is exact once the contact state is right (a semi-smooth Newton step on max(0, .));
each iteration is one tridiagonal solve. Another wall law and the stack-up contacts enter
the Jacobian by their tangents (forces.contact_tangent), so Newton stays quadratic.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from ..crush import commit, tangent
from .forces import (
    CODE,
    MIN_FRACTION,
    PAIR,
    STACK,
    WALL,
    accelerations,
    belt_taut,
    chain_matrix,
    commit_impacts,
    contact_tangent,
    in_contact,
    record,
    solve_bordered,
)

MAX_NEWTON = 20


@njit(cache=True)
def integrate_family(x, v, dt, n_steps, m, k, c, rest, kw, cw, bonded, crush, belt, contact, X, V, A, W,
                     alpha_m, alpha_f, beta, gamma):
    """Advance (x m, v m/s) n_steps of dt s in place with parameters (alpha_m, alpha_f,
    beta, gamma), filling X, V, A (N+1, n) and W (N+1,)."""
    n = x.shape[0]
    xp, vp, xt, vt = np.empty(n), np.empty(n), np.empty(n), np.empty(n)
    acc, f_old, rhs, delta = np.empty(n), np.empty(n), np.empty(n), np.empty(n)
    diag, off = np.empty(n), np.empty(max(n - 1, 1))
    anchor = 0  # the occupant's belt's anchor, if there is one
    if belt is not None:
        anchor = int(belt[0])
    kt = np.empty(k.shape[0])  # one per spring: chain_matrix takes its length as the spring count
    ct = c.copy()
    record(0, x, v, m, k, c, rest, kw, cw, bonded, crush, belt, contact, X, V, A, W)
    for j in range(n_steps):
        commit(x, k, rest, crush)  # the permanent sets, once a step, from its start
        commit_impacts(x, v, rest, bonded, contact)  # and the impacts' speeds
        a = A[j]
        for i in range(n):
            xp[i] = x[i] + dt * v[i] + dt * dt * (0.5 - beta) * a[i]
            vp[i] = v[i] + dt * (1.0 - gamma) * a[i]
        accelerations(x, v, m, k, c, rest, kw, cw, bonded, crush, belt, contact, acc)  # F(x_j, v_j): a_j is algorithmic
        for i in range(n):
            f_old[i] = m[i] * acc[i]
        new = A[j + 1]
        for i in range(n):
            new[i] = a[i]
        for _ in range(MAX_NEWTON):
            for i in range(n):
                xt[i] = xp[i] + beta * dt * dt * new[i]
                vt[i] = vp[i] + gamma * dt * new[i]
            accelerations(xt, vt, m, k, c, rest, kw, cw, bonded, crush, belt, contact, acc)
            tangent(xt, k, rest, crush, kt)
            kwall, cwall = kw, cw
            if contact is not None:
                for i in range(k.shape[0]):
                    ct[i] = c[i]
                    pen = contact[STACK, MIN_FRACTION] * rest[i] - (xt[i + 1] - xt[i])
                    if pen > 0.0:
                        dk, dc = contact_tangent(contact[PAIR + i], pen, vt[i] - vt[i + 1])
                        kt[i] += dk
                        ct[i] += dc
                if contact[WALL, CODE] != 0.0 and not bonded:
                    kwall, cwall = contact_tangent(contact[WALL], -xt[0], -vt[0]) if xt[0] < 0.0 else (0.0, 0.0)
            size = 0.0
            for i in range(n):
                rhs[i] = -((1.0 - alpha_m) * m[i] * new[i] + alpha_m * m[i] * a[i]
                           - (1.0 - alpha_f) * m[i] * acc[i] - alpha_f * f_old[i])
                size = max(size, abs(new[i]))
            border = chain_matrix(1.0 - alpha_m, (1.0 - alpha_f) * beta * dt * dt, (1.0 - alpha_f) * gamma * dt,
                                  m, kt, ct, kwall, cwall, in_contact(xt, bonded), diag, off, belt,
                                  belt_taut(xt, vt, belt))
            solve_bordered(off, diag, rhs, delta, anchor, border)
            change = 0.0
            for i in range(n):
                new[i] += delta[i]
                change = max(change, abs(delta[i]))
            if change <= 1e-12 * (1.0 + size):  # relative to the accelerations: rounding level
                break
        for i in range(n):
            x[i] = xp[i] + beta * dt * dt * new[i]
            v[i] = vp[i] + gamma * dt * new[i]
        W[j + 1] = accelerations(x, v, m, k, c, rest, kw, cw, bonded, crush, belt, contact, acc)
        X[j + 1] = x
        V[j + 1] = v


def alpha_parameters(rho_inf: float) -> tuple[float, float, float, float]:
    """(alpha_m, alpha_f, beta, gamma) of Chung & Hulbert for spectral radius rho_inf in [0, 1]."""
    alpha_m = (2 * rho_inf - 1) / (rho_inf + 1)
    alpha_f = rho_inf / (rho_inf + 1)
    gamma = 0.5 - alpha_m + alpha_f
    return alpha_m, alpha_f, 0.25 * (1 - alpha_m + alpha_f) ** 2, gamma
