"""Metric-by-metric comparison of a run against the reference, with verdicts."""

from __future__ import annotations

import numpy as np

from crashval import engines
from crashval.reference import DEFAULT_METHOD, Model, ModelError, Trajectory, compute

from . import verdict
from .results import MetricComparison
from .tolerances import predicted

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


def prediction_of(model: Model, run_name: str, reference_method: str = DEFAULT_METHOD) -> tuple:
    """(the prediction's metrics, the reference's at dt/2 and dt/4 for a discretisation basis,
    the reproduction's Trajectory where the basis makes one: basis.reproduce)."""
    basis = engines.variant_of(run_name).basis
    if basis.reproduce is not None:
        try:
            traj = basis.reproduce(model)
        except ModelError:  # as predicted(): none can be made
            return None, None, None
        return compute(model, traj), None, traj
    return predicted(model, basis, reference_method), verdict.levels_for(model, basis), None


def compare(model: Model, run_name: str, ref: dict[str, float | None], value: dict[str, float | None],
            ref_traj: Trajectory, run_traj: Trajectory,
            reference_method: str = DEFAULT_METHOD, prediction: tuple | None = None) -> dict[str, MetricComparison]:
    """Per metric the verdict on run `run_name`'s `value` against the reference's `ref`:
    identical, explained by its variant's stated cause (the prediction within the
    reproduction's bound) or unexplained (comparisons.verify.verdict). `prediction`: what
    `prediction_of` returned for this model and run, to judge many values against one."""
    variant = engines.variant_of(run_name)
    basis = variant.basis
    guess, levels, _ = prediction or prediction_of(model, run_name, reference_method)
    own = basis.own(run_traj.settings or {}) if basis.own else 0.0
    out = {}
    for key, r in ref.items():
        v = value[key]
        # No prediction of an identical basis: the reference's own; of another, none could be made.
        p = guess[key] if guess is not None else (r if basis.predict is None else None)
        if r is None or v is None:  # an optional metric, not defined: equal only if neither is
            same = r is None and v is None
            out[key] = MetricComparison(r, v, None, None, None, same, guess[key] if guess else None, basis=basis.kind,
                                        state=verdict.State.IDENTICAL if same else verdict.State.UNEXPLAINED)
            continue
        found = verdict.metric_verdict(key, model, basis, variant.order, ref, v, p, levels, own)
        diff = abs(v - r)
        note = peak_note(ref_traj, run_traj, r, v) if key == "peak_contact_force_time_s" else None
        band = found.check == verdict.BAND
        p_diff = None if found.predicted is None else found.predicted - r
        tolerance = found.bound if band else abs(p_diff or 0.0) + found.bound
        out[key] = MetricComparison(r, v, diff, diff / abs(r) if r else None, tolerance,
                                    found.state is not verdict.State.UNEXPLAINED, guess[key] if guess else None,
                                    note, basis.kind, found.state, v - r, p_diff,
                                    (v - r) if band or found.predicted is None else v - found.predicted,
                                    found.bound, found.check, found.bound_basis)
    return out
