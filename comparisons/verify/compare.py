"""Metric-by-metric comparison of a run against the reference, with verdicts."""

from __future__ import annotations

import numpy as np

from crashval import engines
from crashval.reference import DEFAULT_METHOD, Model, Trajectory

from .results import MetricComparison
from .tolerances import predicted, tolerances

NEAR_EQUAL_PEAKS = 0.01  # pulses whose peaks are within 1 % make the time of peak fragile


def pulse_peaks(traj: Trajectory) -> list[tuple[float, float]]:
    """(time s, force N) of the largest wall force in each contact pulse (a run of samples
    with force > 0), largest first."""
    on = traj.wall_force > 0
    edges = np.flatnonzero(np.diff(np.concatenate(([0], on.astype(np.int8), [0]))))
    peaks = []
    for start, stop in zip(edges[::2], edges[1::2]):
        i = start + int(np.argmax(traj.wall_force[start:stop]))
        peaks.append((float(traj.t[i]), float(traj.wall_force[i])))
    return sorted(peaks, key=lambda p: -p[1])


def _pulse_of(traj: Trajectory, time: float) -> int:
    """Index of the contact pulse (counted from the start) containing `time`, -1 if none."""
    on = traj.wall_force > 0
    starts = np.cumsum(np.diff(np.concatenate(([0], on.astype(np.int8)))) == 1)
    i = int(np.searchsorted(traj.t, time))
    return int(starts[i]) if i < len(on) and on[i] else -1


def peak_note(ref_traj: Trajectory, run_traj: Trajectory, ref_time: float, run_time: float) -> str | None:
    """Say so when the peak force's time is fragile (two near-equal pulses) or when the run's
    peak lies in another contact pulse than the reference's; None otherwise."""
    notes = []
    peaks = pulse_peaks(ref_traj)
    if len(peaks) > 1 and peaks[1][1] >= (1 - NEAR_EQUAL_PEAKS) * peaks[0][1]:
        (t1, f1), (t2, f2) = peaks[:2]
        notes.append(f"the reference has two near-equal force peaks, {f1 / 1e3:.3f} kN at {t1:.5f} s and "
                     f"{f2 / 1e3:.3f} kN at {t2:.5f} s ({100 * (f1 - f2) / f1:.2f} % apart): "
                     "a small change can move the time of peak between them")
    if _pulse_of(ref_traj, ref_time) != _pulse_of(run_traj, run_time):
        notes.append(f"this run's largest force ({run_time:.5f} s) is in a different contact pulse "
                     f"than the reference's ({ref_time:.5f} s)")
    return "; ".join(notes) or None


def compare(model: Model, run_name: str, ref: dict[str, float | None], value: dict[str, float | None],
            ref_traj: Trajectory, run_traj: Trajectory,
            reference_method: str = DEFAULT_METHOD) -> dict[str, MetricComparison]:
    """Per metric the comparison of run `run_name`'s `value` with the reference's `ref`,
    under the tolerance its variant's basis derives (tolerances)."""
    basis = engines.variant_of(run_name).basis
    guess = predicted(model, basis, reference_method)
    tol = tolerances(model, basis, ref, guess, run_traj.settings)
    out = {}
    for key, r in ref.items():
        v = value[key]
        p = guess[key] if guess else None
        if r is None or v is None:  # an optional metric, not defined: equal only if neither is
            out[key] = MetricComparison(r, v, None, None, None, r is None and v is None, p, basis=basis.kind)
            continue
        diff = abs(v - r)
        note = peak_note(ref_traj, run_traj, r, v) if key == "peak_contact_force_time_s" else None
        out[key] = MetricComparison(r, v, diff, diff / abs(r) if r else None, tol[key], bool(diff <= tol[key]), p,
                                    note, basis.kind)
    return out
