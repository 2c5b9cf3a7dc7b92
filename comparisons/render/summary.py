"""Results -> Markdown tables (summary.md, the terminal, CI job summaries)."""

from __future__ import annotations

from typing import Any

from crashval.reference import DEFINITIONS

from .causes import causes
from .numbers import number, shown
from .text import md_code, md_text


def table(header: list[str], rows: list[list[str]]) -> str:
    """A Markdown table, columns padded."""
    rows = [[md_text(c) for c in r] for r in rows]  # one line each, no markup, no | of its own
    widths = [max(len(r[i]) for r in [header] + rows) for i in range(len(header))]

    def line(cells: list[str]) -> str:
        return "| " + " | ".join(c.ljust(w) for c, w in zip(cells, widths)) + " |"
    return "\n".join([line(header), "|" + "|".join("-" * (w + 2) for w in widths) + "|"] + [line(r) for r in rows])


def _relative(x: float | None, reference: float | None, spec: str, percent: bool = True) -> str:
    """`x` (in a metric's unit) relative to |reference|, in % (or as a fraction); absolute
    where the reference is 0."""
    if x is None:
        return "none"
    if not reference:
        return f"{x:{spec}} abs"
    return f"{100 * x / abs(reference):{spec}} %" if percent else f"{x / abs(reference):{spec}}"


def verdict_cell(entry: Any) -> str:
    """A MetricComparison as `explained +10.12 % (predicted +10.12 %, residual 1.7e-15 <= 2.9e-11)`:
    the state, the measured difference, the predicted one, and the residual against its bound
    (relative to the reference; absolute where it is 0). A band says so. A file older than
    schema 3 (no state): its `ok 1.2e-07 <= 1.0e-06`."""
    word = entry.word
    if entry.abs_diff is None:
        return f"{word} (not defined)" if entry.ok else f"{word} (not defined: {entry.reference} / {entry.value})"
    r = entry.reference
    if entry.state is None:
        if entry.rel_diff is None or r == 0:
            return f"{entry.verdict} {entry.abs_diff:.1e} {'<=' if entry.ok else '>'} {entry.tolerance:.1e} abs"
        return f"{entry.verdict} {entry.rel_diff:.1e} {'<=' if entry.ok else '>'} {entry.tolerance / abs(r):.1e}"
    sign = "<=" if entry.ok else ">"
    measured = _relative(entry.diff, r, "+.4g")
    if entry.check == "band":
        return (f"{word} {measured} (band: |difference| {sign} {_relative(entry.bound, r, '.2e')}; Richardson "
                f"{_relative(entry.predicted_diff, r, '+.3g')})")
    return (f"{word} {measured} (predicted {_relative(entry.predicted_diff, r, '+.4g')}, residual "
            f"{_relative(abs(entry.residual), r, '.1e', False)} {sign} {_relative(entry.bound, r, '.1e', False)})")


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
    """The headline: the runs counted by state (a run's state is its worst metric's), the
    largest explained difference in peak force and its cause, what is unexplained, and the
    runs that did not finish."""
    states = results.states()
    count = {s: [n for n, st in states.items() if st == s] for s in ("identical", "explained", "unexplained")}
    parts = [f"{len(count['identical'])} identical"]
    explained = f"{len(count['explained'])} explained"
    force = {n: results.comparison[n].get("peak_contact_force_kN") for n in count["explained"]}
    force = {n: e for n, e in force.items() if e is not None and e.word == "explained" and e.reference}
    if force:
        n, e = max(force.items(), key=lambda item: abs(item[1].diff))
        basis = results.runs[n].tolerance_basis
        label = (basis.label if basis is not None and basis.label else basis.kind if basis is not None else "")
        explained += f" (largest: {n}, {100 * e.diff / abs(e.reference):+.3g} % peak force" + \
            (f", {label}" if label else "") + ")"
    parts.append(explained)
    unexplained = f"{len(count['unexplained'])} unexplained"
    if count["unexplained"]:
        unexplained += ": " + "; ".join(
            f"{n} ({', '.join(k for k, e in results.comparison[n].items() if not e.ok)})" for n in count["unexplained"])
    parts.append(unexplained)
    unfinished = [f"{n}: {r.status.value}" for n, r in results.runs.items() if not r.ok]
    tail = f"; not finished: {', '.join(unfinished)}" if unfinished else ""
    return "Verdict: " + ", ".join(parts) + tail + "."


BOUNDS = ("The prediction p is the reference's own reproduction of the engine's stated cause; r the "
          "reference, v the run. identical and mechanism: |v - p| <= (8 n_steps eps sqrt(m_max / m_min) + the reproduction's "
          "own error) x scale (scale: the larger of |r|, |p| and the metric's natural size; dt/2 for a time); "
          "p = r when identical. Another method (discretisation): p = R, the reference's Richardson "
          "extrapolation, and |v - R| <= |R - r| / 4 + U (U: R from dt/2 and dt/4 against R) + rounding "
          "(the run removes 3/4 of the reference's error); "
          "a band |v - r| <= 2 |R - r| + U for a first-order method or a time. identical: |v - r| within "
          "rounding; explained: the check holds; unexplained: it does not.")


RUN_HEADER = ["run", "status", "wall time s", "versions", "settings"]


def run_rows(results: Any) -> list[list[str]]:
    """Rows of RUN_HEADER: each run's status, wall time, versions and settings."""
    return [[n, r.status.value, "-" if r.wall_time_s is None else f"{r.wall_time_s:.3f}",
             ", ".join(f"{k} {v}" for k, v in r.versions.items()),
             "; ".join(f"{k}={v}" for k, v in r.settings.items())] for n, r in results.runs.items()]


RATING_HEADER = ["run", "history", "corridor", "phase", "magnitude", "slope", "overall", "grade",
                 "max error", "RMS error", "against its explanation"]


def rating_rows(ratings: dict[str, dict[str, Any]], explained: dict[str, dict[str, Any]] | None = None) -> list[list[str]]:
    """Rows of RATING_HEADER: per run and history the ISO 18571 ratings and normalised errors
    against the reference, and the overall rating, grade and max error against the run's
    explanation (the reproduction of its stated cause; "-" where it has none)."""
    def against(name: str, history: str) -> str:
        e = (explained or {}).get(name, {}).get(history)
        return "-" if e is None else f"{shown(e.overall)} {e.grade}, max error {e.max_error:.1e}"
    return [[name, history] + [shown(getattr(r, k)) for k in ("corridor", "phase", "magnitude", "slope", "overall")]
            + [r.grade, f"{r.max_error:.2e}", f"{r.rms_error:.2e}", against(name, history)]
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
                "Each cell: the verdict (identical: within rounding of the reference; explained: the "
                "difference its stated cause predicts, within that reproduction's bound; unexplained: "
                "neither), the measured difference from the reference, the predicted one, and the "
                "residual (measured - predicted) against its bound, relative to the reference (absolute "
                "where it is 0). A band (another method of first order, or a time) bounds the difference "
                "itself.", "",
                table(["metric"] + others, rows), ""]
    out += [verdict(results), ""]
    if results.ratings:
        out += ["## Time-history ratings (ISO/TS 18571, against the reference, 10 kHz)", "",
                "The last column rates the same histories against the run's explanation: the reference's "
                "reproduction of its stated cause.", "",
                table(RATING_HEADER, rating_rows(results.ratings, results.explained_ratings)), ""]
    lines = notes(results)
    if lines:
        out += ["Notes:", ""] + [f"- {md_text(line)}" for line in lines] + [""]
    return "\n".join(out)


def markdown(results: Any) -> str:
    """The whole summary.md."""
    runs = results.runs
    s = results.scenario
    out = [f"# crashval: {md_text(s['name'])}", ""]
    if s.get("description"):
        out += [md_text(s["description"][0].upper() + s["description"][1:]) + ".", ""]
    out += [scenario_line(results), "", tables(results)]
    bases = [f"- **{md_text(n)}** ({md_text(r.tolerance_basis.kind)}): {md_text(r.tolerance_basis.reason)}."
             for n, r in runs.items() if r.tolerance_basis]
    if bases:
        out += ["## What each verdict checks", "", BOUNDS, ""] + bases + [""]
    known = causes(results)
    if known:
        out += ["## Why the engines differ", ""] + [f"- **{md_text(n)}: {md_text(head)}** {md_text(detail)}"
                                                for n, head, detail in known] + [""]
    out += ["## Runs", "", table(RUN_HEADER, run_rows(results)), ""]
    rows = [[k, u, d] for k, (u, d) in DEFINITIONS.items()]
    out += ["## Metric definitions", "", table(["metric", "unit", "definition"], rows), "",
            f"crashval {md_text(results.crashval_version)}, {md_text(results.created)}. "
            f"Reproduce: `{md_code(results.command)}`", ""]
    return "\n".join(out)
