"""The HTML report: Results (with their trajectories) -> index.html and its PNG figures."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

from crashval.reference import DEFINITIONS
from crashval.reference.scenario import to_toml

from .causes import causes
from .html import Html, bullets, figure_html, html_table, join, page
from .numbers import number
from .summary import (
    BOUNDS,
    RATING_HEADER,
    comparison_notes,
    rating_rows,
    run_rows,
    scenario_line,
    verdict,
    verdict_cell,
)

SEED_TERMS = [("max_crush_mm", "maximum crush"), ("max_front_penetration_mm", "front penetration (seed's \"crush depth\")"),
              ("peak_contact_force_kN", "peak wall force"), ("peak_deceleration_g", "peak deceleration"),
              ("energy_absorbed_pct", "energy absorbed")]

CAPTIONS = {
    "fig1_displacement.png": "Displacement from the initial position, m (negative: toward the wall). "
                             "The runs lie on top of each other; the difference plots below show by how much.",
    "fig2_velocity.png": "Velocity, m/s. The front mass bounces on the wall spring while the rest of the car "
                         "is still arriving.",
    "fig3_energy.png": "Energies in kJ; the balance panel in J. An exact solution keeps the balance at 0: "
                       "what remains there is the method's energy error, or energy an engine removes that "
                       "the model does not know of.",
    "fig4_wall_force_crush.png": "Wall force, kN; the front mass's penetration into the wall, mm; crush "
                                 "(the wall-to-rear-mass distance below the undeformed length), mm; the "
                                 "front-to-rear shortening, mm (negative: the chain is stretched).",
    "fig5_space_time.png": "Left: the reference's displacement of every mass over time. Right: each other run "
                           "minus the reference, each on its own colour scale.",
    "fig6_phase_space.png": "Displacement, velocity and time of the front, middle and rear masses.",
    "fig7_differences.png": "Run minus reference, each row on its own scale: wall force (N) and the front "
                            "mass's displacement (m).",
    "fig8_crush_curves.png": "Elastic-plastic springs: force against deflection over the run. Loading follows "
                             "the crush curve (grey dashed), unloading the elastic slope; the area each loop "
                             "encloses is the plastic work the energy balance counts.",
}

SECTIONS = {"summary": "Summary in the seed's terms", "metrics": "Every metric",
            "comparison": "Comparison with the reference", "causes": "Why the engines differ",
            "figures": "Figures", "facts": "Run facts"}


def _seed_terms(results: Any) -> str:
    rows = [[name] + [number(r.metrics.get(k)) if r.metrics else r.status.value for k, _ in SEED_TERMS]
            for name, r in results.runs.items()]
    return html_table(["run"] + [f"{label} ({DEFINITIONS[k][0]})" for k, label in SEED_TERMS], rows)


def _all_metrics(results: Any) -> str:
    runs = results.runs
    rows = [[Html("<code>{}</code>").format(k), unit, definition]
            + [number(r.metrics[k]) if k in r.metrics else r.status.value for r in runs.values()]
            for k, (unit, definition) in DEFINITIONS.items()]
    return html_table(["metric", "unit", "definition"] + list(runs), rows, numeric_from=3)


def _verdict_class(entry: Any) -> str:
    """A cell's colour by its state: dark green identical, light green explained, red unexplained."""
    if not entry.ok:
        return "num bad"
    return "num ok0" if entry.word == "identical" else "num ok1"


def _cell(entry: Any) -> tuple[str, str]:
    return verdict_cell(entry), _verdict_class(entry)


def _comparison(results: Any) -> str:
    others = [n for n in results.runs if n != "reference"]
    if not others:
        return Html("<p>Only the reference ran: nothing to compare.</p>")
    rows = [[Html("<code>{}</code>").format(key)]
            + [_cell(results.comparison[n][key]) if key in results.comparison.get(n, {})
               else (results.runs[n].status.value, "num bad") for n in others] for key in DEFINITIONS]
    legend = Html("<p class='small'>Each cell: the verdict, the measured difference from the reference, the "
                  "predicted one, and the residual (measured &minus; predicted) against the bound of its "
                  "reproduction, relative to the reference. Colour: dark green identical (within rounding), "
                  "light green explained (the predicted difference), red unexplained.</p>")
    out = [legend, html_table(["metric"] + others, rows), _bases(results)]
    if results.ratings:
        out += [Html("<h3>Time-history ratings</h3>"),
                Html("<p>ISO/TS 18571 (crashval's implementation, tested equal to TU Graz's objective_rating_metrics) "
                "of each run's wall force, front displacement and rear velocity against the reference's, "
                "resampled at 10 kHz; grades: excellent "
                "&gt; 0.94, good &gt; 0.8, fair &gt; 0.58, else poor. Errors are normalised by the reference's "
                "largest value. The last column rates the same histories against the run's explanation, the "
                "reference's reproduction of its stated cause: poor against the reference and excellent against "
                "its explanation is a difference explained.</p>"),
                html_table(RATING_HEADER, rating_rows(results.ratings, results.explained_ratings), numeric_from=2)]
    fragile = comparison_notes(results)
    if fragile:
        out.append(bullets(fragile))
    return join(out)


def _bases(results: Any) -> str:
    items = [Html("<b>{}</b> ({}): {}.").format(n, r.tolerance_basis.kind, r.tolerance_basis.reason)
             for n, r in results.runs.items() if r.tolerance_basis]
    if not items:
        return Html("")
    return Html("<p>{}</p>").format(BOUNDS) + bullets(items)


def _causes(results: Any) -> str:
    items = [Html("<b>{}: {}</b> {}").format(name, head, detail) for name, head, detail in causes(results)]
    return bullets(items) if items else Html("<p>No other runs.</p>")


def _figures(results: Any, folder: Path, baseline: dict[str, Any] | None, meanwhile) -> tuple[str, Any]:
    """(the figures' HTML, what meanwhile() returned: work done while a child draws)."""
    model = results.model
    shown = {n: r.trajectory for n, r in results.runs.items() if r.ok and r.trajectory is not None}
    overlay = {n: r["histories"] for n, r in baseline["runs"].items()} if baseline else None
    if not shown:
        return Html("<p>No run finished: nothing to plot.</p>"), meanwhile()
    from . import figures  # matplotlib on use: the commands that draw nothing need not import it

    images, extra = figures.render(model, shown, folder, overlay, meanwhile)
    return join(figure_html(folder / name, CAPTIONS[name]) for name in images), extra


def _facts(results: Any) -> str:
    # The versions and settings are wrapping text, not numbers: no "num" class for them.
    rows = [[n, status, wall, (versions, ""), (settings, "")] for n, status, wall, versions, settings in run_rows(results)]
    return (html_table(["run", "status", "wall time (s)", "versions", "settings"], rows, numeric_from=2)
            + Html("<p>crashval {}, run {}. Reproduce: <code>{}</code></p><p>Scenario:</p><pre>{}</pre>").format(
                results.crashval_version, results.created, results.command or "crashval run", to_toml(results.model)))


def build(results: Any, folder: Path, sections: list[Callable[[Any, Path], tuple[str, str, str]]] = (),
          lead_html: Html | str = "", baseline: dict[str, Any] | None = None) -> Path:
    """Write the figures (PNG) and index.html of `results` into `folder`; return the index
    path. `sections`: extensions' sections, (results, folder) -> (id, title, HTML), after
    the figures; `lead_html` leads the page (a check's verdict: Html, or it is shown as text); `baseline`
    (regression.read's document) has its histories overlaid in the time-history figures."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    model = results.model
    lead = [Html("<p>{}.</p>").format(model.description[0].upper() + model.description[1:]) if model.description
            else "", Html("<p>{}</p>").format(scenario_line(results)), lead_html,
            Html("<p class='verdict {}'>{}</p>").format("pass" if results.ok else "fail", verdict(results))]
    figures_html, extensions = _figures(results, folder, baseline, lambda: [make(results, folder) for make in sections])
    body = {"summary": _seed_terms(results), "metrics": _all_metrics(results), "comparison": _comparison(results),
            "causes": _causes(results), "figures": figures_html}
    parts = [(key, SECTIONS[key], body[key]) for key in body]
    parts += extensions
    parts.append(("facts", SECTIONS["facts"], _facts(results)))
    index = folder / "index.html"
    index.write_text(page(f"crashval: {model.name}", parts, lead=join(lead), nav=True))
    return index
