"""Time-history ratings: ISO/TS 18571 (objective_rating_metrics, TU Graz's implementation,
with its time shift and DTW compiled: iso18571.Rating) and normalised errors, on the
histories a crash test compares: the wall force, the front mass's displacement and the
rear mass's velocity, resampled at 10 kHz (the rate the standard's implementation
expects, dt = 1e-4 s).

Grades, as the standard gives them: excellent > 0.94, good > 0.8, fair > 0.58, else poor.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from crashval.reference import Trajectory

from .results import Rating

RATE_HZ = 10_000
HISTORIES = {  # name -> (unit, how to read it from a trajectory)
    "wall_force": ("kN", lambda tr: tr.wall_force / 1e3),
    "front_displacement": ("m", lambda tr: tr.x[:, 0] - tr.x[0, 0]),
    "rear_velocity": ("m/s", lambda tr: tr.v[:, -1]),
}
GRADES = ((0.94, "excellent"), (0.8, "good"), (0.58, "fair"))
MIN_SAMPLES = 10  # at RATE_HZ: 1 ms; fewer samples define no rating


def grade(rating: float | None) -> str:
    if rating is None:
        return "not defined"
    return next((name for limit, name in GRADES if rating > limit), "poor")


def resampled(traj: Trajectory) -> dict[str, np.ndarray]:
    """{"t": s, HISTORY: values} at RATE_HZ (linear interpolation) up to the last sample."""
    t = np.arange(0.0, traj.t[-1] + 0.5 / RATE_HZ, 1.0 / RATE_HZ)
    t = t[t <= traj.t[-1] + 1e-12]
    return {"t": t, **{name: np.interp(t, traj.t, read(traj)) for name, (_, read) in HISTORIES.items()}}


def iso18571(t: np.ndarray, reference: np.ndarray, comparison: np.ndarray) -> dict[str, Any]:
    """ISO/TS 18571 corridor, phase, magnitude, slope and overall ratings (0..1) of
    `comparison` against `reference`, both sampled at RATE_HZ on `t`, with the grade. A
    history rated against itself is 1.0 throughout, flat or not. A rating the histories do
    not define (the slope rating of a flat one is 0/0) is None, and the overall rating
    with it: never a NaN that would read as a failure."""
    from .iso18571 import Rating as ISO18571

    names = ("corridor", "phase", "magnitude", "slope", "overall")
    if np.array_equal(reference, comparison):
        ratings = dict.fromkeys(names, 1.0)
    elif len(t) < MIN_SAMPLES:  # the slope rating's gradient needs three, its windows more
        ratings = dict.fromkeys(names, np.nan)
    else:
        # The phase rating correlates shifted windows; where a pulse is over, a window is all
        # zeros and numpy warns of 0/0, which the package then handles (a self-rating stays 1.0).
        with np.errstate(invalid="ignore", divide="ignore"):
            iso = ISO18571(np.column_stack([t, reference]), np.column_stack([t, comparison]), dt=1.0 / RATE_HZ)
            ratings = {"corridor": iso.corridor_rating(), "phase": iso.phase_rating(),
                       "magnitude": iso.magnitude_rating(), "slope": iso.slope_rating(),
                       "overall": iso.overall_rating()}
    ratings = {k: float(v) if np.isfinite(v) else None for k, v in ratings.items()}
    if None in ratings.values():
        ratings["overall"] = None
    return {**ratings, "grade": grade(ratings["overall"])}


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
