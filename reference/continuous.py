"""The continuous model solved to tight tolerance: the ground truth where no exact solution exists.

scipy's DOP853 (order 8) on z = (x, v), z' = (v, F(x, v) / m) with the reference's own
forces (integrators.forces.accelerations), restarted at every contact change its event
location finds: the wall's penetration through 0, each segment's stack-up penetration
through 0, the belt's extension past its slack, and where a law is held at F >= 0 (a damped
wall, the belt's damper) the unheld force through 0. Between changes the forces are smooth
(a Hertzian p^n with n < 2 has a kink in its curvature at first touch only), so the solve
keeps its order. Each contact's impact speed v_i (reference.contact) is the exact closing
speed at the onset its event location finds: committed at the start of the piece the
contact begins in, cleared at the piece it ends at, and each piece's samples take their
piece's. (A Hunt-Crossley-family wall's force held at zero, 1 + chi p' <= 0, is not located:
once there a lone mass coasts at exactly that rate, and the switch would sit at zero.)
This is what `--method continuous` runs; the Hunt-Crossley family and Hertz have no
piecewise-linear exact solution. Elastic-plastic springs carry a history (their sets) that
an adaptive step cannot take back, so they are not covered.
"""

from __future__ import annotations

import numpy as np

from .integrators.forces import (
    CODE,
    DAMPING,
    FACTOR,
    FLOOR,
    MIN_FRACTION,
    OPEN,
    PAIR,
    STACK,
    WALL,
    accelerations,
    initial_state,
    parameters,
)
from .model import Model
from .trajectory import Trajectory

RTOL, ATOL = 1e-11, 1e-14


def _switches(model: Model, n_all: int, rows: np.ndarray) -> list:
    """Functions of z whose zeros are the model's contact changes (`rows`: the contact rows
    the forces take, their impacts committed by _commit)."""
    n = model.n
    law = model.wall_contact
    out = [lambda z: -z[0]] if not model.wall_bonded else []
    if law.law == "kelvin-voigt" and law.damping and not model.wall_bonded:
        out.append(lambda z: -law.stiffness * z[0] - law.damping * z[n_all])
    for i, lmin in enumerate(model.min_lengths if model.min_length is not None else ()):
        out.append(lambda z, i=i, lmin=lmin: lmin - (z[i + 1] - z[i]))
    if model.occupant is not None:
        o, j = model.occupant, model.occupant.anchor
        out.append(lambda z: z[j] - z[n] - o.slack)
        if o.damping:
            out.append(lambda z: o.stiffness * (z[j] - z[n] - o.slack) + o.damping * (z[n_all + j] - z[n_all + n]))
    return out


def _direction(g, z: np.ndarray, rate: np.ndarray) -> float:
    """The event direction for switch g at the start, state z moving at `rate`: 0 (either
    way) off the switch; on it (a start on the wall), only back across it, the way opposite
    to the one the motion takes it now."""
    if g(z) != 0.0:
        return 0.0
    h = 1e-9
    ahead = g(z + h * rate) - g(z)
    return -float(np.sign(ahead)) if ahead else 0.0


def _commit(model: Model, rows: np.ndarray, z: np.ndarray, n_all: int) -> None:
    """Each hunt-crossley-family contact's impact at a piece's start z: a contact that is in
    contact or begins now (at its located onset, penetration 0 to rounding, closing) takes
    chi = FACTOR / v_i, v_i its closing speed now (at least FLOOR), once; an open one is
    OPEN (forces.commit_impacts, with the onset itself counted in)."""
    x, v = z[:n_all], z[n_all:]
    rounding = 1e-9 * max(model.length, 1.0)  # of a located onset's state (its dense output's)

    def commit(row, penetration, closing):
        on = penetration > rounding or (penetration > -rounding and closing > 0.0)
        if not on:
            row[DAMPING] = OPEN
        elif row[DAMPING] < 0.0:
            row[DAMPING] = row[FACTOR] / max(closing, row[FLOOR])
    if rows[WALL, CODE] >= 2.0 and not model.wall_bonded:
        commit(rows[WALL], -x[0], -v[0])
    if rows[STACK, CODE] >= 2.0:
        for i, rest in enumerate(model.rest_lengths):
            commit(rows[PAIR + i], rows[STACK, MIN_FRACTION] * rest - (x[i + 1] - x[i]), v[i] - v[i + 1])


def solve_continuous(model: Model, times: np.ndarray | None = None, rtol: float = RTOL) -> Trajectory:
    """`model` by event-located DOP853, sampled at `times` (s; default the model's step grid)."""
    import scipy
    from scipy.integrate import solve_ivp

    if model.has_crush:
        raise ValueError("the continuous solve does not cover elastic-plastic springs (their sets are a history)")
    if times is None:
        times = np.arange(model.n_steps + 1) * model.step
    times = np.asarray(times, dtype=float)
    args = parameters(model)
    x0, v0 = initial_state(model)
    n_all = x0.shape[0]
    buffer = np.empty(n_all)

    def rhs(t, z):
        accelerations(z[:n_all], z[n_all:], *args, buffer)
        return np.concatenate((z[n_all:], buffer))

    rows = args[-1]  # the contact rows, their impacts committed piece by piece
    switches = _switches(model, n_all, rows)
    z, t0, pieces = np.concatenate((x0, v0)), 0.0, []
    end = float(times[-1])
    _commit(model, rows, z, n_all)
    directions = [_direction(g, z, rhs(t0, z)) for g in switches]
    while t0 < end:
        events = []
        for g, d in zip(switches, directions):
            def event(t, y, g=g):
                return g(y)
            event.terminal, event.direction = True, d
            events.append(event)
        sol = solve_ivp(rhs, (t0, end), z, method="DOP853", rtol=rtol, atol=ATOL, events=events, dense_output=True)
        if not sol.success:
            raise RuntimeError(f"DOP853 failed at t = {sol.t[-1]:.6g} s: {sol.message}")
        t1 = float(sol.t[-1])
        pieces.append((t0, t1, sol.sol, rows.copy()))
        # A switch just crossed sits at zero where the next piece starts: it may next be
        # crossed the other way only. The others may be crossed either way.
        before = sol.sol(t0 + 0.5 * (t1 - t0))
        directions = [float(np.sign(g(before))) if hit.size else 0.0 for g, hit in zip(switches, sol.t_events)]
        t0, z = t1, sol.y[:, -1]
        _commit(model, rows, z, n_all)
    Z = np.empty((len(times), 2 * n_all))
    ends = np.array([piece[1] for piece in pieces])
    which = np.minimum(np.searchsorted(ends, times, side="left"), len(pieces) - 1)  # the piece holding each time
    for k, (_, _, dense, _) in enumerate(pieces):
        mine = which == k
        if mine.any():
            Z[mine] = dense(times[mine]).T
    X, V = Z[:, :n_all], np.ascontiguousarray(Z[:, n_all:])
    A, W = np.empty_like(V), np.empty(len(times))
    for j in range(len(times)):
        W[j] = accelerations(np.ascontiguousarray(X[j]), V[j], *args[:-1], pieces[which[j]][3], A[j])
    n = model.n
    occupant = {} if model.occupant is None else {"occupant_x": X[:, n], "occupant_v": V[:, n], "occupant_a": A[:, n]}
    return Trajectory(t=times, x=X[:, :n], v=V[:, :n], a=A[:, :n], wall_force=W, **occupant, engine="reference",
                      variant="continuous", versions={"scipy": scipy.__version__},
                      settings={"method": "continuous", "dt": float(times[1] - times[0]) if len(times) > 1 else 0.0,
                                "solver": f"DOP853, rtol {rtol:g}, atol {ATOL:g}, restarted at each contact change",
                                "pieces": len(pieces)})
