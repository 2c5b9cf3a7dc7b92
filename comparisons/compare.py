"""Metric-by-metric comparison of a run against the reference, with verdicts."""

from __future__ import annotations

from typing import Any

import numpy as np

from reference import Model, Trajectory

from .tolerances import tolerances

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


def compare(model: Model, run_name: str, ref: dict[str, float], value: dict[str, float],
            ref_traj: Trajectory, run_traj: Trajectory) -> dict[str, dict[str, Any]]:
    """results.json's comparison[run_name]: per metric reference, value, abs_diff, rel_diff
    (None when the reference is 0), tolerance (absolute, the metric's unit), ok, predicted
    (the reference's prediction of the engine's value, None when identical), note."""
    tol, predicted = tolerances(model, run_name, ref)
    out = {}
    for key, r in ref.items():
        v = value[key]
        if r is None or v is None:  # an optional metric, not defined: equal only if neither is
            out[key] = {"reference": r, "value": v, "abs_diff": None, "rel_diff": None, "tolerance": None,
                        "ok": r is None and v is None, "predicted": predicted[key] if predicted else None}
            continue
        diff = abs(v - r)
        entry = {"reference": r, "value": v, "abs_diff": diff, "rel_diff": diff / abs(r) if r else None,
                 "tolerance": tol[key], "ok": bool(diff <= tol[key]),
                 "predicted": predicted[key] if predicted else None}
        if key == "peak_contact_force_time_s":
            note = peak_note(ref_traj, run_traj, r, v)
            if note:
                entry["note"] = note
        out[key] = entry
    return out
