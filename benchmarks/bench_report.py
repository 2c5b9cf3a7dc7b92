"""Time the seed report: the whole `crashval run --preset seed` command in a new process
(what a student waits for on `make run`), then in this process the runs, and building
index.html and its figures from them.

    python benchmarks/bench_report.py

The target (issue 13): the whole command in at most 5 s on a machine whose floor
(benchmarks/floor.py) is 2.5 ms, scaled by this one's floor / 2.5 ms. Printed with the
floor, and the report's parts: the figures are drawn half in a forked child.
"""

from __future__ import annotations

import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from floor import floor_run, interleaved

import crashval

TARGET_S = 5.0  # the whole command, on a 2.5 ms floor


def main() -> None:
    floor = interleaved({"floor": floor_run()}, 20)["floor"]
    with tempfile.TemporaryDirectory() as tmp:
        command = [sys.executable, "-m", "crashval", "run", "--preset", "seed", "--out", tmp, "--force"]
        subprocess.run(command, check=True, capture_output=True)  # the numba cache, warm
        times = []
        for _ in range(5):  # the median of five: this machine drifts by tens of percent over seconds
            start = time.perf_counter()
            subprocess.run(command, check=True, capture_output=True)
            times.append(time.perf_counter() - start)
        whole = statistics.median(times)
    start = time.perf_counter()
    results = crashval.run("seed")
    run_time = time.perf_counter() - start
    with tempfile.TemporaryDirectory() as tmp:
        start = time.perf_counter()
        results.report(Path(tmp))
        build = time.perf_counter() - start
    print(f"crashval run --preset seed, a new process: {whole:.2f} s, the median of five "
          f"({', '.join(f'{t:.2f}' for t in sorted(times))}; floor {floor * 1e3:.3f} ms)")
    print(f"  in this process: runs {run_time:.2f} s, report (figures + index.html + results) {build:.2f} s")
    goal = TARGET_S * floor / 2.5e-3
    print(f"target: at most {TARGET_S:g} s on a 2.5 ms floor, so {goal:.2f} s here: "
          f"{'met' if whole <= goal else 'NOT met'} ({whole:.2f} s; {whole:.2f} <= {TARGET_S:g} s unscaled: "
          f"{'yes' if whole <= TARGET_S else 'no'})")


if __name__ == "__main__":
    main()
