"""Embedded Runge-Kutta pairs with error control and located contacts, compiled.

The contract each pair's module (dopri5, bs32) keeps: tableau C, A, B (the steps, order
ORDER), E (higher- minus lower-order weights over the stages and the step's end, first same
as last), P (dense output z(t + s h) = z + h sum_i K_i sum_j P[i, j] s^(j+1)), ERROR_ORDER
(of the embedded solution) and BETA (the PI controller's gain); STABILITY = ADAPTIVE.

The state is z = (u, v), u = x - x(0): the error control sees displacements (m) and
velocities (m/s), not absolute positions, whose size only says where the wall was put.
A step of h is accepted when its error estimate, in Hairer's norm
err = sqrt(mean((h sum_i E_i K_i / (atol + rtol max(|z|, |z_new|)))^2)), is <= 1; the next
step is h min(10, max(0.2, 0.9 err^-a err_prev^BETA)) with a = 1 / (ERROR_ORDER + 1) -
0.75 BETA (Gustafsson's PI controller as Hairer, Norsett & Wanner, Solving ODEs II, IV.2,
use it), after a rejection h max(0.2, 0.9 err^-1/(ERROR_ORDER+1)). The first step is
Hairer's starting-step estimate (Solving ODEs I, II.4).

Contacts located: the forces have kinks (a one-sided wall or belt starting or ending to
act, a damped law held at F >= 0, a stack-up contact), and a step across one loses the
pair's order there. The switch functions (`switches`) change sign at the kinks; when an
accepted step sees one change sign, the earliest root is found by bisection on the dense
output and the step is taken again to end just past it, so no step straddles a kink.
Without location (locate False) steps straddle them and the error control alone shrinks
the step around them. A root within 1e-12 of the duration of the step's start is taken
as crossed already (else a state a rounding short of the kink would stop there forever).
Elastic-plastic springs are not covered: their sets are committed once a step, a history
an adaptive step that may be rejected cannot keep.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from .forces import CODE, MIN_FRACTION, PAIR, STACK, WALL, accelerations, chi, commit_impacts, start_impact

OK, TOO_MANY_STEPS, STEP_UNDERFLOW, NOT_FINITE = 0, 1, 2, 3
MAX_STEPS = 5_000_000  # attempted steps before the controller gives up (a tolerance too tight for double precision)
RECORDED_STEPS = 1_000_000  # accepted steps whose sizes are kept for the step-size figure
SWITCHES = 4  # wall contact, wall's hold, belt slack, belt's hold; then one per segment (stack-up)
STATUS = {OK: "ok", TOO_MANY_STEPS: "too many steps", STEP_UNDERFLOW: "step size underflow",
          NOT_FINITE: "the solution is not finite"}


@njit(cache=True)
def derivative(z, x0, xb, vb, ab, m, k, c, rest, kw, cw, bonded, crush, belt, contact, dz):
    """dz = (v, F / m) at z = (u, v), x = x0 + u, into dz; returns the wall force, N."""
    n = x0.shape[0]
    for i in range(n):
        xb[i] = x0[i] + z[i]
        vb[i] = z[n + i]
    w = accelerations(xb, vb, m, k, c, rest, kw, cw, bonded, crush, belt, contact, ab)
    for i in range(n):
        dz[i] = vb[i]
        dz[n + i] = ab[i]
    return w


@njit(cache=True)
def switches(z, x0, kw, cw, bonded, belt, contact, rest, g):
    """Fill g with functions of z whose sign changes are the force's kinks (1 where none):
    g0 = x_0 (the wall's contact), g1 the wall law's unheld force while in contact, g2 the
    belt's extension past its slack, g3 its unheld force while taut, g[4 + i] segment i's
    length past its stack-up minimum."""
    n = x0.shape[0]
    g[:] = 1.0
    x_front = x0[0] + z[0]
    if not bonded:
        g[0] = x_front
        if x_front < 0.0:
            if contact[WALL, CODE] == 0.0:
                if cw > 0.0:
                    g[1] = -kw * x_front - cw * z[n]
            elif contact[WALL, CODE] >= 2.0:
                g[1] = 1.0 - chi(contact[WALL], -z[n]) * z[n]
    if belt is not None:
        j, o = int(belt[0]), n - 1
        e = x0[j] + z[j] - x0[o] - z[o] - belt[1]
        g[2] = e
        if e > 0.0 and belt[3] > 0.0:
            g[3] = belt[2] * e + belt[3] * (z[n + j] - z[n + o])
    if contact[STACK, MIN_FRACTION] > 0.0:
        for i in range(rest.shape[0]):
            g[SWITCHES + i] = x0[i + 1] + z[i + 1] - x0[i] - z[i] - contact[STACK, MIN_FRACTION] * rest[i]


@njit(cache=True)
def dense(z, K, P, h, s, out):
    """The dense output at z(t + s h) into out."""
    stages, q = P.shape
    for r in range(z.shape[0]):
        acc = 0.0
        for i in range(stages):
            coef, power = 0.0, s
            for j in range(q):
                coef += P[i, j] * power
                power *= s
            acc += K[i, r] * coef
        out[r] = z[r] + h * acc


@njit(cache=True)
def _norm(e, z, znew, rtol, atol):
    total = 0.0
    for r in range(e.shape[0]):
        scale = atol + rtol * max(abs(z[r]), abs(znew[r]))
        total += (e[r] / scale) ** 2
    return np.sqrt(total / e.shape[0])


@njit(cache=True)
def _first_step(z, f0, order, rtol, atol, span, x0, xb, vb, ab, m, k, c, rest, kw, cw, bonded, crush, belt,
                contact, work, f1):
    """Hairer's starting step (Solving ODEs I, II.4) for a method of `order`."""
    zero = np.zeros_like(z)
    d0, d1 = _norm(z, z, zero, rtol, atol), _norm(f0, z, zero, rtol, atol)
    h0 = 1e-6 if d0 < 1e-5 or d1 < 1e-5 else 0.01 * d0 / d1
    h0 = min(h0, span)
    for r in range(z.shape[0]):
        work[r] = z[r] + h0 * f0[r]
    derivative(work, x0, xb, vb, ab, m, k, c, rest, kw, cw, bonded, crush, belt, contact, f1)
    d2 = _norm(f1 - f0, z, zero, rtol, atol) / h0
    h1 = max(1e-6, h0 * 1e-3) if max(d1, d2) <= 1e-15 else (0.01 / max(d1, d2)) ** (1.0 / (order + 1))
    return min(100 * h0, h1, span)


@njit(cache=True)
def integrate(C, A, B, E, P, error_order, beta, x0, v0, times, rtol, atol, locate, max_steps,
              m, k, c, rest, kw, cw, bonded, crush, belt, contact, X, V, AS, WS, step_t, step_h):
    """Solve from (x0 m, v0 m/s) at times[0] to times[-1] s, X, V (len(times), n) filled by
    dense output at `times`, AS and WS with their forces (forces.accelerations with the
    impacts of the step they fall in); step_t, step_h (capacity) the accepted steps' ends
    and sizes, s. Each contact's impact (forces.commit_impacts) is committed at every
    accepted step's start: with the kinks located, a contact's first step starts just past
    its onset. Returns (status, accepted, rejected, evaluations, events located)."""
    n = x0.shape[0]
    N, s = 2 * n, C.shape[0]
    K = np.zeros((s + 1, N))
    z, znew, zs, e = np.zeros(N), np.empty(N), np.empty(N), np.empty(N)
    xb, vb, ab, work = np.empty(n), np.empty(n), np.empty(n), np.empty(N)
    n_switch = SWITCHES + rest.shape[0]
    g_old, g_new, g_try = np.empty(n_switch), np.empty(n_switch), np.empty(n_switch)
    z[n:] = v0
    t, end = times[0], times[-1]
    commit_impacts(x0, v0, rest, bonded, contact)
    derivative(z, x0, xb, vb, ab, m, k, c, rest, kw, cw, bonded, crush, belt, contact, K[0])
    h = _first_step(z, K[0], error_order + 1, rtol, atol, end - t, x0, xb, vb, ab, m, k, c, rest, kw, cw, bonded,
                    crush, belt, contact, work, K[1])
    evaluations = 2
    switches(z, x0, kw, cw, bonded, belt, contact, rest, g_old)
    X[0] = x0
    V[0] = v0
    WS[0] = accelerations(X[0], V[0], m, k, c, rest, kw, cw, bonded, crush, belt, contact, AS[0])
    j = 1
    accepted = rejected = located = 0
    err_prev = 1e-4
    exponent = 1.0 / (error_order + 1) - 0.75 * beta
    status = OK
    retaken = False
    crossed, crossed_side = 0, 1.0
    tiny = 1e-12 * (end - times[0])
    while t < end:
        if accepted + rejected >= max_steps:
            status = TOO_MANY_STEPS
            break
        h = min(h, end - t)
        if h <= 1e-15 * max(abs(t), end - times[0]):
            status = STEP_UNDERFLOW
            break
        for i in range(1, s):
            for r in range(N):
                acc = 0.0
                for q in range(i):
                    acc += A[i, q] * K[q, r]
                zs[r] = z[r] + h * acc
            derivative(zs, x0, xb, vb, ab, m, k, c, rest, kw, cw, bonded, crush, belt, contact, K[i])
        for r in range(N):
            acc = 0.0
            for q in range(s):
                acc += B[q] * K[q, r]
            znew[r] = z[r] + h * acc
        derivative(znew, x0, xb, vb, ab, m, k, c, rest, kw, cw, bonded, crush, belt, contact, K[s])
        evaluations += s
        for r in range(N):
            acc = 0.0
            for q in range(s + 1):
                acc += E[q] * K[q, r]
            e[r] = h * acc
        err = _norm(e, z, znew, rtol, atol)
        if not np.isfinite(err):
            status = NOT_FINITE
            break
        if err > 1.0:
            rejected += 1
            retaken = False
            h *= max(0.2, 0.9 * err ** (-1.0 / (error_order + 1)))
            continue
        switches(znew, x0, kw, cw, bonded, belt, contact, rest, g_new)
        if locate and not retaken:
            # The earliest kink in the step: bisection on the dense output for each switch
            # that changed sign; the step is retaken to end just past it.
            first, earliest = 1.0, -1
            for w in range(n_switch):
                if g_old[w] * g_new[w] < 0.0:
                    lo, hi = 0.0, first
                    dense(z, K, P, h, hi, work)
                    switches(work, x0, kw, cw, bonded, belt, contact, rest, g_try)
                    if g_try[w] * g_old[w] >= 0.0:
                        continue  # not crossed before an earlier one
                    for _ in range(60):
                        mid = 0.5 * (lo + hi)
                        dense(z, K, P, h, mid, work)
                        switches(work, x0, kw, cw, bonded, belt, contact, rest, g_try)
                        if g_try[w] * g_old[w] < 0.0:
                            hi = mid
                        else:
                            lo = mid
                        if hi - lo < 1e-15:
                            break
                    first, earliest = hi, w
            if first < 1.0 - 1e-12 and first * h > tiny:
                located += 1
                h *= first
                retaken = True  # ends at the earliest kink of the step it shortens: not searched again
                crossed, crossed_side = earliest, -np.sign(g_old[earliest])
                continue
        while j < times.shape[0] and times[j] <= t + h:
            theta = (times[j] - t) / h
            dense(z, K, P, h, theta, work)
            for i in range(n):
                X[j, i] = x0[i] + work[i]
                V[j, i] = work[n + i]
            WS[j] = accelerations(X[j], V[j], m, k, c, rest, kw, cw, bonded, crush, belt, contact, AS[j])
            j += 1
        g_old[:] = g_new
        if retaken and g_new[crossed] * crossed_side <= 0.0:
            # The step's end is a rounding short of the kink its dense output put it past:
            # taken as crossed, or the next step would stop at it again.
            g_old[crossed] = crossed_side
        onset = retaken and crossed_side < 0.0  # ended at a located kink, into contact if a contact's
        retaken = False
        t += h
        z[:] = znew
        K[0] = K[s]
        for i in range(n):
            xb[i] = x0[i] + z[i]
        commit_impacts(xb, z[n:], rest, bonded, contact)
        if onset:  # its end is the onset to the dense output's rounding, whichever side of it it fell
            if crossed == 0 and not bonded:
                start_impact(contact[WALL], -z[n])
            elif crossed >= SWITCHES:
                start_impact(contact[PAIR + crossed - SWITCHES], z[n + crossed - SWITCHES] - z[n + crossed - SWITCHES + 1])
        if accepted < step_t.shape[0]:
            step_t[accepted] = t
            step_h[accepted] = h
        accepted += 1
        factor = 0.9 * max(err, 1e-10) ** (-exponent) * err_prev**beta
        err_prev = max(err, 1e-4)
        h *= min(10.0, max(0.2, factor))
    while j < times.shape[0] and status == OK:  # the end itself, if rounding left it out
        for i in range(n):
            X[j, i] = x0[i] + z[i]
            V[j, i] = z[n + i]
        WS[j] = accelerations(X[j], V[j], m, k, c, rest, kw, cw, bonded, crush, belt, contact, AS[j])
        j += 1
    return status, accepted, rejected, evaluations, located


@njit(cache=True)
def sampled_forces(X, V, m, k, c, rest, kw, cw, bonded, crush, belt, contact, A, W):
    """A (m/s^2) and the wall force W (N) at each sampled state (X[j], V[j]) of a run
    sampled at every step, each contact's impact committed at each sample in turn
    (forces.commit_impacts: the first sample in contact gives its v_i)."""
    for j in range(X.shape[0]):
        commit_impacts(X[j], V[j], rest, bonded, contact)
        W[j] = accelerations(X[j], V[j], m, k, c, rest, kw, cw, bonded, crush, belt, contact, A[j])


@dataclass(frozen=True)
class AdaptiveRun:
    """One adaptive solve: the histories on the requested times (X, V m and m/s, A m/s^2, W
    the wall force N), the controller's counts (accepted and rejected steps, evaluations of
    the forces, kinks located) and the accepted steps' ends and sizes (step_t, step_h, s)."""

    X: np.ndarray
    V: np.ndarray
    A: np.ndarray
    W: np.ndarray
    accepted: int
    rejected: int
    evaluations: int
    located: int
    step_t: np.ndarray
    step_h: np.ndarray


def run(module, args: tuple, x0: np.ndarray, v0: np.ndarray, times: np.ndarray, rtol: float, atol: float,
        locate: bool, max_steps: int = MAX_STEPS) -> AdaptiveRun:
    """Solve with pair `module` (dopri5, bs32) and the forces' `args` (forces.parameters);
    RuntimeError with the controller's reason if it gives up."""
    n = x0.shape[0]
    X, V = np.empty((len(times), n)), np.empty((len(times), n))
    A, W = np.empty_like(V), np.empty(len(times))
    step_t, step_h = np.empty(RECORDED_STEPS), np.empty(RECORDED_STEPS)
    status, accepted, rejected, evaluations, located = integrate(
        module.C, module.A, module.B, module.E, module.P, module.ERROR_ORDER, module.BETA, x0, v0,
        times, rtol, atol, locate, max_steps, *args, X, V, A, W, step_t, step_h)
    if status != OK:
        raise RuntimeError(f"the adaptive solve stopped: {STATUS[status]} after {accepted} steps "
                           f"(rtol {rtol:g}, atol {atol:g})")
    kept = min(accepted, RECORDED_STEPS)
    return AdaptiveRun(X, V, A, W, accepted, rejected, evaluations, located, step_t[:kept].copy(), step_h[:kept].copy())
