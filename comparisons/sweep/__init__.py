"""Parameter sweeps: what is varied (spec), running the variants (chunk, here or on a Dask
cluster), the SQLite store (store), the engines across the space (verify), the page (page).

`sweep` is the whole study, as `crashval sweep` runs it; a saltelli:N or morris:N design adds
the metrics' sensitivity indices (sensitivity).
"""

from __future__ import annotations

import shlex
import sqlite3
from dataclasses import dataclass
from pathlib import Path

from crashval import engines
from crashval.reference import Model, ModelError
from crashval.reference.scenario import to_toml

from ..files import check_out, default_out, inside, output_file, output_folder
from ..publish import claim, publish
from . import chunk, cluster, page
from .sensitivity import Sensitivity, analyse
from .spec import Vary, kind, parse_vary, sample
from .store import Store, check_file
from .verify import Verification, verify

__all__ = ["Sensitivity", "SweepResult", "Vary", "Verification", "parse_vary", "sample", "sweep"]


@dataclass(frozen=True)
class SweepResult:
    """counts: variants, computed now, and how many have each status; verification: the
    engines across the space (None without verify); the files written; sensitivity: the
    metrics' indices of a saltelli or morris design (None for grid and lhs), also in
    OUT/sensitivity.json and the database's sensitivity table."""

    counts: dict[str, int]
    verification: Verification | None
    db: Path
    csv: Path | None
    index: Path
    sensitivity: Sensitivity | None = None

    @property
    def ok(self) -> bool:
        """No engine unexplained or unfinished on a verified variant (a sweep's diverged
        variants are results, not failures)."""
        return self.verification is None or self.verification.ok


def _check(model: Model, vary: list[str], how: str, out: Path, db: Path, csv: str | None, dask: str | None,
           chunk_size: int, count: int, runs: list[str], force: bool, meta: dict[str, str]) -> list[Vary]:
    """The request's varies; ModelError naming the option for anything it cannot run, before
    anything is written (a --db it refuses is read, never opened to write)."""
    if not vary:
        raise ModelError("--vary", "give at least one KEY=START:STOP:COUNT")
    varies = [parse_vary(text, model) for text in vary]
    if len({v.name for v in varies}) != len(varies):
        raise ModelError("--vary", "give each key once")
    sample(varies, how)
    if count < 0:
        raise ModelError("--verify", f"must be >= 0, got {count}")
    if chunk_size < 1:
        raise ModelError("--chunk", f"must be >= 1, got {chunk_size}")
    try:
        for name in runs:
            engines.parse(name)
    except engines.UnknownRun as exc:
        raise ModelError("--engines", str(exc)) from None
    check_out(out, force)
    if db.is_dir():
        raise ModelError("--db", f"{db} is a folder; give a file name")
    output_folder(str(db.absolute().parent), db.parent, "--db")
    try:
        check_file(db, [v.name for v in varies], meta)
    except ValueError as exc:
        raise ModelError("--db", str(exc)) from None
    if dask and dask != "local" and "://" not in dask and ":" not in dask:
        raise ModelError("--dask", f"{dask!r} is neither local nor a scheduler address (tcp://host:port)")
    output_file(csv, "--csv")
    if dask and dask != "local":  # reach the scheduler before anything is written
        problem = cluster.reachable(dask)
        if problem:
            raise ModelError("--dask", f"cannot reach the scheduler at {dask} ({problem})")
    return varies


def sweep(model: Model, vary: list[str], how: str = "grid", out: str | Path | None = None, db: str | Path | None = None,
          csv: str | None = None, dask: str | None = None, chunk_size: int = chunk.CHUNK, all_metrics: bool = False,
          count: int = 0, runs: list[str] | None = None, command: str = "",
          progress=chunk.Progress, force: bool = False) -> SweepResult:
    """Run every variant of `model` that `vary` (KEY=START:STOP:COUNT or KEY*=...) and `how`
    (grid, lhs:N, saltelli:N or morris:N) give, `chunk_size` variants a batch call and a transaction, into the SQLite file
    `db` (default OUT/sweep.sqlite; resumed where it holds some); with `count`, verify that
    many finished variants spread over the space on `runs` (default: every default engine
    run but the reference); write OUT/index.html (publish.publish: `force` for a folder
    holding files crashval did not write). ModelError for a request it cannot run."""
    requested = runs or engines.default_runs()
    out = output_folder(out, default_out(model.name, suffix="-sweep"))
    db = Path(db) if db else out / "sweep.sqlite"
    meta = {"scenario": to_toml(model), "vary": " ".join(vary), "sample": how,
            "metrics": "all" if all_metrics else "accumulated"}
    varies = _check(model, vary, how, out, db, csv, dask, chunk_size, count, requested, force, meta)
    runs = [n for n in dict.fromkeys(engines.canonical(n) for n in requested) if n != "reference"]
    db.parent.mkdir(parents=True, exist_ok=True)
    if (name := inside(db, out)) is not None:  # claimed first: a kill once SQLite has made its files leaves them ours
        claim(out, [name], "sweep-db")  # below --out too (OUT/db/x.sqlite): refused by every rerun, unclaimed
    try:
        store = Store(db, [v.name for v in varies], meta)
    except (ValueError, sqlite3.Error) as exc:
        raise ModelError("--db", str(exc)) from None
    try:
        counts = chunk.run(model, varies, how, store, dask=dask, chunk=chunk_size, histories=all_metrics,
                           progress=progress)
        if csv:
            store.export_csv(csv)
        rows = store.rows()
        indices = analyse(rows, varies, how) if kind(how) else None
        if indices is not None:
            store.write_sensitivity(indices.indices)
    finally:
        store.close()
    checked = verify(model, varies, rows, count, runs) if count else None
    command = command or "crashval " + shlex.join(["sweep", "--preset", model.name] + sum(
        (["--vary", v] for v in vary), []) + ["--sample", how] + (["--all-metrics"] if all_metrics else []))
    def build(folder: Path) -> None:
        page.build(rows, [v.name for v in varies], meta, folder, command, checked.html() if checked else "", indices)
        if indices is not None:
            indices.write(folder / "sensitivity.json")

    publish(out, {"sweep": build}, force, whole=False)
    return SweepResult(counts, checked, db, Path(csv) if csv else None, out / "index.html", indices)
