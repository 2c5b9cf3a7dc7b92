"""Forces of the chain and the wall, compiled; shared by every integrator."""

from __future__ import annotations

import numpy as np
from numba import njit

from ..contact import DISSIPATIVE, RESTING, TOUCH
from ..crush import COUNT_C, COUNT_T, POINTS, SET, curve_force, pack, tension_column
from ..model import Model

# The contact laws' rows in the kernels (contact_rows): CODE (reference.contact.LAWS), STIFF,
# EXPONENT, DAMPING (c for kelvin-voigt; for the hunt-crossley family the chi in effect,
# FACTOR / v_i of the impact under way, OPEN while the contact is open), MIN_FRACTION (the
# stack-up's), FACTOR (chi v_i, the law's a) and FLOOR (a resting contact's v_i, m/s).
# `contact` holds the wall's row (WALL), the stack-up law (STACK) and one row per segment
# after it (PAIR + i), each its own impact (reference.contact: per-impact restitution).
CODE, STIFF, EXPONENT, DAMPING, MIN_FRACTION, FACTOR, FLOOR = 0, 1, 2, 3, 4, 5, 6
COLUMNS = 7
WALL, STACK, PAIR = 0, 1, 2
OPEN = -1.0


@njit(cache=True)
def spring_part(law, delta):
    """K delta^n (N) of contact law row `law` at penetration delta >= 0 (m): its elastic part."""
    return law[STIFF] * (delta if law[EXPONENT] == 1.0 else delta ** law[EXPONENT])


@njit(cache=True)
def chi(law, rate):
    """chi (s/m) of a hunt-crossley-family row closing at `rate` (m/s): the committed impact's,
    or, before a step has committed one (the contact began inside it), FACTOR over this
    evaluation's own closing speed, at least FLOOR."""
    if law[DAMPING] >= 0.0:
        return law[DAMPING]
    return law[FACTOR] / (rate if rate > law[FLOOR] else law[FLOOR])


@njit(cache=True)
def contact_force(law, delta, rate):
    """F >= 0 (N) of contact law row `law` at penetration delta > 0 (m) closing at rate
    (m/s): K delta^n + c rate (code 0), K delta^n (1), K delta^n (1 + chi rate) (2 to 5)."""
    f = spring_part(law, delta)
    if law[CODE] == 0.0:
        f += law[DAMPING] * rate
    elif law[CODE] >= 2.0:
        f *= 1.0 + chi(law, rate) * rate
    return f if f > 0.0 else 0.0


@njit(cache=True)
def commit_impacts(x, v, rest, bonded, contact):
    """Commit each hunt-crossley-family contact's impact from the state (x m, v m/s), once a
    step from its start (as crush.commit the sets): a contact in contact and not yet
    committed takes chi = FACTOR / v_i, v_i its closing speed now (at least FLOOR); an open
    one is OPEN again, so its next impact has its own v_i. A state touching and closing
    (within TOUCH of its onset: the seed's first state, an adaptive step ended at a located
    onset) is an onset too, whose speed is the impact's own."""
    if contact is None:
        return
    wall = contact[WALL]
    if wall[CODE] >= 2.0 and not bonded:
        commit_impact(wall, -x[0], -v[0])
    if contact[STACK, CODE] >= 2.0:
        fraction = contact[STACK, MIN_FRACTION]
        for i in range(rest.shape[0]):
            commit_impact(contact[PAIR + i], fraction * rest[i] - (x[i + 1] - x[i]), v[i] - v[i + 1])


@njit(cache=True)
def commit_stretch_impacts(front_x, front_v, stretch, rate, rest, contact):
    """commit_impacts for engines whose coordinates are the stretches: the front mass at
    front_x (m, the wall at 0) moving at front_v (m/s), each segment's stretch
    x_{i+1} - x_i - rest_i (m) and its rate (m/s). Once a step, from its start."""
    wall = contact[WALL]
    if wall[CODE] >= 2.0:
        commit_impact(wall, -front_x, -front_v)
    if contact[STACK, CODE] >= 2.0:
        fraction = contact[STACK, MIN_FRACTION]
        for i in range(rest.shape[0]):
            commit_impact(contact[PAIR + i], fraction * rest[i] - (rest[i] + stretch[i]), -rate[i])


@njit(cache=True)
def has_impacts(contact):
    """Whether any contact of `contact` keeps an impact speed (a hunt-crossley-family law on
    the wall or the stack-up): a loop calls commit_impacts (or commit_stretch_impacts) each
    step only then."""
    return contact[WALL, CODE] >= 2.0 or contact[STACK, CODE] >= 2.0


@njit(cache=True)
def start_impact(row, closing):
    """A hunt-crossley-family contact known to begin now, closing at `closing` (m/s): its chi,
    unless an impact is under way (commit_impacts)."""
    if row[CODE] >= 2.0 and row[DAMPING] < 0.0:
        row[DAMPING] = row[FACTOR] / (closing if closing > row[FLOOR] else row[FLOOR])


@njit(cache=True)
def commit_impact(row, penetration, closing):
    """One contact's commit (commit_impacts) at `penetration` (m) closing at `closing` (m/s)."""
    if penetration > 0.0 or (closing > 0.0 and penetration > -closing * TOUCH):
        if row[DAMPING] < 0.0:
            row[DAMPING] = row[FACTOR] / (closing if closing > row[FLOOR] else row[FLOOR])
    else:
        row[DAMPING] = OPEN


@njit(cache=True)
def contact_tangent(law, delta, rate):
    """(dF/d delta N/m, dF/d rate N s/m) of contact_force, 0 where it is held at 0."""
    if contact_force(law, delta, rate) <= 0.0:
        return 0.0, 0.0
    n = law[EXPONENT]
    slope = law[STIFF] if n == 1.0 else n * law[STIFF] * delta ** (n - 1.0)
    if law[CODE] == 0.0:
        return slope, law[DAMPING]
    if law[CODE] == 1.0:
        return slope, 0.0
    d = chi(law, rate)  # held over the evaluation: its own closing speed's share only at an onset
    return slope * (1.0 + d * rate), spring_part(law, delta) * d


@njit(cache=True)
def wall_law_force(x0, v0, kw, cw, bonded, contact):
    """The wall's force on the front mass at (x0 m, v0 m/s), N (see accelerations)."""
    if bonded:
        return -kw * x0 - cw * v0
    if x0 < 0.0:
        if contact is None or contact[0, CODE] == 0.0:
            wall = -kw * x0 - cw * v0
            return wall if wall > 0.0 else 0.0
        return contact_force(contact[WALL], -x0, -v0)
    return 0.0


@njit(cache=True)
def in_contact(x, bonded):
    """Whether the wall acts on state x (always, for a bonded wall)."""
    return bonded or x[0] < 0.0


@njit(cache=True)
def stackup_force(law, rest, length, closing):
    """The stack-up contact's push (N, >= 0) on a segment of rest length `rest` (m) now
    `length` long, closing at `closing` (m/s): law row `law` (the segment's, PAIR + i) past
    MIN_FRACTION x rest, else 0. It joins the segment's spring force as f - push (mass i
    pushed forward, i + 1 back)."""
    delta = law[MIN_FRACTION] * rest - length
    return contact_force(law, delta, closing) if delta > 0.0 else 0.0


@njit(cache=True)
def stackup(x, v, rest, contact, a):
    """Add the stack-up contacts' forces (N) alone to `a`: segment i shorter than its minimum
    MIN_FRACTION x rest_i pushes mass i forward and mass i + 1 back (stackup_force)."""
    if contact is None:
        return
    for i in range(rest.shape[0]):
        push = stackup_force(contact[PAIR + i], rest[i], x[i + 1] - x[i], v[i] - v[i + 1])
        a[i] -= push
        a[i + 1] += push


@njit(cache=True)
def stackup_stretch_forces(stretch, rate, rest, contact, out):
    """The stack-up contacts' forces, N (> 0 pushing the two masses apart), from each
    segment's stretch x_{i+1} - x_i - rest_i (m) and its rate (m/s), into `out`: for engines
    whose coordinates are the stretches. Returns whether any acts."""
    acting = False
    for i in range(rest.shape[0]):
        out[i] = stackup_force(contact[PAIR + i], rest[i], rest[i] + stretch[i], -rate[i])
        acting = acting or out[i] > 0.0
    return acting


def without_wall(contact: np.ndarray) -> np.ndarray:
    """`contact` with the wall's row set to the Kelvin-Voigt code, so that a call with
    k_w = c_w = 0 leaves the wall out and keeps the stack-up contacts (engines whose
    contact is their own)."""
    rows = contact.copy()
    rows[WALL, CODE] = 0.0
    return rows


@njit(cache=True, fastmath=False)
def accelerations(x, v, m, k, c, rest, kw, cw, bonded, crush, belt, contact, a):
    """Write accelerations (m/s^2) of state (x m, v m/s) into `a`; return the wall force, N.

    Spring i joins masses i and i+1: f = k_i (x_{i+1} - x_i - rest_i) + c_i (v_{i+1} - v_i),
    +f on mass i, -f on mass i+1. Wall on mass 0: F = k_w p - c_w v_0 for p = -x_0 > 0,
    clamped at >= 0 (a wall only pushes); a bonded wall acts for any p, unclamped. An
    elastic-plastic spring (crush[i, COUNT_C] > 0 points) gives k_i s held to its curves with its
    committed set (reference.crush) in place of k_i s. With an occupant (belt =
    (anchor, slack, k_b, c_b), the occupant the last entry of x, after the chain's masses):
    e = x_anchor - x_occupant - slack, T = k_b e + c_b e' when e > 0, held at >= 0, +T on the
    occupant and -T on the anchor. `contact` (parameters; None: the Kelvin-Voigt wall above
    and no stack-up) holds the wall's law when it is another (reference.contact) and the
    stack-up contact between neighbours (`stackup`).
    """
    n = x.shape[0]
    for i in range(n):
        a[i] = 0.0
    springs = rest.shape[0]  # the chain's; an occupant, if any, comes after it
    if contact is None:  # numba prunes the branch that does not apply to the argument's type
        rows = np.full((PAIR + springs, COLUMNS), -1e300)  # no stack-up contact: it never acts
    else:
        rows = contact
    fraction = rows[STACK, MIN_FRACTION]
    if crush is not None:  # some spring is elastic-plastic
        tension = tension_column(crush)
        for i in range(springs):
            s = x[i + 1] - x[i] - rest[i]
            if crush[i, COUNT_C] > 0:  # crush.held_force, written out as crush.commit says why
                d = -s
                p = crush[i, SET]
                held = k[i] * (d - p)
                if held > 0.0 and d > 0.0:
                    limit = curve_force(crush, i, POINTS, int(crush[i, COUNT_C]), d)
                    if held > limit:
                        held = limit
                elif held < 0.0 and crush[i, COUNT_T] > 0:
                    limit = curve_force(crush, i, tension, int(crush[i, COUNT_T]), p - d)
                    if -held > limit:
                        held = -limit
                f = -held + c[i] * (v[i + 1] - v[i])
            else:
                f = k[i] * s + c[i] * (v[i + 1] - v[i])
            delta = fraction * rest[i] - (x[i + 1] - x[i])  # stackup_force, written out
            if delta > 0.0:
                f -= contact_force(rows[PAIR + i], delta, v[i] - v[i + 1])
            a[i] += f
            a[i + 1] -= f
    else:  # all linear: crush is None, and numba compiles this branch alone
        for i in range(springs):
            f = k[i] * (x[i + 1] - x[i] - rest[i]) + c[i] * (v[i + 1] - v[i])
            delta = fraction * rest[i] - (x[i + 1] - x[i])
            if delta > 0.0:
                f -= contact_force(rows[PAIR + i], delta, v[i] - v[i + 1])
            a[i] += f
            a[i + 1] -= f
    wall = wall_law_force(x[0], v[0], kw, cw, bonded, contact)
    a[0] += wall
    if belt is not None:
        j, o = int(belt[0]), n - 1
        e = x[j] - x[o] - belt[1]
        if e > 0.0:
            tension = belt[2] * e + belt[3] * (v[j] - v[o])
            if tension > 0.0:
                a[o] += tension
                a[j] -= tension
    for i in range(n):
        a[i] /= m[i]
    return wall


@njit(cache=True)
def record(j, x, v, m, k, c, rest, kw, cw, bonded, crush, belt, contact, X, V, A, W):
    """Store state j, (x m, v m/s), with its accelerations A[j] and wall force W[j] (the
    forces of that state); return A[j]. For the first and last samples: inside a step loop
    its call costs more than the step (measured 1.4 -> 3.0 ms a seed run)."""
    X[j] = x
    V[j] = v
    W[j] = accelerations(x, v, m, k, c, rest, kw, cw, bonded, crush, belt, contact, A[j])
    return A[j]


@njit(cache=True)
def solve_tridiagonal(lower, diag, upper, rhs, out):
    """Solve the tridiagonal system (lower[i] at (i+1, i), upper[i] at (i, i+1)) into `out`
    (Thomas algorithm, O(n); the chain's matrices are diagonally dominant)."""
    n = diag.shape[0]
    c = np.empty(n)
    d = np.empty(n)
    c[0] = upper[0] / diag[0] if n > 1 else 0.0
    d[0] = rhs[0] / diag[0]
    for i in range(1, n):
        denom = diag[i] - lower[i - 1] * c[i - 1]
        c[i] = upper[i] / denom if i < n - 1 else 0.0
        d[i] = (rhs[i] - lower[i - 1] * d[i - 1]) / denom
    out[n - 1] = d[n - 1]
    for i in range(n - 2, -1, -1):
        out[i] = d[i] - c[i] * out[i + 1]


@njit(cache=True)
def chain_matrix(m_coef, k_coef, c_coef, m, k, c, kw, cw, wall_on, diag, off, belt=None, belt_on=False):
    """Fill diag and off (symmetric tridiagonal) with m_coef M + k_coef K + c_coef C, the
    wall's stiffness and damping on the front mass when `wall_on`, and when `belt_on` an
    occupant's belt (the last entry) on the diagonal; return the belt's coupling between
    the occupant and its anchor, the one entry outside the band (0 when the belt is slack:
    see solve_bordered)."""
    n = m.shape[0]
    for i in range(n):
        diag[i] = m_coef * m[i]
    for i in range(n - 1):
        off[i] = 0.0
    for i in range(k.shape[0]):  # the chain's springs; an occupant comes after the chain
        s = k_coef * k[i] + c_coef * c[i]
        diag[i] += s
        diag[i + 1] += s
        off[i] = -s
    if wall_on:
        diag[0] += k_coef * kw + c_coef * cw
    border = 0.0
    if belt is not None and belt_on:
        s = k_coef * belt[2] + c_coef * belt[3]
        diag[int(belt[0])] += s
        diag[n - 1] += s
        border = -s
    return border


@njit(cache=True)
def solve_bordered(off, diag, rhs, out, anchor, border):
    """Solve the tridiagonal system (off, diag) bordered by one coupling `border` between the
    last unknown (the occupant) and `anchor`, into `out`: the occupant's row is eliminated
    (a Schur complement on the anchor's diagonal), the chain solved by the Thomas
    algorithm, the occupant found last. Any anchor keeps the solve O(n)."""
    if border == 0.0:
        solve_tridiagonal(off, diag, off, rhs, out)
        return
    o = diag.shape[0] - 1
    d = diag[:o].copy()
    r = rhs[:o].copy()
    d[anchor] -= border * border / diag[o]
    r[anchor] -= border * rhs[o] / diag[o]
    solve_tridiagonal(off[:o - 1], d, off[:o - 1], r, out[:o])
    out[o] = (rhs[o] - border * out[anchor]) / diag[o]


@njit(cache=True)
def belt_taut(x, v, belt):
    """Whether the belt pulls at state (x, v): past its slack, with a positive force."""
    if belt is None:
        return False
    j, o = int(belt[0]), x.shape[0] - 1
    e = x[j] - x[o] - belt[1]
    return e > 0.0 and belt[2] * e + belt[3] * (v[j] - v[o]) > 0.0


@njit(cache=True)
def belt_spring(x, belt):
    """The belt's spring force k_b e, N, at positions x (0 without a belt or in its slack)."""
    if belt is None:
        return 0.0
    e = x[int(belt[0])] - x[x.shape[0] - 1] - belt[1]
    return belt[2] * e if e > 0.0 else 0.0


def belt_parameters(model: Model):
    """(anchor, slack m, k_b N/m, c_b N s/m) of the occupant's belt, or None."""
    o = model.occupant
    return None if o is None else (float(o.anchor), float(o.slack), float(o.stiffness), float(o.damping))


def masses_with_occupant(model: Model) -> np.ndarray:
    """The chain's masses, kg, and the occupant's after them if there is one."""
    return model.mass if model.occupant is None else np.append(model.mass, model.occupant.mass)


def contact_rows(model: Model) -> np.ndarray:
    """`contact` of `accelerations`, every contact open (see the columns above): the wall's
    law (WALL), the stack-up law with its minimum-length fraction (STACK) and a copy of it
    for each segment (PAIR + i). A fresh array per run: the kernels commit impacts into it."""
    rows = np.zeros((PAIR + max(model.n - 1, 0), COLUMNS))
    for row, law in ((WALL, model.wall_contact), (STACK, model.stackup_contact)):
        rows[row, :4] = law.row(1.0)  # chi at v_i = 1 m/s: FACTOR
        if law.law in DISSIPATIVE:
            rows[row, FACTOR], rows[row, DAMPING] = rows[row, DAMPING], OPEN
        rows[row, FLOOR] = RESTING * model.speed
    rows[STACK, MIN_FRACTION] = -1e300 if model.min_length is None else model.min_length  # None: never acts
    rows[PAIR:] = rows[STACK]
    return rows


def parameters(model: Model) -> tuple:
    """The arrays and scalars `accelerations` takes after (x, v), in its order. The crush
    state (reference.crush.pack; fresh, zero sets at each call) is None for a linear model:
    numba then compiles the kernels without it, and passing its arrays into every force
    call would cost 3.8x on the seed run (measured 1.45 -> 5.45 ms)."""
    return (masses_with_occupant(model), np.asarray(model.stiffness, dtype=float),
            np.asarray(model.damping, dtype=float), model.rest_lengths, float(model.wall_stiffness),
            float(model.wall_damping), bool(model.wall_bonded),
            pack(model.crush, model.n - 1) if model.has_crush else None, belt_parameters(model),
            contact_rows(model))


def initial_state(model: Model) -> tuple[np.ndarray, np.ndarray]:
    """(x m, v m/s) at t = 0: the chain's, then the occupant's (at its anchor, at its speed)."""
    if model.occupant is None:
        return model.x0, model.v0
    j = model.occupant.anchor
    return np.append(model.x0, model.x0[j]), np.append(model.v0, model.v0[j])
