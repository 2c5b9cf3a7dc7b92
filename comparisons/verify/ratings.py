"""Time-history ratings: ISO/TS 18571 (objective_rating_metrics, TU Graz's implementation,
with its time shift and DTW compiled: iso18571.Rating) and normalised errors, on the
histories a crash test compares: the wall force, the front mass's displacement and the
rear mass's velocity, resampled at 10 kHz (the rate the standard's implementation
expects, dt = 1e-4 s).

Grades, as the standard gives them: excellent > 0.94, good > 0.8, fair > 0.58, else poor.
"""

from __future__ import annotations

import numpy as np

from crashval.reference import Trajectory

from .iso18571 import GRADES, MIN_SAMPLES, RATE_HZ, grade, iso18571  # noqa: F401 (re-exported: the callers' names)
from .results import Rating

HISTORIES = {  # name -> (unit, how to read it from a trajectory)
    "wall_force": ("kN", lambda tr: tr.wall_force / 1e3),
    "front_displacement": ("m", lambda tr: tr.x[:, 0] - tr.x[0, 0]),
    "rear_velocity": ("m/s", lambda tr: tr.v[:, -1]),
}


def resampled(traj: Trajectory) -> dict[str, np.ndarray]:
    """{"t": s, HISTORY: values} at RATE_HZ (linear interpolation) up to the last sample."""
    t = np.arange(0.0, traj.t[-1] + 0.5 / RATE_HZ, 1.0 / RATE_HZ)
    t = t[t <= traj.t[-1] + 1e-12]
    return {"t": t, **{name: np.interp(t, traj.t, read(traj)) for name, (_, read) in HISTORIES.items()}}


def errors(reference: np.ndarray, comparison: np.ndarray) -> dict[str, float]:
    """Max and RMS of (comparison - reference) over max |reference| (dimensionless)."""
    scale = float(np.max(np.abs(reference))) or 1.0
    d = (comparison - reference) / scale
    return {"max_error": float(np.max(np.abs(d))), "rms_error": float(np.sqrt(np.mean(d**2)))}


def rate(reference: dict[str, np.ndarray], comparison: dict[str, np.ndarray]) -> dict[str, Rating]:
    """Per history: the ISO 18571 ratings and the normalised errors of `comparison`
    against `reference` (both from `resampled`, on the same times)."""
    n = min(len(reference["t"]), len(comparison["t"]))
    t = reference["t"][:n]
    return {name: Rating(**iso18571(t, reference[name][:n], comparison[name][:n]),
                         **errors(reference[name][:n], comparison[name][:n]), unit=HISTORIES[name][0])
            for name in HISTORIES}
