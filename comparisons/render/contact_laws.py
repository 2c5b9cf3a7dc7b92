"""The methods page's section on the contact laws: the single-mass restitution table
(studies.restitution), e_eff against the nominal e, and each law's force-penetration loop."""

from __future__ import annotations

from pathlib import Path

from ..studies.restitution import RestitutionRow, loops
from .figures import DPI, fixed_layout, plt
from .html import Html, figure_html, html_table
from .numbers import number

LOOP_E = 0.5


def _save(fig, ax, path: Path) -> None:
    """Both figures' finish: a small title and legend, a grid, fixed margins, the file."""
    ax.title.set_fontsize(9)
    ax.legend(fontsize=7)
    ax.grid(True, alpha=0.3)
    fixed_layout(fig, 1, 1, left=0.9, bottom=0.6, top=0.4)
    fig.savefig(path)
    plt.close(fig)


def restitution_figure(rows: list[RestitutionRow], path: Path) -> None:
    """e_eff against nominal e per law: closed form (line), reference (markers)."""
    fig, ax = plt.subplots(figsize=(7, 5), dpi=DPI)
    ax.plot([0, 1], [0, 1], color="0.6", linewidth=0.8, linestyle=":", label="e_eff = e")
    for i, law in enumerate(dict.fromkeys(r.law for r in rows)):
        mine = [r for r in rows if r.law == law]
        colour = plt.get_cmap("tab10")(i)
        ax.plot([r.nominal for r in mine], [r.closed_form for r in mine], color=colour, linewidth=1.3, label=law)
        ax.plot([r.nominal for r in mine], [r.reference for r in mine], color=colour, marker="o", linestyle="none",
                markersize=4)
    ax.set(xlabel="nominal restitution e", ylabel="effective restitution -v_out / v_in", xlim=(0, 1), ylim=(0, 1.05),
           title="One mass on the wall: line the closed form, dots the reference")
    _save(fig, ax, path)


def loops_figure(path: Path, e: float = LOOP_E) -> None:
    """Each law's force against penetration over one contact at nominal e (DOP853)."""
    fig, ax = plt.subplots(figsize=(7, 5), dpi=DPI)
    for i, (law, (p, f)) in enumerate(loops(e).items()):
        ax.plot(p * 1e3, f / 1e3, color=plt.get_cmap("tab10")(i), linewidth=1.3, label=law)
    ax.set(xlabel="penetration (mm)", ylabel="wall force (kN)",
           title=f"Force-penetration loops at e = {e:g}: the area is the energy lost")
    _save(fig, ax, path)


def section(rows: list[RestitutionRow], folder: Path) -> tuple[str, str, str]:
    """(id, title, html) of the methods page's section, its figures written into `folder`."""
    restitution_figure(rows, folder / "methods_restitution.png")
    loops_figure(folder / "methods_contact_loops.png")
    cells = [[Html("<code>{}</code>").format(r.law), number(r.nominal, 2), number(r.closed_form, 6), number(r.continuous, 8),
              number(r.reference, 6), f"{r.reference_error:.1e}", f"{r.tolerance:.1e}",
              number(r.energy_balance_error_pct, 3), f"{r.first_force_ratio:.1e}"] for r in rows]
    table = html_table(["law", "nominal e", "e_eff, closed form", "e_eff, DOP853", "e_eff, reference (1e-5 s)",
                        "|reference - closed form|", "stated bound", "energy balance error (%)",
                        "first force / peak"], cells)
    text = Html("<p>One mass (the seed's front mass, 93.3 kg, at 12 m/s) strikes the wall once, under each law "
            "(reference.contact) at each nominal e. For every law of the Hunt-Crossley family the effective "
            "restitution has a closed form, r - ln(1 + r) = a - ln(1 + a) with a = chi v_in and e_eff = -r / a, "
            "whatever the stiffness and exponent: the table holds it against the event-located DOP853 solve and "
            "the reference's semi-implicit Euler (its bound: twice its Richardson estimate from dt and dt/2). "
            "Hunt-Crossley and Lankarani-Nikravesh linearise the energy lost for e near 1 and hold there only; "
            "Flores et al. and Gonthier et al. were built for the whole range. Kelvin-Voigt's damping is set from e "
            "by the linear oscillator; held at F >= 0 it lets go early and keeps more speed (Schwager and "
            "Poeschel 2007). The energy balance books each law's dissipation, F - K p^n. The last column is the "
            "force at the first sample in contact over the peak: Kelvin-Voigt's starts at c v, the others at 0.</p>")
    return ("contact-laws", "Contact laws: restitution, energy, loops",
            text + table + figure_html(folder / "methods_restitution.png", "Effective against nominal restitution.")
            + figure_html(folder / "methods_contact_loops.png", f"Force-penetration loops at e = {LOOP_E:g}."))
