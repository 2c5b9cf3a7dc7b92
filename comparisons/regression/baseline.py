"""Baselines: a folder of plain, diffable files that a regression check compares with.

    baseline.json          the scenario, crashval's version, and per run: engine, variant,
                           versions, settings, metrics (keys sorted, one value a line)
    histories/<run>.csv    t_s, wall_force_kN, front_displacement_m, rear_velocity_m_per_s
                           at 10 kHz, one row a sample
"""

from __future__ import annotations

import csv
import errno
import io
import json
import math
import re
from pathlib import Path
from typing import Any

import numpy as np

from crashval.reference import DEFINITIONS, Model, ModelError, reading
from crashval.reference.scenario import from_dict

from ..verify import ratings

FORMAT = 1
MAX_RUNS = 100  # a baseline's runs, each run again by `crashval check`: every engine variant crashval has is fewer
RUN_NAME = re.compile(r"[A-Za-z][A-Za-z0-9_.+-]{0,99}(:[A-Za-z0-9_.+-]{1,100})?")  # what a registered run is called
COLUMNS = ["t_s"] + [f"{name}_{unit.replace('/', '_per_')}" for name, (unit, _) in ratings.HISTORIES.items()]


class BaselineError(ValueError):
    """A missing, corrupt or unusable baseline or tolerance file: exit 2."""


def write(folder: Path, results: Any) -> list[Path]:
    """Write the baseline of finished Results (the OK runs, with their trajectories)."""
    folder = Path(folder)
    (folder / "histories").mkdir(parents=True, exist_ok=True)
    runs = {name: {"engine": r.engine, "variant": r.variant, "versions": r.versions, "settings": r.settings,
                   "metrics": r.metrics} for name, r in results.runs.items() if r.ok}
    doc = {"format": FORMAT, "crashval_version": results.crashval_version, "created": results.created,
           "scenario": results.scenario, "history_rate_hz": ratings.RATE_HZ, "runs": runs}
    written = [folder / "baseline.json"]
    written[0].write_text(json.dumps(doc, indent=2, sort_keys=True) + "\n")
    for name in runs:
        h = ratings.resampled(results.runs[name].trajectory)
        buffer = io.StringIO()
        out = csv.writer(buffer, lineterminator="\n")
        out.writerow(COLUMNS)
        for row in zip(h["t"], *(h[k] for k in ratings.HISTORIES)):
            out.writerow([repr(float(x)) for x in row])
        path = folder / "histories" / f"{_file_name(name)}.csv"
        path.write_text(buffer.getvalue())
        written.append(path)
    return written


def _file_name(run_name: str) -> str:
    return run_name.replace(":", "__")


def read(folder: str | Path) -> dict[str, Any]:
    """The baseline in `folder`: its document, with each run's histories under "histories";
    BaselineError if anything is missing or malformed."""
    folder = Path(folder)
    path = folder / "baseline.json"
    try:
        text = reading.read_text(path, "BASELINE", reading.MAX_BASELINE_BYTES, "baseline.json")
    except reading.Unreadable as exc:
        if exc.errno in (errno.ENOENT, errno.ENOTDIR):
            raise BaselineError(f"BASELINE: {folder} has no baseline.json (write one with crashval baseline)") from None
        raise BaselineError(str(exc)) from None
    try:
        doc = json.loads(text)
        if doc.get("format") != FORMAT:
            raise BaselineError(f"BASELINE: {path}: format {doc.get('format')!r}, this crashval reads {FORMAT}")
        if len(doc["runs"]) > MAX_RUNS:  # each is run again by a check
            raise BaselineError(f"BASELINE: {path} holds {len(doc['runs'])} runs; up to {MAX_RUNS}")
        for name, run in doc["runs"].items():
            if not isinstance(name, str) or not RUN_NAME.fullmatch(name):  # it names a file: it stays in histories/
                raise BaselineError(f"BASELINE: {path}: run name {name!r} is not one; allowed: ENGINE or "
                                    "ENGINE:VARIANT of letters, digits and . _ + -")
            unknown = set(run["metrics"]) - set(DEFINITIONS)
            if unknown:  # metrics are extended, never renamed: an unknown one is not ours
                raise BaselineError(f"BASELINE: {path}: run {name} has metrics this crashval does not know: "
                                    f"{', '.join(sorted(unknown))}")
            for key, value in run["metrics"].items():
                if value is not None and (isinstance(value, bool) or not isinstance(value, (int, float))
                                          or not math.isfinite(value)):
                    raise BaselineError(f"BASELINE: {path}: runs.{name}.metrics.{key} is {value!r}; allowed: a "
                                        "finite number, or null for a metric that is not defined")
            run["histories"] = _read_histories(folder / "histories" / f"{_file_name(name)}.csv")
        from_dict(doc["scenario"], doc["scenario"].get("name", "baseline"))
    except BaselineError:
        raise
    except ModelError as exc:
        raise BaselineError(f"BASELINE: {path}: its scenario is invalid: {exc}") from None
    except (ValueError, KeyError, TypeError, AttributeError, RecursionError) as exc:
        raise BaselineError(f"BASELINE: {path} is corrupt ({type(exc).__name__}: {str(exc)[:200]})") from None
    if not doc["runs"]:
        raise BaselineError(f"BASELINE: {path} holds no runs")
    return doc


def _read_histories(path: Path) -> dict[str, np.ndarray]:
    try:
        text = reading.read_text(path, "BASELINE", reading.MAX_HISTORY_BYTES, "a history file")
    except reading.Unreadable as exc:  # not a ModelError to read(): that says the scenario is invalid
        if exc.errno in (errno.ENOENT, errno.ENOTDIR):
            raise BaselineError(f"BASELINE: missing history file {path}") from None
        raise BaselineError(str(exc)) from None
    rows = list(csv.reader(text.splitlines()))
    if not rows or rows[0] != COLUMNS:
        raise BaselineError(f"BASELINE: {path}: header must be {','.join(COLUMNS)}")
    try:
        data = np.array(rows[1:], dtype=float)
    except ValueError as exc:
        raise BaselineError(f"BASELINE: {path}: {exc}") from None
    if data.ndim != 2 or data.shape[0] < 2 or not np.isfinite(data).all():
        raise BaselineError(f"BASELINE: {path}: needs at least two finite rows")
    return {"t": data[:, 0], **{name: data[:, i + 1] for i, name in enumerate(ratings.HISTORIES)}}


def baseline_model(doc: dict[str, Any]) -> Model:
    return from_dict(doc["scenario"], doc["scenario"].get("name", "baseline"))
