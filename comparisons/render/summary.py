"""Results -> Markdown tables (summary.md, the terminal, CI job summaries)."""

from __future__ import annotations

from typing import Any

from crashval.reference import DEFINITIONS

from .causes import causes
from .numbers import number, shown


def table(header: list[str], rows: list[list[str]]) -> str:
    """A Markdown table, columns padded."""
    rows = [[c.replace("|", "\\|") for c in r] for r in rows]  # a bare | would split the cell
    widths = [max(len(r[i]) for r in [header] + rows) for i in range(len(header))]

    def line(cells: list[str]) -> str:
        return "| " + " | ".join(c.ljust(w) for c, w in zip(cells, widths)) + " |"
    return "\n".join([line(header), "|" + "|".join("-" * (w + 2) for w in widths) + "|"] + [line(r) for r in rows])


def verdict_cell(entry: Any) -> str:
    """A MetricComparison as `ok 1.2e-07 <= 1.0e-06` (relative; absolute where the reference is 0)."""
    word = entry.verdict
    if entry.abs_diff is None:
        return f"{word} (not defined: {entry.reference} / {entry.value})" if not entry.ok else "ok (not defined)"
    if entry.rel_diff is None or entry.reference == 0:
        return f"{word} {entry.abs_diff:.1e} {'<=' if entry.ok else '>'} {entry.tolerance:.1e} abs"
    return f"{word} {entry.rel_diff:.1e} {'<=' if entry.ok else '>'} {entry.tolerance / abs(entry.reference):.1e}"


def scenario_line(results: Any) -> str:
    s, st = results.scenario, results.stability
    v = s["vehicle"]
    masses = v["masses"]
    k, c = v["stiffness"], v["damping"]

    def one(xs: list[float], unit: str) -> str:
        return f"{xs[0]:g} {unit}" if xs and len(set(xs)) == 1 else \
            f"per segment {min(xs, default=0):g}-{max(xs, default=0):g} {unit}"
    mass_text = (f"{len(masses)} equal masses of {masses[0]:g} kg" if len(set(masses)) == 1
                 else f"{len(masses)} masses {min(masses):g}-{max(masses):g} kg") + f" ({sum(masses):g} kg)"
    steps = round(s["time"]["duration"] / s["time"]["step"])
    return (f"{mass_text}, length {v['length']:g} m, springs {one(k, 'N/m')}, dampers {one(c, 'N s/m')}; "
            f"{s['impact']['speed']:g} m/s toward the wall, moving = \"{s['impact']['moving']}\"; wall "
            f"{s['wall']['stiffness']:g} N/m, gap {s['wall']['gap']:g} m; {s['time']['duration']:g} s in steps of "
            f"{s['time']['step']:g} s ({steps} steps). Semi-implicit Euler is stable below "
            f"{st['stable_step_s']:.4g} s (2 / omega_max, omega_max = {st['omega_max_rad_per_s']:.1f} rad/s "
            f"with the wall spring, {st['omega_max_without_wall_rad_per_s']:.1f} rad/s without).")


def verdict(results: Any) -> str:
    failed = results.failures()
    if not failed:
        return "Verdict: every run agrees with the reference within its tolerance."
    return f"Verdict: {len(failed)} outside tolerance or not finished: " + ", ".join(failed) + "."


RUN_HEADER = ["run", "status", "wall time s", "versions", "settings"]


def run_rows(results: Any) -> list[list[str]]:
    """Rows of RUN_HEADER: each run's status, wall time, versions and settings."""
    return [[n, r.status.value, "-" if r.wall_time_s is None else f"{r.wall_time_s:.3f}",
             ", ".join(f"{k} {v}" for k, v in r.versions.items()),
             "; ".join(f"{k}={v}" for k, v in r.settings.items())] for n, r in results.runs.items()]


RATING_HEADER = ["run", "history", "corridor", "phase", "magnitude", "slope", "overall", "grade",
                 "max error", "RMS error"]


def rating_rows(ratings: dict[str, dict[str, Any]]) -> list[list[str]]:
    """Rows of RATING_HEADER: per run and history the ISO 18571 ratings and normalised errors."""
    return [[name, history] + [shown(getattr(r, k)) for k in ("corridor", "phase", "magnitude", "slope", "overall")]
            + [r.grade, f"{r.max_error:.2e}", f"{r.rms_error:.2e}"]
            for name, per in ratings.items() for history, r in per.items()]


def comparison_notes(results: Any) -> list[str]:
    """Each note on a fragile comparison, with the runs it is about."""
    others = [n for n in results.runs if n != "reference"]
    out = []
    by_note: dict[tuple[str, str], list[str]] = {}
    for n in others:
        for key, e in results.comparison.get(n, {}).items():
            for part in (e.note or "").split("; "):
                if part:
                    by_note.setdefault((key, part), []).append(n)
    for (key, note), names_with in by_note.items():
        out.append(f"{key} ({'every run' if names_with == others else ', '.join(names_with)}): {note}")
    return out


def notes(results: Any) -> list[str]:
    """Each run's error, then the comparison notes."""
    return [f"{n}: {r.error}" for n, r in results.runs.items() if r.error] + comparison_notes(results)


def tables(results: Any) -> str:
    """The metrics table and the comparison table, with the verdict and the notes."""
    runs = results.runs
    names = list(runs)
    rows = [[key, unit] + [number(runs[n].metrics[key]) if key in runs[n].metrics else runs[n].status.value
                           for n in names] for key, (unit, _) in DEFINITIONS.items()]
    out = ["## Metrics", "", table(["metric", "unit"] + names, rows), ""]
    others = [n for n in names if n != "reference"]
    if others:
        rows = [[key] + [verdict_cell(results.comparison[n][key]) if key in results.comparison[n]
                         else runs[n].status.value for n in others] for key in DEFINITIONS]
        out += ["## Comparison with the reference", "",
                "Each cell: verdict, relative difference from the reference, relative tolerance "
                "(absolute where the reference is 0).", "",
                table(["metric"] + others, rows), ""]
    out += [verdict(results), ""]
    if results.ratings:
        out += ["## Time-history ratings (ISO/TS 18571, against the reference, 10 kHz)", "",
                table(RATING_HEADER, rating_rows(results.ratings)), ""]
    lines = notes(results)
    if lines:
        out += ["Notes:", ""] + [f"- {line}" for line in lines] + [""]
    return "\n".join(out)


def markdown(results: Any) -> str:
    """The whole summary.md."""
    runs = results.runs
    s = results.scenario
    out = [f"# crashval: {s['name']}", ""]
    if s.get("description"):
        out += [s["description"][0].upper() + s["description"][1:] + ".", ""]
    out += [scenario_line(results), "", tables(results)]
    bases = [f"- **{n}** ({r.tolerance_basis.kind}, safety {r.tolerance_basis.safety:g}): {r.tolerance_basis.reason}."
             for n, r in runs.items() if r.tolerance_basis]
    if bases:
        out += ["## Why each tolerance is what it is", "",
                "tolerance = safety x |predicted - reference| + 1e-6 x |reference| + floor "
                "(1e-9 in the metric's unit; dt/2 for times). The prediction is the reference's own "
                "reproduction of the engine's known difference.", ""] + bases + [""]
    known = causes(results)
    if known:
        out += ["## Why the engines differ", ""] + [f"- **{n}: {head}** {detail}" for n, head, detail in known] + [""]
    out += ["## Runs", "", table(RUN_HEADER, run_rows(results)), ""]
    rows = [[k, u, d] for k, (u, d) in DEFINITIONS.items()]
    out += ["## Metric definitions", "", table(["metric", "unit", "definition"], rows), "",
            f"crashval {results.crashval_version}, {results.created}. Reproduce: `{results.command}`", ""]
    return "\n".join(out)
