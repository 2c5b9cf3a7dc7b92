"""Time each run on the seed preset, in one process, and print the ratios to the reference.

    python benchmarks/bench_engines.py [--preset NAME] [--repeat N]

With a preset that has crush laws (seed-plastic, kamal-like) it also times Exudyn on the
same chain with linear springs: the ratio is what the symbolic crush law and the
once-a-step commit cost.

Each time is the best of N runs after three warm-up runs: the first pays numba's
compilation or cache load and the engines' imports, and the next ones let the allocator
settle (the seed's histories are 5 MB a run; the first few dozen runs take up to 2x longer
while glibc still maps fresh pages for them). The first run after compilation is printed
too. Every run records the full histories: every mass, every step. The issue's target: the reference's seed run under 5 ms.
"""

from __future__ import annotations

import argparse
import dataclasses
import time

from crashval import engines, reference

TARGET_S = 5e-3


def best_time(fn, repeat: int, warmup: int = 3) -> float:
    for _ in range(warmup):
        fn()
    times = []
    for _ in range(repeat):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return min(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--preset", default="seed")
    parser.add_argument("--repeat", type=int, default=5)
    args = parser.parse_args()
    model = reference.load_preset(args.preset)
    runs = ["reference", "reference:velocity-verlet", "exudyn", "pybullet", "pybullet:exact"]
    print(f"{args.preset}: {model.n} masses, {model.n_steps} steps, full histories; "
          f"best of {args.repeat} after 3 warm-up runs")
    reference.solve(model)  # compile or load the numba cache
    start = time.perf_counter()
    reference.solve(model)
    first = time.perf_counter() - start
    times = {name: best_time(lambda name=name: engines.run(model, name), args.repeat) for name in runs}
    metrics_time = best_time(lambda: reference.compute(model, engines.run(model, "reference")), args.repeat) \
        - times["reference"]
    for name, t in times.items():
        print(f"  {name:28s} {t * 1e3:9.2f} ms  {t / times['reference']:8.1f} x reference")
    if model.has_crush:
        linear = dataclasses.replace(model, crush=())
        t = best_time(lambda: engines.run(linear, "exudyn"), args.repeat)
        print(f"  {'exudyn, linear springs':28s} {t * 1e3:9.2f} ms: the crush laws cost "
              f"{times['exudyn'] / t:.2f} x in Exudyn")
    print(f"  {'metrics (one trajectory)':28s} {metrics_time * 1e3:9.2f} ms")
    print(f"  {'reference, first after compile':28s} {first * 1e3:9.2f} ms")
    if args.preset == "seed":  # the target is the seed's
        verdict = "met" if times["reference"] < TARGET_S else "NOT met"
        print(f"target: reference seed run under {TARGET_S * 1e3:g} ms: {verdict} ({times['reference'] * 1e3:.2f} ms)")


if __name__ == "__main__":
    main()
