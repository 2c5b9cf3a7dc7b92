"""Step ends of an error-controlled engine run, put on the model's fixed grid."""

from __future__ import annotations

import numpy as np

from crashval.reference import Model
from crashval.reference.integrators import parameters
from crashval.reference.integrators.embedded import sampled_forces


def on_grid(model: Model, t: np.ndarray, x: np.ndarray, v: np.ndarray, a: np.ndarray, extra: dict):
    """The step ends an engine recorded (times t; Exudyn and Drake keep no dense output), put
    on the model's grid: positions by the quintic Hermite interpolant of each coordinate's
    x, v, a at the step ends (scipy BPoly.from_derivatives, error O(h^6), above DOPRI5's
    O(h^5) steps), velocities by its derivative; accelerations and the wall force by the
    model's forces at that interpolated state, as the reference's adaptive pairs sample
    theirs (the engine computed none at the grid's times)."""
    from scipy.interpolate import BPoly

    keep = np.concatenate(([True], np.diff(t) > 0))  # a repeated final time, if the engine wrote one
    grid = np.arange(model.n_steps + 1) * model.step
    if extra:
        x, v, a = (np.column_stack((q, extra[f"occupant_{k}"])) for q, k in ((x, "x"), (v, "v"), (a, "a")))
    X, V = np.empty((len(grid), x.shape[1])), np.empty((len(grid), x.shape[1]))
    for i in range(x.shape[1]):
        curve = BPoly.from_derivatives(t[keep], np.column_stack((x[keep, i], v[keep, i], a[keep, i])))
        X[:, i], V[:, i] = curve(grid), curve.derivative()(grid)
    A, W = np.empty_like(X), np.empty(len(grid))
    sampled_forces(X, V, *parameters(model), A, W)
    n = model.n
    extra = {"occupant_x": X[:, n], "occupant_v": V[:, n], "occupant_a": A[:, n]} if extra else {}
    return grid, X[:, :n], V[:, :n], A[:, :n], W, extra
