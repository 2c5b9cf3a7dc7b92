"""The page "What the method and step do": methods.html and its figures, from the
convergence study (the scenario and its contact-free version) and the stability study.

Every sentence that states a result takes its number from the data on the page.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from crashval import engines
from crashval.reference import Model, Trajectory, energies

from .. import forked
from ..studies import convergence, restitution
from . import contact_laws, work_precision
from .figures import DPI, fixed_layout, keep, legend_below, plain, plt
from .html import Html, bullets, figure_html, html_table, page
from .numbers import number


def nominal_order(run_name: str) -> str:
    """The run's nominal order as its engine variant states it ("exact" for none, "?" unknown)."""
    try:
        order = engines.variant_of(run_name).order
    except engines.UnknownRun:
        return "?"
    return "exact" if order is None else str(order)


def _fmt(x: float | None, digits: int = 3) -> str:
    return number(x, digits, "-")


def _order(entry: dict) -> str:
    """An observed order, marked (!) where it is not in the asymptotic range."""
    return _fmt(entry.get("order")) + (" (!)" if entry.get("asymptotic") is False else "")


MARKERS = "osv^DPX*<>hdp8"
DASHES = {"reference": "-", "exudyn": "--", "pybullet": "-."}


def run_style(names: list[str], name: str) -> dict:
    """Colour and marker per run (up to 20 apart), line style per engine."""
    i = names.index(name)
    return {"color": plt.get_cmap("tab20")(i % 20), "marker": MARKERS[i % len(MARKERS)], "markersize": 4,
            "linestyle": DASHES.get(name.partition(":")[0], ":"), "linewidth": 1.3}


def _loglog(study: dict[str, Any], pick, xlabel: str, ylabel: str, title: str, ax, x_of=None) -> None:
    names = list(study)
    for name, entry in study.items():
        x = np.asarray(x_of(entry) if x_of else entry["steps"])
        y = np.asarray(pick(entry), dtype=float)
        if y.shape != x.shape:  # not defined for this run
            continue
        good = y > 0
        ax.loglog(x[good], y[good], label=plain(name), **run_style(names, name))
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_title(title, fontsize=10)
    ax.grid(True, which="both", alpha=0.3)


def _slopes(ax, steps: list[float], anchor: float) -> None:
    h = np.asarray(steps)
    for p in (1, 2, 4):
        ax.loglog(h, anchor * (h / h[-1]) ** p, color="grey", linewidth=0.8, linestyle=(0, (2, 2)))
        ax.annotate(f"slope {p}", (h[0], anchor * (h[0] / h[-1]) ** p), fontsize=7, color="grey")


# What an error is measured against (studies.convergence.truth_of): the y labels and the
# page's words for it.
AGAINST = {"exact": ("F_exact", "u_exact", "the exact solution"),
           "consecutive": ("F_h/r", "u_h/r", "the next finer step (self-convergence: no exact solution)")}


def _truth(study: dict[str, Any]) -> str:
    return next(iter(study.values()), {}).get("truth", "exact")


def _errors(values: list | None) -> list[float]:
    return [np.nan if e is None else e for e in values or []]


def convergence_figure(seed: dict[str, Any], smooth: dict[str, Any], path: Path) -> None:
    fig, axes = plt.subplots(1, 3, figsize=(16, 5.5), dpi=DPI)
    (f_seed, _, _), (_, u_free, _) = AGAINST[_truth(seed)], AGAINST[_truth(smooth)]
    _loglog(seed, lambda e: _errors(e["metrics"]["peak_contact_force_kN"]["errors"]), "step (s)",
            "relative error of the peak wall force", "scenario: peak force", axes[0])
    _loglog(seed, lambda e: _errors(e["histories"]["wall_force_max"]["errors"]), "step (s)",
            f"max |F - {f_seed}| / max {f_seed}", "scenario: wall-force history", axes[1])
    _loglog(smooth, lambda e: _errors(e["histories"]["displacement_max"]["errors"]), "step (s)",
            f"max |u - {u_free}| / max |{u_free}|", "contact-free: displacement history", axes[2])
    for ax, study in zip(axes, (seed, seed, smooth)):
        if study:  # no reference run asked for: no contact-free study
            _slopes(ax, next(iter(study.values()))["steps"], 1e-1)
    bottom = legend_below(fig, axes, 5)
    fig.suptitle(f"Error against {AGAINST[_truth(seed)][2]} vs step, with reference slopes", fontsize=13)
    fixed_layout(fig, 1, 3, left=0.85, bottom=bottom, wgap=0.9)
    fig.savefig(path)
    plt.close(fig)


def work_precision_figure(seed: dict[str, Any], path: Path) -> None:
    fig, ax = plt.subplots(figsize=(11, 7.5), dpi=DPI)
    f = AGAINST[_truth(seed)][0]
    _loglog(seed, lambda e: _errors(e["histories"]["wall_force_max"]["errors"]), "wall time of one run (s)",
            f"max |F - {f}| / max {f}", "Work-precision: wall-force error vs wall time (each point a step)",
            ax, x_of=lambda e: e["wall_time_s"])
    fixed_layout(fig, 1, 1, left=1.0, bottom=legend_below(fig, ax, 3), top=0.4)
    fig.savefig(path)
    plt.close(fig)


def energy_figure(model: Model, trajs: dict[str, Trajectory], path: Path) -> dict[str, float]:
    """Energy error (KE + PE + damper work - KE_0) / KE_0 vs time at the finest step; returns
    each run's largest |error| in %."""
    fig, ax = plt.subplots(figsize=(11, 7.5), dpi=DPI)
    largest = {}
    names = list(trajs)
    for name, traj in trajs.items():
        e = energies(model, traj)
        err = 100 * (e.total - e.kinetic[0]) / e.kinetic[0]
        largest[name] = float(np.max(np.abs(err)))
        idx = keep(err)  # each bin's extremes: no peak a pixel could show is lost
        ax.plot(traj.t[idx], err[idx], label=plain(f"{name} (max {largest[name]:.2g} %)"),
                **{**run_style(names, name), "marker": None})
    ax.set_yscale("symlog", linthresh=1e-6)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("energy error (% of KE_0), symmetric log scale")
    ax.set_title(f"Energy behaviour at dt = {model.step:g} s", fontsize=11)
    ax.grid(True, alpha=0.3)
    fixed_layout(fig, 1, 1, left=1.0, bottom=legend_below(fig, ax, 3), top=0.4)
    fig.savefig(path)
    plt.close(fig)
    return largest


def _table(header: list[str], rows: list[list[str]]) -> str:
    return html_table(header, rows, numeric_from=len(header))  # text cells throughout


def build(model: Model, seed: dict[str, Any], smooth: dict[str, Any], stability: dict[str, Any],
          trajs: dict[str, Trajectory], folder: Path, unsupported: dict[str, str] | None = None,
          adaptive: dict[str, Any] | None = None, controlled: dict[str, str] | None = None) -> Path:
    """Write methods.html and its figures into `folder`; return its path. `unsupported`:
    the runs left out, each with why; `adaptive`: studies.adaptive's document (its section);
    `controlled`: the error-controlled runs named, kept out of the step sweep, each with why."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    def two() -> None:
        convergence_figure(seed, smooth, folder / "methods_convergence.png")
        work_precision_figure(seed, folder / "methods_work_precision.png")

    with forked.Child(two) as child:  # two figures in a forked child, the third here meanwhile
        largest = energy_figure(model, trajs, folder / "methods_energy.png")
        child.result()
    steps = next(iter(seed.values()))["steps"]
    smooth_steps = next(iter(smooth.values()))["steps"] if smooth else []
    against = AGAINST[_truth(seed)][2]
    first = 0 if _truth(seed) == "exact" else 1  # self-convergence: no error at the finest step

    rows = []
    for name, entry in seed.items():
        free = smooth.get(name, {}).get("histories", {}).get("displacement_max", {})
        rows.append([Html("<code>{}</code>").format(name), nominal_order(name), _order(free),
                     _order(entry["histories"]["displacement_max"]),
                     _order(entry["histories"]["wall_force_max"]),
                     _order(entry["metrics"]["peak_contact_force_kN"]),
                     _fmt(entry["histories"]["wall_force_max"]["errors"][first]),
                     _fmt(entry["wall_time_s"][first])])
    order_table = _table(["run", "nominal order", "order, contact-free (displacement)",
                          "order, scenario (displacement)", "order, scenario (wall force)",
                          "order, scenario (peak force)", f"wall-force error at {steps[first]:g} s",
                          f"wall time at {steps[first]:g} s (s)"], rows)

    floors = []  # where a run's displacement error stops falling with the step (studies.convergence.error_floor)
    for name, entry in seed.items():
        h = entry["histories"]["displacement_max"]
        if h.get("floor_step") is not None:
            errs = dict(zip(steps[first:], h["errors"][first:]))
            finer = max(x for x in steps[first:] if x < h["floor_step"])
            floors.append(Html("<code>{}</code>: the displacement error stops falling below dt = {} s ({} at {} s "
                               "against {} at {} s): below it rounding, not the step, sets the error.").format(
                name, f"{h['floor_step']:g}", _fmt(errs[finer]), f"{finer:g}", _fmt(errs[h["floor_step"]]),
                f"{h['floor_step']:g}"))
    floor_html = (Html("<p>Error floors:</p>") + bullets(floors)) if floors else Html("")

    gci_rows = []
    for name, entry in seed.items():
        g = entry["metrics"]["peak_contact_force_kN"]["gci"]
        gci_rows.append([Html("<code>{}</code>").format(name), _fmt(g.get("p")), _fmt(g.get("extrapolated"), 9),
                         _fmt(g.get("gci_fine21")), _fmt(g.get("asymptotic_ratio")),
                         g.get("note", "oscillatory" if g.get("oscillatory") else "")])
    gci_table = _table(["run", "observed p", "extrapolated peak force (kN)", "GCI_fine (21)",
                        "GCI_32 / (r^p GCI_21)", "note"], gci_rows)

    st_rows = []
    for case, c in stability["cases"].items():
        for method, r in c["methods"].items():
            if "observed_s" in r:
                st_rows.append([case, Html("<code>{}</code>").format(method), _fmt(r["predicted_s"], 6),
                                _fmt(r["observed_s"], 6), f"{100 * (r['observed_over_predicted'] - 1):+.3f} %",
                                _fmt(r["omega_h_at_limit"], 4)])
            elif "bounded" in r:
                st_rows.append([case, Html("<code>{}</code>").format(method), "none (unconditionally stable)",
                                f"bounded at {r['bounded_at_s']:g} s: {r['bounded']}", "",
                                f"rho(G) = {r['spectral_radius_at']:.6f}"])
        for run, r in c.get("engines", {}).items():  # an engine's run beside its method's predicted limit
            observed = (_fmt(r["observed_s"], 6) if "observed_s" in r
                        else r.get("unsupported", r.get("failed", r.get("note", ""))))
            st_rows.append([case, Html("<code>{}</code> (as <code>{}</code>)").format(run, r["predicted_as"]),
                            _fmt(r.get("predicted_s"), 6), observed,
                            f"{100 * (r['observed_over_predicted'] - 1):+.3f} %" if "observed_s" in r else "",
                            _fmt(r.get("omega_h_at_limit"), 4)])
    st_table = _table(["case", "method", "predicted limit (s)", "observed limit (s)", "observed - predicted",
                       "omega_max dt at the limit"], st_rows)
    fe = stability["cases"]["bonded wall"]["methods"]["forward-euler"]["growth"]
    fe_text = ", ".join(f"{g['growth_per_step']:+.2e} at {g['step_s']:g} s" for g in fe)

    ref = seed.get("reference", {})
    rk4 = seed.get("reference:rk4", {})
    fe_run = seed.get("reference:forward-euler", {})
    say = []
    e0, e1 = ref["histories"]["wall_force_max"]["errors"][first:first + 2] if ref else (0.0, 0.0)
    if e0 > 0:  # a car that never reaches the wall has no wall-force error to halve
        say.append(f"Halving the step from {steps[first + 1]:g} s to {steps[first]:g} s cuts the seed method's wall-force "
                   f"error from {e1:.2e} to {e0:.2e}, a factor {e1 / e0:.2f}: a first-order method halves its "
                   "error when the step halves.")
    p_free = smooth.get("reference:rk4", {}).get("histories", {}).get("displacement_max", {}).get("order")
    p_seed = rk4.get("histories", {}).get("wall_force_max", {}).get("order")
    if p_free is not None and p_seed is not None:
        say.append(f"RK4 is fourth order where the forces are smooth: {p_free:.2f} on the contact-free chain. "
                   f"On the crash it shows {p_seed:.2f} in the wall force. Each time the front mass touches "
                   "or leaves the wall, the wall force has a kink (k_w max(0, p)), and a method that steps "
                   "across a kink without locating it commits an error there that no higher order removes.")
    if fe_run:
        say.append(f"Forward Euler gains energy: at {steps[0]:g} s its largest energy error is "
                   f"{largest.get('reference:forward-euler', float('nan')):.3g} % of KE_0, against "
                   f"{largest.get('reference', float('nan')):.3g} % for the seed's semi-implicit Euler at the same "
                   f"step. Its growth per step on the bonded-wall model is {fe_text}.")
    se = stability["cases"]["bonded wall"]["methods"]["semi-implicit-euler"]
    say.append(f"Stability is a property of the step, not of accuracy: semi-implicit Euler stays bounded up to "
               f"{se['observed_s']:.5g} s on the bonded-wall model (omega_max dt = {se['omega_h_at_limit']:.4g}), "
               f"{se['observed_s'] / model.step:.0f} times the seed's step, yet at that step it is far from accurate.")
    intro = (Html("<p>A time step is how far a method jumps at once. A smaller step costs more work and, in a "
                  "convergent method, gives a smaller error; the <i>order</i> says how fast: halving the step "
                  "divides the error by 2 for order 1, 4 for order 2, 16 for order 4. ")
             + (Html("Errors here are against the exact solution of the same model, sampled on each run's own grid.")
                if first == 0 else Html("This model has no exact solution (crush laws or an occupant's one-sided "
                "belt), so an error here is a run's change from its next finer step, compared on the coarser grid: "
                "for a method of order p it shrinks by 2^p per halving just as an error does, but the finest step "
                "has none."))
             + Html("</p>") + bullets(say)
             + (Html("<p>Left out (the engine cannot make this model): {}.</p>").format("; ".join(
                 f"{name}: {why}" for name, why in unsupported.items())) if unsupported else "")
             + (Html("<p>Not in the step sweep: {}: {}.</p>").format(", ".join(controlled), next(iter(
                 controlled.values()))) if controlled else ""))
    sections = [
        ("order", "Observed order", Html("<p>Steps: {} s (scenario); {} s (contact-free). The order is from the two "
                                         "finest steps; (!): not in the asymptotic range, the next coarser pair "
                                         "giving an order more than {} away, or the error not falling. Finer steps "
                                         "({} s) may reach it, unless a floor holds the error (rounding, an engine's "
                                         "own contact model, the grid's sampling of a peak).</p>").format(
            ", ".join(f"{h:g}" for h in steps), ", ".join(f"{h:g}" for h in smooth_steps),
            f"{convergence.ASYMPTOTIC:g}", ", ".join(f"{h:g}" for h in convergence.finer_steps(steps)))
         + order_table + floor_html
         + figure_html(folder / "methods_convergence.png", f"Errors against {against}, log-log, with slopes 1, 2, 4.")),
        ("gci", "Grid Convergence Index of the peak wall force",
         Html("<p>Celik et al. (2008): from the three finest steps, the observed order p, the extrapolated value, "
              "GCI_fine = 1.25 |relative change| / (r^p - 1), and the asymptotic-range check GCI_32 / (r^p GCI_21), "
              "near 1 in the asymptotic range.</p>") + gci_table),
        ("work", "Work and precision",
         figure_html(folder / "methods_work_precision.png", "Each run's wall-force error against its wall time.")),
        ("energy", "Energy behaviour",
         figure_html(folder / "methods_energy.png", "Energy error over the run at the finest step.")),
        ("stability", "Stability",
         Html("<p>omega_max = {:.2f} rad/s with the wall spring, {:.2f} rad/s without. The seed's wall acts only in "
              "contact, so the limit is measured on two linear versions of the model: the wall bonded, and the "
              "free chain. Observed: bisection on the step, a run of {} steps counted as diverged when its energy "
              "exceeds {:.0e} x its initial energy or turns non-finite.</p>").format(
             stability["omega_max_rad_per_s"], stability["omega_max_without_wall_rad_per_s"],
             stability["observe_steps"], stability["divergence_factor"])
         + (Html("<p>The scenario's {} wall is not linear: the bonded case's wall is a linear spring of {:.6g} N/m, "
                 "{}.</p>").format(stability["bonded_wall"]["scenario_law"], stability["bonded_wall"]["stiffness_N_per_m"],
                                   stability["bonded_wall"]["as"])
            if stability.get("bonded_wall", {}).get("scenario_law", "kelvin-voigt") != "kelvin-voigt" else Html(""))
         + st_table
         + Html("<p>Exudyn's velocity Verlet (velocity-verlet-half-step) is predicted as semi-implicit Euler: it "
                "is that method on a shifted grid, and carries a state that a one-step matrix of (x, v) does not "
                "see.</p>")),
    ]
    if adaptive and any(adaptive["cases"].values()):
        sections.insert(3, work_precision.section({"scenario": seed, "contact-free": smooth}, adaptive,
                                                  model.duration, folder))
    sections.append(contact_laws.section(restitution.table(), folder))
    text = page(f"crashval: what the method and step do ({model.name})", sections, lead=intro,
                heading=f"What the method and step do: {model.name}")
    path = folder / "methods.html"
    path.write_text(text)
    return path
