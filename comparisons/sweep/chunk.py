"""Running a sweep: variants of one scenario through the reference's batch kernel
(reference.batch) in chunks, each chunk stored in one transaction (sweep.store), here or
on a Dask cluster (sweep.cluster)."""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from typing import Any

from crashval.reference import DIVERGENCE_ENERGY_FACTOR, Model, ModelError, batch
from crashval.reference.model import stable_step
from crashval.reference.scenario import to_dict

from ..status import Status
from .cluster import run_chunks
from .spec import Vary, builder, sample
from .store import variant_key

CHUNK = 500  # variants per batch call and per transaction


def run_chunk(base: dict[str, Any], varies: list[Vary], chunk: list[tuple[int, dict[str, float]]],
              histories: bool = False) -> list[dict]:
    """Rows of a chunk of (index, parameters), through the batch kernel (with `histories`,
    the CFC-filtered peaks and the OLC too); an invalid or diverging variant is a row with
    its reason. Pure: the same chunk gives the same rows (workers call it too)."""
    rows, batched = [], []
    build = builder(base, varies)
    for idx, params in chunk:
        row = {"key": variant_key(params), "idx": idx, "params": params, "metrics": {}, "status": Status.OK.value,
               "reason": None}
        try:
            model = build(params)
        except ModelError as exc:
            row.update(status=Status.INVALID.value, reason=str(exc))
            rows.append(row)
            continue
        rows.append(row)
        batched.append((row, model))
    for (row, model), (metrics, diverged) in zip(batched, batch.run([m for _, m in batched], histories)):
        if diverged is None:
            row["metrics"] = metrics
            if not histories:
                row["reason"] = f"batch kernel: the CFC-filtered peaks and the OLC {batch.NOT_ACCUMULATED}"
        else:
            row.update(status=Status.DIVERGED.value, reason=_diverged(model, diverged))
    return rows


def _diverged(model: Model, t: float) -> str:
    """Why a variant that diverged at t (s) is no result, with its stability limit."""
    return (f"energy left {DIVERGENCE_ENERGY_FACTOR:g} x KE_0 at t = {t:.6g} s; semi-implicit Euler is stable "
            f"below dt = {stable_step(model):.4g} s (dt = {model.step:g} s)")


class Progress:
    """A bar with rate and time left on a terminal; otherwise a plain line after the first
    chunk, then every `every` s, and at the end."""

    def __init__(self, total: int, done: int, stream=None, every: float = 5.0):
        stream = stream or sys.stderr  # the command's stderr now, not the one at import
        self.total, self.done, self.stream, self.every = total, done, stream, every
        self.start = self.last = time.monotonic()
        self.first = done
        self.tty = stream.isatty()

    def update(self, count: int) -> None:
        self.done += count
        now = time.monotonic()
        rate = (self.done - self.first) / max(now - self.start, 1e-9)
        left = (self.total - self.done) / rate if rate > 0 else float("inf")
        text = f"{self.done}/{self.total} variants, {rate:.0f}/s, {left:.0f} s left"
        if self.tty:
            filled = int(30 * self.done / max(self.total, 1))
            self.stream.write(f"\r[{'#' * filled}{'.' * (30 - filled)}] {text}   ")
            if self.done >= self.total:
                self.stream.write("\n")
        elif self.done - count == self.first or now - self.last >= self.every or self.done >= self.total:
            self.stream.write(text + "\n")
            self.last = now
        self.stream.flush()


def run(model: Model, varies: list[Vary], how: str, store, dask: str | None = None, chunk: int = CHUNK,
        histories: bool = False, progress: Callable[[int, int], Progress] = Progress) -> dict[str, int]:
    """Run every variant not yet in `store`, a chunk per transaction; counts by status."""
    base = to_dict(model)
    variants = list(enumerate(sample(varies, how)))
    done = store.done()
    todo = [(i, p) for i, p in variants if variant_key(p) not in done]
    chunks = [todo[i:i + chunk] for i in range(0, len(todo), chunk)]
    bar = progress(len(variants), len(variants) - len(todo))
    if dask:
        for rows in run_chunks(run_chunk, dask, base, varies, chunks, histories):
            store.write(rows)
            bar.update(len(rows))
    else:
        for chunk in chunks:
            rows = run_chunk(base, varies, chunk, histories)
            store.write(rows)
            bar.update(len(rows))
    return {"variants": len(variants), "computed": len(todo), **store.counts()}
