"""The model in Newton's reduced coordinates (`newton:featherstone`): SolverFeatherstone on
one articulation of prismatic joints along +Z, float32 on Warp's CPU kernels.

The front body's joint is to the world, q_0 = x_0; each next body's joint is to the body in
front of it at the segment's rest length, q_i = x_i - x_i-1 - L_i-1, and carries the segment:
its joint stiffness k_i-1 and damping c_i-1 (Newton's drive, tau = k (0 - q) - c qd). An
occupant is a body of its own on a prismatic joint to the world. Everything else (the wall,
the crush laws' held forces, the stack-up, the belt) is a body force from the step's start,
computed with the reference's compiled forces in float64 from Newton's float32 state: this
variant has no contact of its own. Newton's step then solves H qdd = tau (H the joint-space
mass matrix, Cholesky in float32) and integrates qd += qdd dt, q += qd dt.

Its float32 rounding acts on the joints' coordinates: the front's position (centimetres on
the seed) and each segment's deflection, not the 4 m absolute positions of the particle
variants. `float32_steps` repeats that loop in float32 in the order of Newton's kernels (the
prediction): it reproduces every preset's and unequal-gap's positions, velocities and wall
forces to the bit, so the basis's factor is 1.

The mass matrix of prismatic joints along one axis is constant (H_ij the mass of the bodies
at and behind the later joint): it is built once (update_mass_matrix_interval beyond the
run), which halves the run's kernel launches and leaves every result unchanged.
"""

from __future__ import annotations

import contextlib
import sys

import numpy as np
from numba import njit

from crashval.reference import Model, Trajectory, compute
from crashval.reference.crush import commit
from crashval.reference.integrators.forces import accelerations, commit_impacts, has_impacts, initial_state, parameters

from .base import applied_arguments, float32_said

CONTACT = "none: the wall a body force from the step's start"


def _joints(model: Model):
    """(masses, joint stiffness, joint damping) of the chain's joints 1 .. n-1: a crush law's
    segment keeps its damper alone, its spring an applied force."""
    params = parameters(model)
    plastic, args = applied_arguments(model, params, native=False)
    return params, args, np.where(plastic, 0.0, model.stiffness) * np.ones(model.n - 1), \
        np.asarray(model.damping, dtype=float) * np.ones(model.n - 1)


def build(warp, newton, model: Model, interval: int | None = None):
    """(model, solver, state, after, control) of the run: the articulation at its initial
    state, the mass matrix built every `interval` steps (None: once)."""
    params, _, ke, kd = _joints(model)
    m = params[0]
    x0, v0 = initial_state(model)
    n = model.n
    rest = model.rest_lengths
    with contextlib.redirect_stdout(sys.stderr):
        b = newton.ModelBuilder(up_axis=newton.Axis.Z, gravity=(0.0, 0.0, 0.0))
        inertia = warp.mat33(np.eye(3, dtype=np.float32))  # no rotation: it never enters
        bodies = [b.add_link(mass=float(mass), inertia=inertia, lock_inertia=True) for mass in m]
        chain = [b.add_joint_prismatic(-1, bodies[0], axis=newton.Axis.Z, armature=0.0, stiffness=0.0, damping=0.0)]
        for i in range(1, n):
            at = warp.transform((0.0, 0.0, float(rest[i - 1])), warp.quat_identity())
            chain.append(b.add_joint_prismatic(bodies[i - 1], bodies[i], parent_xform=at, axis=newton.Axis.Z,
                                               armature=0.0, stiffness=float(ke[i - 1]), damping=float(kd[i - 1]),
                                               rest_q=0.0))
        b.add_articulation(chain)
        if model.occupant is not None:
            b.add_articulation([b.add_joint_prismatic(-1, bodies[n], axis=newton.Axis.Z, armature=0.0)])
        sim = b.finalize(device="cpu")
        q, qd = sim.joint_q.numpy(), sim.joint_qd.numpy()  # views: the states copy them
        q[0], qd[0] = x0[0], v0[0]
        q[1:n] = x0[1:n] - x0[:n - 1] - rest
        qd[1:n] = v0[1:n] - v0[:n - 1]
        if model.occupant is not None:
            q[n], qd[n] = x0[n], v0[n]
        solver = newton.solvers.SolverFeatherstone(sim, angular_damping=0.0,
                                                   update_mass_matrix_interval=interval or model.n_steps + 2)
        state, after, control = sim.state(), sim.state(), sim.control()
        newton.eval_fk(sim, state.joint_q, state.joint_qd, state)
    return sim, solver, state, after, control


def run(warp, newton, model: Model, interval: int | None = None) -> tuple[np.ndarray, ...]:
    """(X, V, A, wall force) of `model` in SolverFeatherstone, fixed steps of model.step s;
    the positions and velocities Newton's forward kinematics gives its bodies."""
    dt, steps = model.step, model.n_steps
    params, args, _, _ = _joints(model)
    m, k, c, rest, kw, cw, bonded, crush, belt, rows = params
    impacts = has_impacts(rows)
    _, solver, state, after, control = build(warp, newton, model, interval)
    bodies = len(m)
    X, Vd = np.empty((steps + 2, bodies)), np.empty((steps + 2, bodies))
    force = np.zeros(steps + 1)
    applied, xs, vs = np.zeros(bodies), np.empty(bodies), np.empty(bodies)
    with contextlib.redirect_stdout(sys.stderr):
        for j in range(steps + 2):
            xs[:], vs[:] = state.body_q.numpy()[:, 2], state.body_qd.numpy()[:, 2]
            X[j], Vd[j] = xs, vs
            if j == steps + 1:
                break
            commit(xs, k, rest, crush)
            if impacts:
                commit_impacts(xs, vs, rest, bonded, args[-1])
            force[j] = accelerations(xs, vs, *args, applied)
            state.clear_forces()
            state.body_f.numpy()[:, 2] = applied
            solver.step(state, after, control, None, dt)
            state, after = after, state
    return X[:-1], Vd[:-1], np.diff(Vd, axis=0) / dt, force


@njit(cache=True)
def float32_steps(q, qd, dt, n_steps, n, mass, ke, kd, rest, ones, k, k_held, zeros, rest64, kw_a, cw_a, bonded,
                  crush, belt, contact, impacts, X, V, W):
    """The reduced-coordinate loop in float32 (q, qd, dt, mass, ke, kd, rest: float32), filling
    X, V (absolute, by forward kinematics x_i = (x_i-1 + L_i-1) + q_i) and W. Per step: the
    applied forces f from the widened state (sets and impacts committed first), rounded to
    float32; tau_i = sum of f over the bodies at and behind joint i, plus ke (0 - q_i) - kd qd_i;
    H qdd = tau by Cholesky (H_ij the mass at and behind joint max(i, j)); qd += qdd dt,
    q += qd dt. Bodies from n on (the occupant) are each on a joint to the world. Each sum
    and product in the order of Newton's kernels (eval_rigid_tau's backward pass, dense_gemm,
    dense_cholesky with 1 / L_jj, dense_subs, jcalc_integrate): the zero terms of its spatial
    algebra (a prismatic chain along one axis: no torque, no rotation) add nothing."""
    bodies = q.shape[0]
    x, v = np.empty(bodies, dtype=np.float32), np.empty(bodies, dtype=np.float32)
    xs, vs, applied = np.empty(bodies), np.empty(bodies), np.empty(bodies)
    tau = np.empty(bodies, dtype=np.float32)
    zero = np.float32(0.0)
    L = np.zeros((n, n), dtype=np.float32)
    for j in range(n):  # Newton's dense_cholesky of H = J^T (M J), its sums over bodies front to rear
        s = zero
        for b in range(j, n):
            s += mass[b]
        for p in range(j):
            s -= L[j, p] * L[j, p]
        s = np.sqrt(s)
        inv = np.float32(1.0) / s
        L[j, j] = s
        for i in range(j + 1, n):
            s = zero
            for b in range(i, n):
                s += mass[b]
            for p in range(j):
                s -= L[i, p] * L[j, p]
            L[i, j] = s * inv
    y = np.empty(n, dtype=np.float32)
    for step in range(n_steps + 1):
        x[0], v[0] = q[0], qd[0]
        for i in range(1, n):
            x[i] = (x[i - 1] + rest[i - 1]) + q[i]
            v[i] = v[i - 1] + qd[i]
        for i in range(n, bodies):
            x[i], v[i] = q[i], qd[i]
        X[step] = x
        V[step] = v
        for i in range(bodies):
            xs[i], vs[i] = x[i], v[i]
        commit(xs, k, rest64, crush)
        if impacts:
            commit_impacts(xs, vs, rest64, bonded, contact)
        W[step] = accelerations(xs, vs, ones, k_held, zeros, rest64, kw_a, cw_a, bonded, crush, belt, contact, applied)
        if step == n_steps:
            break
        acc = np.float32(0.0)
        for i in range(n - 1, -1, -1):
            acc += np.float32(applied[i])
            drive = zero if i == 0 else -kd[i - 1] * qd[i] + ke[i - 1] * (zero - q[i])
            tau[i] = acc + drive
        for i in range(n):
            s = tau[i]
            for p in range(i):
                s -= L[i, p] * y[p]
            y[i] = s / L[i, i]
        for i in range(n - 1, -1, -1):
            s = y[i]
            for p in range(i + 1, n):
                s -= L[p, i] * y[p]
            y[i] = s / L[i, i]
        for i in range(n, bodies):  # a one-joint articulation: its Cholesky factor sqrt(m)
            root = np.sqrt(mass[i])
            y_i = (np.float32(applied[i]) / root) / root
            qd[i] = qd[i] + y_i * dt
            q[i] = q[i] + qd[i] * dt
        for i in range(n):
            qd[i] = qd[i] + y[i] * dt
            q[i] = q[i] + qd[i] * dt


def float32_prediction(model: Model) -> dict[str, float | None]:
    """The metrics of float32_reproduction."""
    return compute(model, float32_reproduction(model))


def float32_reproduction(model: Model) -> Trajectory:
    """The reduced-coordinate loop repeated in float32 (float32_steps)."""
    params, args, ke, kd = _joints(model)
    m, k = params[0], params[1]
    x0, v0 = initial_state(model)
    n, steps, f32 = model.n, model.n_steps, np.float32
    q, qd = np.empty(len(m), dtype=f32), np.empty(len(m), dtype=f32)
    q[0], qd[0] = x0[0], v0[0]
    q[1:n], qd[1:n] = x0[1:n] - x0[:n - 1] - model.rest_lengths, v0[1:n] - v0[:n - 1]
    q[n:], qd[n:] = x0[n:], v0[n:]
    X, V = (np.empty((steps + 2, len(m)), dtype=f32) for _ in range(2))
    W = np.empty(steps + 2)
    ones, k_held, *rest_of = args
    float32_steps(q, qd, f32(model.step), steps + 1, n, m.astype(f32), ke.astype(f32), kd.astype(f32),
                  model.rest_lengths.astype(f32), ones, k, k_held, *rest_of, has_impacts(params[-1]), X, V, W)
    return repeat_trajectory(model, X, V, W, "newton-featherstone-model")


def repeat_trajectory(model: Model, X: np.ndarray, V: np.ndarray, W: np.ndarray, engine: str) -> Trajectory:
    """A float32 repeat's histories, recorded one step past the end as the runs record them
    (X, V float32; W the wall force), sampled as the runs are: a the step's (v_j+1 - v_j) /
    dt, the bodies from model.n on the occupant."""
    n = model.n
    A = np.diff(V.astype(float), axis=0) / model.step
    X, V, W = X[:-1].astype(float), V[:-1].astype(float), W[:-1]
    occupant = {} if model.occupant is None else {"occupant_x": X[:, n], "occupant_v": V[:, n], "occupant_a": A[:, n]}
    return Trajectory(t=np.arange(model.n_steps + 1) * model.step, x=X[:, :n], v=V[:, :n], a=A[:, :n],
                      wall_force=W, engine=engine, **occupant)


def cause(model: Model, comparison: dict, settings: dict) -> tuple[str, str]:
    return ("Newton's reduced coordinates in float32: the joints' coordinates round at every step.",
            f"They are the front's position and each segment's deflection (centimetres), not the {model.length:g} m "
            f"absolute positions of the particle variants, so the rounding is smaller. "
            + float32_said(comparison, settings, "+.3g"))
