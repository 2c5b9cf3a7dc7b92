"""The model in PyBullet: one reduced-coordinate multibody, the masses as links on
prismatic joints along x, each link's parent the one in front of it.

Joint 0 is the front mass's displacement; joint i > 0 is the stretch of the spring between
masses i-1 and i, so that spring is the joint force -k q_i - c q_i', applied each step by
torque control from the state at the start of the step (Bullet's multibody integrator is
semi-implicit Euler, like the reference). Only the front link collides, through a sphere,
with a static box whose face is the wall at x = 0.

Contact variants:
- native: changeDynamics(contactStiffness=k_w, contactDamping=0). Bullet turns these into
  ERP/CFM and solves the contact implicitly (native_steps: the force from the end-of-step
  penetration), which acts as an extra damper of about k_w dt.
- exact: the same contact loaded from URDF with a negative damping d (accepted only from
  URDF; exact_contact_damping): the solver then applies the explicit penalty force
  k_w p from the penetration at the start of the step, as the reference does. An
  implementation detail of Bullet's solver, not a physical setting: labelled so in every
  output. A wall damper c_w (the scenario's wall.damping) is then a joint force on the
  front link from the step's start, max(-c_w v_0, -k_w p) while p > 0: the wall never pulls.

Another wall law (reference.contact): the exact variant turns the contact off and applies
the reference's law as a joint force on the front link from the step's start; the native
variant's contact is a linear spring-damper, so it runs the closest Kelvin-Voigt wall
(base.linear_wall) and says so in its settings. The stack-up contacts between neighbours are
joint forces on the stretch joints from the step's start, in both variants.

Sampling: the contact force solved in the step from t_j to t_j+1 is the force that acted
over that step, so it is sample j, as the reference's F(x_j).
"""

from __future__ import annotations

import os
import tempfile
from dataclasses import dataclass

import numpy as np
from numba import njit

from crashval.reference import Model, Trajectory, compute
from crashval.reference.contact import KELVIN_VOIGT
from crashval.reference.crush import commit, pack, step_forces
from crashval.reference.integrators.forces import (
    accelerations,
    commit_impacts,
    commit_stretch_impacts,
    contact_rows,
    has_impacts,
    initial_state,
    parameters,
    stackup_stretch_forces,
    wall_law_force,
    without_wall,
)

from .base import (
    MECHANISM,
    SAME_EQUATIONS,
    Basis,
    Engine,
    Variant,
    closest_wall_cause,
    linear_wall,
    minus,
    said,
)
from .quiet import quiet

CONTACTS = ("native", "exact")


def exact_contact_damping(model: Model) -> float:
    """The URDF contact damping d, N s/m, of the exact variant. Bullet forms its contact's
    erp = k_w dt / (k_w dt + d) and cfm = 1 / (k_w dt + d); with k_w dt + d < 0 its solver
    applies the explicit penalty force k_w p of the step's start, with k_w dt + d > 0 its
    implicit soft contact (measured at k_w = 1e12 N/m, dt = 1e-5 s: d = -1.01e7 matches the
    reference to 1.5e-13 of the peak force, d = -0.99e7 is 2 % off, -1000 was 52 % off).
    -1000, or -20 k_w dt where that is lower, keeps k_w dt + d far below 0."""
    return -max(1000.0, 20.0 * model.wall_stiffness * model.step)


def sphere_radius(model: Model) -> float:
    """Radius, m, of the front link's collision sphere: twice the largest penetration
    energy allows, sqrt(2 KE_0 / k_w), plus 5 cm. Bullet adds a second contact point (and
    so doubles the stiffness) once the sphere's centre passes the wall face."""
    return 2.0 * (2.0 * model.initial_kinetic_energy / model.wall_stiffness) ** 0.5 + 0.05


@dataclass(frozen=True)
class PyBulletSettings:
    """contact: "native" (Bullet's soft contact) or "exact" (exact_contact_damping's URDF damping)."""

    contact: str = "native"


def settings(variant: str) -> PyBulletSettings:
    """Settings of run `pybullet` ("") or `pybullet:exact`."""
    contact = variant or "native"
    if contact not in CONTACTS:
        raise ValueError(f"unknown PyBullet contact {variant!r}; allowed: {', '.join(CONTACTS)}")
    return PyBulletSettings(contact=contact)


def _num(value: float) -> str:
    """A float as URDF text, exactly (repr of a Python float round-trips)."""
    return repr(float(value))


def _urdf(model: Model, contact_damping: float) -> str:
    """A URDF of the chain: a fixed base, then one prismatic link per mass."""
    x0, radius = model.x0, sphere_radius(model)
    # The fixed base gets an inertial block only to keep Bullet's URDF importer quiet.
    links = ['<link name="base"><inertial><mass value="0"/><inertia ixx="0" iyy="0" izz="0" '
             'ixy="0" ixz="0" iyz="0"/></inertial></link>']
    joints = []
    for i, m in enumerate(model.masses):
        collision = contact = ""
        if i == 0:
            collision = (f'<collision><geometry><sphere radius="{_num(radius)}"/></geometry></collision>')
            contact = (f'<contact><stiffness value="{_num(model.wall_stiffness)}"/>'
                       f'<damping value="{_num(contact_damping)}"/><lateral_friction value="0"/>'
                       f'<restitution value="0"/></contact>')
        links.append(f'<link name="m{i}">{contact}<inertial><mass value="{_num(m)}"/>'
                     f'<inertia ixx="1" iyy="1" izz="1" ixy="0" ixz="0" iyz="0"/></inertial>'
                     f'{collision}</link>')
        offset = x0[0] + radius if i == 0 else x0[i] - x0[i - 1]
        joints.append(f'<joint name="j{i}" type="prismatic"><parent link="{"base" if i == 0 else f"m{i - 1}"}"/>'
                      f'<child link="m{i}"/><origin xyz="{_num(offset)} 0 0"/><axis xyz="1 0 0"/>'
                      f'<limit lower="1" upper="-1" effort="0" velocity="1e9"/></joint>')
    if model.occupant is not None:  # one more link, its joint the occupant's travel from its anchor
        o = model.occupant
        links.append(f'<link name="occupant"><inertial><mass value="{_num(o.mass)}"/>'
                     f'<inertia ixx="1" iyy="1" izz="1" ixy="0" ixz="0" iyz="0"/></inertial></link>')
        joints.append(f'<joint name="belt" type="prismatic"><parent link="m{o.anchor}"/><child link="occupant"/>'
                      f'<origin xyz="0 0 0"/><axis xyz="1 0 0"/>'
                      f'<limit lower="1" upper="-1" effort="0" velocity="1e9"/></joint>')
    # One element a line: Bullet reads a URDF file in fixed-size pieces and corrupts a line
    # longer than them (a 15-mass chain in one line loads; 60 masses, 20 kB, did not).
    return '<?xml version="1.0"?>\n<robot name="chain">\n' + "\n".join(links + joints) + "\n</robot>\n"


# PyBullet's client API carries at most MAX_DEGREE_OF_FREEDOM = 128 joint states of a body
# (SharedMemoryPublic.h); measured: 127 prismatic links run, 128 fail in getJointStates.
MAX_JOINTS = 127


def _pybullet():
    with quiet():  # its first import prints "pybullet build time: ..." from C
        import pybullet
    return pybullet


def load(model: Model, config: PyBulletSettings, cid: int) -> tuple[int, int, list[int]]:
    """(car, wall, joints): the chain loaded into client `cid` with the run's settings, its
    joints' motors off and its initial joint velocities set."""
    p = _pybullet()

    n = model.n
    p.setGravity(0, 0, 0, physicsClientId=cid)
    p.setPhysicsEngineParameter(fixedTimeStep=model.step, numSubSteps=0, contactSlop=0, physicsClientId=cid)
    half = 2.0 * sphere_radius(model)  # thicker than the sphere: it never passes through
    wall_shape = p.createCollisionShape(p.GEOM_BOX, halfExtents=[half, half, half], physicsClientId=cid)
    wall = p.createMultiBody(baseMass=0, baseCollisionShapeIndex=wall_shape,
                             basePosition=[-half, 0, 0], physicsClientId=cid)
    contact_damping = exact_contact_damping(model) if config.contact == "exact" else 0.0
    with tempfile.TemporaryDirectory() as tmp:
        path = os.path.join(tmp, "chain.urdf")
        with open(path, "w") as f:
            f.write(_urdf(model, contact_damping))
        car = p.loadURDF(path, useFixedBase=True, physicsClientId=cid)
    joints = list(range(n + (model.occupant is not None)))
    # Body-level settings go in their own call, or Bullet applies them to the base only.
    p.changeDynamics(car, -1, linearDamping=0, angularDamping=0, physicsClientId=cid)
    for j in joints:
        p.changeDynamics(car, j, linearDamping=0, angularDamping=0, jointDamping=0,
                         maxJointVelocity=1e9, physicsClientId=cid)
    if config.contact == "native":
        p.changeDynamics(car, 0, contactStiffness=model.wall_stiffness, contactDamping=0.0,
                         lateralFriction=0, restitution=0, physicsClientId=cid)
    p.setJointMotorControlArray(car, joints, p.VELOCITY_CONTROL, forces=[0.0] * len(joints), physicsClientId=cid)
    qd0 = np.append(np.diff(model.v0, prepend=0.0), 0.0)  # relative joint velocities; the occupant at its anchor's
    for j in joints:
        p.resetJointState(car, j, 0.0, float(qd0[j]), physicsClientId=cid)
    return car, wall, joints


def run(model: Model, config: PyBulletSettings) -> Trajectory:
    """Simulate `model` with fixed steps of model.step s, every step recorded."""
    p = _pybullet()

    dt, steps, n = model.step, model.n_steps, model.n
    links = n + (model.occupant is not None)
    if links > MAX_JOINTS:
        raise NotImplementedError(f"a chain of {links} links (masses and occupant): PyBullet reports the state of at "
                                  f"most {MAX_JOINTS} joints of one body (its API's MAX_DEGREE_OF_FREEDOM is 128)")
    scenario = model
    model, closest = linear_wall(model, "Bullet") if config.contact == "native" else (model, "")
    applied = config.contact == "exact" and model.wall_law != KELVIN_VOIGT  # the law as a joint force
    contact_damping = exact_contact_damping(model) if config.contact == "exact" else 0.0
    cid = p.connect(p.DIRECT)
    try:
        car, wall, joints = load(model, config, cid)
        if applied:
            p.setCollisionFilterPair(car, wall, 0, -1, 0, physicsClientId=cid)
        occupant = model.occupant
        rows, lengths, pushes = contact_rows(model), model.rest_lengths, np.empty(n - 1)
        impacts = has_impacts(rows)  # a call a step costs ~30 us: only where a law keeps v_i

        k = np.concatenate(([0.0], model.stiffness, [0.0] * (occupant is not None)))
        c = np.concatenate(([0.0], model.damping, [0.0] * (occupant is not None)))
        # Elastic-plastic springs: the held force from the stretch at the step's start, with
        # the set committed there, as the reference does (reference.crush.step_forces).
        crush = pack(model.crush, n - 1) if model.has_crush else None
        springs = np.empty(n - 1)
        # One step past the end: a_j = (v_{j+1} - v_j) / dt is the acceleration Bullet used.
        q = np.empty((steps + 2, len(joints)))
        qd = np.empty((steps + 2, len(joints)))
        force = np.zeros(steps + 1)
        for j in range(steps + 2):
            states = p.getJointStates(car, joints, physicsClientId=cid)
            q[j] = [s[0] for s in states]
            qd[j] = [s[1] for s in states]
            if j == steps + 1:
                break
            torques = -k * q[j] - c * qd[j]
            if crush is not None:
                step_forces(q[j, 1:n], k[1:n], crush, springs)
                torques[1:n] = -springs - c[1:n] * qd[j, 1:n]
            # each contact's impact speed (reference.contact), once a step from its start
            if impacts:
                commit_stretch_impacts(float(q[j, 0] + model.gap), float(qd[j, 0]), q[j, 1:n], qd[j, 1:n], lengths, rows)
            if n > 1 and stackup_stretch_forces(q[j, 1:n], qd[j, 1:n], lengths, rows, pushes):
                torques[1:n] += pushes
            damper = 0.0
            if applied:
                damper = wall_law_force(float(q[j, 0] + model.gap), float(qd[j, 0]), 0.0, 0.0, False, rows)
                torques[0] += damper
            elif model.wall_damping and q[j, 0] < -model.gap:
                penetration = -(q[j, 0] + model.gap)
                damper = max(-model.wall_damping * qd[j, 0], -model.wall_stiffness * penetration)
                torques[0] += damper
            if occupant is not None:  # the belt pulls the occupant back (+x) once past its slack
                extension = -q[j, n] - occupant.slack
                tension = occupant.stiffness * extension - occupant.damping * qd[j, n] if extension > 0 else 0.0
                torques[n] = max(0.0, tension)
            p.setJointMotorControlArray(car, joints, p.TORQUE_CONTROL, forces=torques.tolist(), physicsClientId=cid)
            p.stepSimulation(physicsClientId=cid)
            force[j] = damper + sum(cp[9] for cp in p.getContactPoints(car, wall, physicsClientId=cid))
        version = str(p.getAPIVersion(physicsClientId=cid))
    finally:
        p.disconnect(physicsClientId=cid)

    x = model.x0 + np.cumsum(q[:, :n], axis=1)
    v = np.cumsum(qd[:, :n], axis=1)
    a = np.diff(v, axis=0) / dt
    extra = {}
    if occupant is not None:
        xo, vo = x[:, occupant.anchor] + q[:, n], v[:, occupant.anchor] + qd[:, n]
        extra = {"occupant_x": xo[:-1], "occupant_v": vo[:-1], "occupant_a": np.diff(vo) / dt}
    return Trajectory(t=np.arange(steps + 1) * dt, x=x[:-1], v=v[:-1], a=a, wall_force=force, **extra,
                      engine="pybullet", variant="" if config.contact == "native" else config.contact,
                      versions={"pybullet": _version(), "pybullet_api": version},
                      settings={"contact": config.contact, "dt": dt, "steps": steps, "numSubSteps": 0,
                                "contactSlop": 0, "contactStiffness": model.wall_stiffness,
                                "contactDamping": contact_damping, "wallBodyContactDamping": WALL_BODY_CONTACT_DAMPING,
                                "wallDamping": model.wall_damping,
                                "sphereRadius": sphere_radius(model),
                                "note": ("contact off; the wall's law a joint force from the step's start" if applied
                                         else f"URDF contact damping {contact_damping:g} (below -k_w dt) makes Bullet "
                                         "apply the explicit penalty force: an implementation detail, not physics")
                                if config.contact == "exact" else "Bullet's own soft contact (ERP/CFM)",
                                "wall": closest or scenario.wall_contact.describe(),
                                "stackup": "joint forces on the stretch joints from the step's start ("
                                           + scenario.stackup_contact.describe() + ")"})


def _version() -> str:
    from importlib.metadata import version

    return version("pybullet")


# The static wall box keeps btCollisionObject's default contact damping, 0.1 N s/m, and
# Bullet adds the two bodies' dampings (btManifoldResult): the native contact has it.
WALL_BODY_CONTACT_DAMPING = 0.1


@njit(cache=True)
def native_steps(x, v, dt, n_steps, m, k, c, rest, kw, cw, bonded, crush, belt, contact, d, X, V, A, W):
    """Bullet's native contact on the chain, as its solver computes it, filling X, V, A, W.
    Springs, belt and wall damper act from the step's start, as `run` applies them; the
    contact impulse makes the end-of-step velocity v' and penetration p' = -(x_0 + v' dt)
    satisfy F = k_w p' - d v' (ERP = k_w dt / (k_w dt + d), CFM = 1 / (k_w dt + d)):

        F = (k_w p_free - d u) / (1 + (k_w dt^2 + d dt) / m_0),   F >= 0,

    p_free the penetration after a step without it, u the free velocity (plus x_0 / dt while
    the mass is still short of the wall: Bullet's speculative contact). The wall damper:
    max(-c_w v_0, -k_w p) while p > 0, as in `run`."""
    n = x.shape[0]
    for j in range(n_steps + 1):
        commit(x, k, rest, crush)
        commit_impacts(x, v, rest, bonded, contact)
        X[j] = x
        V[j] = v
        a = A[j]
        accelerations(x, v, m, k, c, rest, 0.0, 0.0, False, crush, belt, contact, a)
        damper = 0.0
        if cw > 0.0 and x[0] < 0.0:
            damper = max(-cw * v[0], kw * x[0])
        a[0] += damper / m[0]
        free = v[0] + a[0] * dt
        lead = free + x[0] / dt if x[0] > 0.0 else free
        force = (kw * -(x[0] + free * dt) - d * lead) / (1.0 + (kw * dt * dt + d * dt) / m[0])
        force = max(force, 0.0)
        a[0] += force / m[0]
        W[j] = damper + force
        if j < n_steps:
            for i in range(n):
                v[i] += a[i] * dt
                x[i] += v[i] * dt


def native_trajectory(model: Model) -> Trajectory:
    """Bullet's native contact on `model`, reproduced with the reference's forces
    (native_steps; for another wall law, on the closest Kelvin-Voigt wall it runs)."""
    model = linear_wall(model, "Bullet")[0]
    x, v = initial_state(model)
    steps, n = model.n_steps, model.n
    X, V, A = (np.empty((steps + 1, x.shape[0])) for _ in range(3))
    W = np.empty(steps + 1)
    *forces, contact = parameters(model)
    native_steps(x.copy(), v.copy(), model.step, steps, *forces, without_wall(contact), WALL_BODY_CONTACT_DAMPING,
                 X, V, A, W)
    occupant = {} if model.occupant is None else {"occupant_x": X[:, n], "occupant_v": V[:, n], "occupant_a": A[:, n]}
    return Trajectory(t=np.arange(steps + 1) * model.step, x=X[:, :n], v=V[:, :n], a=A[:, :n], wall_force=W,
                      engine="pybullet-native-model", **occupant)


def native_prediction(model: Model) -> dict[str, float | None]:
    """The metrics of native_trajectory: the native variant's predicted metrics."""
    return compute(model, native_trajectory(model))


def _native(model: Model, comparison: dict, settings: dict) -> tuple[str, str]:
    if model.wall_law != KELVIN_VOIGT:  # it ran the closest linear wall: that is the difference
        return closest_wall_cause("Bullet", model, comparison, settings)
    f, bal = comparison["peak_contact_force_kN"], comparison["energy_balance_error_pct"]
    relative = f.value / f.reference - 1 if f.reference else None
    return (f"Bullet solves its contact implicitly: about an extra wall damper k_w dt = "
            f"{model.wall_stiffness * model.step:.3g} N s/m.",
            "Bullet's contact force comes from the penetration at the end of the step (and the wall body's default "
            f"contact damping, {WALL_BODY_CONTACT_DAMPING:g} N s/m), where the reference's comes from its start. Peak "
            f"force {said(minus(f.value, f.reference), '+.4g')} kN ({said(relative, '+.3f', 100)} %); that solve, "
            f"reproduced with the reference's forces, predicts {said(minus(f.predicted, f.reference), '+.4g')} kN. "
            f"The energy it removes shows up as a balance error of {said(bal.value, '.3g')} % (reference "
            f"{said(bal.reference, '.3g')} %), because the model has no such damper.")


def _exact(model: Model, comparison: dict, settings: dict) -> tuple[str, str]:
    return (f"the URDF contact with damping {exact_contact_damping(model):g} N s/m (below -k_w dt)",
            "makes Bullet apply the explicit penalty force, as the reference does. This is an implementation detail "
            f"of Bullet's solver, not physics. Peak force differs by {said(comparison['peak_contact_force_kN'].rel_diff, '.1e')} "
            "(relative).")


ENGINE = Engine(
    "pybullet",
    (Variant("", 1, Basis(MECHANISM, "Bullet's native soft contact is solved implicitly, from the end-of-step "
                             "penetration (about an extra wall damper k_w dt): that solve reproduced with the "
                             "reference's forces, to rounding", native_prediction, 1.0, label="implicit contact",
                          reproduce=native_trajectory),
             _native, default=True),
     Variant("exact", 1, SAME_EQUATIONS, _exact, default=True)),
    settings, run, lambda name: "" if name == "native" else name)
