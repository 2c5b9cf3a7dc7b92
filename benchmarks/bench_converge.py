"""Time the convergence study of the seed preset: every reference method and engine setting
at six steps, the contact-free sweep, the stability study and the methods page.

    python benchmarks/bench_converge.py

The target: under 2 minutes on this 2-core machine.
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


if __name__ == "__main__":
    main()
