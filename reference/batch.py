"""Many variants of one model shape per call: the seed's semi-implicit Euler, compiled and
parallel over variants (numba prange), the metrics accumulated during the run instead of
stored histories.

Each variant is reference.integrators.semi_implicit_euler's step, state by state, for
every kind of model: linear or elastic-plastic springs (reference.crush), a damped or
bonded wall, an occupant on its belt:

    a_j = F(x_j, v_j) / m;   v_{j+1} = v_j + a_j dt;   x_{j+1} = x_j + v_{j+1} dt

and each metric is compute()'s definition applied to the samples j = 0 ... N as they pass
(maxima, first arg-maxima, the permanent sets as metrics.permanent_sets replays them, and
the trapezoidal sums of the damper and plastic work and of the wall impulse in the same
order), so a variant's metrics equal a single run's to rounding (tests/test_sweep.py holds
them to 1e-9). What needs a whole history is not accumulated: the CFC-filtered peaks and
the OLC (SAE J211 filters run forwards and backwards) come from three kept histories when
asked for (`histories`).
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

from .crush import COUNT_C, COUNT_T, POINTS, SET, curve_force, pack, points, tension_column
from .integrators.forces import (
    CODE,
    EXPONENT,
    MIN_FRACTION,
    PAIR,
    STACK,
    WALL,
    belt_parameters,
    commit_impacts,
    contact_force,
    contact_rows,
    has_impacts,
    initial_state,
    masses_with_occupant,
    spring_part,
    wall_law_force,
)
from .metrics import DIVERGENCE_ENERGY_FACTOR as DIVERGED
from .metrics import filtered_decelerations, occupant_load_criterion
from .model import STANDARD_GRAVITY, Model
from .trajectory import Trajectory

# The metrics the kernel accumulates, in their column order (compute()'s names and units).
METRICS = ("peak_contact_force_kN", "peak_contact_force_time_s", "max_front_penetration_mm", "max_crush_mm",
           "max_shortening_mm", "peak_deceleration_g", "peak_front_deceleration_g", "initial_kinetic_energy_kJ",
           "final_kinetic_energy_kJ", "energy_absorbed_pct", "energy_dissipated_pct", "energy_balance_error_pct",
           "wall_impulse_Ns", "final_com_velocity_m_per_s", "permanent_crush_mm", "energy_plastic_pct",
           "rebound_velocity_m_per_s", "coefficient_of_restitution", "min_segment_length_mm", "peak_occupant_deceleration_g",
           "occupant_travel_mm", "belt_peak_force_kN")
OCCUPANT = METRICS[-3:]  # None without an occupant, as compute() gives them
KEPT_BATCH = 64  # variants per kernel call when histories are kept (23 MB for the seed)
NOT_ACCUMULATED = "need whole histories: kept and computed only with --all-metrics (about 20 ms a variant)"


def _shape(model: Model) -> tuple:
    """What variants must share to go through one kernel call."""
    return model.n, model.occupant is not None, model.has_crush


def run(models: list[Model], histories: bool = False) -> list[tuple[dict[str, float | None], float | None]]:
    """Per model: (metrics in compute()'s units; the time in s at which the run diverged,
    or None). Models of different shapes (masses, occupant, crush) go through one kernel
    call per shape. With `histories` the kernel also keeps the front and rear accelerations
    and the rear velocity, and the CFC-filtered peaks and the OLC are computed from them by
    the metrics' own functions (about 20 ms more a variant)."""
    if not models:
        return []
    if histories and len(models) > KEPT_BATCH:  # the kept histories: 24 bytes a sample a variant
        return [r for i in range(0, len(models), KEPT_BATCH) for r in run(models[i:i + KEPT_BATCH], True)]
    groups: dict[tuple, list[int]] = {}
    for i, model in enumerate(models):
        groups.setdefault(_shape(model), []).append(i)
    results: list = [None] * len(models)
    for indices in groups.values():
        for i, result in zip(indices, _run_shape([models[i] for i in indices], histories)):
            results[i] = result
    return results


def _run_shape(models: list[Model], histories: bool) -> list:
    count, n = len(models), models[0].n
    springs = max(n - 1, 1)
    starts = [initial_state(mo) for mo in models]
    x0, v0 = np.array([s[0] for s in starts]), np.array([s[1] for s in starts])
    m = np.array([masses_with_occupant(mo) for mo in models])
    k, c, rest = (np.zeros((count, springs)) for _ in range(3))
    for row, mo in enumerate(models):
        k[row, :n - 1], c[row, :n - 1], rest[row, :n - 1] = mo.stiffness, mo.damping, mo.rest_lengths
    scalars = np.array([[mo.wall_stiffness, mo.wall_damping, mo.step, mo.length, float(mo.wall_bonded),
                         mo.total_mass] for mo in models])
    steps = np.array([mo.n_steps for mo in models], dtype=np.int64)
    plastic = models[0].has_crush
    size = max(points(mo.crush) for mo in models) if plastic else 1
    crush = np.array([pack(mo.crush or (None,) * (n - 1), n - 1, size) for mo in models]) if plastic \
        else np.zeros((count, 1, POINTS + 6))
    occupant = models[0].occupant is not None
    belt = np.array([belt_parameters(mo) if occupant else (0.0, 0.0, 0.0, 0.0) for mo in models])
    contact = np.array([contact_rows(mo) for mo in models])
    out = np.zeros((count, len(METRICS) + 1))
    kept = np.zeros((count, int(steps.max()) + 1 if histories else 1, 3))
    _kernel(m, x0, v0, k, c, rest, scalars, steps, plastic, crush, occupant, belt, contact, histories, kept, out)
    results = []
    for model, row, kept_one in zip(models, out, kept):
        metrics = dict(zip(METRICS, (float(value) for value in row[:-1])))
        if not occupant:
            metrics.update(dict.fromkeys(OCCUPANT))
        if n == 1:
            metrics["min_segment_length_mm"] = None
        diverged = None if np.isnan(row[-1]) else float(row[-1])
        if histories and diverged is None:
            metrics.update(_from_histories(model, kept_one[:model.n_steps + 1]))
        results.append((metrics, diverged))
    return results


def _from_histories(model: Model, kept: np.ndarray) -> dict[str, float | None]:
    """The CFC-filtered peaks and the OLC from the kept (front a, rear a, rear v) samples,
    through the metrics' own functions on a two-mass stand-in trajectory (front, rear)."""
    t = np.arange(model.n_steps + 1) * model.step
    zeros = np.zeros_like(t)
    traj = Trajectory(t=t, x=np.column_stack([zeros, zeros]), v=np.column_stack([zeros, kept[:, 2]]),
                      a=np.column_stack([kept[:, 0], kept[:, 1]]), wall_force=zeros, engine="reference")
    values, _ = filtered_decelerations(traj)
    values["olc_rear_g"] = occupant_load_criterion(traj)[0]
    return values


@njit(cache=True, parallel=True)
def _kernel(m, x0, v0, k, c, rest, scalars, steps, plastic, crush, occupant, belt, contact, keep, kept, out):
    for variant in prange(m.shape[0]):
        _one(m[variant], x0[variant].copy(), v0[variant].copy(), k[variant], c[variant], rest[variant],
             scalars[variant], steps[variant], plastic, crush[variant].copy(), occupant, belt[variant],
             contact[variant], keep, kept[variant], out[variant])


@njit(cache=True)
def _one(m, x, v, k, c, rest, scalars, n_steps, plastic, crush, occupant, belt, contact, keep, kept, out):
    """Run one variant from (x, v) for n_steps, writing METRICS (then the divergence time,
    NaN if none) into `out`, and with `keep` each sample's front and rear accelerations
    and rear velocity into kept[j]. scalars: (k_w, c_w, dt, length, bonded, chain mass);
    the occupant, if any, is the last entry of x; contact: forces.contact_rows (the wall's
    law and the stack-up contact, their stored energy K delta^(n+1) / (n+1) and the rest of
    their work booked as dissipated, as metrics.energies)."""
    kw, cw, dt, length, bonded, total_mass = scalars[0], scalars[1], scalars[2], scalars[3], scalars[4] > 0, scalars[5]
    n_all = x.shape[0]
    n = n_all - 1 if occupant else n_all  # the chain's masses
    springs = n - 1
    a = np.empty(n_all)
    held_prev, set_prev = np.zeros(max(springs, 1)), np.zeros(max(springs, 1))
    inverse = 1.0 / k
    tension = tension_column(crush)
    anchor, o = int(belt[0]), n_all - 1
    travel0 = x[o] - x[anchor]
    peak, peak_j, max_pen, max_crush, max_short, max_front_a = -np.inf, 0, 0.0, 0.0, 0.0, -np.inf
    ke0, ke, work, plastic_work, impulse, max_error, rebound, com0 = 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
    max_occ_a, max_travel, max_belt, set_sum, stack_energy = -np.inf, 0.0, 0.0, 0.0, 0.0
    prev_power, prev_wall = 0.0, 0.0
    diverged = np.nan
    wall_law, stack = contact[WALL], contact[STACK]
    law_wall = wall_law[CODE] != 0.0 and not bonded
    impacts = has_impacts(contact)  # per-impact restitution to commit
    shortest = np.inf
    for j in range(n_steps + 1):
        if impacts:  # at each step's start (each sample), as semi_implicit_euler
            commit_impacts(x, v, rest, bonded, contact)
        # semi_implicit_euler's forces, with the sample's energies in the same pass.
        ke, com, spring, power, plastic_power = 0.0, 0.0, 0.0, 0.0, 0.0
        for i in range(n_all):
            a[i] = 0.0
        for i in range(springs):
            s = x[i + 1] - x[i] - rest[i]
            dv = v[i + 1] - v[i]
            if plastic and crush[i, COUNT_C] > 0:
                d = -s
                p = crush[i, SET]
                held = k[i] * (d - p)
                new_set = p
                if held > 0.0 and d > 0.0:
                    limit = curve_force(crush, i, POINTS, int(crush[i, COUNT_C]), d)
                    if held > limit:
                        held = limit
                        new_set = d - held / k[i]
                elif held < 0.0 and crush[i, COUNT_T] > 0:
                    limit = curve_force(crush, i, tension, int(crush[i, COUNT_T]), p - d)
                    if -held > limit:
                        held = -limit
                        new_set = d - held / k[i]
                crush[i, SET] = new_set  # at the last sample too, as metrics.permanent_sets replays it
                f = -held + c[i] * dv
                if j > 0:
                    plastic_power += 0.5 * (held + held_prev[i]) * (new_set - set_prev[i])
                held_prev[i], set_prev[i] = held, new_set
                spring += held * held * inverse[i]  # F^2 / k_e, as metrics.energies
            else:
                f = k[i] * s + c[i] * dv
                spring += k[i] * s * s
            length_i = x[i + 1] - x[i]
            shortest = min(shortest, length_i)
            delta = stack[MIN_FRACTION] * rest[i] - length_i
            if delta > 0.0:  # forces.stackup_force
                push = contact_force(contact[PAIR + i], delta, -dv)
                f -= push
                elastic = spring_part(stack, delta)
                stack_energy += elastic * delta / (stack[EXPONENT] + 1.0)
                power += (push - elastic) * -dv
            a[i] += f
            a[i + 1] -= f
            power += c[i] * dv * dv
        spring *= 0.5
        spring += stack_energy
        stack_energy = 0.0
        wall = wall_law_force(x[0], v[0], kw, cw, bonded, contact)
        a[0] += wall
        tension_b = 0.0
        if occupant:
            e = x[anchor] - x[o] - belt[1]
            if e > 0.0:
                rate = v[anchor] - v[o]
                pull = belt[2] * e + belt[3] * rate
                if pull > 0.0:
                    a[o] += pull
                    a[anchor] -= pull
                    tension_b = pull
                spring += 0.5 * belt[2] * e * e
                power += (tension_b - belt[2] * e) * rate
        for i in range(n_all):
            a[i] /= m[i]
            ke += 0.5 * m[i] * v[i] * v[i]
        for i in range(n):
            com += v[i] * m[i]
        com /= total_mass
        if keep:
            kept[j, 0], kept[j, 1], kept[j, 2] = a[0], a[n - 1], v[n - 1]
        penetration = -x[0] if bonded or x[0] < 0.0 else 0.0
        wall_energy = 0.5 * kw * penetration * penetration
        if law_wall:  # F - K p^n is the law's damper (metrics.energies)
            elastic = spring_part(wall_law, penetration)
            wall_energy = elastic * penetration / (wall_law[EXPONENT] + 1.0)
            power += -(wall - elastic) * v[0]
        elif cw > 0.0:  # the damper's part of the wall force, F - k_w p (metrics.energies)
            power += -(wall - kw * penetration) * v[0]
        if j == 0:
            ke0, com0 = ke, com
        else:
            work += 0.5 * (prev_power + power) * dt
            impulse += 0.5 * (prev_wall + wall) * dt
            plastic_work += plastic_power
        prev_power, prev_wall = power, wall
        stored = ke + spring + wall_energy
        max_error = max(max_error, abs(stored + work + plastic_work - ke0))
        if not np.isfinite(stored) or stored > DIVERGED * ke0:
            diverged = j * dt
            break
        if wall > peak:
            peak, peak_j = wall, j
        max_pen = max(max_pen, penetration)
        max_crush = max(max_crush, length - x[n - 1])
        max_short = max(max_short, length - (x[n - 1] - x[0]))
        max_front_a = max(max_front_a, a[0])
        rebound = max(rebound, com)
        if occupant:
            max_occ_a = max(max_occ_a, a[o])
            max_travel = max(max_travel, -((x[o] - x[anchor]) - travel0))
            max_belt = max(max_belt, tension_b)
        if j == n_steps:
            break
        for i in range(n_all):
            v[i] += a[i] * dt
            x[i] += v[i] * dt
    if plastic:
        for i in range(springs):
            if crush[i, COUNT_C] > 0:
                set_sum += crush[i, SET]
    out[0] = peak / 1e3
    out[1] = peak_j * dt
    out[2] = max_pen * 1e3
    out[3] = max_crush * 1e3
    out[4] = max_short * 1e3
    out[5] = peak / total_mass / STANDARD_GRAVITY
    out[6] = max_front_a / STANDARD_GRAVITY
    out[7] = ke0 / 1e3
    out[8] = ke / 1e3
    out[9] = 100.0 * (1.0 - ke / ke0)
    out[10] = 100.0 * work / ke0
    out[11] = 100.0 * max_error / ke0
    out[12] = impulse
    out[13] = com
    out[14] = set_sum * 1e3
    out[15] = 100.0 * plastic_work / ke0
    out[16] = rebound
    out[17] = rebound / abs(com0)
    out[18] = shortest * 1e3
    out[19] = max_occ_a / STANDARD_GRAVITY
    out[20] = max_travel * 1e3
    out[21] = max_belt / 1e3
    out[22] = diverged
