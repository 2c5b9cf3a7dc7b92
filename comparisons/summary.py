"""results.json -> Markdown tables (summary.md, the terminal, CI job summaries)."""

from __future__ import annotations

from typing import Any

from reference import DEFINITIONS


def _table(header: list[str], rows: list[list[str]]) -> str:
    rows = [[c.replace("|", "\\|") for c in r] for r in rows]  # a bare | would split the cell
    widths = [max(len(r[i]) for r in [header] + rows) for i in range(len(header))]
    line = lambda cells: "| " + " | ".join(c.ljust(w) for c, w in zip(cells, widths)) + " |"  # noqa: E731
    return "\n".join([line(header), "|" + "|".join("-" * (w + 2) for w in widths) + "|"] + [line(r) for r in rows])


def _verdict_cell(entry: dict[str, Any]) -> str:
    word = "ok" if entry["ok"] else "FAIL"
    if entry["abs_diff"] is None:
        return f"{word} (not defined: {entry['reference']} / {entry['value']})" if not entry["ok"] else "ok (not defined)"
    if entry["rel_diff"] is None or entry["reference"] == 0:
        return f"{word} {entry['abs_diff']:.1e} {'<=' if entry['ok'] else '>'} {entry['tolerance']:.1e} abs"
    rel_tol = entry["tolerance"] / abs(entry["reference"])
    return f"{word} {entry['rel_diff']:.1e} {'<=' if entry['ok'] else '>'} {rel_tol:.1e}"


def _value(value: float | None) -> str:
    return "not defined" if value is None else f"{value:.6g}"


def scenario_line(results: dict[str, Any]) -> str:
    s, st = results["scenario"], results["stability"]
    v = s["vehicle"]
    masses = v["masses"]
    equal = len(set(masses)) == 1
    k, c = v["stiffness"], v["damping"]
    one = lambda xs, unit: f"{xs[0]:g} {unit}" if xs and len(set(xs)) == 1 else f"per segment {min(xs, default=0):g}-{max(xs, default=0):g} {unit}"  # noqa: E731
    mass_text = (f"{len(masses)} equal masses of {masses[0]:g} kg" if equal
                 else f"{len(masses)} masses {min(masses):g}-{max(masses):g} kg") + f" ({sum(masses):g} kg)"
    steps = round(s["time"]["duration"] / s["time"]["step"])
    return (f"{mass_text}, length {v['length']:g} m, springs {one(k, 'N/m')}, dampers {one(c, 'N s/m')}; "
            f"{s['impact']['speed']:g} m/s toward the wall, moving = \"{s['impact']['moving']}\"; wall "
            f"{s['wall']['stiffness']:g} N/m, gap {s['wall']['gap']:g} m; {s['time']['duration']:g} s in steps of "
            f"{s['time']['step']:g} s ({steps} steps). Semi-implicit Euler is stable below "
            f"{st['stable_step_s']:.4g} s (2 / omega_max, omega_max = {st['omega_max_rad_per_s']:.1f} rad/s "
            f"with the wall spring, {st['omega_max_without_wall_rad_per_s']:.1f} rad/s without).")


def verdict(results: dict[str, Any]) -> str:
    failed = [f"{name}: {r['status']}" for name, r in results["runs"].items() if r["status"] != "ok"]
    failed += [f"{name} {key}" for name, c in results["comparison"].items() for key, e in c.items() if not e["ok"]]
    if not failed:
        return "Verdict: every run agrees with the reference within its tolerance."
    return f"Verdict: {len(failed)} outside tolerance or not finished: " + ", ".join(failed) + "."


RATING_HEADER = ["run", "history", "corridor", "phase", "magnitude", "slope", "overall", "grade",
                 "max error", "RMS error"]


def rating_rows(ratings: dict[str, Any]) -> list[list[str]]:
    """Rows of RATING_HEADER: per run and history the ISO 18571 ratings and normalised errors."""
    return [[name, history] + [f"{r[k]:.3f}" for k in ("corridor", "phase", "magnitude", "slope", "overall")]
            + [r["grade"], f"{r['max_error']:.2e}", f"{r['rms_error']:.2e}"]
            for name, per in ratings.items() for history, r in per.items()]


def tables(results: dict[str, Any]) -> str:
    """The metrics table and the comparison table, with the verdict and the notes."""
    runs = results["runs"]
    names = list(runs)
    rows = []
    for key, (unit, _) in DEFINITIONS.items():
        rows.append([key, unit] + [_value(runs[n]["metrics"][key]) if key in runs[n]["metrics"]
                                   else runs[n]["status"] for n in names])
    out = ["## Metrics", "", _table(["metric", "unit"] + names, rows), ""]
    others = [n for n in names if n != "reference"]
    if others:
        rows = [[key] + [_verdict_cell(results["comparison"][n][key]) if key in results["comparison"][n]
                         else runs[n]["status"] for n in others] for key in DEFINITIONS]
        out += ["## Comparison with the reference", "",
                "Each cell: verdict, relative difference from the reference, relative tolerance "
                "(absolute where the reference is 0).", "",
                _table(["metric"] + others, rows), ""]
    out += [verdict(results), ""]
    if results.get("ratings"):
        out += ["## Time-history ratings (ISO/TS 18571, against the reference, 10 kHz)", "",
                _table(RATING_HEADER, rating_rows(results["ratings"])), ""]
    notes = [f"- {n}: {r['error']}" for n, r in runs.items() if r.get("error")]
    by_note: dict[tuple[str, str], list[str]] = {}
    for n in others:
        for key, e in results["comparison"][n].items():
            for part in (e.get("note") or "").split("; "):
                if part:
                    by_note.setdefault((key, part), []).append(n)
    for (key, note), names_with in by_note.items():
        who = "every run" if names_with == others else ", ".join(names_with)
        notes.append(f"- {key} ({who}): {note}")
    if notes:
        out += ["Notes:", ""] + notes + [""]
    return "\n".join(out)


def markdown(results: dict[str, Any], command: str) -> str:
    """The whole summary.md."""
    runs = results["runs"]
    s = results["scenario"]
    out = [f"# crashval: {s['name']}", ""]
    if s.get("description"):
        out += [s["description"][0].upper() + s["description"][1:] + ".", ""]
    out += [scenario_line(results), "", tables(results)]
    bases = [f"- **{n}** ({r['tolerance_basis']['kind']}, safety {r['tolerance_basis']['safety']:g}): "
             f"{r['tolerance_basis']['reason']}." for n, r in runs.items() if "tolerance_basis" in r]
    if bases:
        out += ["## Why each tolerance is what it is", "",
                "tolerance = safety x |predicted - reference| + 1e-6 x |reference| + floor "
                "(1e-9 in the metric's unit; dt/2 for times). The prediction is the reference's own "
                "reproduction of the engine's known difference.", ""] + bases + [""]
    rows = [[n, r["status"], f"{r.get('wall_time_s', float('nan')):.3f}",
             ", ".join(f"{k} {v}" for k, v in r.get("versions", {}).items()),
             "; ".join(f"{k}={v}" for k, v in r.get("settings", {}).items())] for n, r in runs.items()]
    out += ["## Runs", "", _table(["run", "status", "wall time s", "versions", "settings"], rows), ""]
    rows = [[k, u, d] for k, (u, d) in DEFINITIONS.items()]
    out += ["## Metric definitions", "", _table(["metric", "unit", "definition"], rows), "",
            f"crashval {results['crashval_version']}, {results['created']}. Reproduce: `{command}`", ""]
    return "\n".join(out)
