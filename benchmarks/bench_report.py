"""Time the seed report: the run, then building index.html and its figures from it.

    python benchmarks/bench_report.py

The target: the whole report for the seed preset renders in under 15 s.
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import crashval

TARGET_S = 15.0


def main() -> None:
    start = time.perf_counter()
    results = crashval.run("seed")
    run_time = time.perf_counter() - start
    with tempfile.TemporaryDirectory() as tmp:
        start = time.perf_counter()
        results.report(Path(tmp))
        build = time.perf_counter() - start
    print(f"seed: runs {run_time:.2f} s, report (8 figures + index.html) {build:.2f} s, "
          f"{build / run_time:.1f} x the runs")
    print(f"target: report under {TARGET_S:g} s: {'met' if build < TARGET_S else 'NOT met'} ({build:.2f} s)")


if __name__ == "__main__":
    main()
