"""Variants per second of a seed sweep (stiffness x speed x damping), measured in one run:
the batch kernel on 1 core and on every core, the same through a Dask LocalCluster, and
the single-run path (solve + compute) in a loop, with every metric (CFC filters and OLC
included) and with only the metrics the kernel accumulates.

    python benchmarks/bench_sweep.py [--variants N]

The issue's target: 10,000 variants in under 10 s on this 2-core machine. Each timing
after a warm-up that compiles or loads the numba cache; the Dask figure includes the
cluster's start, as a user pays it.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time

import numba

from crashval import reference
from crashval.comparisons.sweep import chunk, spec
from crashval.comparisons.sweep.store import Store
from crashval.reference import batch

TARGET = (10_000, 10.0)  # variants, s


def sweep_time(varies, how, dask=None) -> float:
    with tempfile.TemporaryDirectory() as tmp:
        store = Store(os.path.join(tmp, "s.sqlite"), [v.name for v in varies], {"bench": how})
        start = time.perf_counter()
        chunk.run(reference.load_preset("seed"), varies, how, store, dask=dask, progress=_Quiet)
        elapsed = time.perf_counter() - start
        store.close()
    return elapsed


class _Quiet:
    def __init__(self, *args):
        pass

    def update(self, count):
        pass


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--variants", type=int, default=TARGET[0])
    args = parser.parse_args()
    side = max(1, round(args.variants ** (1 / 3)))
    seed = reference.load_preset("seed")
    varies = [spec.parse_vary(f"vehicle.stiffness=4e5:1.6e6:{side}", seed),
              spec.parse_vary(f"impact.speed=8:20:{side}", seed),
              spec.parse_vary(f"vehicle.damping=100:2000:{side}", seed)]
    count = side ** 3
    chunk.run_chunk(reference.scenario.to_dict(seed), varies, list(enumerate(spec.sample(varies, "grid")))[:8])
    cores = numba.config.NUMBA_NUM_THREADS
    rates = {}
    for threads in sorted({1, cores}):
        numba.set_num_threads(threads)
        rates[f"batch kernel, {threads} core{'s' * (threads > 1)}"] = count / sweep_time(varies, "grid")
    numba.set_num_threads(cores)
    rates["batch kernel, Dask LocalCluster (incl. start)"] = count / sweep_time(varies, "grid", dask="local")
    loop = [spec.build(reference.scenario.to_dict(seed), varies, p) for p in spec.sample(varies, "grid")[:200]]
    start = time.perf_counter()
    for model in loop:
        reference.compute(model, reference.solve(model))
    rates["single-run path in a loop"] = len(loop) / (time.perf_counter() - start)
    start = time.perf_counter()
    for model in loop:  # the fair comparison: only the metrics the kernel accumulates
        reference.compute(model, reference.solve(model), names=list(batch.METRICS))
    rates["single-run loop, the kernel's metrics only"] = len(loop) / (time.perf_counter() - start)
    single = rates["single-run path in a loop"]
    print(f"seed sweep, {count} variants (stiffness x speed x damping), {os.cpu_count()} cores")
    for name, rate in rates.items():
        print(f"  {name:46s} {rate:9.0f} variants/s  {rate / single:6.1f} x the single-run loop")
    best = max(rates[k] for k in rates if k.startswith("batch kernel,") and "Dask" not in k)
    seconds = TARGET[0] / best
    print(f"target: {TARGET[0]} variants under {TARGET[1]:g} s: {'met' if seconds < TARGET[1] else 'NOT met'} "
          f"({seconds:.2f} s at {best:.0f} variants/s)")


if __name__ == "__main__":
    main()
