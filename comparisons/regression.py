"""Baselines and regression checks for CI.

A baseline is a folder of plain, diffable files:
    baseline.json          the scenario, crashval's version, and per run: engine, variant,
                           versions, metrics (keys sorted, one value a line)
    histories/<run>.csv    t_s, wall_force_kN, front_displacement_m, rear_velocity_m_per_s
                           at 10 kHz, one row a sample
A check runs the baseline's scenario (or the model as it now stands) on the baseline's runs
and compares: each metric within |new - baseline| <= abs + rel |baseline| (defaults below,
overridable per metric in a TOML file), each history by its normalised max and RMS error
and its ISO/TS 18571 overall rating against the baseline.
"""

from __future__ import annotations

import csv
import io
import json
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from reference import DEFINITIONS, Model, ModelError
from reference.scenario import from_dict, to_dict

from . import ratings

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

FORMAT = 1
COLUMNS = ["t_s"] + [f"{name}_{unit.replace('/', '_per_')}" for name, (unit, _) in ratings.HISTORIES.items()]


class BaselineError(ValueError):
    """A missing, corrupt or unusable baseline or tolerance file: exit 2."""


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
        data = tomllib.loads(Path(path).read_text())
    except FileNotFoundError:
        raise BaselineError(f"--tolerances: no such file {path}") from None
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise BaselineError(f"--tolerances: malformed TOML in {path}: {exc}") from None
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
    if isinstance(value, bool) or not isinstance(value, (int, float)) or value < 0:
        raise BaselineError(f"--tolerances: {where} must be a number >= 0, got {value!r}")
    return float(value)


def write(folder: Path, results: dict[str, Any], trajectories: dict) -> list[Path]:
    """Write the baseline of a finished run (results.json's document and its trajectories)."""
    folder = Path(folder)
    (folder / "histories").mkdir(parents=True, exist_ok=True)
    runs = {name: {"engine": r["engine"], "variant": r["variant"], "versions": r["versions"],
                   "settings": r["settings"], "metrics": r["metrics"]}
            for name, r in results["runs"].items() if r["status"] == "ok"}
    doc = {"format": FORMAT, "crashval_version": results["crashval_version"], "created": results["created"],
           "scenario": results["scenario"], "history_rate_hz": ratings.RATE_HZ, "runs": runs}
    written = [folder / "baseline.json"]
    written[0].write_text(json.dumps(doc, indent=2, sort_keys=True) + "\n")
    for name in runs:
        h = ratings.resampled(trajectories[name])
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
    if not path.is_file():
        raise BaselineError(f"BASELINE: {folder} has no baseline.json (write one with crashval baseline)")
    try:
        doc = json.loads(path.read_text())
        if doc.get("format") != FORMAT:
            raise BaselineError(f"BASELINE: {path}: format {doc.get('format')!r}, this crashval reads {FORMAT}")
        for name, run in doc["runs"].items():
            unknown = set(run["metrics"]) - set(DEFINITIONS)
            if unknown:  # metrics are extended, never renamed: an unknown one is not ours
                raise BaselineError(f"BASELINE: {path}: run {name} has metrics this crashval does not know: "
                                    f"{', '.join(sorted(unknown))}")
            run["histories"] = _read_histories(folder / "histories" / f"{_file_name(name)}.csv")
        from_dict(doc["scenario"], doc["scenario"].get("name", "baseline"))
    except BaselineError:
        raise
    except ModelError as exc:
        raise BaselineError(f"BASELINE: {path}: its scenario is invalid: {exc}") from None
    except (ValueError, KeyError, TypeError, AttributeError) as exc:
        raise BaselineError(f"BASELINE: {path} is corrupt ({type(exc).__name__}: {exc})") from None
    if not doc["runs"]:
        raise BaselineError(f"BASELINE: {path} holds no runs")
    return doc


def _read_histories(path: Path) -> dict[str, np.ndarray]:
    if not path.is_file():
        raise BaselineError(f"BASELINE: missing history file {path}")
    rows = list(csv.reader(path.read_text().splitlines()))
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


def compare_runs(doc: dict[str, Any], results: dict[str, Any], trajectories: dict,
                 tol: Tolerances) -> list[dict[str, Any]]:
    """One case per baseline run x metric and run x history: name, baseline, value, diff,
    tolerance, ratio (diff / tolerance, > 1 fails) and ok; sorted worst first."""
    cases = []
    for name, base in doc["runs"].items():
        run = results["runs"].get(name)
        if run is None or run["status"] != "ok":
            status = "missing" if run is None else run["status"]
            cases.append({"run": name, "quantity": "run", "kind": "run", "ok": False, "ratio": float("inf"),
                          "message": f"{name} did not finish: {status} {run.get('error', '') if run else ''}".strip()})
            continue
        for key in DEFINITIONS:
            if key not in base["metrics"]:  # added to crashval after the baseline was written
                cases.append({"run": name, "quantity": key, "kind": "new", "ok": True, "ratio": 0.0,
                              "message": f"not in the baseline (added since): now {run['metrics'][key]}; "
                                         "not checked until the baseline is rewritten"})
                continue
            cases.append(_metric_case(name, key, base["metrics"].get(key), run["metrics"][key], tol))
        now = ratings.resampled(trajectories[name])
        for history in ratings.HISTORIES:
            cases.append(_history_case(name, history, base["histories"], now, tol))
    return sorted(cases, key=lambda c: -c["ratio"])


def _metric_case(run: str, key: str, base: float | None, value: float | None, tol: Tolerances) -> dict[str, Any]:
    unit = DEFINITIONS[key][0]
    if base is None or value is None:
        ok = base is None and value is None
        return {"run": run, "quantity": key, "kind": "metric", "unit": unit, "baseline": base, "value": value,
                "ok": ok, "ratio": 0.0 if ok else float("inf"),
                "message": "not defined in either" if ok else f"baseline {base}, now {value}: defined in one only"}
    diff = abs(value - base)
    tolerance = tol.metric_abs[key] + tol.metric_rel[key] * abs(base)
    ratio = diff / tolerance if tolerance else (0.0 if diff == 0 else float("inf"))
    rel = f" ({100 * diff / abs(base):.3g} % relative)" if base else ""
    return {"run": run, "quantity": key, "kind": "metric", "unit": unit, "baseline": base, "value": value,
            "diff": value - base, "tolerance": tolerance, "ratio": ratio, "ok": diff <= tolerance,
            "message": f"baseline {base:.9g} {unit}, now {value:.9g} {unit}, difference {value - base:+.4g} {unit}"
                       f"{rel}, tolerance {tolerance:.3g} {unit}"}


def _history_case(run: str, history: str, base: dict[str, np.ndarray], now: dict[str, np.ndarray],
                  tol: Tolerances) -> dict[str, Any]:
    n = min(len(base["t"]), len(now["t"]))
    if len(base["t"]) != len(now["t"]) or not np.allclose(base["t"][:n], now["t"][:n], rtol=0, atol=1e-9):
        return {"run": run, "quantity": f"history:{history}", "kind": "history", "ok": False, "ratio": float("inf"),
                "message": f"the time grid changed: {len(base['t'])} samples to {base['t'][-1]:g} s in the baseline, "
                           f"{len(now['t'])} to {now['t'][-1]:g} s now"}
    rated = {**ratings.iso18571(base["t"], base[history], now[history]), **ratings.errors(base[history], now[history])}
    limits = {"max_error": tol.max_error[history], "rms_error": tol.rms_error[history]}
    ratios = [rated[k] / limit if limit else (0.0 if rated[k] == 0 else float("inf")) for k, limit in limits.items()]
    rating_ratio = (1 - rated["overall"]) / (1 - tol.min_rating[history]) if tol.min_rating[history] < 1 else 0.0
    ratio = max(ratios + [rating_ratio])
    ok = (rated["max_error"] <= limits["max_error"] and rated["rms_error"] <= limits["rms_error"]
          and rated["overall"] >= tol.min_rating[history])
    unit = ratings.HISTORIES[history][0]
    return {"run": run, "quantity": f"history:{history}", "kind": "history", "unit": unit, **rated, "ratio": ratio,
            "ok": ok, "message": f"max error {rated['max_error']:.3g} (tolerance {limits['max_error']:.3g}), RMS error "
                                 f"{rated['rms_error']:.3g} (tolerance {limits['rms_error']:.3g}), ISO 18571 overall "
                                 f"{rated['overall']:.3f} {rated['grade']} (minimum {tol.min_rating[history]:.3g}; "
                                 f"corridor {rated['corridor']:.3f}, phase {rated['phase']:.3f}, magnitude "
                                 f"{rated['magnitude']:.3f}, slope {rated['slope']:.3f})"}


def version_changes(doc: dict[str, Any], results: dict[str, Any]) -> list[str]:
    """One line per engine or crashval version that differs from the baseline's."""
    lines = []
    if doc.get("crashval_version") != results["crashval_version"]:
        lines.append(f"crashval changed: {doc.get('crashval_version')} -> {results['crashval_version']}")
    for name, base in doc["runs"].items():
        now = results["runs"].get(name, {}).get("versions", {})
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


def junit_xml(cases: list[dict[str, Any]], suite: str) -> str:
    """JUnit XML: one testcase per run x metric and run x history; a failure's message
    names the baseline, the new value, the difference and the tolerance."""
    import xml.etree.ElementTree as ET

    failures = sum(not c["ok"] for c in cases)
    root = ET.Element("testsuites", name="crashval", tests=str(len(cases)), failures=str(failures))
    node = ET.SubElement(root, "testsuite", name=suite, tests=str(len(cases)), failures=str(failures), errors="0")
    for c in sorted(cases, key=lambda c: (c["run"], c["kind"], c["quantity"])):
        case = ET.SubElement(node, "testcase", classname=f"crashval.{c['run']}", name=c["quantity"], time="0")
        if not c["ok"]:
            ET.SubElement(case, "failure", message=c["message"], type="regression").text = c["message"]
        else:
            ET.SubElement(case, "system-out").text = c["message"]
    ET.indent(root)
    return '<?xml version="1.0" encoding="utf-8"?>\n' + ET.tostring(root, encoding="unicode") + "\n"


CELL_HEADER = ["run", "quantity", "baseline", "now", "difference", "tolerance", "difference / tolerance"]


def _cells(c: dict[str, Any]) -> list[str]:
    if c["kind"] == "metric" and "diff" in c:
        unit = c["unit"]
        rel = f" ({100 * c['diff'] / abs(c['baseline']):+.3g} % relative)" if c["baseline"] else ""
        return [c["run"], c["quantity"], f"{c['baseline']:.6g} {unit}", f"{c['value']:.6g} {unit}",
                f"{c['diff']:+.3g} {unit}{rel}", f"{c['tolerance']:.3g} {unit}", f"{c['ratio']:.3g}"]
    if c["kind"] == "metric":  # not defined in the baseline or now (an optional metric)
        show = lambda v: "not defined" if v is None else f"{v:.6g} {c['unit']}"  # noqa: E731
        return [c["run"], c["quantity"], show(c["baseline"]), show(c["value"]), c["message"], "-",
                "-" if c["ok"] else "inf"]
    if c["kind"] == "history" and "overall" in c:
        return [c["run"], c["quantity"], "-", f"ISO 18571 {c['overall']:.3f} ({c['grade']})",
                f"max {c['max_error']:.2e}, RMS {c['rms_error']:.2e}", "see message", f"{c['ratio']:.3g}"]
    if c["kind"] == "new":
        return [c["run"], c["quantity"], "not in the baseline", "-", c["message"], "-", "-"]
    return [c["run"], c["quantity"], "-", "-", c["message"], "-", "inf"]


def markdown(cases: list[dict[str, Any]], baseline_path: str, doc: dict[str, Any], versions: list[str],
             scenario: list[str]) -> str:
    """A CI job summary: the verdict, what changed around the model, what moved (worst
    first), then everything that held."""
    from .summary import _table

    moved = [c for c in cases if not c["ok"]]
    held = [c for c in cases if c["ok"]]
    head = (f"# crashval check: {doc['scenario'].get('name', '?')}: "
            + (f"FAIL, {len(moved)} of {len(cases)} moved" if moved else f"PASS, all {len(cases)} held"))
    out = [head, "", f"Baseline `{baseline_path}` (crashval {doc.get('crashval_version')}, {doc.get('created')}).", ""]
    out += ["Engine and crashval versions against the baseline:", ""]
    out += [f"- {line}" for line in versions] or ["- unchanged"]
    out += ["", "Scenario against the baseline's:", ""] + ([f"- {line}" for line in scenario] or ["- unchanged"])
    if moved:
        out += ["", "## What moved (worst first)", "", _table(CELL_HEADER, [_cells(c) for c in moved])]
        out += ["", "Messages:", ""] + [f"- {c['run']} {c['quantity']}: {c['message']}" for c in moved]
    out += ["", "## Everything that held", "", _table(CELL_HEADER, [_cells(c) for c in held]) if held else "nothing", ""]
    return "\n".join(out)


def check_html(cases: list[dict[str, Any]], baseline_path: str, versions: list[str], scenario: list[str]) -> str:
    """The check's verdict, changes and moved quantities, for the top of the HTML report."""
    from .report import escape as e
    from .report import html_table

    moved = [c for c in cases if not c["ok"]]
    parts = [f"<h2 id='check'>Check against the baseline</h2><p class='verdict {'fail' if moved else 'pass'}'>"
             + (f"FAIL: {len(moved)} of {len(cases)} moved" if moved else f"PASS: all {len(cases)} held")
             + f" (baseline <code>{e(baseline_path)}</code>; grey dotted lines in figures 1, 2 and 4)</p>"]
    parts.append("<ul>" + "".join(f"<li>{e(x)}</li>" for x in versions + scenario) + "</ul>" if versions or scenario
                 else "<p>Versions and scenario as in the baseline.</p>")
    if moved:
        parts.append(html_table(CELL_HEADER, [[e(x) for x in _cells(c)] for c in moved], numeric_from=len(CELL_HEADER)))
    return "\n".join(parts)
