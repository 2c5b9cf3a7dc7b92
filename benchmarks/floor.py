"""The floor every benchmark divides by: a minimal compiled loop of the seed's method.

    a = F(x, v) / m;   v += a dt;   x += v dt       (semi-implicit Euler)

on the seed's chain, linear springs and dampers and the penalty wall, storing x and v at
every step: the least a compiled run of this model can cost on this machine. The same
loop for every benchmark, so each ratio says how far an implementation is from it, and
ratios from machines that differ by 2x in absolute speed can be compared.

`interleaved` times several functions in turn, round after round, and gives each one's
median: the machines here drift by tens of percent over seconds, and interleaving puts
every function under the same drift. Between processes the floor itself moves by up to
2x (measured 0.69 to 1.44 ms here, with glibc's allocator pinned or not), so a ratio is
read within one run, and a target is checked over several runs.
"""

from __future__ import annotations

import statistics
import time

import numpy as np
from numba import njit

from crashval import reference


@njit(cache=True)
def _loop(x, v, dt, n_steps, m, k, c, rest, kw, X, V):
    n = x.shape[0]
    a = np.empty(n)
    for j in range(n_steps):
        X[j] = x
        V[j] = v
        for i in range(n):
            a[i] = 0.0
        for i in range(n - 1):
            f = k[i] * (x[i + 1] - x[i] - rest[i]) + c[i] * (v[i + 1] - v[i])
            a[i] += f
            a[i + 1] -= f
        if x[0] < 0.0:
            a[0] -= kw * x[0]
        for i in range(n):
            v[i] += a[i] / m[i] * dt
            x[i] += v[i] * dt
    X[n_steps] = x
    V[n_steps] = v


@njit(cache=True)
def _loop_all(x, v, dt, n_steps, m, k, c, rest, kw, X, V, A, W):
    """_loop also storing the accelerations and the wall force, as the reference does: not
    the floor, the part of the distance to it that keeping those histories explains."""
    n = x.shape[0]
    for j in range(n_steps + 1):
        X[j] = x
        V[j] = v
        a = A[j]
        for i in range(n):
            a[i] = 0.0
        for i in range(n - 1):
            f = k[i] * (x[i + 1] - x[i] - rest[i]) + c[i] * (v[i + 1] - v[i])
            a[i] += f
            a[i + 1] -= f
        wall = -kw * x[0] if x[0] < 0.0 else 0.0
        a[0] += wall
        W[j] = wall
        for i in range(n):
            a[i] /= m[i]
        if j == n_steps:
            break
        for i in range(n):
            v[i] += a[i] * dt
            x[i] += v[i] * dt


def floor_run(model=None, every_history: bool = False):
    """A function running the minimal loop once on `model` (the seed by default), its
    histories allocated as a run's are; with `every_history`, _loop_all."""
    model = model or reference.load_preset("seed")
    m, k, c = model.mass, np.asarray(model.stiffness, float), np.asarray(model.damping, float)
    rest, kw, x0, v0 = model.rest_lengths, float(model.wall_stiffness), model.x0, model.v0
    steps, dt, n = model.n_steps, model.step, model.n

    def run():
        X, V = np.empty((steps + 1, n)), np.empty((steps + 1, n))
        _loop(x0.copy(), v0.copy(), dt, steps, m, k, c, rest, kw, X, V)
        return X, V

    def run_all():
        X, V, A = (np.empty((steps + 1, n)) for _ in range(3))
        W = np.empty(steps + 1)
        _loop_all(x0.copy(), v0.copy(), dt, steps, m, k, c, rest, kw, X, V, A, W)
        return X, V

    if every_history:
        run_all()
        return run_all
    run()  # compile or load the cache
    return run


def interleaved(functions: dict, rounds: int, warmup: int = 3) -> dict[str, float]:
    """{name: median time in s} of each function, called in turn `rounds` times after
    `warmup` rounds."""
    for _ in range(warmup):
        for fn in functions.values():
            fn()
    times = {name: [] for name in functions}
    for _ in range(rounds):
        for name, fn in functions.items():
            start = time.perf_counter()
            fn()
            times[name].append(time.perf_counter() - start)
    return {name: statistics.median(t) for name, t in times.items()}
