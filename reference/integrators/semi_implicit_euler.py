"""Semi-implicit (symplectic) Euler, the seed's method.

    a_j = F(x_j, v_j) / m;   v_{j+1} = v_j + a_j dt;   x_{j+1} = x_j + v_{j+1} dt

First order; for the undamped linear chain stable for dt < 2 / omega_max.
"""

from __future__ import annotations

from numba import njit

from ..crush import COUNT_C, COUNT_T, POINTS, SET, curve_force, tension_column
from . import stability
from .forces import CODE, MIN_FRACTION, PAIR, STACK, WALL, commit_impact, contact_force

ORDER = 1  # nominal, on smooth damped models
STABILITY = stability.CONDITIONAL
EVALUATIONS = 1  # one force evaluation a step
TENSION_SPLIT = True  # integrate takes tension_laws (see there); integrators.integrate passes it


@njit(cache=True, nogil=True)  # nogil: callers may run variants in threads (validation.fit)
def integrate(x, v, dt, n_steps, m, k, c, rest, kw, cw, bonded, crush, belt, contact, X, V, A, W, tension_laws=None):
    """Advance (x m, v m/s) n_steps of dt s in place, filling X, V, A (N+1, n) and W (N+1,).

    The forces are forces.accelerations written out in the step loop, operation for
    operation, with crush.commit in the same pass: the seed's method is the one every run,
    sweep and study spends its time in, and a call per step that passes the model's arrays
    costs their reference counting, as much as the step itself (benchmarks/bench_engines.py
    prints the ratio to a minimal loop). One difference, by design: a plastic spring's
    force at the step's start is the held force its set was just committed from, where
    commit-then-accelerations evaluates k_e (d - p) again with the new set, the same value
    to rounding (p = d - F / k_e), at the cost of a second hold per spring and step.
    tests/test_methods.py holds the two equal: to the bit on linear models, to rounding on
    plastic ones.

    `tension_laws` is the crush state again when some law has a tension curve (else None, and
    numba compiles the loop without the tension branch, TENSION_SPLIT). Without tension
    curves no set falls below zero, so k_e (d - p) <= k_e d and the first segment never
    holds: the curve is looked up only past its first point."""
    n = x.shape[0]
    springs = rest.shape[0]  # the chain's; an occupant, if any, comes after it
    tension = 0
    if crush is not None:
        tension = tension_column(crush)
    wall_row = contact[WALL]  # bound once
    fraction = contact[STACK, MIN_FRACTION]
    law_wall = wall_row[CODE] != 0.0
    # forces.commit_impacts, written out where the penetrations are at hand: at each
    # step's start (every state of this loop is one), a contact's impact speed
    impact_wall = wall_row[CODE] >= 2.0 and not bonded
    impact_stack = contact[STACK, CODE] >= 2.0
    for j in range(n_steps + 1):
        X[j] = x
        V[j] = v
        a = A[j]
        for i in range(n):
            a[i] = 0.0
        if crush is not None:
            for i in range(springs):
                s = x[i + 1] - x[i] - rest[i]
                if crush[i, COUNT_C] > 0:
                    d = -s
                    p = crush[i, SET]
                    held = k[i] * (d - p)
                    if tension_laws is None:
                        if held > 0.0 and d > crush[i, POINTS]:
                            limit = curve_force(crush, i, POINTS, int(crush[i, COUNT_C]), d)
                            if held > limit:
                                held = limit
                                if j < n_steps:  # crush.commit: the set, once a step, from its start
                                    crush[i, SET] = d - held / k[i]
                    elif held > 0.0 and d > 0.0:
                        limit = curve_force(crush, i, POINTS, int(crush[i, COUNT_C]), d)
                        if held > limit:
                            held = limit
                            if j < n_steps:
                                crush[i, SET] = d - held / k[i]
                    elif held < 0.0 and crush[i, COUNT_T] > 0:
                        limit = curve_force(crush, i, tension, int(crush[i, COUNT_T]), p - d)
                        if -held > limit:
                            held = -limit
                            if j < n_steps:
                                crush[i, SET] = d - held / k[i]
                    f = -held + c[i] * (v[i + 1] - v[i])
                else:
                    f = k[i] * s + c[i] * (v[i + 1] - v[i])
                delta = fraction * rest[i] - (x[i + 1] - x[i])  # forces.stackup_force, written out
                if impact_stack:
                    commit_impact(contact[PAIR + i], delta, v[i] - v[i + 1])
                if delta > 0.0:
                    f -= contact_force(contact[PAIR + i], delta, v[i] - v[i + 1])
                a[i] += f
                a[i + 1] -= f
        else:
            for i in range(springs):
                f = k[i] * (x[i + 1] - x[i] - rest[i]) + c[i] * (v[i + 1] - v[i])
                delta = fraction * rest[i] - (x[i + 1] - x[i])
                if impact_stack:
                    commit_impact(contact[PAIR + i], delta, v[i] - v[i + 1])
                if delta > 0.0:
                    f -= contact_force(contact[PAIR + i], delta, v[i] - v[i + 1])
                a[i] += f
                a[i + 1] -= f
        wall = 0.0
        if bonded:
            wall = -kw * x[0] - cw * v[0]
        else:
            if impact_wall:
                commit_impact(wall_row, -x[0], -v[0])
            if x[0] < 0.0:
                if law_wall:
                    wall = contact_force(wall_row, -x[0], -v[0])
                else:
                    wall = -kw * x[0] - cw * v[0]
                    if wall < 0.0:
                        wall = 0.0
        a[0] += wall
        if belt is not None:
            b, o = int(belt[0]), n - 1
            e = x[b] - x[o] - belt[1]
            if e > 0.0:
                pull = belt[2] * e + belt[3] * (v[b] - v[o])
                if pull > 0.0:
                    a[o] += pull
                    a[b] -= pull
        W[j] = wall
        if j == n_steps:
            for i in range(n):
                a[i] /= m[i]
            break
        for i in range(n):  # one pass: the same operations as dividing first, then stepping
            a[i] /= m[i]
            v[i] += a[i] * dt
            x[i] += v[i] * dt
