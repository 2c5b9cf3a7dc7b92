"""The model in MuJoCo: the chain as nested bodies on slide joints along x, each body a
child of the one in front of it.

Joint 0 is the front mass's absolute position (its body sits at the world origin and
qpos[0] starts at the gap); joint i > 0 is the stretch of spring i-1, so that spring is
the joint's own stiffness (MuJoCo's passive force -k q_i, evaluated at the step's start)
and a damper between masses i-1 and i is a force on joint i alone. An occupant is one
more body, a child of its anchor, its joint the occupant's travel from the anchor.

Variants:
- native: MuJoCo's own contact, a sphere on body 0 against a plane at x = 0 (condim 1),
  solref (-k_w / m_0, -c_w / m_0) (MuJoCo's direct form is an acceleration: per unit of
  the front mass, which is the contact's effective mass in these coordinates) and a
  constant impedance d = IMPEDANCE. The dampers are generalised forces from the step's
  start, so the contact law is the one difference: MuJoCo's soft constraint solves for a
  reference acceleration (contact_force), and its force also holds back what pushes the
  front mass from behind.
- exact: no contact; the penalty wall and the dampers are generalised forces
  (qfrc_applied) from the state at the step's start, with MuJoCo's semi-implicit Euler:
  the reference's sequence to rounding.
- implicit-damping: as exact, the dampers as joint damping instead, which MuJoCo's Euler
  integrates implicitly, (M + dt D) a = f: another method (implicit_damping_steps).
- implicitfast: the same model with MuJoCo's implicitfast integrator, which for joint
  damping alone takes the same implicit step.
- rk4: the same model with MuJoCo's RK4: springs and dampers evaluated at each stage, the
  wall force (a generalised force, set once a step) held over the step, which makes the
  method first order while in contact (rk4_held_wall_steps).

Another wall law (reference.contact) is a generalised force in every variant but native,
whose contact is a linear spring-damper: that runs the closest Kelvin-Voigt wall
(base.linear_wall) and says so in its settings. The stack-up contacts between neighbours are
generalised forces on the stretch joints from the step's start, in every variant.

Sampling: x, v at the step's start, a the acceleration MuJoCo integrated from there, and
the wall force that acted over the step, as the reference's F(x_j).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from crashval.reference import Model, Trajectory, compute
from crashval.reference.contact import KELVIN_VOIGT
from crashval.reference.crush import commit, pack, step_forces
from crashval.reference.integrators.forces import (
    accelerations,
    chain_matrix,
    commit_impacts,
    commit_stretch_impacts,
    contact_rows,
    has_impacts,
    initial_state,
    parameters,
    solve_tridiagonal,
    stackup,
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

# MuJoCo clamps a constraint's impedance to [mjMINIMP, mjMAXIMP] = [0.0001, 0.9999]: the
# native contact takes the stiffest, constant over the penetration (solimp dmin = dmax).
IMPEDANCE = 0.9999


@dataclass(frozen=True)
class MujocoSettings:
    """contact: "native" (MuJoCo's soft contact) or "exact" (the penalty wall as a
    generalised force); dampers: "applied" (generalised forces from the step's start) or
    "joint" (joint damping); integrator: MuJoCo's name for it."""

    contact: str = "native"
    dampers: str = "applied"
    integrator: str = "Euler"


VARIANTS = {"": MujocoSettings(), "exact": MujocoSettings(contact="exact"),
            "implicit-damping": MujocoSettings(contact="exact", dampers="joint"),
            "implicitfast": MujocoSettings(contact="exact", dampers="joint", integrator="implicitfast"),
            "rk4": MujocoSettings(contact="exact", dampers="joint", integrator="RK4")}


def settings(variant: str) -> MujocoSettings:
    """Settings of run `mujoco` ("") or `mujoco:VARIANT`."""
    name = "" if variant == "native" else variant
    if name not in VARIANTS:
        raise ValueError(f"unknown MuJoCo variant {variant!r}; allowed: native, "
                         f"{', '.join(v for v in VARIANTS if v)}")
    return VARIANTS[name]


def _num(value: float) -> str:
    """A float as MJCF text, exactly (repr of a Python float round-trips)."""
    return repr(float(value))


def contact_parameters(model: Model) -> tuple[float, float, float, float]:
    """(K, B, I, R) of the native contact's row as MuJoCo forms them: solref's direct
    (stiffness, damping) per unit mass over d^2 and d, the impedance d, and the regulariser
    R = (1 - d) / d x the row's approximate diagonal, body 0's inverse weight 1 / (3 m_0)
    (its mobility 1 / m_0 along x, none along y and z, averaged over the three)."""
    d, m0 = IMPEDANCE, float(model.masses[0])
    return (model.wall_stiffness / m0 / d**2, model.wall_damping / m0 / d, d, (1 - d) / d / (3 * m0))


def _mjcf(model: Model, config: MujocoSettings) -> str:
    """The chain (and occupant) as MJCF: nested bodies on slide joints, no gravity."""
    native = config.contact == "native"
    joint_damping = config.dampers == "joint"
    radius = 0.1
    solref = f'solref="{_num(-model.wall_stiffness / model.masses[0])} {_num(-model.wall_damping / model.masses[0])}"'
    solimp = f'solimp="{IMPEDANCE} {IMPEDANCE} 0.001 0.5 2"'  # dmin = dmax: the impedance is constant
    opened, closed = [], []
    for i, mass in enumerate(model.masses):
        pos = 0.0 if i == 0 else model.rest_lengths[i - 1]
        if i == 0:
            joint = '<joint name="q0" type="slide" axis="1 0 0"/>'
        else:
            spring = 0.0 if model.crush and model.crush[i - 1] is not None else model.stiffness[i - 1]
            damper = model.damping[i - 1] if joint_damping else 0.0
            joint = (f'<joint name="q{i}" type="slide" axis="1 0 0" stiffness="{_num(spring)}" springref="0" '
                     f'damping="{_num(damper)}"/>')
        geom = (f'<geom type="sphere" size="{radius}" pos="{radius} 0 0" condim="1" {solref} {solimp}/>'
                if i == 0 and native else "")
        opened.append(f'<body name="m{i}" pos="{_num(pos)} 0 0">{joint}'
                      f'<inertial pos="0 0 0" mass="{_num(mass)}" diaginertia="1 1 1"/>{geom}')
        closed.append("</body>")
        if model.occupant is not None and i == model.occupant.anchor:
            opened.append(f'<body name="occupant" pos="0 0 0"><joint name="belt" type="slide" axis="1 0 0"/>'
                          f'<inertial pos="0 0 0" mass="{_num(model.occupant.mass)}" diaginertia="1 1 1"/></body>')
    # The plane takes the sphere's solref and solimp: a contact mixes the two geoms'.
    plane = f'<geom type="plane" size="10 10 0.1" zaxis="1 0 0" condim="1" {solref} {solimp}/>' if native else ""
    flag = "" if native else '<flag contact="disable"/>'
    return (f'<mujoco model="chain"><compiler inertiafromgeom="false"/>'
            f'<option timestep="{_num(model.step)}" gravity="0 0 0" integrator="{config.integrator}">{flag}</option>'
            f'<worldbody>{plane}{"".join(opened)}{"".join(closed)}</worldbody></mujoco>')


def _unsupported(model: Model, config: MujocoSettings) -> None:
    if config.contact == "native" and model.wall_bonded:
        raise NotImplementedError("a bonded wall: MuJoCo's contact only pushes (the exact variant applies it)")
    if config.integrator == "RK4" and (model.has_crush or model.occupant is not None):
        raise NotImplementedError("crush laws or an occupant in the rk4 variant: their forces, set once a step, "
                                  "would be held over its stages (the exact and implicit-damping variants have them)")


def run(model: Model, config: MujocoSettings) -> Trajectory:
    """Simulate `model` with fixed steps of model.step s, every step recorded."""
    import mujoco

    _unsupported(model, config)
    scenario = model
    native = config.contact == "native"
    model, closest = linear_wall(model, "MuJoCo") if native else (model, "")
    # MuJoCo's own handler prints a warning and appends it to MUJOCO_LOG.TXT in the current
    # folder: a file outside any output folder. The run keeps its warnings in its settings.
    mujoco.set_mju_user_warning(_WARNINGS.append)
    _WARNINGS.clear()
    mj = mujoco.MjModel.from_xml_string(_mjcf(model, config))
    data = mujoco.MjData(mj)
    bad_acceleration = mujoco.mjtWarning.mjWARN_BADQACC
    n, steps, dt = model.n, model.n_steps, model.step
    occupant = model.occupant
    # qpos order is the bodies' depth-first order: the occupant right after its anchor.
    order = list(range(n))
    if occupant is not None:
        order.insert(occupant.anchor + 1, n)
    order = np.array(order)
    v0 = np.append(np.diff(model.v0, prepend=0.0), 0.0)  # relative; the occupant at its anchor's speed
    data.qpos[order == 0] = model.gap
    data.qvel[:] = v0[order]
    # The dampers' generalised forces -c q' (none when they are joint damping), per joint.
    minus_c = -np.concatenate(([0.0], model.damping, [0.0]))[order] if config.dampers == "applied" \
        else np.zeros(len(order))
    k = np.concatenate(([0.0], model.stiffness))
    crush = pack(model.crush, n - 1) if model.has_crush else None
    springs = np.empty(n - 1)
    chain = np.flatnonzero(order < n)[1:]  # the spring joints, in the chain's order
    belt = int(np.flatnonzero(order == n)[0]) if occupant is not None else None
    q, qd, qa = (np.empty((steps + 1, len(order))) for _ in range(3))
    force = np.zeros(steps + 1)
    kw, cw = model.wall_stiffness, model.wall_damping
    rows = contact_rows(model)
    impacts = has_impacts(rows)  # a call a step costs ~30 us: only where a law keeps v_i
    lengths = model.rest_lengths
    pushes, stretch, rate = np.empty(n - 1), np.empty(n - 1), np.empty(n - 1)
    contiguous = slice(1, n) if n > 1 and np.array_equal(chain, np.arange(1, n)) else None
    # MjData's fixed-size arrays as numpy views, bound once: each attribute access makes a
    # new view. (The efc_ arrays are laid out anew each step: read through data.)
    qpos, qvel, qacc, qfrc = data.qpos, data.qvel, data.qacc, data.qfrc_applied
    warning = data.warning[bad_acceleration]
    plastic = np.array([i for i, law in enumerate(model.crush or ()) if law is not None], dtype=int)
    bonded = model.wall_bonded
    for j in range(steps + 1):
        q[j], qd[j] = qpos, qvel
        np.multiply(minus_c, qvel, out=qfrc)
        if contiguous is not None:  # views, no copies (the joints in the chain's order, in one run)
            chain_q, chain_qd = qpos[contiguous], qvel[contiguous]
        else:
            stretch[:], rate[:] = qpos[chain], qvel[chain]
            chain_q, chain_qd = stretch, rate
        if impacts:  # each contact's impact speed (reference.contact), once a step from its start
            commit_stretch_impacts(float(qpos[0]), float(qvel[0]), chain_q, chain_qd, lengths, rows)
        wall = 0.0
        if not native:  # the reference's law (forces.accelerations)
            wall = wall_law_force(float(qpos[0]), float(qvel[0]), kw, cw, bonded, rows)
            qfrc[0] += wall
        if n > 1 and stackup_stretch_forces(chain_q, chain_qd, lengths, rows, pushes):
            qfrc[contiguous if contiguous is not None else chain] += pushes
        if crush is not None:
            step_forces(qpos[chain], k[1:], crush, springs)
            qfrc[chain[plastic]] -= springs[plastic]
        if belt is not None:
            extension = -qpos[belt] - occupant.slack
            tension = occupant.stiffness * extension - occupant.damping * qvel[belt] if extension > 0 else 0.0
            qfrc[belt] += max(0.0, tension)
        mujoco.mj_step(mj, data)
        if warning.number:
            # MuJoCo resets the state when an acceleration passes 1e10 or is not finite, and
            # steps on from the start: past here the run has diverged, which the NaNs say.
            q[j + 1:], qd[j + 1:], qa[j:], force[j:] = np.nan, np.nan, np.nan, np.nan
            qvel[:] = np.nan
            break
        qa[j] = qacc
        if native:
            wall = float(data.efc_force.sum())  # condim 1: one normal row a contact
        force[j] = wall
    if config.dampers == "joint":
        # MuJoCo keeps qacc of the explicit forces (of RK4's first stage) and integrates
        # (M + dt D)^-1 f (RK4's combination): the acceleration the step used is the
        # velocities' difference (one step past the end).
        last = data.qvel.copy()
        qa = np.diff(np.vstack([qd, last]), axis=0) / dt
    inverse = np.argsort(order)
    q, qd, qa = q[:, inverse], qd[:, inverse], qa[:, inverse]  # the chain's order, then the occupant
    x, v, a = (np.cumsum(arr[:, :n], axis=1) for arr in (q, qd, qa))
    x += _offsets(model)
    extra = {}
    if occupant is not None:
        j = occupant.anchor
        extra = {"occupant_x": x[:, j] + q[:, n], "occupant_v": v[:, j] + qd[:, n], "occupant_a": a[:, j] + qa[:, n]}
    name = next(key for key, value in VARIANTS.items() if value == config)
    return Trajectory(t=np.arange(steps + 1) * dt, x=x, v=v, a=a, wall_force=force, **extra,
                      engine="mujoco", variant=name, versions={"mujoco": mujoco.__version__},
                      settings={"contact": config.contact, "dampers": config.dampers, "integrator": config.integrator,
                                "dt": dt, "steps": steps, "solref": ([-kw / model.masses[0], -cw / model.masses[0]]
                                                                     if native else None),
                                "solimp": [IMPEDANCE, IMPEDANCE, 0.001, 0.5, 2] if native else None,
                                "note": ("MuJoCo's soft contact (a sphere on a plane, condim 1)" if native else
                                         "contact disabled; the wall a generalised force from the step's start"),
                                "wall": closest or scenario.wall_contact.describe(),
                                "stackup": "generalised forces on the stretch joints from the step's start ("
                                           + scenario.stackup_contact.describe() + ")",
                                "messages": " ".join(_WARNINGS)})


_WARNINGS: list[str] = []  # this process's MuJoCo warnings, from the run that is stepping


def _offsets(model: Model) -> np.ndarray:
    """Each mass's absolute position at zero stretch, less the front's: the bodies' offsets."""
    return np.concatenate(([0.0], np.cumsum(model.rest_lengths)))


@njit(cache=True)
def native_steps(x, v, dt, n_steps, m, k, c, rest, kw, cw, bonded, crush, belt, contact, K, B, imp, R, X, V, A, W):
    """MuJoCo's native contact on the chain, as its solver computes it, filling X, V, A, W.
    Springs, dampers and belt act from the step's start, as `run` applies them; with the
    front mass's free acceleration a_free and its penetration p = -x_0 > 0, the contact row
    (Jacobian 1 on x_0, A = 1 / m_0 exactly) solves

        F = (K imp p - B v_0 - a_free) / (1 / m_0 + R),   F >= 0

    (reference acceleration K imp p - B v_0, regulariser R: contact_parameters)."""
    n = x.shape[0]
    for j in range(n_steps + 1):
        commit(x, k, rest, crush)
        commit_impacts(x, v, rest, bonded, contact)
        X[j] = x
        V[j] = v
        a = A[j]
        accelerations(x, v, m, k, c, rest, 0.0, 0.0, False, crush, belt, contact, a)
        force = 0.0
        if x[0] < 0.0:
            force = max((K * imp * -x[0] - B * v[0] - a[0]) / (1.0 / m[0] + R), 0.0)
        a[0] += force / m[0]
        W[j] = force
        if j < n_steps:
            for i in range(n):
                v[i] += a[i] * dt
                x[i] += v[i] * dt


@njit(cache=True)
def implicit_damping_steps(x, v, dt, n_steps, m, k, c, rest, kw, cw, bonded, crush, belt, contact, X, V, A, W):
    """Semi-implicit Euler with the chain's dampers taken implicitly, as MuJoCo's Euler
    takes joint damping: (M + dt C) a = F(x, v), F the forces at the step's start with the
    chain's dampers -C v in them (C their tridiagonal matrix; the occupant's row, if any, uncoupled: its belt is a generalised
    force from the step's start, as `run` applies it), then v += a dt, x += v dt. Crush
    sets are committed at each step's start, as the reference and `run` do."""
    n = x.shape[0]
    diag, off, rhs = np.empty(n), np.empty(max(n - 1, 1)), np.empty(n)
    chain_matrix(1.0, 0.0, dt, m, k, c, kw, cw, False, diag, off)
    for j in range(n_steps + 1):
        commit(x, k, rest, crush)
        commit_impacts(x, v, rest, bonded, contact)
        X[j] = x
        V[j] = v
        a = A[j]
        W[j] = accelerations(x, v, m, k, c, rest, kw, cw, bonded, crush, belt, contact, a)  # F(x, v) / m, dampers in
        for i in range(n):
            rhs[i] = a[i] * m[i]
        solve_tridiagonal(off, diag, off, rhs, a)
        if j < n_steps:
            for i in range(n):
                v[i] += a[i] * dt
                x[i] += v[i] * dt


@njit(cache=True)
def rk4_held_wall_steps(x, v, dt, n_steps, m, k, c, rest, kw, cw, bonded, contact, X, V, A, W):
    """Classical RK4 on the chain with the wall force W_j and the stack-up forces of the
    step's start held over the step, as MuJoCo's RK4 takes a generalised force set once a
    step; A[j] is the step's (v_{j+1} - v_j) / dt, as `run` records it."""
    n = x.shape[0]
    K, S = np.empty((4, n)), np.empty((4, n))  # each stage's acceleration and velocity
    xs, held = np.empty(n), np.empty(n)
    for j in range(n_steps + 1):
        commit_impacts(x, v, rest, bonded, contact)
        X[j] = x
        V[j] = v
        wall = accelerations(x, v, m, k, c, rest, kw, cw, bonded, None, None, contact, K[0])  # wall, stack-up in K[0]
        for i in range(n):
            held[i] = 0.0
        stackup(x, v, rest, contact, held)
        held[0] += wall
        S[0] = v
        for s, h in enumerate((0.5 * dt, 0.5 * dt, dt)):
            for i in range(n):
                xs[i] = x[i] + h * S[s, i]
                S[s + 1, i] = v[i] + h * K[s, i]
            accelerations(xs, S[s + 1], m, k, c, rest, 0.0, 0.0, False, None, None, None, K[s + 1])
            for i in range(n):
                K[s + 1, i] += held[i] / m[i]
        W[j] = wall
        for i in range(n):
            step_v = dt / 6.0 * (K[0, i] + 2.0 * K[1, i] + 2.0 * K[2, i] + K[3, i])
            x[i] += dt / 6.0 * (S[0, i] + 2.0 * S[1, i] + 2.0 * S[2, i] + S[3, i])
            A[j, i] = step_v / dt
            v[i] += step_v


def _steps_trajectory(model: Model, native: bool, rk4: bool = False) -> Trajectory:
    x, v = initial_state(model)
    steps, n = model.n_steps, model.n
    X, V, A = (np.empty((steps + 1, x.shape[0])) for _ in range(3))
    W = np.empty(steps + 1)
    m, k, c, rest, kw, cw, bonded, crush, belt, contact = parameters(model)
    if native:
        native_steps(x.copy(), v.copy(), model.step, steps, m, k, c, rest, kw, cw, bonded, crush, belt,
                     without_wall(contact), *contact_parameters(model), X, V, A, W)
    elif rk4:
        rk4_held_wall_steps(x.copy(), v.copy(), model.step, steps, m, k, c, rest, kw, cw, bonded, contact, X, V, A, W)
    else:
        implicit_damping_steps(x.copy(), v.copy(), model.step, steps, m, k, c, rest, kw, cw, bonded, crush, belt,
                               contact, X, V, A, W)
    occupant = {} if model.occupant is None else {"occupant_x": X[:, n], "occupant_v": V[:, n], "occupant_a": A[:, n]}
    return Trajectory(t=np.arange(steps + 1) * model.step, x=X[:, :n], v=V[:, :n], a=A[:, :n], wall_force=W,
                      engine="mujoco-model", **occupant)


def native_reproduction(model: Model) -> Trajectory:
    """MuJoCo's native contact reproduced with the reference's forces (for another wall law,
    on the closest Kelvin-Voigt wall it runs: base.linear_wall)."""
    return _steps_trajectory(linear_wall(model, "MuJoCo")[0], native=True)


def implicit_damping_reproduction(model: Model) -> Trajectory:
    """Semi-implicit Euler with implicit dampers (implicit_damping_steps)."""
    return _steps_trajectory(model, native=False)


def rk4_reproduction(model: Model) -> Trajectory:
    """RK4 with the wall held over each step (rk4_held_wall_steps)."""
    return _steps_trajectory(model, native=False, rk4=True)


def native_prediction(model: Model) -> dict[str, float | None]:
    return compute(model, native_reproduction(model))


def implicit_damping_prediction(model: Model) -> dict[str, float | None]:
    return compute(model, implicit_damping_reproduction(model))


def rk4_prediction(model: Model) -> dict[str, float | None]:
    return compute(model, rk4_reproduction(model))


def _native(model: Model, comparison: dict, settings: dict) -> tuple[str, str]:
    if model.wall_law != KELVIN_VOIGT:  # it ran the closest linear wall: that is the difference
        return closest_wall_cause("MuJoCo", model, comparison, settings)
    f, p = comparison["peak_contact_force_kN"], comparison["max_front_penetration_mm"]
    relative = f.value / f.reference - 1 if f.reference else None
    return ("MuJoCo's contact solves for a reference acceleration, so its force also holds back what pushes the "
            "front mass from behind.",
            f"With solref = -k_w / m_0 = {-model.wall_stiffness / model.masses[0]:.6g} and impedance {IMPEDANCE}, "
            f"its force is (k_w p / d - m_0 a_free) / (1 + m_0 R): the penalty law's k_w p plus the springs' push on the "
            f"front mass. Peak force {said(minus(f.value, f.reference), '+.4g')} kN ({said(relative, '+.3f', 100)} %), "
            f"penetration {said(minus(p.value, p.reference), '+.4g')} mm; that law, reproduced with the reference's "
            f"forces, predicts {said(minus(f.predicted, f.reference), '+.4g')} kN.")


def _exact(model: Model, comparison: dict, settings: dict) -> tuple[str, str]:
    return ("the penalty wall and the dampers as generalised forces from the step's start, contact off",
            "make MuJoCo's Euler the reference's semi-implicit Euler. Peak force differs by "
            f"{said(comparison['peak_contact_force_kN'].rel_diff, '.1e')} (relative).")


def _implicit(model: Model, comparison: dict, settings: dict) -> tuple[str, str]:
    f, ke = comparison["peak_contact_force_kN"], comparison["final_kinetic_energy_kJ"]
    return (f"MuJoCo's {settings.get('integrator', 'Euler')} integrates joint damping implicitly: another method.",
            f"(M + dt C) a = F - C v moves the peak force by {said(minus(f.value, f.reference), '+.4g')} kN "
            f"({said(f.rel_diff, '.1e')} relative) and the final kinetic energy by "
            f"{said(minus(ke.value, ke.reference), '+.4g', 1e3)} J; that step, reproduced with the reference's forces, "
            f"predicts {said(minus(f.predicted, f.reference), '+.4g')} kN.")


def _rk4(model: Model, comparison: dict, settings: dict) -> tuple[str, str]:
    f, bal = comparison["peak_contact_force_kN"], comparison["energy_balance_error_pct"]
    return ("MuJoCo's RK4 holds the wall force, set once a step, over the step: first order while in contact.",
            f"Peak force {said(minus(f.value, f.reference), '+.4g')} kN ({said(f.rel_diff, '.1e')} relative), "
            f"energy balance error {said(bal.value, '.3g')} % (reference {said(bal.reference, '.3g')} %); RK4 with the "
            f"held wall, reproduced with the reference's forces, predicts {said(minus(f.predicted, f.reference), '+.4g')} "
            "kN. Without contact it is fourth order (the contact-free case of crashval converge).")


IMPLICIT = Basis(MECHANISM, "MuJoCo's Euler takes joint damping implicitly, (M + dt C) a = F - C v: that step "
                 "reproduced with the reference's forces, to rounding", implicit_damping_prediction, 1.0,
                 label="implicit dampers", reproduce=implicit_damping_reproduction)

ENGINE = Engine(
    "mujoco",
    (Variant("", 1, Basis(MECHANISM, "MuJoCo's soft contact solves for a reference acceleration, F = (K imp p - "
                             "a_free) / (1 / m_0 + R) (it also holds back the springs' push): that law reproduced "
                             "with the reference's forces, to rounding", native_prediction, 1.0, label="soft contact",
                          reproduce=native_reproduction),
             _native, default=True, smooth=True,
             stability_as="semi-implicit-euler"),
     Variant("exact", 1, SAME_EQUATIONS, _exact, default=True, smooth=True, stability_as="semi-implicit-euler"),
     Variant("implicit-damping", 1, IMPLICIT, _implicit, smooth=True, stability_as="semi-implicit-euler"),
     Variant("implicitfast", 1, IMPLICIT, _implicit, smooth=True, stability_as="semi-implicit-euler"),
     Variant("rk4", 4, Basis(MECHANISM, "MuJoCo's RK4 with the wall force held over each step (set once a step "
                             "as a generalised force): that method reproduced with the reference's forces, to rounding",
                             rk4_prediction, 1.0, label="RK4, the wall held over a step",
                          reproduce=rk4_reproduction),
             _rk4, smooth=True, stability_as="rk4")),
    settings, run, lambda name: "" if name == "native" else name)

