"""Energies and crash metrics of a trajectory: one code path for every engine.

Nothing here knows which engine made the trajectory; it needs only the model's parameters.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .cfc import cfc_filter
from .contact import DISSIPATIVE, RESTING, onset_speeds
from .crush import pack, replay
from .model import STANDARD_GRAVITY, Model
from .trajectory import Trajectory

# Pinned names (an interface) -> (unit, definition shown to users).
DEFINITIONS: dict[str, tuple[str, str]] = {
    "peak_contact_force_kN": ("kN", "largest wall force on the front mass"),
    "peak_contact_force_time_s": ("s", "time of that largest wall force (the first sample that reaches it)"),
    "max_front_penetration_mm": ("mm", "largest travel of the front mass into the wall, max(-x_front); "
                                 "the seed's \"frontal crush depth\" (its Figure 5)"),
    "max_crush_mm": ("mm", "dynamic crush as a crash test measures it: largest amount by which the "
                     "wall-to-rear-mass distance falls below the undeformed length "
                     "(the rear mass's displacement when gap = 0)"),
    "max_shortening_mm": ("mm", "largest loss of front-to-rear length, max(L - (x_rear - x_front))"),
    "peak_deceleration_g": ("g", "peak wall force / total mass / 9.80665 (the seed's figure)"),
    "peak_front_deceleration_g": ("g", "largest acceleration of the front mass away from the wall / 9.80665"),
    "initial_kinetic_energy_kJ": ("kJ", "kinetic energy at t = 0"),
    "final_kinetic_energy_kJ": ("kJ", "kinetic energy at the last sample"),
    "energy_absorbed_pct": ("%", "100 (1 - KE_end / KE_0), the seed's definition: elastic energy "
                            "still stored counts as absorbed"),
    "energy_dissipated_pct": ("%", "100 x damper work / KE_0 (heat, the energy really gone)"),
    "energy_balance_error_pct": ("%", "100 x max over the run of |KE + spring PE + wall PE + damper work "
                                 "+ plastic work - KE_0| / KE_0"),
    "wall_impulse_Ns": ("N s", "integral of the wall force over time (trapezoidal rule)"),
    "final_com_velocity_m_per_s": ("m/s", "velocity of the centre of mass at the last sample "
                                   "(> 0: moving away from the wall)"),
    "permanent_crush_mm": ("mm", "front-to-rear length lost for good at the end: the sum of the springs' "
                           "permanent sets (0 for linear springs)"),
    "energy_plastic_pct": ("%", "100 x plastic work / KE_0 (energy gone into permanent crush)"),
    "rebound_velocity_m_per_s": ("m/s", "largest centre-of-mass velocity away from the wall over the run "
                                 "(0 if the car never moves back)"),
    "coefficient_of_restitution": ("-", "rebound velocity / the centre of mass's initial speed"),
    "min_segment_length_mm": ("mm", "shortest distance between neighbouring masses over the run (< 0: a pair "
                              "has passed each other; the stack-up contact acts below stackup.min_length x the "
                              "rest length); null with one mass"),
    "peak_occupant_deceleration_g": ("g", "largest deceleration of the occupant (acceleration away from "
                                     "the wall) / 9.80665; null without an occupant"),
    "occupant_travel_mm": ("mm", "largest forward travel of the occupant relative to its anchor mass; "
                           "null without an occupant"),
    "belt_peak_force_kN": ("kN", "largest belt force; null without an occupant"),
    # As crash tests report accelerations: filtered by SAE J211's channel frequency classes.
    "peak_front_deceleration_cfc60_g": ("g", "largest deceleration of the front mass after an SAE J211 "
                                        "CFC 60 filter (the class for vehicle structure accelerations)"),
    "peak_front_deceleration_cfc180_g": ("g", "the same after a CFC 180 filter"),
    "peak_rear_deceleration_cfc60_g": ("g", "largest deceleration of the rear mass (where a compartment "
                                       "accelerometer would sit) after a CFC 60 filter"),
    "peak_rear_deceleration_cfc180_g": ("g", "the same after a CFC 180 filter"),
    "olc_rear_g": ("g", "Occupant Load Criterion of the rear mass's pulse (Euro NCAP: a virtual occupant "
                   "flies free 65 mm, then is restrained uniformly over 235 mm); null where it is not "
                   "defined: a rear mass starting at rest, or a record that ends before the free flight "
                   "does (the reason is kept in the run's notes)"),
}


@dataclass(frozen=True, eq=False)
class Energies:
    """Energy histories, J, shape (N+1,): kinetic, spring (elastic, recoverable), wall
    (penalty), the cumulative damper work (trapezoidal rule on the damper power
    sum c_i (dv_i)^2, plus the belt's and the wall's dampers) and the cumulative plastic
    work (trapezoidal rule on the held force times the growth of each permanent set; 0 for
    linear springs); and those permanent
    sets, m, shape (N+1, n-1), as replayed from the positions (permanent_sets)."""

    kinetic: np.ndarray
    spring: np.ndarray
    wall: np.ndarray
    damper_work: np.ndarray
    plastic_work: np.ndarray
    sets: np.ndarray

    @property
    def total(self) -> np.ndarray:
        """KE + spring PE + wall PE + damper and plastic work, J: stays at KE_0 for an exact solution."""
        return self.kinetic + self.spring + self.wall + self.damper_work + self.plastic_work


def wall_force(model: Model, x_front: np.ndarray, v_front: np.ndarray,
               v_onset: np.ndarray | None = None) -> np.ndarray:
    """The wall's force on the front mass, N, at sampled front positions (m) and velocities
    (m/s): its law (reference.contact; k_w p - c_w v_0 for kelvin-voigt) while p = -x_0 > 0,
    held at >= 0 (the wall only pushes); a bonded wall acts for any x_0, unheld. Each
    impact's v_i is the closing speed at its first sample in contact (contact.onset_speeds),
    of `v_onset` (m/s) where given: a run that committed its impacts from other velocities
    than it samples (semi-implicit Euler's, of a run on its staggered grid)."""
    if model.wall_bonded:
        return model.wall_stiffness * -x_front - model.wall_damping * v_front
    law = model.wall_contact
    closing = -(v_front if v_onset is None else v_onset)
    onset = onset_speeds(-x_front, closing, RESTING * model.speed) if law.law in DISSIPATIVE else model.speed
    return law.force(-x_front, -v_front, onset)


def first_contact_force_ratio(traj: Trajectory) -> float:
    """The wall force at the first sample in contact over the peak wall force: Kelvin-Voigt's
    jump to c v shows here, a law that starts from zero force gives ~0 (reference.contact)."""
    w = traj.wall_force
    return float(w[int(np.argmax(w > 0))] / w.max())


def stackup_state(model: Model, x: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The stack-up contacts' penetration delta = l_min - (x_{i+1} - x_i) (m), closing rate
    (m/s) and force (N, >= 0), shape (samples, n - 1); each impact's v_i as wall_force's."""
    delta = model.min_lengths - np.diff(x, axis=1)
    rate = -np.diff(v, axis=1)
    law = model.stackup_contact
    onset = onset_speeds(delta, rate, RESTING * model.speed) if law.law in DISSIPATIVE else model.speed
    return delta, rate, law.force(delta, rate, onset)


def _work(power: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Cumulative work, J, of a power history (W) at times t (s): the trapezoidal rule."""
    return np.concatenate(([0.0], np.cumsum(0.5 * (power[1:] + power[:-1]) * np.diff(t))))


def energies(model: Model, traj: Trajectory) -> Energies:
    """Energy histories of `traj` under `model`'s parameters, J."""
    m, k, c = model.mass, np.asarray(model.stiffness), np.asarray(model.damping)
    penetration = -traj.x[:, 0] if model.wall_bonded else np.clip(-traj.x[:, 0], 0.0, None)
    work = _work((np.diff(traj.v, axis=1) ** 2) @ c, traj.t)
    sets, held = permanent_sets(model, traj)
    spring = 0.5 * (held**2) @ (1.0 / k) if model.n > 1 else np.zeros(len(traj.t))  # F^2 / 2 k_e
    plastic = np.concatenate(([0.0], np.cumsum(np.sum(0.5 * (held[1:] + held[:-1]) * np.diff(sets, axis=0), axis=1))))
    kinetic = 0.5 * (traj.v**2) @ m
    if model.occupant is not None:  # its kinetic energy, the belt's spring energy and damper work
        o = model.occupant
        kinetic = kinetic + 0.5 * o.mass * traj.occupant_v**2
        e, rate, tension = belt_state(model, traj)
        spring = spring + 0.5 * o.stiffness * np.where(e > 0, e, 0.0) ** 2
        # The damper's part of the held tension, T - k e: c e' while the belt pulls, -k e once
        # the tension is held at 0 (the spring's energy is then lost, not stored).
        work = work + _work(np.where(e > 0, (tension - o.stiffness * e) * rate, 0.0), traj.t)
    wall = model.wall_contact
    if wall.dissipates:  # the damper's part of the held wall force, F - k_w p^n
        v0 = traj.v[:, 0]
        damper = wall_force(model, traj.x[:, 0], v0) - (model.wall_stiffness * penetration if model.wall_bonded
                                                         else wall.elastic_force(penetration))
        work = work + _work(-damper * v0, traj.t)
    if model.n > 1:  # the stack-up contacts: elastic energy stored, the rest of their work lost
        delta, rate, force = stackup_state(model, traj.x, traj.v)
        law = model.stackup_contact
        spring = spring + np.sum(law.elastic_energy(delta), axis=1)
        if law.dissipates:
            work = work + _work(np.sum((force - law.elastic_force(delta)) * rate, axis=1), traj.t)
    stored = 0.5 * model.wall_stiffness * penetration**2 if model.wall_bonded else wall.elastic_energy(penetration)
    return Energies(kinetic=kinetic, spring=spring, wall=stored, damper_work=work, plastic_work=plastic, sets=sets)


def belt_state(model: Model, traj: Trajectory) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The belt's extension beyond its slack e (m), its rate (m/s) and its force (N, >= 0)."""
    o = model.occupant
    e = traj.x[:, o.anchor] - traj.occupant_x - o.slack
    rate = traj.v[:, o.anchor] - traj.occupant_v
    tension = np.where(e > 0, np.clip(o.stiffness * e + o.damping * rate, 0.0, None), 0.0)
    return e, rate, tension


def permanent_sets(model: Model, traj: Trajectory) -> tuple[np.ndarray, np.ndarray]:
    """Permanent sets (m, compression > 0) and spring forces (N, compression > 0) of every
    segment at every sample, shape (N+1, n-1), replayed from the positions (zero sets and
    k d forces for linear springs)."""
    ns = model.n - 1
    P, F = np.zeros((len(traj.t), ns)), np.zeros((len(traj.t), ns))
    if ns:
        k = np.asarray(model.stiffness, dtype=float)
        crush = pack(model.crush if model.crush else (None,) * ns, ns)
        replay(np.ascontiguousarray(traj.x), k, model.rest_lengths, crush, P, F)
    return P, F


# A passive model can only lose energy, but a stable explicit run near its step limit
# shows large bounded energy errors (semi-implicit Euler's grow like omega dt / 2: the
# seed-front case reaches 8 x KE_0 at 0.95 x the limit and stays bounded), so the
# divergence criterion sits well above them.
DIVERGENCE_ENERGY_FACTOR = 10.0


def divergence(model: Model, traj: Trajectory) -> tuple[float | None, float]:
    """(the first time, s, at which the run is non-finite or its KE + PE exceeds
    DIVERGENCE_ENERGY_FACTOR x KE_0, None if never; and the largest (KE + PE) / KE_0 over
    the run, inf if non-finite), from one pass over the energies."""
    finite = np.isfinite(traj.x).all(axis=1) & np.isfinite(traj.v).all(axis=1)
    with np.errstate(all="ignore"):
        e = energies(model, traj)
        ratio = (e.kinetic + e.spring + e.wall) / model.initial_kinetic_energy
    ratio = np.where(finite & np.isfinite(ratio), ratio, np.inf)
    bad = ~(ratio <= DIVERGENCE_ENERGY_FACTOR)
    return (float(traj.t[np.argmax(bad)]) if bad.any() else None), float(np.max(ratio))


def max_energy_ratio(model: Model, traj: Trajectory) -> float:
    """Largest (KE + spring PE + wall PE) / KE_0 over the run (inf if non-finite)."""
    return divergence(model, traj)[1]


def divergence_time(model: Model, traj: Trajectory) -> float | None:
    """First time, s, at which the run is non-finite or its KE + PE exceeds
    DIVERGENCE_ENERGY_FACTOR x KE_0; None if never."""
    return divergence(model, traj)[0]


def compute(model: Model, traj: Trajectory, names=None) -> dict[str, float | None]:
    """The pinned metrics of `traj` (see DEFINITIONS), in their stated units; None for a
    metric that is not defined for the run (compute_with_notes says why). `names`: only these (the filtered
    decelerations and the OLC, most of the cost, are then computed only if asked for)."""
    return compute_with_notes(model, traj, names)[0]


_ENERGETIC = ("initial_kinetic_energy_kJ", "final_kinetic_energy_kJ", "energy_absorbed_pct", "energy_dissipated_pct",
              "energy_balance_error_pct", "permanent_crush_mm", "energy_plastic_pct")
_FILTERED = tuple(f"peak_{where}_deceleration_cfc{cfc}_g" for where in ("front", "rear") for cfc in (60, 180))


def compute_with_notes(model: Model, traj: Trajectory, names=None) -> tuple[dict[str, float | None], dict[str, str]]:
    """compute's metrics (all, or those in `names`), and for each one that is None the reason."""
    force = traj.wall_force
    peak = int(np.argmax(force))
    x_front, x_rear = traj.x[:, 0], traj.x[:, -1]
    com = traj.v @ model.mass / model.total_mass
    rebound = max(0.0, float(np.max(com)))
    values = {
        "peak_contact_force_kN": force[peak] / 1e3,
        "peak_contact_force_time_s": float(traj.t[peak]),
        "max_front_penetration_mm": max(0.0, float(np.max(-x_front))) * 1e3,
        "max_crush_mm": max(0.0, float(np.max(model.length - x_rear))) * 1e3,
        "max_shortening_mm": max(0.0, float(np.max(model.length - (x_rear - x_front)))) * 1e3,
        "peak_deceleration_g": force[peak] / model.total_mass / STANDARD_GRAVITY,
        "peak_front_deceleration_g": float(np.max(traj.a[:, 0])) / STANDARD_GRAVITY,
        "wall_impulse_Ns": float(np.trapezoid(force, traj.t)),
        "final_com_velocity_m_per_s": float(traj.v[-1] @ model.mass) / model.total_mass,
        "rebound_velocity_m_per_s": rebound,
        "coefficient_of_restitution": rebound / abs(float(com[0])),
        "min_segment_length_mm": float(np.min(np.diff(traj.x, axis=1))) * 1e3 if model.n > 1 else None,
        **occupant_metrics(model, traj),
    }
    if names is None or set(names) & set(_ENERGETIC):  # the energies replay the plastic sets: costly
        e = energies(model, traj)
        ke0 = e.kinetic[0]
        values.update({
            "initial_kinetic_energy_kJ": ke0 / 1e3,
            "final_kinetic_energy_kJ": e.kinetic[-1] / 1e3,
            "energy_absorbed_pct": 100.0 * (1.0 - e.kinetic[-1] / ke0),
            "energy_dissipated_pct": 100.0 * e.damper_work[-1] / ke0,
            "energy_balance_error_pct": 100.0 * float(np.max(np.abs(e.total - ke0))) / ke0,
            "permanent_crush_mm": float(np.sum(e.sets[-1])) * 1e3,
            "energy_plastic_pct": 100.0 * e.plastic_work[-1] / ke0,
        })
    notes: dict[str, str] = {}
    if names is None or set(names) & set(_FILTERED):
        filtered, notes_filtered = filtered_decelerations(traj)
        values.update(filtered)
        notes.update(notes_filtered)
    if names is None or "olc_rear_g" in names:
        values["olc_rear_g"], why = occupant_load_criterion(traj)
        if why:
            notes["olc_rear_g"] = why
    if model.occupant is None:
        for key in ("peak_occupant_deceleration_g", "occupant_travel_mm", "belt_peak_force_kN"):
            notes[key] = "no occupant in this scenario"
    if model.n == 1:
        notes["min_segment_length_mm"] = "one mass: no segment"
    keys = [key for key in DEFINITIONS if key in values] if names is None else names
    return ({key: (None if values[key] is None else float(values[key])) for key in keys},
            {key: why for key, why in notes.items() if key in keys})


def occupant_metrics(model: Model, traj: Trajectory) -> dict[str, float | None]:
    """The occupant's peak deceleration (g), forward travel relative to its anchor (mm) and
    the belt's peak force (kN); None without an occupant."""
    if model.occupant is None or traj.occupant_x is None:
        return dict.fromkeys(("peak_occupant_deceleration_g", "occupant_travel_mm", "belt_peak_force_kN"))
    j = model.occupant.anchor
    forward = -((traj.occupant_x - traj.x[:, j]) - (traj.occupant_x[0] - traj.x[0, j]))
    return {"peak_occupant_deceleration_g": float(np.max(traj.occupant_a)) / STANDARD_GRAVITY,
            "occupant_travel_mm": max(0.0, float(np.max(forward))) * 1e3,
            "belt_peak_force_kN": float(np.max(belt_state(model, traj)[2])) / 1e3}


def filtered_decelerations(traj: Trajectory) -> tuple[dict[str, float | None], dict[str, str]]:
    """Peak decelerations (g) of the front and rear masses after CFC 60 and CFC 180
    (reference.cfc: SAE J211-1 Appendix C, crashmetrics.signals.cfc_filter compiled),
    deceleration being the acceleration away from the wall (+x); None, with the reason, where
    the sampling is too coarse for the filter class."""
    out, notes = {}, {}
    for where, index in (("front", 0), ("rear", -1)):
        for cfc in (60, 180):
            key = f"peak_{where}_deceleration_cfc{cfc}_g"
            try:
                out[key] = float(np.max(cfc_filter(traj.t, traj.a[:, index], cfc))) / STANDARD_GRAVITY
            except ValueError as exc:
                out[key], notes[key] = None, str(exc)
    return out, notes


def occupant_load_criterion(traj: Trajectory) -> tuple[float | None, str]:
    """(OLC in g of the rear mass's pulse, or None, and why): crashmetrics.pulse.olc on the
    forward (-x) velocity and acceleration, with g = 9.80665."""
    from crashmetrics.pulse import olc

    v0 = -float(traj.v[0, -1])
    if not v0 > 0:
        return None, f"the rear mass starts at {v0:g} m/s: no pulse to load an occupant"
    try:
        return olc(traj.t, -traj.a[:, -1], v0, gravity=STANDARD_GRAVITY).value, ""
    except ValueError as exc:
        return None, str(exc)
