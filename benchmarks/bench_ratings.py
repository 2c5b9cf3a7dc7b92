"""Time ISO/TS 18571 ratings: crashval's (comparisons.verify.iso18571, the time shift and
the DTW compiled into numba's cache) against TU Graz's objective_rating_metrics.

    python benchmarks/bench_ratings.py

Prints, each measured in this run: the first rating in each of two new processes (what
`crashval run` or `crashval check` pays before its first rating: compile, or cache load),
and the median of 20 ratings of one 1500-sample history (0.15 s at 10 kHz) as a ratio to
the library's. The target: at most 20 ms a rating (issue 13), on a machine whose minimal
seed loop takes 2.5 ms (benchmarks/bench_engines.py prints it).
"""

from __future__ import annotations

import subprocess
import sys
import time

import numpy as np

TARGET_MS = 20.0
FIRST = """
import time, numpy as np
import crashval  # as in the command: numba and the reference's kernels are loaded first
t = np.arange(1500) * 1e-4
a = np.sin(np.pi * np.clip((t - 0.01) / 0.06, 0, 1)) ** 2
b = 0.9 * np.sin(np.pi * np.clip((t - 0.012) / 0.06, 0, 1)) ** 2
start = time.perf_counter()
from {module} import {name} as R
imported = time.perf_counter()
R(np.column_stack([t, a]), np.column_stack([t, b])).overall_rating()
print(imported - start, time.perf_counter() - imported)
"""


def first_rating(module: str, name: str) -> tuple[float, float]:
    """(the import of the rating's module, the first rating), s, in a new process."""
    out = subprocess.run([sys.executable, "-c", FIRST.format(module=module, name=name)], check=True,
                         capture_output=True, text=True).stdout
    imported, first = out.split()[-2:]
    return float(imported), float(first)


def median_ms(cls, a: np.ndarray, b: np.ndarray, t: np.ndarray, repeats: int = 20) -> float:
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        cls(np.column_stack([t, a]), np.column_stack([t, b])).overall_rating()
        times.append(time.perf_counter() - start)
    return 1e3 * float(np.median(times))


def main() -> None:
    from floor import floor_run, interleaved
    from objective_rating_metrics.rating import ISO18571

    from crashval.comparisons.verify.iso18571 import Rating

    floor = interleaved({"floor": floor_run()}, 20)["floor"]

    for label, module, name in (("crashval", "crashval.comparisons.verify.iso18571", "Rating"),
                                ("objective_rating_metrics", "objective_rating_metrics.rating", "ISO18571")):
        for attempt in ("first", "second"):
            imported, first = first_rating(module, name)
            print(f"{attempt} new process, {label}: import {imported:.3f} s, first rating {first:.3f} s")
    t = np.arange(1500) * 1e-4
    rng = np.random.default_rng(0)
    a = np.sin(np.pi * np.clip((t - 0.01) / 0.06, 0, 1)) ** 2
    b = 0.9 * np.sin(np.pi * np.clip((t - 0.012) / 0.06, 0, 1)) ** 2 + 0.01 * rng.standard_normal(t.size)
    ours, theirs = median_ms(Rating, a, b, t), median_ms(ISO18571, a, b, t)
    print(f"one rating of 1500 samples: crashval {ours:.2f} ms, objective_rating_metrics {theirs:.2f} ms "
          f"({ours / theirs:.3f} x the library's)")
    scaled = TARGET_MS * floor / 2.5e-3
    print(f"target: at most {TARGET_MS:g} ms on a 2.5 ms floor; the floor here is {floor * 1e3:.3f} ms, so at most "
          f"{scaled:.2f} ms: {'met' if ours <= scaled else 'NOT met'} ({ours:.2f} ms)")


if __name__ == "__main__":
    main()
