"""Many variants of one linear chain per call: the seed's semi-implicit Euler, compiled and
parallel over variants (numba prange), the metrics accumulated during the run instead of
stored histories.

Each variant is the step of reference.integrators.semi_implicit_euler, state by state:

    a_j = F(x_j, v_j) / m;   v_{j+1} = v_j + a_j dt;   x_{j+1} = x_j + v_{j+1} dt

and each metric is compute()'s definition applied to the samples j = 0 ... N as they pass
(maxima, first arg-maxima, and the trapezoidal sums of the damper work and the wall impulse
in the same order), so a variant's metrics equal a single run's to rounding. What needs a
whole history is not accumulated: the CFC-filtered peaks and the OLC (SAE J211 filters run
forwards and backwards) come from three kept histories when asked for (`histories`), and
the occupant's metrics are not covered. Covered: linear springs, no occupant, a wall that
only pushes; anything else goes through the single-run path.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

from .metrics import DIVERGENCE_ENERGY_FACTOR as DIVERGED
from .metrics import filtered_decelerations, occupant_load_criterion
from .model import STANDARD_GRAVITY, Model
from .trajectory import Trajectory

# The metrics the kernel accumulates, in their column order (compute()'s names and units).
METRICS = ("peak_contact_force_kN", "peak_contact_force_time_s", "max_front_penetration_mm", "max_crush_mm",
           "max_shortening_mm", "peak_deceleration_g", "peak_front_deceleration_g", "initial_kinetic_energy_kJ",
           "final_kinetic_energy_kJ", "energy_absorbed_pct", "energy_dissipated_pct", "energy_balance_error_pct",
           "wall_impulse_Ns", "final_com_velocity_m_per_s", "permanent_crush_mm", "energy_plastic_pct",
           "rebound_velocity_m_per_s", "coefficient_of_restitution")
KEPT_BATCH = 64  # variants per kernel call when histories are kept (23 MB for the seed)
NOT_ACCUMULATED = "need whole histories: kept and computed only with --all-metrics (about 20 ms a variant)"


def covers(model: Model) -> bool:
    """Whether the batch kernel runs `model` (linear springs, no occupant, a pushing wall)."""
    return model.is_linear and model.occupant is None and not model.wall_bonded and model.n > 1


def run(models: list[Model], histories: bool = False) -> list[tuple[dict[str, float | None], float | None]]:
    """Per model: (metrics in compute()'s units; the time in s at which the run diverged,
    or None). Every model must be covered and have the same number of masses. With
    `histories` the kernel also keeps the front and rear accelerations and the rear
    velocity, and the CFC-filtered peaks and the OLC are computed from them by the metrics'
    own functions (about 20 ms more a variant)."""
    if not models:
        return []
    if histories and len(models) > KEPT_BATCH:  # the kept histories: 24 bytes a sample a variant
        return [r for i in range(0, len(models), KEPT_BATCH) for r in run(models[i:i + KEPT_BATCH], True)]
    n = models[0].n
    for model in models:
        if not covers(model) or model.n != n:
            raise ValueError(f"batch.run: {model.name} is not a linear chain of {n} masses without occupant")
    count = len(models)
    m, x0, v0 = (np.array([getattr(mo, a) for mo in models]) for a in ("mass", "x0", "v0"))
    k, c, rest = (np.array([np.asarray(getattr(mo, a), dtype=float) for mo in models])
                  for a in ("stiffness", "damping", "rest_lengths"))
    scalars = np.array([[mo.wall_stiffness, mo.wall_damping, mo.step, mo.length] for mo in models])
    steps = np.array([mo.n_steps for mo in models], dtype=np.int64)
    out = np.zeros((count, len(METRICS) + 1))
    kept = np.zeros((count, int(steps.max()) + 1 if histories else 1, 3))
    _kernel(m, x0, v0, k, c, rest, scalars, steps, histories, kept, out)
    results = []
    for model, row, kept_one in zip(models, out, kept):
        metrics = dict(zip(METRICS, (float(value) for value in row[:-1])))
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
def _kernel(m, x0, v0, k, c, rest, scalars, steps, keep, kept, out):
    for variant in prange(m.shape[0]):
        _one(m[variant], x0[variant].copy(), v0[variant].copy(), k[variant], c[variant], rest[variant],
             scalars[variant, 0], scalars[variant, 1], scalars[variant, 2], scalars[variant, 3],
             steps[variant], keep, kept[variant], out[variant])


@njit(cache=True)
def _one(m, x, v, k, c, rest, kw, cw, dt, length, n_steps, keep, kept, out):
    """Run one variant from (x, v) for n_steps of dt s, writing METRICS (then the
    divergence time, NaN if none) into `out`, and with `keep` each sample's front and rear
    accelerations and rear velocity into kept[j]."""
    n = x.shape[0]
    a = np.empty(n)
    total_mass = 0.0
    for i in range(n):
        total_mass += m[i]
    peak, peak_j, max_pen, max_crush, max_short, max_front_a = -np.inf, 0, 0.0, 0.0, 0.0, -np.inf
    ke0, ke, work, impulse, max_error, rebound, com0 = 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
    prev_power, prev_wall = 0.0, 0.0
    diverged = np.nan
    for j in range(n_steps + 1):
        # reference.integrators.forces.accelerations for a linear chain, with the sample's
        # energies in the same pass over the springs and the masses.
        ke, com, spring, power, wall_power = 0.0, 0.0, 0.0, 0.0, 0.0
        for i in range(n):
            a[i] = 0.0
        for i in range(n - 1):
            s = x[i + 1] - x[i] - rest[i]
            dv = v[i + 1] - v[i]
            f = k[i] * s + c[i] * dv
            a[i] += f
            a[i + 1] -= f
            power += c[i] * dv * dv
            spring += 0.5 * k[i] * s * s
        wall = 0.0
        if x[0] < 0.0:
            wall = -kw * x[0] - cw * v[0]
            if wall < 0.0:
                wall = 0.0
        a[0] += wall
        for i in range(n):
            a[i] /= m[i]
            ke += 0.5 * m[i] * v[i] * v[i]
            com += v[i] * m[i]
        com /= total_mass
        if keep:
            kept[j, 0], kept[j, 1], kept[j, 2] = a[0], a[n - 1], v[n - 1]
        penetration = -x[0] if x[0] < 0.0 else 0.0
        if cw > 0.0 and penetration > 0.0:  # the wall damper, held so that the wall never pulls
            damper = max(-cw * v[0], -kw * penetration)
            wall_power = -damper * v[0]
        power += wall_power
        if j == 0:
            ke0, com0 = ke, com
        else:
            work += 0.5 * (prev_power + power) * dt
            impulse += 0.5 * (prev_wall + wall) * dt
        prev_power, prev_wall = power, wall
        total = ke + spring + 0.5 * kw * penetration * penetration + work
        max_error = max(max_error, abs(total - ke0))
        if not np.isfinite(total) or total > DIVERGED * ke0:
            diverged = j * dt
            break
        if wall > peak:
            peak, peak_j = wall, j
        max_pen = max(max_pen, penetration)
        max_crush = max(max_crush, length - x[n - 1])
        max_short = max(max_short, length - (x[n - 1] - x[0]))
        max_front_a = max(max_front_a, a[0])
        rebound = max(rebound, com)
        if j == n_steps:
            break
        for i in range(n):
            v[i] += a[i] * dt
            x[i] += v[i] * dt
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
    out[14] = 0.0
    out[15] = 0.0
    out[16] = rebound
    out[17] = rebound / abs(com0)
    out[18] = diverged
