"""The seed's section of the report: its quoted results under both readings, what its car
would need for 400 mm at 20 g, and its parameter claims as the model answers them."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from ..render.html import bullets, escape, figure_html, html_table
from . import against_test, parameter_claims

TITLE = "The seed's claims"


def section(results: Any, folder: Path) -> tuple[str, str, str]:
    """(id, title, HTML) of the seed's section, from results.extensions."""
    ext = results.extensions
    against = ext.get("seed_against_test")  # absent from results an older crashval wrote
    return ("claims", TITLE, claims_html(ext["seed_claims"]) + calibrated_html(ext["seed_calibrated"])
            + parameter_claims_html(ext["seed_parameter_claims"], folder)
            + (against_test.section_html(against, results.model, folder) if against else ""))


def _range(lo: float | None, hi: float | None, unit: str) -> str:
    if lo is not None and hi is not None:
        return f"{lo:g}-{hi:g} {unit}"
    return f"&gt; {lo:g} {unit}" if lo is not None else f"&lt; {hi:g} {unit}"


def claims_html(claims: list[dict[str, Any]]) -> str:
    """Every claim, evaluated under both readings, marked inside or outside its range."""
    rows = []
    for c in claims:
        row = [f"{escape(c['claim'])}<br><span class='small'>{escape(c['source'])}</span>",
               _range(c["low"], c["high"], escape(c["unit"])), escape(c["definition"])]
        for reading in ("all", "front"):
            inside = c["inside"][reading]
            remark = c.get("remarks", {}).get(reading)
            row.append((f"{c['values'][reading]:.4g} {escape(c['unit'])} {'inside' if inside else 'outside'}"
                        + (f"<br><span class='small'>{escape(remark)}</span>" if remark else ""),
                        "num in" if inside else "num out"))
        rows.append(row)
    held = {c["claim"] for c in claims if any(c["inside"].values())}
    neither = sorted({c["claim"] for c in claims} - held)
    only = {r: sorted({c["claim"] for c in claims if c["inside"][r] and not c["inside"]["front" if r == "all" else "all"]})
            for r in ("all", "front")}
    plain = [f"<b>No reading and no definition reproduces:</b> {escape('; '.join(neither))}."] if neither else []
    plain += [f"Only with <code>moving = \"{r}\"</code>: {escape('; '.join(v))}." for r, v in only.items() if v]
    plain.append("The seed's method section sets \"initial velocities ... to zero for all masses except the front "
                 "mass\", yet its 100.8 kJ is the whole vehicle at 12 m/s (its text also says 1440 kg, which would "
                 "give 103.7 kJ). The two readings cannot both hold.")
    note = ("<p class='small'>Each claim is evaluated with the reference at the seed's parameters, under both "
            "readings of its text and under every metric definition its words allow.</p>")
    return (note + html_table(["claim (where)", "claimed", "definition used", "moving = all", "moving = front"], rows,
                              numeric_from=3) + bullets(plain))


def calibrated_html(cal: dict[str, Any]) -> str:
    """What stiffness the seed's car would need for its claimed 400 mm at 20 g (claims.calibrated)."""
    k = cal["metrics"]
    return ("<h3>What would the seed's car need for 400 mm at 20 g?</h3><p>No stiffness of its linear springs "
            "(a linear spring has a<sub>max</sub> x<sub>max</sub> = v<sup>2</sup>: 400 mm means 37 g). "
            "<code>crashval calibrate</code> meets both only with plastic springs and a damped wall: the preset "
            f"<code>{escape(cal['preset'])}</code>, stiffness {cal['stiffness']:.3g} N/m, crush force "
            f"{cal['crush_force'] / 1e3:.4g} kN, wall {cal['wall_stiffness']:.3g} N/m with "
            f"{cal['wall_damping'] / 1e3:.3g} kN s/m. It gives {k['max_crush_mm']:.4g} mm at "
            f"{k['peak_deceleration_g']:.4g} g, but {k['max_front_penetration_mm']:.4g} mm of that crush is the "
            f"front mass sinking into the soft wall. The car shortens by {k['max_shortening_mm']:.3g} mm, keeps "
            f"{k['permanent_crush_mm']:.3g} mm of permanent crush and rebounds (restitution "
            f"{k['coefficient_of_restitution']:.2f}). The wall damper takes {k['energy_dissipated_pct']:.3g} % of the "
            f"energy, and the peak comes at t = {k['peak_contact_force_time_s']:.2g} s"
            + (", the damper's jump at first touch" if k["peak_contact_force_time_s"] < 1e-3 else "")
            + ". So the claims do not follow from a car whose structure crushes (README: Calibration).</p>"
            + without_jump_html(cal))


def without_jump_html(cal: dict[str, Any]) -> str:
    """The same question with a wall whose force starts from zero (claims.WITHOUT_JUMP)."""
    rows = cal.get("without_jump")  # absent from results an older crashval wrote
    if not rows or "first_force_ratio" not in cal:
        return ""
    linear, free = rows
    lk, fk = linear["metrics"], free["metrics"]
    return ("<h3>And without the first-touch jump?</h3><p>The damped wall's force jumps to c v at first touch: "
            f"{cal['first_force_ratio']:.0%} of <code>{escape(cal['preset'])}</code>'s peak is there at the first "
            "sample in contact. A Hunt-Crossley wall, K p<sup>n</sup> (1 + chi p'), starts from zero. With the same "
            f"four keys (its restitution for the damping) and n = 1, <code>crashval calibrate</code> gets no closer "
            f"than {lk['max_crush_mm']:.4g} mm at {lk['peak_deceleration_g']:.4g} g "
            f"({lk['max_crush_mm'] / 400 - 1:+.1%} and {lk['peak_deceleration_g'] / 20 - 1:+.1%}; preset "
            f"<code>{escape(linear['preset'])}</code>, e = {linear['restitution']:.3g}, its first sample "
            f"{linear['first_force_ratio']:.1e} of its peak). A pulse that rises from zero is less square, so the "
            "same crush costs more deceleration. With the exponent free as well it meets both "
            f"({fk['max_crush_mm']:.4g} mm at {fk['peak_deceleration_g']:.4g} g, preset "
            f"<code>{escape(free['preset'])}</code>), but at n = {free['exponent']:.3g}: p<sup>{free['exponent']:.2g}</sup> "
            f"rises to most of its force within a fraction of a millimetre, and its first sample already carries "
            f"{free['first_force_ratio']:.0%} of the peak. So 400 mm at 20 g needs the jump, by whatever name.</p>")


def parameter_claims_html(data: dict[str, Any], folder: Path) -> str:
    """The seed's parameter claims: a figure and what the model does (parameter_claims)."""
    import matplotlib.pyplot as plt

    fig = parameter_claims.figure(data)
    fig.savefig(folder / "fig9_parameter_claims.png")
    plt.close(fig)
    caption = ("The seed's parameter claims swept with the batch kernel (9 variants each, the seed's other "
               "parameters kept). Left: a linear stiffness gradient at the same mean; middle: damping; right: "
               "impact speed.")
    return ("<h3>The seed's parameter claims</h3>" + figure_html(folder / "fig9_parameter_claims.png", caption)
            + bullets([escape(f) for f in parameter_claims.findings(data)]))
