"""Regression checks: a new run of a baseline's scenario and runs against the baseline.

Each metric must hold |new - baseline| <= abs + rel |baseline| (defaults below,
overridable per metric in a TOML file), each history its normalised max and RMS error and
its ISO/TS 18571 overall rating against the baseline's.
"""

from __future__ import annotations

import errno
import math
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from crashval.reference import DEFINITIONS, Model, reading
from crashval.reference.scenario import to_dict

from ..render.numbers import shown
from ..render.summary import verdict_cell
from ..verify import ratings
from ..verify.results import Rating
from .baseline import BaselineError

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

INF = float("inf")


@dataclass(frozen=True)
class Case:
    """One checked quantity: a run's metric ("metric"), history ("history"), a metric the
    baseline lacks ("new"), the run itself ("run": it did not finish) or its verdict against
    the reference ("verdict": crashval run's, failing where a metric is unexplained). ratio:
    difference / tolerance (residual / bound for a verdict; > 1 fails); message: baseline,
    now, difference and tolerance in words."""

    run: str
    quantity: str
    kind: str
    ok: bool
    ratio: float
    message: str
    unit: str | None = None
    baseline: float | None = None
    value: float | None = None
    diff: float | None = None
    tolerance: float | None = None
    rating: Rating | None = None


@dataclass(frozen=True)
class Tolerances:
    """Per metric (abs in the metric's unit, rel); per history the largest normalised max
    and RMS error and the smallest ISO 18571 overall rating."""

    metric_abs: dict[str, float]
    metric_rel: dict[str, float]
    max_error: dict[str, float]
    rms_error: dict[str, float]
    min_rating: dict[str, float]


# Defaults: a regression is any change beyond rounding. Runs are deterministic, so on one
# machine an unchanged model reproduces its baseline to the last bit; across machines and
# BLAS builds, sums reorder at the 1e-12 level. 1e-6 relative sits far above that and far
# below what a 1 % parameter change moves (1e-3 and more).
DEFAULT_REL, DEFAULT_ABS = 1e-6, 1e-9
DEFAULT_MAX_ERROR, DEFAULT_RMS_ERROR, DEFAULT_MIN_RATING = 1e-6, 1e-6, 0.94  # 0.94: "excellent"


def default_tolerances(step: float) -> Tolerances:
    """The defaults; a time metric gets half a sample, `step` / 2 s, as absolute tolerance."""
    abs_ = {k: (step / 2 if k.endswith("_time_s") else DEFAULT_ABS) for k in DEFINITIONS}
    names = list(ratings.HISTORIES)
    return Tolerances(abs_, dict.fromkeys(DEFINITIONS, DEFAULT_REL), dict.fromkeys(names, DEFAULT_MAX_ERROR),
                      dict.fromkeys(names, DEFAULT_RMS_ERROR), dict.fromkeys(names, DEFAULT_MIN_RATING))


def load_tolerances(path: str | Path, step: float) -> Tolerances:
    """Defaults overridden by a TOML file:
        [metrics.NAME] abs = ..., rel = ...      ([metrics] abs/rel: every metric)
        [histories.NAME] max_error, rms_error, min_rating   ([histories]: every history)"""
    try:
        data = tomllib.loads(reading.read_text(path, "--tolerances", reading.MAX_TOLERANCES_BYTES,
                                               "a tolerances file"))
    except reading.Unreadable as exc:  # a folder, a FIFO, a device, too large, no permission
        if exc.errno == errno.ENOENT:
            raise BaselineError(f"--tolerances: no such file {path}") from None
        raise BaselineError(f"--tolerances: cannot read {path} ({exc.reason})") from None
    except tomllib.TOMLDecodeError as exc:
        raise BaselineError(f"--tolerances: malformed TOML in {path}: {exc}") from None
    except RecursionError:
        raise BaselineError(f"--tolerances: malformed TOML in {path}: nested too deep") from None
    t = default_tolerances(step)
    unknown = set(data) - {"metrics", "histories"}
    if unknown:
        raise BaselineError(f"--tolerances: unknown table {sorted(unknown)[0]!r}; allowed: metrics, histories")
    _override(data.get("metrics", {}), DEFINITIONS, {"abs": t.metric_abs, "rel": t.metric_rel}, "metrics")
    _override(data.get("histories", {}), ratings.HISTORIES,
              {"max_error": t.max_error, "rms_error": t.rms_error, "min_rating": t.min_rating}, "histories")
    return t


def _override(table: dict, names, fields: dict[str, dict[str, float]], where: str) -> None:
    for key, value in table.items():
        if key in fields:  # applies to every name
            for name in fields[key]:
                fields[key][name] = _number(value, f"{where}.{key}")
        elif key in names and isinstance(value, dict):
            for field, number in value.items():
                if field not in fields:
                    raise BaselineError(f"--tolerances: {where}.{key}.{field}: unknown; allowed: {', '.join(fields)}")
                fields[field][key] = _number(number, f"{where}.{key}.{field}")
        else:
            raise BaselineError(f"--tolerances: {where}.{key}: unknown; allowed: {', '.join(fields)} or a "
                                f"{where[:-1]} name")


def _number(value: Any, where: str) -> float:
    """A tolerance: finite and >= 0; a minimum rating also at most 1 (ratings are 0..1)."""
    top = 1.0 if where.endswith("min_rating") else math.inf
    try:
        number = float(value) if isinstance(value, (int, float)) and not isinstance(value, bool) else math.nan
    except OverflowError:  # a TOML integer beyond any float
        number = math.inf
    if not (math.isfinite(number) and 0 <= number <= top):
        allowed = "a number from 0 to 1" if top == 1 else "a finite number >= 0"
        raise BaselineError(f"--tolerances: {where} must be {allowed}, got {value!r}")
    return number



#####WRITE


def compare_runs(doc: dict[str, Any], results: Any, tol: Tolerances) -> list[Case]:
    """One case per baseline run x metric and run x history of `results` against the
    baseline document `doc`; sorted worst first."""
    cases = []
    for name, base in doc["runs"].items():
        run = results.runs.get(name)
        if run is None or not run.ok:
            status = "missing" if run is None else run.status.value
            cases.append(Case(name, "run", "run", False, INF,
                              f"{name} did not finish: {status} {run.error or '' if run else ''}".strip()))
            continue
        for key in DEFINITIONS:
            if key not in base["metrics"]:  # added to crashval after the baseline was written
                cases.append(Case(name, key, "new", True, 0.0, f"not in the baseline (added since): now "
                                  f"{run.metrics[key]}; not checked until the baseline is rewritten"))
                continue
            cases.append(_metric_case(name, key, base["metrics"].get(key), run.metrics[key], tol))
        now = ratings.resampled(run.trajectory)
        for history in ratings.HISTORIES:
            cases.append(_history_case(name, history, base["histories"], now, tol))
        if name in results.comparison:
            cases.append(_verdict_case(name, results.comparison[name], results.states().get(name, "identical")))
    return sorted(cases, key=lambda c: -c.ratio)


def _verdict_case(run: str, comparison: dict[str, Any], state: str) -> Case:
    """The run's verdict against the reference, as `crashval run` gives it: it fails where a
    metric is unexplained, its message naming measured, predicted, residual and bound."""
    ratios = {k: abs(e.residual) / e.bound if e.bound else (0.0 if not e.residual else INF)
              for k, e in comparison.items() if e.residual is not None}
    bad = [k for k, e in comparison.items() if not e.ok]
    worst = max(ratios, key=ratios.get, default=None)
    shown = bad or ([worst] if worst else [])
    message = f"{state} against the reference" + "".join(
        f"; {k}: {verdict_cell(comparison[k])}" for k in shown)
    return Case(run, "verdict", "verdict", not bad, max(ratios.values(), default=0.0) if not bad else
                max([ratios.get(k, INF) for k in bad]), message)


def _metric_case(run: str, key: str, base: float | None, value: float | None, tol: Tolerances) -> Case:
    unit = DEFINITIONS[key][0]
    if base is None or value is None:
        ok = base is None and value is None
        return Case(run, key, "metric", ok, 0.0 if ok else INF,
                    "not defined in either" if ok else f"baseline {base}, now {value}: defined in one only",
                    unit, base, value)
    diff = abs(value - base)
    tolerance = tol.metric_abs[key] + tol.metric_rel[key] * abs(base)
    ratio = diff / tolerance if tolerance else (0.0 if diff == 0 else float("inf"))
    rel = f" ({100 * diff / abs(base):.3g} % relative)" if base else ""
    return Case(run, key, "metric", diff <= tolerance, ratio,
                f"baseline {base:.9g} {unit}, now {value:.9g} {unit}, difference {value - base:+.4g} {unit}{rel}, "
                f"tolerance {tolerance:.3g} {unit}", unit, base, value, value - base, tolerance)


def _history_case(run: str, history: str, base: dict[str, np.ndarray], now: dict[str, np.ndarray],
                  tol: Tolerances) -> Case:
    n = min(len(base["t"]), len(now["t"]))
    if len(base["t"]) != len(now["t"]) or not np.allclose(base["t"][:n], now["t"][:n], rtol=0, atol=1e-9):
        return Case(run, f"history:{history}", "history", False, INF,
                    f"the time grid changed: {len(base['t'])} samples to {base['t'][-1]:g} s in the baseline, "
                    f"{len(now['t'])} to {now['t'][-1]:g} s now")
    rated = {**ratings.iso18571(base["t"], base[history], now[history]), **ratings.errors(base[history], now[history])}
    limits = {"max_error": tol.max_error[history], "rms_error": tol.rms_error[history]}
    ratios = [rated[k] / limit if limit else (0.0 if rated[k] == 0 else float("inf")) for k, limit in limits.items()]
    rated_overall = rated["overall"] is not None  # None: not defined for the histories (a flat one)
    rating_ratio = ((1 - rated["overall"]) / (1 - tol.min_rating[history])
                    if rated_overall and tol.min_rating[history] < 1 else 0.0)
    ratio = max(ratios + [rating_ratio])
    ok = (rated["max_error"] <= limits["max_error"] and rated["rms_error"] <= limits["rms_error"]
          and (not rated_overall or rated["overall"] >= tol.min_rating[history]))
    iso = (f"ISO 18571 overall {rated['overall']:.3f} {rated['grade']} (minimum {tol.min_rating[history]:.3g}; "
           if rated_overall else "ISO 18571 overall not defined, so checked by the errors alone (")
    unit = ratings.HISTORIES[history][0]
    return Case(run, f"history:{history}", "history", ok, ratio,
                f"max error {rated['max_error']:.3g} (tolerance {limits['max_error']:.3g}), RMS error "
                f"{rated['rms_error']:.3g} (tolerance {limits['rms_error']:.3g}), {iso}"
                + ", ".join(f"{k} {shown(rated[k])}" for k in ("corridor", "phase", "magnitude", "slope")) + ")",
                unit=unit, rating=Rating(**rated, unit=unit))


def version_changes(doc: dict[str, Any], results: Any) -> list[str]:
    """One line per engine or crashval version that differs from the baseline's."""
    lines = []
    if doc.get("crashval_version") != results.crashval_version:
        lines.append(f"crashval changed: {doc.get('crashval_version')} -> {results.crashval_version}")
    for name, base in doc["runs"].items():
        run = results.runs.get(name)
        now = run.versions if run else {}
        for package in sorted(set(base["versions"]) | set(now)):
            if base["versions"].get(package) != now.get(package):
                lines.append(f"{name}: {package} changed: {base['versions'].get(package)} -> {now.get(package)}")
    return lines


def scenario_changes(doc: dict[str, Any], model: Model) -> list[str]:
    """The scenario fields that differ between the baseline and the checked model."""
    now, then = to_dict(model), doc["scenario"]
    lines = []
    for section, values in now.items():
        if isinstance(values, dict):
            for key, value in values.items():
                old = then.get(section, {}).get(key)
                if old != value:
                    show = lambda v: v if not isinstance(v, list) or len(set(v)) > 1 else f"{v[0]!r} x {len(v)}"  # noqa: E731
                    lines.append(f"{section}.{key}: {show(old)} -> {show(value)}")
    return lines



#####OUT
