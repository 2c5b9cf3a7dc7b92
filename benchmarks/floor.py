"""The floor every benchmark divides by: a minimal compiled loop of the seed's method.

    a = F(x, v) / m;   v += a dt;   x += v dt       (semi-implicit Euler)

on the seed's chain, linear springs and dampers and the penalty wall, storing x and v at
every step: the least a compiled run of this model can cost on this machine. The same
loop for every benchmark, so each ratio says how far an implementation is from it, and
ratios from machines that differ by 2x in absolute speed can be compared.

`interleaved` times several functions in turn, round after round, and gives each one's
median: the machines here drift by tens of percent over seconds, and interleaving puts
every function under the same drift.

The floor once moved by 2x between runs of a benchmark (0.66 to 1.77 ms). Two causes,
each measured here, and what the benchmarks do about them:
- glibc's malloc gives a freed block of a run's size (the seed's histories are 1.8 MB an
  array) back to the kernel or keeps it, depending on the process's earlier allocations;
  a run whose histories are faulted in afresh took 1.75 ms, 0.73 ms with freed memory
  kept. Importing this module keeps it (retain_freed_memory), so the ratios compare
  compute, not page faults.
- after a parallel region, numba's OpenMP workers spin-wait for more work; on 2 cores
  they took the core from the single-threaded runs timed next to them (the floor 0.69 ->
  0.96 to 1.33 ms when interleaved with the batch kernel). Parallel code is timed in
  rounds of its own (bench_engines).
"""

from __future__ import annotations

import ctypes
import ctypes.util
import statistics
import time

import numpy as np
from numba import njit

from crashval import reference

# glibc's mallopt parameters (malloc.h), and the largest mmap threshold it accepts on 64-bit.
M_TRIM_THRESHOLD, M_MMAP_THRESHOLD, MMAP_THRESHOLD_MAX = -1, -3, 32 * 2**20


def retain_freed_memory() -> bool:
    """Have glibc's malloc keep freed blocks up to 32 MB in the process for the next
    allocation (no page faults on reuse); False where there is no glibc mallopt, and the
    platform's own policy holds."""
    try:
        mallopt = ctypes.CDLL(ctypes.util.find_library("c") or None).mallopt
    except (OSError, AttributeError):
        return False
    return bool(mallopt(M_MMAP_THRESHOLD, MMAP_THRESHOLD_MAX) and mallopt(M_TRIM_THRESHOLD, 2**31 - 1))


RETAINED = retain_freed_memory()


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
