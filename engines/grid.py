"""Step ends of an error-controlled engine run, put on the model's fixed grid."""

from __future__ import annotations

import numpy as np

from crashval.reference import Model
from crashval.reference.integrators import parameters
from crashval.reference.integrators.embedded import sampled_forces


def on_grid(model: Model, t: np.ndarray, x: np.ndarray, v: np.ndarray, a: np.ndarray, extra: dict):
    """The step ends an engine recorded (times t; Exudyn and Drake keep no dense output), put
    on the model's grid: positions by the quintic Hermite interpolant of each coordinate's
    x, v, a at the step ends (hermite5, error O(h^6), above DOPRI5's O(h^5) steps),
    velocities by its derivative; accelerations and the wall force by the
    model's forces at that interpolated state, as the reference's adaptive pairs sample
    theirs (the engine computed none at the grid's times)."""
    keep = np.concatenate(([True], np.diff(t) > 0))  # a repeated final time, if the engine wrote one
    grid = np.arange(model.n_steps + 1) * model.step
    if extra:
        x, v, a = (np.column_stack((q, extra[f"occupant_{k}"])) for q, k in ((x, "x"), (v, "v"), (a, "a")))
    X, V = hermite5(t[keep], x[keep], v[keep], a[keep], grid)
    A, W = np.empty_like(X), np.empty(len(grid))
    sampled_forces(X, V, *parameters(model), A, W)
    n = model.n
    extra = {"occupant_x": X[:, n], "occupant_v": V[:, n], "occupant_a": A[:, n]} if extra else {}
    return grid, X[:, :n], V[:, :n], A[:, :n], W, extra


def hermite5(t: np.ndarray, x: np.ndarray, v: np.ndarray, a: np.ndarray, times: np.ndarray):
    """(X, V) at `times` of the piecewise quintic through each interval's ends with their
    values x, first derivatives v and second derivatives a (rows per time t, increasing;
    columns per coordinate): the interpolant scipy's BPoly.from_derivatives builds, in
    closed form (with s = (time - t_i) / h_i, the quintic Hermite basis), vectorised over
    times and coordinates where BPoly loops over intervals in Python."""
    i = np.clip(np.searchsorted(t, times, side="right") - 1, 0, len(t) - 2)
    h = (t[i + 1] - t[i])[:, None]
    s = ((times - t[i])[:, None]) / h
    s2, s3 = s * s, s * s * s
    s4, s5 = s3 * s, s3 * s2
    x0, v0, a0, x1, v1, a1 = x[i], v[i] * h, a[i] * h * h, x[i + 1], v[i + 1] * h, a[i + 1] * h * h
    X = (x0 * (1 - 10 * s3 + 15 * s4 - 6 * s5) + v0 * (s - 6 * s3 + 8 * s4 - 3 * s5)
         + a0 * (0.5 * s2 - 1.5 * s3 + 1.5 * s4 - 0.5 * s5) + x1 * (10 * s3 - 15 * s4 + 6 * s5)
         + v1 * (-4 * s3 + 7 * s4 - 3 * s5) + a1 * (0.5 * s3 - s4 + 0.5 * s5))
    dX = (x0 * (-30 * s2 + 60 * s3 - 30 * s4) + v0 * (1 - 18 * s2 + 32 * s3 - 15 * s4)
          + a0 * (s - 4.5 * s2 + 6 * s3 - 2.5 * s4) + x1 * (30 * s2 - 60 * s3 + 30 * s4)
          + v1 * (-12 * s2 + 28 * s3 - 15 * s4) + a1 * (1.5 * s2 - 4 * s3 + 2.5 * s4))
    return X, dX / h
