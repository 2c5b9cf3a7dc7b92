"""Time the convergence study of the seed preset: every reference method and engine setting
at six steps, the contact-free sweep, the stability study and the methods page.

    python benchmarks/bench_converge.py

The target: under 2 minutes on this 2-core machine. Then the stability study's growth with
the chain's length, which sets its size limit (comparisons.studies.stability.MAX_MASSES):
the time at 15 to MAX_MASSES masses, the fitted exponent, and the largest as a ratio of
the seed's.
"""

from __future__ import annotations

import subprocess
import sys
import tempfile
import time
from pathlib import Path

TARGET_S = 120.0


def main() -> None:
    exe = Path(sys.executable).with_name("crashval")
    with tempfile.TemporaryDirectory() as tmp:
        start = time.perf_counter()
        subprocess.run([str(exe), "converge", "--preset", "seed", "--out", tmp], check=True,
                       stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        elapsed = time.perf_counter() - start
    print(f"crashval converge --preset seed: {elapsed:.1f} s, {elapsed / TARGET_S:.2f} x the target")
    print(f"target: under {TARGET_S:g} s: {'met' if elapsed < TARGET_S else 'NOT met'}")
    stability_growth()


def stability_growth() -> None:
    import numpy as np

    import crashval
    from crashval.comparisons.studies.stability import MAX_MASSES
    from crashval.reference.scenario import to_toml

    text = to_toml(crashval.load("seed"))
    sizes = [15, 30, 60, MAX_MASSES]
    seconds = []
    for n in sizes:
        start = time.perf_counter()
        crashval.stability(text.replace("masses = 15", f"masses = {n}"))
        seconds.append(time.perf_counter() - start)
        print(f"stability study, {n} masses: {seconds[-1]:.1f} s")
    exponent = np.polyfit(np.log(sizes), np.log(seconds), 1)[0]
    print(f"time ~ n^{exponent:.2f}; {MAX_MASSES} masses take {seconds[-1] / seconds[0]:.1f} x the seed's 15")


if __name__ == "__main__":
    main()
