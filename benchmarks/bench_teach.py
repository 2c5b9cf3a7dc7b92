"""Time one change on the teaching page (`crashval teach`): a request to its endpoint, from
the query to the JSON the page draws, against the bare run it makes (engines.run at the same
settings), for the reference's methods and each engine's default run, on the seed.

    python benchmarks/bench_teach.py

The target (issue 17): "well under a second" a change; printed as the request's time and its
ratio to the bare run (what the page adds: the divergence check, the metrics, the energy
balance, the figures' columns, JSON and HTTP).
"""

from __future__ import annotations

import json
import statistics
import threading
import time
import urllib.request

from crashval import engines
from crashval.comparisons.teach import TeachServer, lesson
from crashval.reference import load_preset

TARGET_S = 1.0
REPEATS = 5


def _median(work) -> float:
    times = []
    for _ in range(REPEATS):
        start = time.perf_counter()
        work()
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def _change(server: TeachServer, controls: dict[str, str]) -> bytes:
    """One change as the page sends it: a POST of the controls as JSON (the only run the
    endpoint takes)."""
    request = urllib.request.Request(server.url + "api/run", json.dumps(controls).encode(),
                                     {"Content-Type": "application/json"})
    with urllib.request.urlopen(request) as answer:
        return answer.read()


def main() -> None:
    seed = load_preset("seed")
    server = TeachServer(seed, port=0)
    threading.Thread(target=server.serve, daemon=True).start()
    cases = [("reference", m) for m in ("semi-implicit-euler", "rk4", "newmark", "dopri5")]
    cases += [(run, "semi-implicit-euler") for run in lesson.runs() if run != "reference"]
    print(f"{'run':32s} {'request s':>10s} {'bare run s':>11s} {'ratio':>7s} {'x target':>9s}")
    for run, method in cases:
        controls = {"step": "1e-05", "engine": run, "method": method}
        name = f"reference:{method}" if run == "reference" else run
        model = lesson.variant(seed, lesson.parse({}, seed))
        _change(server, controls)  # warm: numba's cache, imports
        request = _median(lambda c=controls: _change(server, c))
        bare = _median(lambda n=name, m=model: engines.run(m, n))
        print(f"{name:32s} {request:10.3f} {bare:11.3f} {request / bare:7.2f} {request / TARGET_S:9.2f}")
    server.stop()


if __name__ == "__main__":
    main()
