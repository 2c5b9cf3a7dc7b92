"""Variants per second of a seed sweep (stiffness x speed x damping), measured in one run:
the batch kernel on 1 core and on every core, the same through a Dask LocalCluster, and
the single-run path (solve + compute) in a loop, with every metric (CFC filters and OLC
included) and with only the metrics the kernel accumulates; then a seed-plastic sweep
(stiffness x yield force x speed) through the same kernel, and the whole README sweep
command (10,000 seed variants, its report included) in a new process.

    python benchmarks/bench_sweep.py [--variants N]

Each time per variant is also a ratio to the floor (benchmarks/floor.py). The targets
(issue 13), for a machine whose floor is 2.5 ms and scaled by this one's floor / 2.5 ms:
a 10,000-variant seed-plastic sweep in at most 30 s, the 10,000-variant seed sweep command
in at most 6 s. Each timing after a warm-up that compiles or loads the numba cache; the
Dask figure includes the cluster's start, as a user pays it.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time

import numba
from floor import floor_run, interleaved

from crashval import reference
from crashval.comparisons.sweep import chunk, spec
from crashval.comparisons.sweep.store import Store
from crashval.reference import batch

TARGET = (10_000, 10.0)  # variants, s
PLASTIC_TARGET_S = 30.0  # 10,000 seed-plastic variants, on a 2.5 ms floor
COMMAND_TARGET_S = 6.0  # the README's 10,000-variant seed sweep command, on a 2.5 ms floor
COMMAND = ["sweep", "--preset", "seed", "--vary", "vehicle.stiffness=4e5:1.6e6:25", "--vary", "impact.speed=8:20:20",
           "--vary", "vehicle.damping=100:2000:20"]


def sweep_time(varies, how, dask=None, preset="seed") -> float:
    with tempfile.TemporaryDirectory() as tmp:
        store = Store(os.path.join(tmp, "s.sqlite"), [v.name for v in varies], {"bench": how})
        start = time.perf_counter()
        chunk.run(reference.load_preset(preset), varies, how, store, dask=dask, progress=_Quiet)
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

    floor = interleaved({"floor": floor_run()}, 20)["floor"]
    scale = floor / 2.5e-3
    plastic = reference.load_preset("seed-plastic")
    side = max(1, round(args.variants ** (1 / 3)))
    varies = [spec.parse_vary(f"vehicle.stiffness*=0.5:2:{side}", plastic),
              spec.parse_vary(f"vehicle.crush.yield_force*=0.5:2:{side}", plastic),
              spec.parse_vary(f"impact.speed=8:20:{side}", plastic)]
    chunk.run_chunk(reference.scenario.to_dict(plastic), varies, list(enumerate(spec.sample(varies, "grid")))[:8])
    elapsed = sweep_time(varies, "grid", preset="seed-plastic")
    per = elapsed / side ** 3
    print(f"seed-plastic sweep, {side ** 3} variants (stiffness x yield force x speed): {elapsed:.2f} s, "
          f"{per * 1e3:.3f} ms a variant = {per / floor:.2f} x the floor ({floor * 1e3:.3f} ms)")
    goal = PLASTIC_TARGET_S * scale * side ** 3 / 10_000
    print(f"target: at most {PLASTIC_TARGET_S:g} s for 10,000 on a 2.5 ms floor, so {goal:.2f} s here: "
          f"{'met' if elapsed <= goal else 'NOT met'}")
    with tempfile.TemporaryDirectory() as tmp:
        start = time.perf_counter()
        subprocess.run([sys.executable, "-m", "crashval", *COMMAND, "--out", tmp, "--force"], check=True,
                       capture_output=True)
        whole = time.perf_counter() - start
    goal = COMMAND_TARGET_S * scale
    print(f"the README's sweep command (10,000 seed variants, report included, a new process): {whole:.2f} s; "
          f"target {COMMAND_TARGET_S:g} s on a 2.5 ms floor, so {goal:.2f} s here: {'met' if whole <= goal else 'NOT met'}")


if __name__ == "__main__":
    main()
