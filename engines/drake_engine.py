"""The model in Drake: a MultibodyPlant of one rigid body per mass, each on a prismatic
joint to the world along x (so q_i = x_i, the wall face at x = 0), neighbours joined by
LinearSpringDamper force elements (their free length the rest length).

Variants:
- native (`drake`): the discrete plant (time step dt) with Drake's point contact, a sphere
  on the front body against a half space, solved by SAP. Drake takes the contact
  implicitly, at the end of the step, and the springs explicitly, from its start:
  F = k_w max(0, -(x_n + (dt + tau) v_n+1)) while x_n <= 0, tau the pair's relaxation
  time (a linear damper c_w = k_w tau). Every contact property is set: the defaults of an
  unset dissipation and relaxation time change the peak force by about 80 %.
- exact: the discrete plant, no contact; the wall is a generalised force from the step's
  start: the reference's semi-implicit Euler to rounding.
- continuous: the continuous plant (time step 0) with its point contact, a Hunt-Crossley
  law F = k p (1 + d p'), under Drake's fixed-step semi-explicit Euler.
- rk3[-accA]: the continuous plant under Drake's error-controlled RK3 at target accuracy
  A (default DEFAULT_ACCURACY): another method for the same model.

Everything the plant has no element for (a wall its contact cannot express, the stack-up
contacts, the crush laws' held forces, the occupant's belt) is a generalised force that a
small LeafSystem computes from the plant's state with the reference's compiled forces
(forces.accelerations with the linear springs and the dampers left to Drake): in the
discrete plant it is sampled at the step's start; in the continuous plant it is evaluated
at each stage. The crush sets and the impacts' speeds are committed once a step, from its
start, as the reference commits them (rk3: once a step of Drake's own). An occupant is one more body on its own joint.

Sampling: x, v at the step's start; a the step's (v_j+1 - v_j) / dt (the discrete plant
and semi-explicit Euler); the wall force that acted over the step, from the plant's contact
results at the step's start (use_sampled_output_ports off, so they are the step's own and
not the last one's), or the applied force where the wall is one. RK3's step ends are put on
the grid (engines/grid.py): x, v by interpolation, a and the wall force the reference's
forces at the interpolated state.
"""

from __future__ import annotations

import re
from collections.abc import Callable
from dataclasses import dataclass
from importlib.metadata import version
from typing import Any

import numpy as np
from numba import njit

from crashval.reference import Model, Trajectory, compute
from crashval.reference.contact import KELVIN_VOIGT
from crashval.reference.crush import commit
from crashval.reference.integrators import RTOL_RANGE
from crashval.reference.integrators.forces import (
    accelerations,
    commit_impacts,
    has_impacts,
    initial_state,
    parameters,
    without_wall,
)

from .base import (
    ANOTHER_METHOD,
    MECHANISM,
    SAME_EQUATIONS,
    Basis,
    Engine,
    Variant,
    applied_arguments,
    closest_wall_cause,
    linear_wall,
    minus,
    richardson,
    said,
)
from .grid import on_grid
from .quiet import quiet

EXTRA = "pip install 'crashval[drake]'"
DEFAULT_ACCURACY = 1e-6
SPHERE = 0.1  # m, the front body's contact sphere: only its lowest point touches


@dataclass(frozen=True)
class DrakeSettings:
    """plant: "discrete" (time step dt) or "continuous" (time step 0); contact: "native"
    (Drake's point contact) or "exact" (the wall a generalised force); integrator: the
    continuous plant's, by Drake's name ("semi_explicit_euler" fixed-step, "runge_kutta3"
    error-controlled at target accuracy `accuracy`)."""

    plant: str = "discrete"
    contact: str = "native"
    integrator: str | None = None
    accuracy: float | None = None


VARIANTS = {"": DrakeSettings(), "exact": DrakeSettings(contact="exact"),
            "continuous": DrakeSettings(plant="continuous", integrator="semi_explicit_euler"),
            "rk3": DrakeSettings(plant="continuous", integrator="runge_kutta3", accuracy=DEFAULT_ACCURACY)}


def settings(variant: str) -> DrakeSettings:
    """Settings of run `drake` (""), `drake:exact`, `drake:continuous` or `drake:rk3[-accA]`."""
    name = "" if variant == "native" else variant
    family, accuracy = _family(name)
    low, high = RTOL_RANGE
    if family == "rk3" and accuracy:
        if not re.fullmatch(r"[0-9]+(\.[0-9]*)?([eE][-+]?[0-9]+)?", accuracy):
            raise ValueError(f"Drake's RK3 accuracy {accuracy!r} is not a number (rk3-accA, A in [{low:g}, {high:g}])")
        value = float(accuracy)
        if not low <= value <= high:
            raise ValueError(f"Drake's RK3 accuracy {accuracy!r} is outside [{low:g}, {high:g}]")
        return DrakeSettings(plant="continuous", integrator="runge_kutta3", accuracy=value)
    if name not in VARIANTS:
        raise ValueError(f"unknown Drake variant {variant!r}; allowed: native, exact, continuous, rk3, rk3-accA or "
                         f"rk3-rtolA (A in [{low:g}, {high:g}])")
    return VARIANTS[name]


def _family(name: str) -> tuple[str, str]:
    """(family, accuracy text) of a variant name: rk3-accA, or rk3-rtolA as the work-precision
    study (comparisons.studies.adaptive) names an error-controlled run."""
    for mark in ("-acc", "-rtol"):
        family, found, accuracy = name.partition(mark)
        if found:
            return family, accuracy
    return name, ""


def _variant(config: DrakeSettings) -> str:
    if config.integrator == "runge_kutta3":
        return "rk3" if config.accuracy == DEFAULT_ACCURACY else f"rk3-acc{config.accuracy:g}"
    return next(key for key, value in VARIANTS.items() if value == config)


def _native_wall(model: Model, config: DrakeSettings) -> bool:
    """Whether the plant's own contact is the wall (else the wall is a generalised force)."""
    if config.contact == "exact":
        return False
    if config.plant == "discrete":
        return True  # SAP's linear compliant contact: the Kelvin-Voigt wall, or the closest one
    # The continuous point contact is Hunt-Crossley with a constant d: the undamped linear
    # wall is its d = 0; any other law is applied as a generalised force.
    return model.wall_law == KELVIN_VOIGT and not model.wall_damping and not model.wall_bonded


def _unsupported(model: Model, config: DrakeSettings) -> None:
    if config.plant == "discrete" and config.contact == "native" and model.wall_bonded:
        raise NotImplementedError("a bonded wall: Drake's point contact only pushes (drake:exact applies it)")
    if config.integrator == "runge_kutta3":
        # Measured: with either, RK3 at 1e-6 lands outside 10 accuracies on the deceleration
        # peaks (seed-claims' damped wall 2.6e-3, camry's crush far more): its controller sees
        # a force jump only through its error estimate, and the grid's accelerations would
        # need the sets committed inside each step. (The stack-up contacts start from zero
        # force: the Hunt-Crossley test model runs within 10 accuracies with them.)
        if model.has_crush:
            raise NotImplementedError("crush laws in the rk3 variant: their sets are committed once a step, inside "
                                      "Drake's own steps (drake, drake:exact and drake:continuous have them)")
        if model.wall_bonded:
            raise NotImplementedError("a bonded wall in the rk3 variant: its contact only pushes (drake:exact and "
                                      "drake:continuous apply it)")
        if not _native_wall(model, config):
            raise NotImplementedError(f"the {model.wall_contact.describe()} wall in the rk3 variant: Drake's continuous "
                                      "point contact is Hunt-Crossley with a constant d, so this wall would be a "
                                      "generalised force whose onset RK3's error control does not locate (drake, "
                                      "drake:exact and drake:continuous run it)")


def _material(properties, stiffness: float, relaxation: float):
    """Every contact property Drake reads, set: unset ones take defaults that change the answer."""
    from pydrake.geometry import AddContactMaterial
    from pydrake.multibody.plant import CoulombFriction

    AddContactMaterial(dissipation=0.0, point_stiffness=stiffness, friction=CoulombFriction(0.0, 0.0),
                       properties=properties)
    properties.AddProperty("material", "relaxation_time", float(relaxation))
    return properties


def _applied(n_v: int, forces):
    """A LeafSystem from the plant's state (q, v) to the generalised forces `forces(x, v)`."""
    from pydrake.systems.framework import LeafSystem

    class Applied(LeafSystem):
        def __init__(self):
            super().__init__()
            self.state = self.DeclareVectorInputPort("state", 2 * n_v)
            self.DeclareVectorOutputPort("generalized_force", n_v, self.calc)

        def calc(self, context, output):
            state = self.state.Eval(context)
            output.SetFromVector(forces(state[:n_v], state[n_v:]))

    return Applied()


@dataclass
class _System:
    """One run's Drake diagram and what the run reads and commits through: the plant, its
    context, the simulator (and the continuous plant's integrator), each mass's velocity
    index (`order`), the generalised forces' function and the model they are of."""

    model: Model
    native: bool
    closest: str
    plant: Any
    context: Any
    simulator: Any
    integrator: Any
    order: np.ndarray
    forces: Callable[[np.ndarray, np.ndarray], np.ndarray]
    applied_wall: list
    state: tuple  # (xs, vs): the force function's work arrays, in the chain's order
    parameters: tuple


def _pydrake():
    try:
        import pydrake  # noqa: F401  (the package, before its modules: a missing extra is one line)
    except ImportError:
        raise NotImplementedError(f"Drake is not installed: {EXTRA} installs it") from None


def build(model: Model, config: DrakeSettings, applied: bool = True) -> _System:
    """The run's diagram: the plant (bodies, joints, springs, contact) and, with `applied`,
    the LeafSystem of the generalised forces on its applied-force port; the initial state
    set, the simulator made (benchmarks/bench_engines.py steps it bare)."""
    _pydrake()
    from pydrake.geometry import HalfSpace, ProximityProperties, Sphere
    from pydrake.math import RigidTransform
    from pydrake.multibody.plant import AddMultibodyPlant, MultibodyPlantConfig
    from pydrake.multibody.tree import LinearSpringDamper, PrismaticJoint, SpatialInertia, UnitInertia
    from pydrake.systems.analysis import ResetIntegratorFromFlags, Simulator
    from pydrake.systems.framework import DiagramBuilder

    _unsupported(model, config)
    native = _native_wall(model, config)
    closest = ""
    if native and config.plant == "discrete":
        model, closest = linear_wall(model, "Drake")
    dt, n = model.step, model.n
    discrete = config.plant == "discrete"
    builder = DiagramBuilder()
    plant, _ = AddMultibodyPlant(MultibodyPlantConfig(
        time_step=dt if discrete else 0.0, contact_model="point", discrete_contact_approximation="sap",
        sap_near_rigid_threshold=0.0, use_sampled_output_ports=False), builder)
    plant.mutable_gravity_field().set_gravity_vector([0.0, 0.0, 0.0])
    params = parameters(model)
    m, k, c, rest, kw, cw, bonded, crush, belt, rows = params
    bodies, joints = [], []
    for i, mass in enumerate(m):  # the chain's masses, then the occupant's
        body = plant.AddRigidBody(f"m{i}", SpatialInertia(float(mass), np.zeros(3), UnitInertia(1.0, 1.0, 1.0)))
        joints.append(plant.AddJoint(PrismaticJoint(f"q{i}", plant.world_frame(), body.body_frame(), [1.0, 0.0, 0.0])))
        bodies.append(body)
    plastic, applied_args = applied_arguments(model, params, native)
    rows_a = applied_args[-1]
    for i in range(n - 1):  # a crush law's spring is a generalised force: Drake's spring keeps the damper
        plant.AddForceElement(LinearSpringDamper(bodies[i], [0.0, 0.0, 0.0], bodies[i + 1], [0.0, 0.0, 0.0],
                                                 float(rest[i]), 0.0 if plastic[i] else float(k[i]), float(c[i])))
    if native:
        # Point stiffnesses combine in series (k1 k2 / (k1 + k2)): 2 k_w each. Relaxation
        # times add: the sphere carries c_w / k_w. The continuous plant's dissipation is
        # Hunt-Crossley's d, 0 here (_native_wall).
        plant.RegisterCollisionGeometry(bodies[0], RigidTransform([SPHERE, 0.0, 0.0]), Sphere(SPHERE), "front",
                                        _material(ProximityProperties(), 2.0 * kw, cw / kw if discrete else 0.0))
        plant.RegisterCollisionGeometry(plant.world_body(), HalfSpace.MakePose([1.0, 0.0, 0.0], [0.0, 0.0, 0.0]),
                                        HalfSpace(), "wall", _material(ProximityProperties(), 2.0 * kw, 0.0))
    plant.Finalize()
    order = np.array([j.velocity_start() for j in joints])
    if [j.position_start() for j in joints] != list(order):  # one coordinate a prismatic joint: q and v alike
        raise RuntimeError("Drake numbered the joints' positions and velocities differently")
    # The generalised forces: the reference's forces with the linear springs and every damper
    # left out (Drake's elements), the wall too where the contact is Drake's.
    tau, xs, vs = np.zeros(len(m)), np.empty(len(m)), np.empty(len(m))
    applied_wall = [0.0]

    def forces(q, v):
        xs[:], vs[:] = q[order], v[order]
        applied_wall[0] = accelerations(xs, vs, *applied_args, tau)
        out = np.empty(len(m))
        out[order] = tau
        return out

    # Nothing to apply (the native wall, no stack-up, crush law or belt): no LeafSystem, whose
    # Python call at each evaluation cost RK3 on the seed 12 x its bare loop.
    if applied and (not native or model.min_length is not None or model.has_crush or model.occupant is not None):
        forcing = builder.AddSystem(_applied(len(m), forces))
        builder.Connect(plant.get_state_output_port(), forcing.get_input_port(0))
        builder.Connect(forcing.get_output_port(0), plant.get_applied_generalized_force_input_port())
    diagram = builder.Build()
    with quiet():  # with the half-space wall, Drake warns that deformable bodies (there are none) cannot touch it
        root = diagram.CreateDefaultContext()
    context = plant.GetMyMutableContextFromRoot(root)
    x0, v0 = initial_state(model)
    for joint, x, v in zip(joints, x0, v0):
        joint.set_translation(context, float(x))
        joint.set_translation_rate(context, float(v))
    simulator = Simulator(diagram, root)
    integrator = None
    if not discrete:
        integrator = ResetIntegratorFromFlags(simulator, config.integrator, dt if config.accuracy is None
                                              else model.end_time)
        if config.accuracy is None:
            integrator.set_fixed_step_mode(True)
        else:
            integrator.set_target_accuracy(config.accuracy)
    return _System(model, native, closest, plant, context, simulator, integrator, order, forces, applied_wall,
                   (xs, vs), (m, k, c, rest, kw, cw, bonded, crush, belt, rows_a))


def run(model: Model, config: DrakeSettings) -> Trajectory:
    """Simulate `model` with fixed steps of model.step s, every step recorded."""
    scenario = model
    system = build(model, config)
    model, native, closest = system.model, system.native, system.closest
    plant, context, simulator, integrator = system.plant, system.context, system.simulator, system.integrator
    order, forces, applied_wall = system.order, system.forces, system.applied_wall
    xs, vs = system.state
    m, k, c, rest, kw, cw, bonded, crush, belt, rows_a = system.parameters
    dt, steps, n = model.step, model.n_steps, model.n
    discrete = config.plant == "discrete"
    impacts = has_impacts(rows_a)
    contact_port = plant.get_contact_results_output_port()

    def start_of_step(x, v):  # the reference's commits, from the step's start (x, v in the chain's order)
        xs[:], vs[:] = x, v
        commit(xs, k, rest, crush)
        if impacts:
            commit_impacts(xs, vs, rest, bonded, rows_a)

    def wall_force() -> float:
        if not native:
            forces(plant.GetPositions(context), plant.GetVelocities(context))
            return applied_wall[0]
        results = contact_port.Eval(context)
        return sum(abs(results.point_pair_contact_info(i).contact_force()[0])
                   for i in range(results.num_point_pair_contacts()))

    counts = {}
    if config.accuracy is None:
        Q, Vd = np.empty((steps + 2, len(m))), np.empty((steps + 2, len(m)))
        force = np.zeros(steps + 1)
        simulator.Initialize()
        for j in range(steps + 2):  # one step past the end: the last step's acceleration
            Q[j], Vd[j] = plant.GetPositions(context)[order], plant.GetVelocities(context)[order]
            if j == steps + 1:
                break
            if not (np.isfinite(Q[j]).all() and np.isfinite(Vd[j]).all()):
                Q[j:], Vd[j:], force[j:] = np.nan, np.nan, np.nan  # diverged: the NaNs say so
                break
            start_of_step(Q[j], Vd[j])
            try:
                force[j] = wall_force()
                simulator.AdvanceTo((j + 1) * dt)
            except RuntimeError as exc:  # Drake refuses a state past float range (SceneGraph's poses)
                if "non-finite" not in str(exc):
                    raise
                Q[j + 1:], Vd[j + 1:], force[j:] = np.nan, np.nan, np.nan
                break
        X, V, A = Q[:-1], Vd[:-1], np.diff(Vd, axis=0) / dt
    else:
        log_t, log_q, log_v, log_a = [], [], [], []
        accel_port = plant.get_generalized_acceleration_output_port()

        def monitor(root_context):
            from pydrake.systems.framework import EventStatus

            q, v = plant.GetPositions(context), plant.GetVelocities(context)
            log_t.append(root_context.get_time())
            log_q.append(q[order])
            log_v.append(v[order])
            log_a.append(accel_port.Eval(context)[order])
            start_of_step(q[order], v[order])
            return EventStatus.Succeeded()

        simulator.set_monitor(monitor)
        simulator.Initialize()
        simulator.AdvanceTo(model.end_time)
        t = np.array(log_t)
        extra = {}
        if model.occupant is not None:
            extra = {f"occupant_{key}": np.array(values)[:, n] for key, values in
                     (("x", log_q), ("v", log_v), ("a", log_a))}
        t, X, V, A, force, extra = on_grid(model, t, np.array(log_q)[:, :n], np.array(log_v)[:, :n],
                                           np.array(log_a)[:, :n], extra)
        counts = {"steps": integrator.get_num_steps_taken(),
                  "rejected_steps": integrator.get_num_step_shrinkages_from_error_control(),
                  "function_evaluations": integrator.get_num_derivative_evaluations(),
                  "on the grid": "quintic Hermite interpolation of each step's x, v, a (Drake's dense output "
                                 "is not kept); a and the wall force: the model's forces at the interpolated state"}
        X = np.column_stack([X] + ([extra["occupant_x"]] if extra else []))
        V = np.column_stack([V] + ([extra["occupant_v"]] if extra else []))
        A = np.column_stack([A] + ([extra["occupant_a"]] if extra else []))
    occupant = {}
    if model.occupant is not None:
        occupant = {"occupant_x": X[:, n], "occupant_v": V[:, n], "occupant_a": A[:, n]}
    wall = (closest or scenario.wall_contact.describe()) if native else scenario.wall_contact.describe()
    return Trajectory(t=np.arange(steps + 1) * dt, x=X[:, :n], v=V[:, :n], a=A[:, :n], wall_force=force,
                      **occupant, engine="drake", variant=_variant(config), versions={"drake": version("drake")},
                      settings={"plant": config.plant, "time_step": dt if discrete else 0.0, "dt": dt, "steps": steps,
                                "contact_model": "point", "discrete_contact_approximation": "sap" if discrete else None,
                                "sap_near_rigid_threshold": 0.0, "integrator": config.integrator,
                                "target_accuracy": config.accuracy, "rtol": config.accuracy,
                                "contact": ("Drake's point contact, a sphere on a half space (point_stiffness 2 k_w "
                                            "each, in series k_w; " + ("relaxation_time c_w / k_w on the sphere)"
                                                                       if discrete else "dissipation 0)"))
                                           if native else "none: the wall a generalised force",
                                "wall": wall,
                                "generalised forces": "LeafSystem of the reference's compiled forces: "
                                                      + ("" if native else "the wall, ")
                                                      + "stack-up, crush laws' held forces, belt", **counts})


@njit(cache=True)
def implicit_contact_steps(x, v, dt, n_steps, m, k, c, rest, kw, tau, bonded, crush, belt, contact, X, V, A, W):
    """Drake's discrete point contact on the chain, filling X, V, A, W: every other force from
    the step's start, with the front mass's free acceleration a_free, and the contact at the
    step's end while x_n <= 0:

        F = k_w max(0, -(x_n + (dt + tau) v_n+1)),  v_n+1 = v_n + dt (a_free + F / m_0)

    solved for F: k_w max(0, -(x_n + (dt + tau)(v_n + dt a_free))) / (1 + k_w (dt + tau) dt / m_0)."""
    n = x.shape[0]
    for j in range(n_steps + 1):
        commit(x, k, rest, crush)
        commit_impacts(x, v, rest, bonded, contact)
        X[j] = x
        V[j] = v
        a = A[j]
        accelerations(x, v, m, k, c, rest, 0.0, 0.0, False, crush, belt, contact, a)
        force = 0.0
        if x[0] <= 0.0:
            h = dt + tau
            force = max(kw * -(x[0] + h * (v[0] + dt * a[0])) / (1.0 + kw * h * dt / m[0]), 0.0)
        a[0] += force / m[0]
        W[j] = force
        if j < n_steps:
            for i in range(n):
                v[i] += a[i] * dt
                x[i] += v[i] * dt


def native_prediction(model: Model) -> dict[str, float | None]:
    """The metrics of native_reproduction."""
    return compute(model, native_reproduction(model))


def native_reproduction(model: Model) -> Trajectory:
    """Drake's discrete point contact reproduced with the reference's forces
    (implicit_contact_steps; for another wall law, on the closest Kelvin-Voigt wall it runs)."""
    model = linear_wall(model, "Drake")[0]
    x, v = initial_state(model)
    steps, n = model.n_steps, model.n
    X, V, A = (np.empty((steps + 1, x.shape[0])) for _ in range(3))
    W = np.empty(steps + 1)
    m, k, c, rest, kw, cw, bonded, crush, belt, contact = parameters(model)
    implicit_contact_steps(x.copy(), v.copy(), model.step, steps, m, k, c, rest, kw, cw / kw, bonded, crush, belt,
                           without_wall(contact), X, V, A, W)
    occupant = {} if model.occupant is None else {"occupant_x": X[:, n], "occupant_v": V[:, n], "occupant_a": A[:, n]}
    return Trajectory(t=np.arange(steps + 1) * model.step, x=X[:, :n], v=V[:, :n], a=A[:, :n], wall_force=W,
                      engine="drake-model", **occupant)


def _native(model: Model, comparison: dict, settings: dict) -> tuple[str, str]:
    if model.wall_law != KELVIN_VOIGT:
        return closest_wall_cause("Drake", model, comparison, settings)
    f, p = comparison["peak_contact_force_kN"], comparison["max_front_penetration_mm"]
    relative = f.value / f.reference - 1 if f.reference else None
    return ("Drake's discrete plant takes the point contact implicitly, at the end of the step.",
            f"F = k_w max(0, -(x_n + (dt + c_w / k_w) v_n+1)) with the springs from the step's start: the wall "
            f"acts on the position the step reaches. Peak force {said(minus(f.value, f.reference), '+.4g')} kN "
            f"({said(relative, '+.3f', 100)} %), penetration {said(minus(p.value, p.reference), '+.4g')} mm; that "
            f"step, reproduced with the reference's forces, predicts {said(minus(f.predicted, f.reference), '+.4g')} "
            "kN (SAP solves it to its tolerance, about 1e-8 m).")


def _exact(model: Model, comparison: dict, settings: dict) -> tuple[str, str]:
    return ("the wall a generalised force from the step's start, contact off",
            "makes Drake's discrete plant the reference's semi-implicit Euler (its force elements are taken from the "
            f"step's start). Peak force differs by {said(comparison['peak_contact_force_kN'].rel_diff, '.1e')} "
            "(relative).")


def _continuous(model: Model, comparison: dict, settings: dict) -> tuple[str, str]:
    wall = ("Its point contact with dissipation 0 is k_w max(0, -x_0)." if settings.get("contact", "").startswith("Drake")
            else "The wall, which its Hunt-Crossley contact does not express, is a generalised force.")
    return ("Drake's continuous plant under its fixed-step semi-explicit Euler is the reference's method.",
            f"{wall} Peak force differs by {said(comparison['peak_contact_force_kN'].rel_diff, '.1e')} (relative).")


def _rk3(model: Model, comparison: dict, settings: dict) -> tuple[str, str]:
    f = comparison["peak_contact_force_kN"]
    return (f"Drake's RK3 chose its own steps (target accuracy {settings.get('target_accuracy', 0):g}).",
            f"{settings.get('steps')} steps, {settings.get('rejected_steps')} shrunk by its error control, "
            f"{settings.get('function_evaluations')} evaluations; the wall's kink is not located, and its step ends "
            f"are put on the grid by quintic Hermite interpolation: peak force "
            f"{said(minus(f.value, f.reference), '+.4g')} kN ({said(f.rel_diff, '+.3g', 100)} %) from the reference.")


# The continuous RK3's metrics within 10 accuracies of the exact ones, beside the reference's
# own step error (Richardson), as the reference's error-controlled pairs are held.
ACCURACY_FACTOR = 10.0
UNDER_CONTROL = Basis(ANOTHER_METHOD.kind, "another method for the same continuous model under Drake's error "
                      "control, its contact kink not located: may differ by the reference's own discretisation error "
                      f"(Richardson estimate from dt and dt/2), x2, and by {ACCURACY_FACTOR:g} x its target accuracy",
                      richardson, 2.0, lambda settings: ACCURACY_FACTOR * settings["target_accuracy"],
                      # Its kinks not located, its own error there is its control's, not small beside the
                      # reference's (seed-occupant's rear CFC 180 peak: 0.85 of it): the band, said so.
                      closer=None)

# SAP solves each step's contact iteratively, to its relative tolerance (1e-6): the reproduction
# matches Drake's metrics to 5e-6 (seed, peak force) - 6e-5 (seed-plastic) of the difference,
# where TAMSI, which solves this one contact directly, matches it to 1e-12 (its removal is
# announced, so the variant keeps SAP). Its 1e-6 is a step's; over the contact's steps the
# metrics' residual reached 1.35e-6 of their scale (seed-claims, the rear CFC 60 peak; 1.02e-6
# unequal-gap's peak force), so the reproduction is held to 10 x the tolerance, of each
# metric's scale: a bound that does not grow with the difference it explains.
SAP_REL_TOLERANCE = 1e-5

ENGINE = Engine(
    "drake",
    (Variant("", 1, Basis(MECHANISM, "Drake's discrete point contact acts on the step's end position, F = k_w "
                             "max(0, -(x_n + (dt + tau) v_n+1)), the springs from its start: that step reproduced with "
                             "the reference's forces, to SAP's relative tolerance", native_prediction,
                             reproduction=SAP_REL_TOLERANCE, reproduction_why="10 x SAP's relative tolerance",
                             label="contact at the step's end", reproduce=native_reproduction),
             _native, study=False, taught=True),
     # None is in the studies' default runs (study=False, no stability_as): a Drake step costs
     # 70-230 us, 10-20 x the reference's, and the optional extra may be missing; converge
     # takes any of them by name (crashval converge --runs drake:rk3). In the stability study
     # their edges differ from semi-implicit Euler's (tests/test_drake.py says why), so the
     # two-run edge never holds and each bisects: 20 runs a case, 1180 s for the suite
     # against 781 s measured with them in it.
     Variant("exact", 1, SAME_EQUATIONS, _exact, study=False),
     Variant("continuous", 1, SAME_EQUATIONS, _continuous, study=False),
     Variant("rk3", 3, UNDER_CONTROL, _rk3, study=False, rtols=(1e-4, 1e-6, 1e-8))),
    settings, run, lambda name: "" if name == "native" else _family(name)[0])

