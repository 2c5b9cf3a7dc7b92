"""numba's cache, compiled once before the test workers start.

numba compiles a cache=True function on its first call in a process and writes the result
beside its source (__pycache__). In a fresh clone the cache is empty, so each pytest-xdist
worker, and each command a test starts before a worker has written the cache, compiled the
same functions again: the seed's run alone compiles 25 of them in 17.5 s. `compile_all`
calls every compiled function of crashval's (through its runs of every engine, the batch
kernel, the metrics and the ratings) on tiny versions of the presets, in two processes that take
half the runs each. conftest runs it once a session, only when a source holding a compiled
function has changed since it last did (pytest's cache keeps the sources' stamps).
"""

from __future__ import annotations

import dataclasses
import hashlib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
# Every argument type a compiled function is specialised on: the linear chain, the plastic
# chain, the occupant, a chain with a crush curve and a restitution law.
PRESETS = ("seed", "seed-plastic", "seed-occupant", "camry-2018-ncap", "seed-claims-hunt-crossley")
PACKAGES = ("reference", "engines", "comparisons", "crashval")
STEPS = 20  # steps a warm-up run: the types are what compile, not the length


def stamp() -> str:
    """A digest of the (path, size, mtime) of every source with a compiled function: what
    numba's own cache index checks, so a changed source changes it."""
    digest = hashlib.sha256()
    for path in sorted(p for top in PACKAGES for p in (ROOT / top).glob("**/*.py")):
        if b"njit" in path.read_bytes():
            status = path.stat()
            digest.update(f"{path.relative_to(ROOT)}:{status.st_size}:{status.st_mtime_ns}\n".encode())
    return digest.hexdigest()


def _part(half: int) -> None:
    """The engine runs, batch runs, metrics and ratings of one half (0 or 1), in a pool's
    process whose output goes nowhere: the engines' libraries print from C (PyBullet's build
    time a connection), which would land in the terminal before the session's header."""
    import os
    import warnings

    quiet = os.open(os.devnull, os.O_WRONLY)
    os.dup2(quiet, 1)
    os.dup2(quiet, 2)

    import numpy as np

    import crashval
    from crashval import engines
    from crashval.comparisons.verify.iso18571 import iso18571
    from crashval.reference import batch, load_preset

    models = []
    for name in PRESETS:
        model = load_preset(name)
        models.append(dataclasses.replace(model, duration=STEPS * model.step))
    runs = [r for r in engines.allowed_runs() if not r.startswith(("octave", "external"))]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for model in models:  # crashval.run: the engines' runs, and the comparisons' predictions of them
            try:  # a run an engine refuses is a status in the results; an error here is the tests' to show
                crashval.run(model, engines=runs[half::2], extensions=False)
            except Exception:  # noqa: BLE001
                continue
        if half == 0:
            for model in models:
                for histories in (False, True):
                    try:
                        batch.run([model], histories)
                    except Exception:  # noqa: BLE001 - a model the kernel does not take
                        continue
        else:
            t = np.linspace(0.0, 0.1, 1001)
            iso18571(t, np.sin(40 * t), np.sin(40 * t + 0.1))


def compile_all() -> None:
    """_part(0) and _part(1) in two forked processes."""
    import multiprocessing

    with multiprocessing.get_context("fork").Pool(2) as pool:
        pool.map(_part, (0, 1))
