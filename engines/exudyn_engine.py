"""The model in Exudyn: one Node1D + ObjectMass1D per mass, coordinate spring-dampers
between neighbours, and the wall as a limit stop on the front mass's coordinate.

Another wall law (reference.contact), and a damped wall, are a coordinate spring-damper
whose force is a symbolic user function of the law (evaluated in C++); so is each
segment's stack-up contact, one more connector between the two masses.

Exudyn's coordinates are displacements from the reference (rest) positions, so a spring
offset of 0 means rest length = initial spacing, and the front mass meets the wall when its
displacement reaches -gap: the limit stop's lower bound.
"""

from __future__ import annotations

import contextlib
import dataclasses
import io
import sys
from dataclasses import dataclass
from typing import Any

import numpy as np

from crashval.reference import Model, Trajectory, compute, solve, staggered_start
from crashval.reference.contact import DISSIPATIVE, KELVIN_VOIGT, ContactLaw
from crashval.reference.crush import commit, pack, sets
from crashval.reference.integrators import ATOL_PER_RTOL, DEFAULT_RTOL, checked_rtol
from crashval.reference.integrators.forces import (
    DAMPING,
    FACTOR,
    FLOOR,
    MIN_FRACTION,
    OPEN,
    PAIR,
    STACK,
    WALL,
    accelerations,
    commit_impacts,
    contact_rows,
    parameters,
    start_impact,
)
from crashval.reference.metrics import wall_force

from .base import (
    ANOTHER_METHOD,
    DISCRETISATION,
    DISSIPATIVE_METHOD,
    MECHANISM,
    Basis,
    Engine,
    Variant,
    another_method,
    minus,
    richardson,
    said,
)
from .grid import on_grid
from .quiet import quiet

# Exudyn solver names accepted as variants (lower case) -> exudyn.DynamicSolverType name.
SOLVERS = {s.lower(): s for s in ("VelocityVerlet", "ExplicitEuler", "ExplicitMidpoint", "RK33", "RK44",
                                  "RK67", "GeneralizedAlpha", "TrapezoidalIndex2")}
DEFAULT_SOLVER = "velocityverlet"
# Exudyn's error-controlled solvers, run with timeIntegration.automaticStepSize; a variant
# dopri5-rtolR (ode23-rtolR) sets relativeTolerance R, absoluteTolerance 1e-3 R (as the
# reference's pairs, reference.integrators.ATOL_PER_RTOL).
AUTOMATIC = {"dopri5": "DOPRI5", "ode23": "ODE23"}
# Variant `se-start`: VelocityVerlet started from the velocity that puts it on semi-implicit
# Euler's staggered grid (reference.staggered_start), so its positions are the reference's
# exactly even when a_0 != 0. It tests that Exudyn's model is the reference's model, apart
# from the method; it is a verification device, not a physical initial condition.
SE_START = "se-start"


@dataclass(frozen=True)
class ExudynSettings:
    """solver: a key of SOLVERS or AUTOMATIC (with rtol); start: "state" (the scenario's initial velocities) or
    "staggered" (see SE_START); discontinuous_iterations: contact-switch iterations per step
    (1 for ExplicitEuler, 2 otherwise: the wrong value costs newtons of peak force)."""

    solver: str = DEFAULT_SOLVER
    start: str = "state"
    discontinuous_iterations: int | None = None
    rtol: float | None = None  # an AUTOMATIC solver's relativeTolerance

    @property
    def iterations(self) -> int:
        if self.discontinuous_iterations is not None:
            return self.discontinuous_iterations
        return 1 if self.solver == "expliciteuler" else 2


def settings(variant: str) -> ExudynSettings:
    """Settings of run `exudyn` (""), `exudyn:SOLVER`, `exudyn:dopri5[-rtolR]`,
    `exudyn:ode23[-rtolR]` or `exudyn:se-start`."""
    if variant == SE_START:
        return ExudynSettings(start="staggered")
    automatic, _, tolerance = variant.partition("-rtol")
    if automatic in AUTOMATIC:
        try:
            rtol = float(tolerance) if tolerance else DEFAULT_RTOL
        except ValueError:
            rtol = float("nan")  # refused below, as any rtol outside the range
        return ExudynSettings(solver=automatic, rtol=checked_rtol(rtol, f"Exudyn's {AUTOMATIC[automatic]}"))
    solver = variant or DEFAULT_SOLVER
    if solver not in SOLVERS:
        raise ValueError(f"unknown Exudyn solver {variant!r}; allowed: {', '.join(SOLVERS)}, {SE_START}")
    return ExudynSettings(solver=solver)


@dataclass
class _System:
    """The items of one run's system: what the sensors and the read-out refer to. `keep`
    holds what must stay referenced while the system lives (the container, the symbolic
    user functions)."""

    mbs: Any
    nodes: list
    wall: int
    occupant_node: int | None
    plastic: Any
    x0: np.ndarray
    keep: list


def build(model: Model, config: ExudynSettings) -> _System:
    """The run's Exudyn system (nodes, masses, springs, wall, belt, crush laws), no sensors."""
    import exudyn as exu
    from exudyn import itemInterface as ii

    if config.start == "staggered" and model.occupant is not None:
        raise NotImplementedError("the staggered start is for the chain alone (no occupant)")
    sc = exu.SystemContainer()  # must stay referenced while mbs lives
    mbs = sc.AddSystem()
    x0, v0 = model.x0, (staggered_start(model) if config.start == "staggered" else model.v0)
    nodes = [mbs.AddNode(ii.Node1D(referenceCoordinates=[x0[i]], initialCoordinates=[0.0],
                                   initialVelocities=[v0[i]])) for i in range(model.n)]
    for node, m in zip(nodes, model.masses):
        mbs.AddObject(ii.ObjectMass1D(nodeNumber=node, mass=m))
    markers = [mbs.AddMarker(ii.MarkerNodeCoordinate(nodeNumber=node, coordinate=0)) for node in nodes]
    springs = [mbs.AddObject(ii.ObjectConnectorCoordinateSpringDamper(
        markerNumbers=[markers[i], markers[i + 1]], stiffness=k, damping=c, offset=0.0))
        for i, (k, c) in enumerate(zip(model.stiffness, model.damping))]
    handles = []  # symbolic user functions: each must stay referenced while the system lives
    plastic = _Plastic(model, mbs, springs) if model.has_crush else None
    impacts = _Impacts(model, staggered=config.start == "staggered", located=config.rtol is not None)
    commits = [part.commit for part in (plastic, impacts) if part]
    if commits:
        mbs.SetPreStepUserFunction(commits[0] if len(commits) == 1 else lambda mbs, t: all(c(mbs, t) for c in commits))
    ground = mbs.AddNode(ii.NodePointGround(referenceCoordinates=[0.0, 0.0, 0.0]))
    ground_marker = mbs.AddMarker(ii.MarkerNodeCoordinate(nodeNumber=ground, coordinate=0))
    law = model.wall_contact
    if law.law != KELVIN_VOIGT and not model.wall_bonded:
        wall = mbs.AddObject(ii.ObjectConnectorCoordinateSpringDamper(
            markerNumbers=[ground_marker, markers[0]], stiffness=0.0, damping=0.0, offset=0.0))
        handles.append(_symbolic(mbs, wall, _law_force(law, model.gap, impacts.chi(WALL))))
    elif model.wall_damping or config.rtol is not None:
        # Exudyn's limit stop is k (q - s) + d v in contact (its documented law), so its
        # damper pulls the mass back as it leaves; the model's wall never pulls. A damped
        # wall is therefore a symbolic user function (evaluated in C++) with the clamped law.
        # So is the wall of an automatic step size: the stop's contact state is data, set
        # between steps, so a step across the touch ran with the state of its start, a kink
        # its error estimate cannot see (seed, DOPRI5 at rtol 1e-6: peak force +0.4 %).
        wall = mbs.AddObject(ii.ObjectConnectorCoordinateSpringDamper(
            markerNumbers=[ground_marker, markers[0]], stiffness=model.wall_stiffness,
            damping=model.wall_damping, offset=0.0))
        handles.append(_symbolic(mbs, wall, _one_sided(model.wall_stiffness, model.wall_damping, model.gap)))
    else:
        data = mbs.AddNode(ii.NodeGenericData(numberOfDataCoordinates=3, initialCoordinates=[0.0, 0.0, 0.0]))
        # The stop acts on (front displacement - ground) below -gap: penetration = -gap - u_front.
        wall = mbs.AddObject(ii.ObjectConnectorCoordinateSpringDamperExt(
            markerNumbers=[ground_marker, markers[0]], nodeNumber=data, stiffness=0.0, damping=0.0,
            useLimitStops=True, limitStopsLower=-model.gap, limitStopsUpper=1e10,
            limitStopsStiffness=model.wall_stiffness, limitStopsDamping=0.0))

    stack = model.stackup_contact
    for i, lmin in enumerate(model.min_lengths if model.min_length is not None else ()):
        # the stack-up contacts: e = l_min - (l_i + u) > 0
        connector = mbs.AddObject(ii.ObjectConnectorCoordinateSpringDamper(
            markerNumbers=[markers[i], markers[i + 1]], stiffness=0.0, damping=0.0, offset=0.0))
        handles.append(_symbolic(mbs, connector, _law_force(stack, model.rest_lengths[i] - lmin, impacts.chi(PAIR + i))))

    occupant = model.occupant
    if occupant is not None:  # one more Node1D at its anchor; the belt a limit stop past the slack
        j = occupant.anchor
        occ_node = mbs.AddNode(ii.Node1D(referenceCoordinates=[x0[j]], initialCoordinates=[0.0],
                                         initialVelocities=[v0[j]]))
        mbs.AddObject(ii.ObjectMass1D(nodeNumber=occ_node, mass=occupant.mass))
        occ_marker = mbs.AddMarker(ii.MarkerNodeCoordinate(nodeNumber=occ_node, coordinate=0))
        if occupant.damping or config.rtol is not None:  # held at >= 0: the limit-stop damper would push
            belt = mbs.AddObject(ii.ObjectConnectorCoordinateSpringDamper(
                markerNumbers=[markers[j], occ_marker], stiffness=occupant.stiffness, damping=occupant.damping,
                offset=0.0))
            handles.append(_symbolic(mbs, belt, _one_sided(occupant.stiffness, occupant.damping, occupant.slack)))
        else:
            belt_data = mbs.AddNode(ii.NodeGenericData(numberOfDataCoordinates=3, initialCoordinates=[0.0, 0.0, 0.0]))
            mbs.AddObject(ii.ObjectConnectorCoordinateSpringDamperExt(
                markerNumbers=[markers[j], occ_marker], nodeNumber=belt_data, stiffness=0.0, damping=0.0,
                useLimitStops=True, limitStopsLower=-occupant.slack, limitStopsUpper=1e10,
                limitStopsStiffness=occupant.stiffness, limitStopsDamping=0.0))
    return _System(mbs, nodes, wall, occ_node if occupant is not None else None, plastic, x0, [sc, handles])


def simulation_settings(model: Model, config: ExudynSettings):
    """(SimulationSettings, solver type) of the run: fixed steps of model.step, no files."""
    import exudyn as exu

    s = exu.SimulationSettings()
    ti = s.timeIntegration
    ti.numberOfSteps = model.n_steps
    ti.endTime = model.end_time
    ti.verboseMode = 0
    ti.adaptiveStep = False
    ti.automaticStepSize = config.rtol is not None
    ti.discontinuous.useRecommendedStepSize = False
    ti.discontinuous.maxIterations = config.iterations
    s.solution.file.write = False  # else solution/coordinatesSolution.txt lands in the cwd
    s.solution.sensors.writePeriod = model.step  # the default, 0.01 s, misses the peak
    s.show.statistics = False
    s.show.computationTime = False
    if config.rtol is not None:
        # numberOfSteps caps the step at endTime / numberOfSteps: 1 leaves it to the controller.
        # The sensors then record each step's end (no dense output): see grid.on_grid.
        ti.numberOfSteps = 1
        ti.relativeTolerance = config.rtol
        ti.absoluteTolerance = ATOL_PER_RTOL * config.rtol
        return s, getattr(exu.DynamicSolverType, AUTOMATIC[config.solver])
    return s, getattr(exu.DynamicSolverType, SOLVERS[config.solver])


def run(model: Model, config: ExudynSettings) -> Trajectory:
    """Simulate `model` with fixed steps of model.step s, every step recorded."""
    import exudyn as exu
    from exudyn import itemInterface as ii

    system = build(model, config)
    mbs, nodes, wall, occ_node, plastic, x0 = (system.mbs, system.nodes, system.wall, system.occupant_node,
                                               system.plastic, system.x0)
    occupant = model.occupant

    def sensor(**kw):
        return mbs.AddSensor(ii.SensorNode(storeInternal=True, writeToFile=False, **kw))

    out = exu.OutputVariableType
    s_x = [sensor(nodeNumber=node, outputVariableType=out.Coordinates) for node in nodes]
    s_v = [sensor(nodeNumber=node, outputVariableType=out.Coordinates_t) for node in nodes]
    s_a = [sensor(nodeNumber=node, outputVariableType=out.Coordinates_tt) for node in nodes]
    s_f = mbs.AddSensor(ii.SensorObject(objectNumber=wall, outputVariableType=out.Force,
                                        storeInternal=True, writeToFile=False))
    s_o = [sensor(nodeNumber=occ_node, outputVariableType=kind)
           for kind in (out.Coordinates, out.Coordinates_t, out.Coordinates_tt)] if occupant is not None else []
    mbs.Assemble()

    steps = model.n_steps
    s, solver_type = simulation_settings(model, config)
    # Exudyn prints through Python's sys.stdout ("WARNING: VelocityVerlet: still under
    # development", every run): kept off the caller's output, and said only with a run that fails.
    printed = io.StringIO()
    solver = exu.MainSolverExplicit() if config.rtol is not None else None  # its counts are the run's
    try:
        with quiet(), contextlib.redirect_stdout(printed):
            if solver is None:
                finished = mbs.SolveDynamic(s, solverType=solver_type)
            else:
                s.timeIntegration.solverType = solver_type
                finished = solver.SolveSystem(mbs, s)
    except Exception:
        sys.stderr.write(printed.getvalue())
        raise
    if not finished:
        words = " ".join(printed.getvalue().split())
        raise RuntimeError(f"Exudyn SolveDynamic ({config.solver}) did not finish"
                           + (f"; it printed: {words[-1000:]}" if words else ""))

    def stored(sensors):
        return np.column_stack([mbs.GetSensorStoredData(q)[:, 1] for q in sensors])

    t = mbs.GetSensorStoredData(s_f)[:, 0]
    force = -mbs.GetSensorStoredData(s_f)[:, 1]  # Exudyn's Force is negative in compression
    x, v, a = x0 + stored(s_x), stored(s_v), stored(s_a)
    extra = {}
    if occupant is not None:
        xo, vo, ao = (mbs.GetSensorStoredData(q)[:, 1] for q in s_o)
        extra = {"occupant_x": x0[occupant.anchor] + xo, "occupant_v": vo, "occupant_a": ao}
    automatic = {}
    if solver is not None:
        t, x, v, a, force, extra = on_grid(model, t, x, v, a, extra)
        automatic = {"automaticStepSize": True, "relativeTolerance": config.rtol,
                     "absoluteTolerance": ATOL_PER_RTOL * config.rtol, "steps": solver.it.currentStepIndex,
                     "rejected_steps": solver.it.rejectedAutomaticStepSizeSteps,
                     "function_evaluations": (solver.GetNumberOfStages() - 1)
                     * (solver.it.currentStepIndex + solver.it.rejectedAutomaticStepSizeSteps),
                     "on the grid": "quintic Hermite interpolation of each step's x, v, a (no dense output); "
                                    "a and the wall force: the model's forces at the interpolated state"}
    if t.shape[0] != steps + 1:
        raise RuntimeError(f"Exudyn recorded {t.shape[0]} samples, expected {steps + 1}")
    return Trajectory(t=t, x=x, v=v, a=a, wall_force=force, **extra,
                      engine="exudyn", variant=_variant(config),
                      versions={"exudyn": exu.__version__},
                      settings={"solver": {**SOLVERS, **AUTOMATIC}[config.solver], "start": config.start,
                                "dt": model.step, "steps": steps,
                                "discontinuous.maxIterations": config.iterations,
                                "adaptiveStep": False, "automaticStepSize": False,
                                "wall": (f"ObjectConnectorCoordinateSpringDamper, symbolic springForceUserFunction "
                                         f"of the law ({model.wall_contact.describe()})"
                                         if model.wall_law != KELVIN_VOIGT else
                                         "ObjectConnectorCoordinateSpringDamper, symbolic springForceUserFunction "
                                         "max(0, k p - c v) (Exudyn's limit-stop damper pulls)"
                                         if model.wall_damping else "ObjectConnectorCoordinateSpringDamperExt limit stop"),
                                "stackup": "one ObjectConnectorCoordinateSpringDamper a segment, symbolic "
                                           f"springForceUserFunction ({model.stackup_contact.describe()})",
                                "crush": ("symbolic springForceUserFunction (held force) + PreStepUserFunction "
                                          "(commits the sets once a step)") if plastic else "none",
                                "belt": ("none" if occupant is None else "CoordinateSpringDamper, symbolic "
                                         "springForceUserFunction max(0, k e + c e') (Exudyn's limit-stop damper "
                                         "pushes)" if occupant.damping else "CoordinateSpringDamperExt limit stop "
                                         "at -slack"),
                                "messages": printed.getvalue().strip(), **automatic})


def _variant(config: ExudynSettings) -> str:
    if config.start == "staggered":
        return SE_START
    if config.rtol is not None:
        return config.solver + ("" if config.rtol == DEFAULT_RTOL else f"-rtol{config.rtol:g}")
    return "" if config.solver == DEFAULT_SOLVER else config.solver


def _symbolic(mbs, item: int, function):
    """Install `function` (written in exudyn.symbolic operations) as the item's symbolic
    springForceUserFunction: Exudyn records it once and evaluates it in C++, with no Python
    per call. The returned handle must stay referenced while the system lives."""
    from exudyn.utilities import CreateSymbolicUserFunction

    handle = CreateSymbolicUserFunction(mbs, function, "springForceUserFunction", item)
    mbs.SetObjectParameter(item, "springForceUserFunction", handle)
    return handle


def _one_sided(k: float, c: float, start: float):
    """A spring-damper that acts one way only, in Exudyn's sign: -max(0, k e + c e') with
    e = -u - start > 0, else 0 (u: the connector's displacement, e' = -its velocity). The
    damped wall is one (k_w, c_w, start = gap: e is the penetration), the damped belt
    another (k_b, c_b, start = slack: e is the extension past the slack)."""
    from exudyn import symbolic as esym

    def force(mbs, t, itemNumber, displacement, velocity, stiffness, damping, offset):
        e = -displacement - start
        return esym.IfThenElse(e > 0.0, -esym.max(0.0, k * e - c * velocity), esym.Real(0.0))
    return force


def _law_force(law: ContactLaw, start: float, chi):
    """A contact law (reference.contact) in Exudyn's sign: the penetration e = -u - start > 0
    (u the connector's displacement), its rate -u', and the force F pushing the two markers
    apart returned as -F (Exudyn's connector force > 0 pulls them together), as _one_sided.
    chi(closing): the symbolic chi of the contact's impact (_Impacts.chi)."""
    from exudyn import symbolic as esym

    code, k, n, d = (float(value) for value in law.row(1.0))

    def force(mbs, t, itemNumber, displacement, velocity, stiffness, damping, offset):
        e = -displacement - start
        spring = k * e if n == 1.0 else k * esym.pow(esym.max(e, 0.0), n)
        f = spring - d * velocity if code == 0 else spring if code == 1 else spring * (1.0 - chi(-velocity) * velocity)
        return esym.IfThenElse(e > 0.0, -esym.max(0.0, f), esym.Real(0.0))
    return force


class _Impacts:
    """Per-impact restitution (reference.contact) in Exudyn without Python per force
    evaluation: each hunt-crossley-family contact's chi is a named symbolic variable, OPEN
    while the contact is open, which a PreStepUserFunction commits once a step from the
    coordinates at its start (the reference's compiled forces.commit_impacts on the kernels'
    contact rows); until then the law takes its factor over its own closing speed, as the
    reference's evaluations inside a step do (forces.chi).

    staggered (se-start): the closing speeds are semi-implicit Euler's, (x_j - x_{j-1}) / dt,
    whose positions these are, so the commits are the reference's. located (the automatic
    step solvers, whose steps may span much of a contact): an impact that began inside the
    last step takes the closing speed at its onset on the cubic Hermite through the step's
    two ends (the reference's embedded pairs locate it as an event)."""

    def __init__(self, model: Model, staggered: bool = False, located: bool = False):
        from exudyn import symbolic as esym

        self.model, self.rows, self.x0 = model, contact_rows(model), model.x0
        self.rest = model.rest_lengths
        self.staggered, self.located = staggered, located
        self.start = None  # (t, x, v, the closing speeds' v) of the step under way
        self.trial_end = 0.0
        self.chis = {}
        if model.wall_contact.law in DISSIPATIVE and not model.wall_bonded:
            self.chis[WALL] = esym.Real("chi_w", OPEN)
        if model.stackup_contact.law in DISSIPATIVE and model.min_length is not None:
            self.chis.update({PAIR + i: esym.Real(f"chi_s{i}", OPEN) for i in range(model.n - 1)})

    def __bool__(self) -> bool:
        return bool(self.chis)

    def chi(self, row: int):
        """chi(closing): the contact's symbolic chi (s/m) at a closing speed (m/s)."""
        from exudyn import symbolic as esym

        variable, factor, floor = self.chis.get(row), float(self.rows[row, FACTOR]), float(self.rows[row, FLOOR])
        if variable is None:
            return lambda closing: esym.Real(0.0)
        return lambda closing: esym.IfThenElse(variable >= 0.0, variable, factor / esym.max(closing, floor))

    def _gaps(self, x, v):
        """Each row's (penetration m, closing rate m/s): the wall's, then each segment's."""
        pen = np.concatenate(([-x[0]], self.rows[STACK, MIN_FRACTION] * self.rest - np.diff(x)))
        return pen, np.concatenate(([-v[0]], v[:-1] - v[1:]))

    def commit(self, mbs, t) -> bool:
        """Exudyn calls this before each trial step with t its end and the state at its start:
        a state not seen before is a new step's start, at the end time of the trial before it."""
        n = self.model.n
        x = self.x0 + np.asarray(mbs.systemData.GetODE2Coordinates()[:n])
        v = np.asarray(mbs.systemData.GetODE2Coordinates_t()[:n])
        if self.start is None:
            self.start = (0.0, x, v, self.model.v0)
        elif not (np.array_equal(x, self.start[1]) and np.array_equal(v, self.start[2])):
            t0, x0, v0, closing0 = self.start
            closing = (x - x0) / self.model.step if self.staggered else v
            if self.located:
                self._locate(self.trial_end - t0, *self._gaps(x0, v0), *self._gaps(x, v))
            self.start = (self.trial_end, x, v, closing)
        self.trial_end = t
        commit_impacts(x, self.start[3], self.rest, False, self.rows)
        for row, variable in self.chis.items():
            variable.SetValue(float(self.rows[row, DAMPING]))
        return True

    def _locate(self, h, p0, r0, p1, r1):
        """start_impact for each open contact that began inside a step of h s: its closing speed
        at the root of the cubic Hermite through (p0, r0) and (p1, r1)."""
        from scipy.interpolate import CubicHermiteSpline  # here: scipy.interpolate costs every command 0.4 s to import
        from scipy.optimize import brentq

        for j, row in enumerate((WALL, *range(PAIR, PAIR + len(self.rest)))):
            if row not in self.chis or self.rows[row, DAMPING] >= 0.0 or not p0[j] <= 0.0 < p1[j]:
                continue
            cubic = CubicHermiteSpline([0.0, h], [p0[j], p1[j]], [r0[j], r1[j]])
            onset = brentq(cubic, 0.0, h, xtol=1e-15 * h + 1e-300)
            start_impact(self.rows[row], float(cubic.derivative()(onset)))


def _curve(points, x):
    """The symbolic piecewise-linear curve through (0, 0) and `points` at x, extrapolated
    along its last segment (reference.crush.curve_force)."""
    from exudyn import symbolic as esym

    pts = [(0.0, 0.0)] + list(points)
    (d0, f0), (d1, f1) = pts[-2], pts[-1]
    expr = f0 + (f1 - f0) / (d1 - d0) * (x - d0)
    for (d0, f0), (d1, f1) in reversed(list(zip(pts[:-2], pts[1:-1]))):
        expr = esym.IfThenElse(x < d1, f0 + (f1 - f0) / (d1 - d0) * (x - d0), expr)
    return expr


class _Plastic:
    """Elastic-plastic springs in Exudyn without Python per force evaluation: each plastic
    segment's held force (reference.crush) is a symbolic user function of its deflection
    and of its permanent set, a named symbolic variable; a PreStepUserFunction commits the
    sets once a step from the coordinates at its start (the reference's compiled
    crush.commit) and writes the variables, as the reference's integrators do. The cost is
    measured in benchmarks/bench_engines.py."""

    def __init__(self, model: Model, mbs, springs: list[int]):
        from exudyn import symbolic as esym

        self.model, self.commit_sets = model, commit
        self.crush = pack(model.crush, model.n - 1)
        self.k, self.rest, self.x0 = np.asarray(model.stiffness, float), model.rest_lengths, model.x0
        # One named symbolic Real per plastic segment: exudyn 1.13.6's symbolic Vector
        # corrupts the heap from about 8 components (free(): invalid pointer, measured).
        self.sets = {i: esym.Real(f"p{i}", 0.0) for i, law in enumerate(model.crush) if law is not None}
        self.handles = [_symbolic(mbs, springs[i], self._force(i)) for i in self.sets]

    def _force(self, i: int):
        from exudyn import symbolic as esym

        law, k, sets = self.model.crush[i], float(self.k[i]), self.sets

        def force(mbs, t, itemNumber, displacement, velocity, stiffness, damping, offset):
            d, p = -displacement, sets[i]
            held = k * (d - p)  # the elastic trial, held to the curves as in crush.held_force
            held = esym.IfThenElse(d > 0.0, esym.min(held, _curve(law.compression, d)), held)
            if law.tension:
                held = esym.IfThenElse(held < 0.0, esym.max(held, -_curve(law.tension, p - d)), held)
            return -held + damping * velocity  # Exudyn's f_SD > 0 pulls, as a stretch
        return force

    def commit(self, mbs, t) -> bool:
        x = self.x0 + mbs.systemData.GetODE2Coordinates()[:self.model.n]
        self.commit_sets(x, self.k, self.rest, self.crush)
        p = sets(self.crush)
        for i, variable in self.sets.items():
            variable.SetValue(float(p[i]))
        return True


def _force_at_samples(model: Model, traj: Trajectory, v_onset: np.ndarray | None = None) -> Trajectory:
    """`traj` with its wall force evaluated at its own sampled (x, v), as Exudyn's Force
    sensor does. Exudyn's step uses the half-step velocity, its sample the full-step one:
    with a wall damper the two differ by c_w dt/2 a_0 (without one they are equal). A
    restitution law's v_i is the closing speed it committed (_Impacts): `v_onset`'s where
    given (the staggered grid's, semi-implicit Euler's velocities), else the samples'."""
    if not model.wall_contact.dissipates:
        return traj
    onset = None if v_onset is None else v_onset[:, 0]
    return dataclasses.replace(traj, wall_force=wall_force(model, traj.x[:, 0], traj.v[:, 0], onset))


def _half_step_verlet_run(model: Model) -> Trajectory:
    """The reference's half-step velocity Verlet, sampled as Exudyn samples."""
    return _force_at_samples(model, solve(model, "velocity-verlet-half-step"))


def _half_step_verlet(model: Model) -> dict[str, float | None]:
    return compute(model, _half_step_verlet_run(model))


def _half_step_velocities(model: Model) -> dict[str, float | None]:
    return compute(model, _half_step_velocities_run(model))


def _half_step_velocities_run(model: Model) -> Trajectory:
    """Semi-implicit Euler's positions with velocity Verlet's velocities: v + dt/2 a, and at
    t = 0 the staggered start itself; sampled as Exudyn samples."""
    traj = solve(model)
    v = traj.v + model.step / 2 * traj.a
    v[0] = staggered_start(model)
    # Exudyn's acceleration at t = 0 is the forces' at that staggered start (its dampers see
    # v[0]), not at v0: a difference only a front-moving start shows (seed-front, a_0 != 0).
    a = traj.a.copy()
    accelerations(model.x0, v[0], *parameters(model), a[0])
    # Its impacts commit semi-implicit Euler's closing speeds (_Impacts, staggered), whose
    # positions these are: on the two-mass Hunt-Crossley case the samples' own moved v_i,
    # the peak force by 0.037 kN of its -0.33 kN difference (1.7e-5 of its scale, 2236 kN).
    return _force_at_samples(model, dataclasses.replace(traj, v=v, a=a), traj.v)


def _velocity_verlet(model: Model, comparison: dict, settings: dict) -> tuple[str, str]:
    f, ke, bal = (comparison[k] for k in ("peak_contact_force_kN", "final_kinetic_energy_kJ",
                                          "energy_balance_error_pct"))
    positions = ("Started on the reference's staggered grid, its positions are the reference's: "
                 if settings.get("start") == "staggered" else "Its positions are the reference's when a_0 = 0; here ")
    return ("velocity Verlet samples velocities half a step from semi-implicit Euler.",
            f"Final kinetic energy {said(minus(ke.value, ke.reference), '+.4g', 1e3)} J (predicted "
            f"{said(minus(ke.predicted, ke.reference), '+.4g', 1e3)} J, from v + dt/2 a); energy balance error "
            f"{said(bal.value, '.3g')} % against the reference's {said(bal.reference, '.3g')} % (velocity Verlet's "
            f"energy error is second order without dampers). {positions}peak force differs by "
            f"{said(f.rel_diff, '.1e')} (relative).")


def _forward_euler(model: Model, comparison: dict, settings: dict) -> tuple[str, str]:
    f, bal = comparison["peak_contact_force_kN"], comparison["energy_balance_error_pct"]
    return ("forward Euler gains energy on an undamped oscillator at any step.",
            f"Its energy balance error is {said(bal.value, '.3g')} % (reference {said(bal.reference, '.3g')} %), and "
            f"its peak force {said(minus(f.value, f.reference), '+.4g')} kN.")


ORDERS = {"velocityverlet": 1, "expliciteuler": 1, "explicitmidpoint": 2, "rk33": 3, "rk44": 4, "rk67": 6,
          "generalizedalpha": 2, "trapezoidalindex2": 2}  # nominal; VelocityVerlet first order with dampers
# A step across an unlocated kink: Exudyn's controller sees the wall and the belt only through
# its error estimate. The reference's own pairs without location (tests/test_adaptive) land
# 6.9-57 rtol from the exact peak force on the seed, so these variants are held to 100 rtol.
KINK_FACTOR = 100.0
AUTOMATIC_BASIS = Basis(DISCRETISATION, "another method for the same continuous model under Exudyn's error control, "
                        "its contact kinks not located: may differ by the reference's own discretisation error "
                        f"(Richardson estimate from dt and dt/2), x2, and by {KINK_FACTOR:g} x its relativeTolerance",
                        richardson, 2.0, lambda settings: KINK_FACTOR * settings["relativeTolerance"],
                        closer=None)  # its kinks not located: its own error is its control's (the band)


def _automatic(model: Model, comparison: dict, settings: dict) -> tuple[str, str]:
    f = comparison["peak_contact_force_kN"]
    return (f"Exudyn's {settings['solver']} chose its own steps (relativeTolerance {settings['relativeTolerance']:g}).",
            f"{settings['steps']} steps, {settings['rejected_steps']} rejected, {settings['function_evaluations']} "
            f"evaluations; the wall's and the belt's kinks are not located, and its step ends are put on the grid "
            f"by quintic Hermite interpolation: peak force {said(minus(f.value, f.reference), '+.4g')} kN "
            f"({said(f.rel_diff, '+.3g', 100)} %) from the reference.")


STUDIED = ("velocityverlet", "expliciteuler", "rk44", "generalizedalpha", "trapezoidalindex2")

ENGINE = Engine(
    "exudyn",
    (Variant("", ORDERS[DEFAULT_SOLVER], Basis(
        MECHANISM, "Exudyn's VelocityVerlet is the reference's velocity Verlet step for step (positions = "
        "semi-implicit Euler's when a_0 = 0, velocities half a step apart; its Force sensor samples a wall damper "
        "at the full-step velocity): predicted exactly by that integrator", _half_step_verlet, 1.0, label="velocity Verlet",
        reproduce=_half_step_verlet_run),
        _velocity_verlet, default=True),)
    + tuple(Variant(s, ORDERS[s], DISSIPATIVE_METHOD if s == "generalizedalpha" else ANOTHER_METHOD,
                    _forward_euler if s == "expliciteuler" else another_method,
                    study=s in STUDIED) for s in SOLVERS if s != DEFAULT_SOLVER)
    # rtols: Exudyn's ODE23 at 1e-6 takes 1.0 s on the seed (1e-8: 6.6 s), its DOPRI5 at 1e-9 1.2 s.
    + tuple(Variant(name, order, AUTOMATIC_BASIS, _automatic, study=False, rtols=rtols)
            for name, order, rtols in (("dopri5", 5, (1e-5, 1e-7, 1e-9)), ("ode23", 3, (1e-3, 1e-4, 1e-5))))
    + (Variant(SE_START, ORDERS[DEFAULT_SOLVER], Basis(
        MECHANISM, "VelocityVerlet started on semi-implicit Euler's staggered grid: the reference's positions "
        "exactly, velocities v + dt/2 a", _half_step_velocities, 1.0,
        label="velocity Verlet on the staggered grid", reproduce=_half_step_velocities_run), _velocity_verlet, study=False),),
    settings, run, lambda name: "" if name == DEFAULT_SOLVER else name.partition("-rtol")[0])
