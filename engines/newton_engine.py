"""The model in NVIDIA Newton (on Warp, CPU): one particle per mass on the crash axis,
which is Newton's +Z (the wall its ground plane z = 0, the car above it moving down),
neighbours joined by Newton's damped springs, SolverSemiImplicit. Newton computes in
float32: there is no float64 mode.

Variants:
- native (`newton`): the wall is Newton's soft contact of a particle with the ground plane,
  F = ke c (c the penetration; ke the mean of the model's soft_contact_ke and the shape's,
  both k_w; kd, kf, mu 0: the default damping acts on approach only, kd min(v_n, 0), and
  the defaults ke 1e3 / 2.5e3 would be another wall).
- exact: no shape; the wall a force on the front particle from the step's start, added to
  Newton's particle forces before its springs: native and exact agree bit for bit on the
  seed, so the two differ from the reference by float32 alone.
- featherstone: Newton's reduced coordinates, SolverFeatherstone (newton_featherstone).

Everything Newton has no element for (a wall its contact cannot express: damped, another
law or bonded; the stack-up contacts, the crush laws' held forces, the occupant's belt) is
a force added to the particles' from the step's start, computed in float64 with the
reference's compiled forces from Newton's float32 state; the crush sets and the impacts'
speeds are committed once a step, from its start. An occupant is one more particle, at
its anchor.

The difference is float32's rounding, above all of the positions: |x| up to the car's
length (4 m on the seed, one ulp 2.4e-7 - 4.8e-7 m) takes increments v dt of about 1.2e-4 m
a step, each rounded. `float32_steps` repeats Newton's loop in float32 (its springs' and
its integrator's operations in their order) with the same applied forces: the prediction.

Sampling: x, v at the step's start (float32, widened); a the step's (v_j+1 - v_j) / dt;
the wall force that acted over the step: Newton's contact law evaluated in float32 on the
step's start state (Newton keeps no per-particle contact force), or the applied force.

Warp compiles its CPU kernels on first use (10 to 50 s, said on stderr) into its kernel
cache: WARP_CACHE_PATH if set, else CACHE below the Python environment (never the home
folder unasked).
"""

from __future__ import annotations

import contextlib
import os
import sys
from dataclasses import dataclass
from importlib.metadata import version
from pathlib import Path

import numpy as np
from numba import njit

from crashval.reference import Model, Trajectory, compute
from crashval.reference.contact import KELVIN_VOIGT
from crashval.reference.crush import commit
from crashval.reference.integrators.forces import (
    accelerations,
    commit_impacts,
    has_impacts,
    initial_state,
    parameters,
)

from . import newton_featherstone
from .base import MECHANISM, Basis, Engine, Variant, applied_arguments, float32_said, plastic_segments
from .quiet import quiet

EXTRA = "pip install 'crashval[newton]'"
CACHE = Path(sys.prefix) / "share" / "crashval" / "warp-cache"
EPS32 = float(np.finfo(np.float32).eps)  # 2^-23, so half an ulp at 1 is 2^-24


@dataclass(frozen=True)
class NewtonSettings:
    """contact: "native" (Newton's particle - ground plane soft contact) or "exact" (the
    wall a force from the step's start); solver: "semi-implicit" (particles and springs,
    SolverSemiImplicit) or "featherstone" (bodies on prismatic joints, SolverFeatherstone,
    the wall always applied)."""

    contact: str = "native"
    solver: str = "semi-implicit"


VARIANTS = {"": NewtonSettings(), "exact": NewtonSettings(contact="exact"),
            "featherstone": NewtonSettings(contact="exact", solver="featherstone")}


def settings(variant: str) -> NewtonSettings:
    """Settings of run `newton` (""), `newton:exact` or `newton:featherstone`."""
    name = "" if variant == "native" else variant
    if name not in VARIANTS:
        raise ValueError(f"unknown Newton variant {variant!r}; allowed: native, exact, featherstone")
    return VARIANTS[name]


def _native_wall(model: Model, config: NewtonSettings) -> bool:
    """Whether Newton's own contact is the wall: the undamped linear wall (its damping acts
    on approach only, so no other law is its own)."""
    return (config.contact == "native" and model.wall_law == KELVIN_VOIGT and not model.wall_damping
            and not model.wall_bonded)


def cache_dir() -> Path:
    """Warp's kernel cache for crashval's runs."""
    return Path(os.environ["WARP_CACHE_PATH"]) if os.environ.get("WARP_CACHE_PATH") else CACHE


def _unsupported(model: Model, config: NewtonSettings) -> None:
    if _native_wall(model, config) and model.occupant is not None and model.occupant.anchor == 0:
        raise NotImplementedError("an occupant belted to the front mass in the native variant: its particle sits at "
                                  "the front's place, where the plane would push it too (newton:exact runs it)")


def cold(folder: Path) -> bool:
    """Whether Warp's cache `folder` holds no compiled Newton kernel yet."""
    return not any(folder.glob("*/*newton*"))


def _import():
    """(warp, newton) with the cache set and Warp's messages kept off stdout."""
    try:
        import warp
    except ImportError:
        raise NotImplementedError(f"Newton is not installed: {EXTRA} installs it") from None
    warp.config.quiet = True
    warp.config.log_level = warp.LOG_WARNING  # not each kernel module's load time
    folder = cache_dir()
    # Set once: Warp's init resolves the folder to its versioned child (folder/1.20.1); set
    # again, later kernels (Featherstone's) landed unversioned in the folder, and every later
    # process warned of "artifacts from a previous Warp version" and compiled them anew.
    current = Path(warp.config.kernel_cache_dir or "/")
    if current != folder and folder not in current.parents:
        warp.config.kernel_cache_dir = str(folder)
    try:
        with contextlib.redirect_stdout(sys.stderr):
            import newton
    except ImportError:
        raise NotImplementedError(f"Newton is not installed: {EXTRA} installs it") from None
    with quiet():  # without a GPU driver, Warp's init prints a CUDA warning from C (once a process)
        warp.init()
    return warp, newton


def _applied_forces(model: Model, native: bool):
    """forces(x, v, out) -> wall force: every force Newton has no element for (see the
    module docstring), N, from the float64 view of the state, into `out` (float64)."""
    params = parameters(model)
    m, k, c, rest, kw, cw, bonded, crush, belt, rows = params
    plastic, args = applied_arguments(model, params, native)
    rows_a = args[-1]
    impacts = has_impacts(rows)

    def start(x, v):  # the reference's commits, once a step from its start
        commit(x, k, rest, crush)
        if impacts:
            commit_impacts(x, v, rest, bonded, rows_a)

    def forces(x, v, out):
        return accelerations(x, v, *args, out)

    return start, forces, plastic


def _springs(model: Model, plastic: np.ndarray):
    """(stiffness, damping) of each Newton spring: a crush law's spring is an applied force,
    so its Newton spring keeps the damper alone."""
    return np.where(plastic, 0.0, model.stiffness), np.asarray(model.damping, dtype=float)


def build(model: Model, config: NewtonSettings):
    """(model, solver, state, after, control, contacts) of the run: the particles, springs
    and, for the native wall, the plane and its contact with the front particle; Warp's
    messages on stderr (benchmarks/bench_engines.py steps it bare)."""
    _, newton = _import()
    _unsupported(model, config)
    native = _native_wall(model, config)
    x0, v0 = initial_state(model)
    m = parameters(model)[0]
    kw = float(model.wall_stiffness)
    ke, kd = _springs(model, plastic_segments(model))
    with contextlib.redirect_stdout(sys.stderr):  # Warp prints its kernels' compile times
        builder = newton.ModelBuilder(up_axis=newton.Axis.Z, gravity=(0.0, 0.0, 0.0))
        for i, mass in enumerate(m):
            builder.add_particle((0.0, 0.0, float(x0[i])), (0.0, 0.0, float(v0[i])), float(mass), radius=0.0)
        for i in range(model.n - 1):
            builder.add_spring(i, i + 1, float(ke[i]), float(kd[i]), 0.0)
        if native:
            # Shapes add mass from their density: 0. The contact takes the mean of the
            # shape's and the model's ke, kd, kf, mu: both set.
            builder.add_ground_plane(cfg=newton.ModelBuilder.ShapeConfig(ke=kw, kd=0.0, kf=0.0, mu=0.0, ka=0.0,
                                                                         density=0.0))
        sim = builder.finalize(device="cpu")
        sim.soft_contact_ke, sim.soft_contact_kd, sim.soft_contact_kf, sim.soft_contact_mu = kw, 0.0, 0.0, 0.0
        sim.particle_grid = None  # no particle-particle contact (radius 0 besides)
        solver = newton.solvers.SolverSemiImplicit(sim)
        state, after, control = sim.state(), sim.state(), sim.control()
        contacts = None
        if native:
            # A fixed plane: the contacts collided once, at the start; the force kernel takes each
            # step's penetration. Their gap, half the first segment beyond the front, keeps the
            # front particle's pair alone: the model's wall meets the front mass only, and
            # Newton's plane would push any particle that reaches it (seed-plastic's second mass
            # does, by 4.4e-5 m, which moved its crush by 2 mm).
            reach = 0.5 * model.rest_lengths[0] if model.n > 1 else 1.0
            pipeline = newton.CollisionPipeline(sim, soft_contact_gap=float(model.gap + reach))
            contacts = pipeline.contacts()
            pipeline.collide(state, contacts)
            pairs = contacts.soft_contact_particle.numpy()[:int(contacts.soft_contact_count.numpy()[0])]
            if list(pairs) != [0]:
                raise RuntimeError(f"Newton collided particles {list(pairs)} with the wall, expected the front's alone")
    return sim, solver, state, after, control, contacts


def run(model: Model, config: NewtonSettings) -> Trajectory:
    """Simulate `model` with fixed steps of model.step s, every step recorded."""
    warp, newton = _import()
    _unsupported(model, config)
    if cold(cache_dir()):
        sys.stderr.write(f"newton: Warp compiles its CPU kernels into {cache_dir()} (once, 10 to 50 s)\n")
    if config.solver == "featherstone":
        return _trajectory(model, config, *newton_featherstone.run(warp, newton, model))
    native = _native_wall(model, config)
    dt, steps = model.step, model.n_steps
    m = parameters(model)[0]
    kw = float(model.wall_stiffness)
    start, forces, _ = _applied_forces(model, native)
    _, solver, state, after, control, contacts = build(model, config)
    with contextlib.redirect_stdout(sys.stderr):
        Q, Vd = np.empty((steps + 2, len(m))), np.empty((steps + 2, len(m)))
        force = np.zeros(steps + 1)
        applied, xs, vs = np.zeros(len(m)), np.empty(len(m)), np.empty(len(m))
        kw32, zero32 = np.float32(kw), np.float32(0.0)
        for j in range(steps + 2):
            q, qd = state.particle_q.numpy(), state.particle_qd.numpy()  # views of the CPU arrays
            xs[:], vs[:] = q[:, 2], qd[:, 2]
            Q[j], Vd[j] = xs, vs
            if j == steps + 1:
                break
            start(xs, vs)
            wall = forces(xs, vs, applied)
            state.clear_forces()
            f = state.particle_f.numpy()
            f[:, 2] = applied  # float32, as Newton adds each force
            force[j] = float(kw32 * max(zero32, -q[0, 2])) if native else wall
            solver.step(state, after, control, contacts, dt)
            state, after = after, state
    return _trajectory(model, config, Q[:-1], Vd[:-1], np.diff(Vd, axis=0) / dt, force)


def _trajectory(model: Model, config: NewtonSettings, X, V, A, force) -> Trajectory:
    """The run's Trajectory from its bodies' (particles') X, V, A and its wall force."""
    n, native = model.n, _native_wall(model, config)
    featherstone = config.solver == "featherstone"
    occupant = {} if model.occupant is None else {"occupant_x": X[:, n], "occupant_v": V[:, n],
                                                  "occupant_a": A[:, n]}
    solver = ({"solver": "SolverFeatherstone", "joints": "prismatic along +Z: the front's to the world, each next "
               "body's to the one in front at the rest length, with the segment's stiffness and damping",
               "mass_matrix": "built once (constant for prismatic joints along one axis)"}
              if featherstone else {"solver": "SolverSemiImplicit"})
    contact = (newton_featherstone.CONTACT if featherstone else
               "particle - ground plane soft contact, ke = k_w (model and shape), kd, kf, mu 0; the front particle's "
               "pair alone, collided once" if native else "none: the wall a force from the step's start")
    return Trajectory(t=np.arange(model.n_steps + 1) * model.step, x=X[:, :n], v=V[:, :n], a=A[:, :n],
                      wall_force=force, **occupant, engine="newton",
                      variant=next(name for name, c in VARIANTS.items() if c == config),
                      versions={"newton": version("newton"), "warp-lang": version("warp-lang")},
                      settings={**solver, "dt": model.step, "steps": model.n_steps, "precision": "float32",
                                "device": "cpu", "axis": "+Z (the ground plane z = 0 is the wall)",
                                "contact": contact, "wall": model.wall_contact.describe(),
                                "applied forces": "the reference's compiled forces from the float32 state: "
                                                  + ("" if native else "the wall, ")
                                                  + "stack-up, crush laws' held forces, belt",
                                "kernel_cache": str(cache_dir())})


@njit(cache=True)
def float32_steps(x, v, dt, n_steps, inv_mass, ke, kd, rest, native, kw, ones, k, k_held, zeros, rest64, kw_a, cw_a,
                  bonded, crush, belt, contact, impacts, X, V, W):
    """Newton's SolverSemiImplicit on the chain in float32 (x, v, dt, inv_mass, ke, kd, rest,
    kw: float32), filling X, V and W. Per step: the applied forces (the run's: the reference's
    compiled forces in float64 on the widened state, sets and impacts committed first) start
    each particle's force, rounded to float32; then each spring (i, i + 1) in order, as
    Newton's eval_spring: l = |x_i - x_i+1|, dir = (x_i - x_i+1) (1 / l),
    f_s = dir (ke (l - rest) + kd (dir (v_i - v_i+1))), f_i -= f_s, f_i+1 += f_s; the
    plane's contact on particle 0, f_0 -= x_0 k_w while x_0 < 0 (native); then
    v += (f inv_mass) dt, x += v dt."""
    n = x.shape[0]
    f = np.empty(n, dtype=np.float32)
    xs, vs, applied = np.empty(n), np.empty(n), np.empty(n)
    zero = np.float32(0.0)
    one = np.float32(1.0)
    for j in range(n_steps + 1):
        X[j] = x
        V[j] = v
        for i in range(n):
            xs[i] = x[i]
            vs[i] = v[i]
        commit(xs, k, rest64, crush)
        if impacts:
            commit_impacts(xs, vs, rest64, bonded, contact)
        wall = accelerations(xs, vs, ones, k_held, zeros, rest64, kw_a, cw_a, bonded, crush, belt, contact, applied)
        for i in range(n):
            f[i] = np.float32(applied[i])
        for i in range(rest.shape[0]):
            xij = x[i] - x[i + 1]
            vij = v[i] - v[i + 1]
            length = abs(xij)
            direction = xij * (one / length)
            fs = direction * (ke[i] * (length - rest[i]) + kd[i] * (direction * vij))
            f[i] -= fs
            f[i + 1] += fs
        if native:
            wall = 0.0
            if x[0] < zero:
                contact_force = x[0] * kw
                f[0] -= contact_force
                wall = -float(contact_force)
        W[j] = wall
        if j < n_steps:
            for i in range(n):
                v[i] = v[i] + (f[i] * inv_mass[i]) * dt
                x[i] = x[i] + v[i] * dt


def float32_prediction(model: Model, config: NewtonSettings = VARIANTS[""]) -> dict[str, float | None]:
    """The metrics of float32_reproduction."""
    return compute(model, float32_reproduction(model, config))


def float32_reproduction(model: Model, config: NewtonSettings = VARIANTS[""]) -> Trajectory:
    """Newton's loop repeated in float32 (float32_steps) with the run's applied forces: the
    reference's model, rounded as Newton rounds it."""
    native = _native_wall(model, config)
    x0, v0 = initial_state(model)
    params = parameters(model)
    m, k, c, rest64, kw, cw, bonded, crush, belt, rows = params
    plastic, args = applied_arguments(model, params, native)
    ke, kd = _springs(model, plastic)
    f32 = np.float32
    x, v = x0.astype(f32), v0.astype(f32)
    rest = np.abs(x[:model.n - 1] - x[1:model.n])  # add_spring's, from the float32 positions
    inv_mass = f32(1.0) / m.astype(f32)
    steps = model.n_steps
    X, V = (np.empty((steps + 2, len(m)), dtype=f32) for _ in range(2))  # one step past the end, as the run
    W = np.empty(steps + 2)
    ones, k_held, *rest_of = args  # float32_steps takes k (the commits') between them
    float32_steps(x, v, f32(model.step), steps + 1, inv_mass, ke.astype(f32), kd.astype(f32), rest, native, f32(kw),
                  ones, k, k_held, *rest_of, has_impacts(rows), X, V, W)
    return newton_featherstone.repeat_trajectory(model, X, V, W, "newton-model")


def _exact_prediction(model: Model) -> dict[str, float | None]:
    return float32_prediction(model, VARIANTS["exact"])


def _exact_reproduction(model: Model) -> Trajectory:
    return float32_reproduction(model, VARIANTS["exact"])


def _cause(model: Model, comparison: dict, settings: dict) -> tuple[str, str]:
    return ("Newton computes in float32: its positions round at every step.",
            f"|x| up to {model.length:g} m takes increments v dt of about {model.speed * model.step:.2g} m a step, each "
            f"rounded to one float32 ulp ({EPS32 * model.length:.2g} m at the rear). "
            + float32_said(comparison, settings, "+.4g"))


# The float32 loop (float32_steps) repeats Newton's to the bit on every preset and on
# scenarios/unequal-gap.toml (measured: every metric equal), so its factor is 1; a compiler
# that rounds Warp's kernels otherwise (a fused multiply-add) moves a metric by float32 ulps,
# 6e-8 relative, inside the 1e-6 every tolerance has.
FLOAT32 = "Newton rounds to float32: its loop repeated in float32 with the reference's forces, to rounding"
FEATHERSTONE = ("Newton's reduced coordinates round to float32: the joints' loop repeated in float32 with the "
                "reference's forces, in its kernels' order, to rounding")
ENGINE = Engine(
    "newton",
    (Variant("", 1, Basis(MECHANISM, FLOAT32, float32_prediction, 1.0, label="float32",
                          reproduce=float32_reproduction), _cause, study=False, taught=True),
     Variant("exact", 1, Basis(MECHANISM, FLOAT32 + " (the wall a force from the step's start)", _exact_prediction,
                               1.0, label="float32", reproduce=_exact_reproduction), _cause, study=False),
     Variant("featherstone", 1, Basis(MECHANISM, FEATHERSTONE, newton_featherstone.float32_prediction, 1.0,
                                     label="float32, reduced coordinates",
                                     reproduce=newton_featherstone.float32_reproduction),
             newton_featherstone.cause, study=False)),
    settings, run, lambda name: "" if name == "native" else name)
