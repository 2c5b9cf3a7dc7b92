"""The methods page's section on error-controlled runs: work-precision with the adaptive
pairs beside the fixed-step methods, and where one run's steps go.

Data: the convergence sweeps (fixed steps: a run's evaluations are its steps times its
method's EVALUATIONS, reference.integrators; an engine's are not known, so it is drawn
against wall time only) and studies.adaptive's document.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from crashval.reference.integrators import EVALUATIONS, family

from .figures import DPI, fixed_layout, legend_below, plain, plt
from .html import Html, bullets, figure_html

CASES = (("scenario", "wall_force_max", "max |F - F_true| / max F_true"),
         ("contact-free", "displacement_max", "max |u - u_true| / max |u_true|"))


def fixed_evaluations(name: str, entry: dict[str, Any], duration: float) -> list[float] | None:
    """Force evaluations of a fixed-step reference run at each of its steps; None if not known."""
    engine, _, variant = name.partition(":")
    if engine != "reference":
        return None
    per_step = EVALUATIONS.get(family(variant or "semi-implicit-euler"))
    return None if per_step is None else [per_step * round(duration / h) for h in entry["steps"]]


def _draw(ax, x, y, label: str, style: dict) -> None:
    x, y = np.asarray(x, dtype=float), np.asarray([np.nan if v is None else v for v in y], dtype=float)
    good = np.isfinite(y) & (y > 0) & np.isfinite(x)
    if good.any():
        ax.loglog(x[good], y[good], label=plain(label), **style)


def figure(sweeps: dict[str, dict], adaptive: dict[str, Any], duration: float, path: Path) -> None:
    """Error vs evaluations (left) and vs wall time (right), the scenario above and its
    contact-free version below; fixed-step runs thin and grey-toned, adaptive ones bold."""
    fig, axes = plt.subplots(2, 2, figsize=(15, 10.5), dpi=DPI)
    fixed_colors = plt.get_cmap("tab20b")
    bold = plt.get_cmap("tab10")
    for row, (case, key, ylabel) in enumerate(CASES):
        sweep = sweeps.get(case, {})
        for i, (name, entry) in enumerate(sweep.items()):
            style = {"color": fixed_colors(i % 20), "marker": ".", "linewidth": 0.9, "alpha": 0.8}
            y = entry["histories"][key]["errors"]
            evals = fixed_evaluations(name, entry, duration)
            if evals is not None:
                _draw(axes[row, 0], evals, y, name, style)
            _draw(axes[row, 1], entry["wall_time_s"], y, name, style)
        for j, (name, rows) in enumerate(adaptive["cases"].get(case, {}).items()):
            style = {"color": bold(j % 10), "marker": "o", "markersize": 5, "linewidth": 2.2,
                     "linestyle": "--" if name.endswith("-noevents") else "-"}
            _draw(axes[row, 0], rows["evaluations"], rows[key], f"{name} (rtol)", style)
            _draw(axes[row, 1], rows["wall_time_s"], rows[key], f"{name} (rtol)", style)
        for col, xlabel in enumerate(("force evaluations of one run", "wall time of one run (s)")):
            ax = axes[row, col]
            ax.set_xlabel(xlabel)
            ax.set_ylabel(ylabel)
            # y=1.0: no decoration sits above these axes, so this is where matplotlib's automatic
            # placement puts the title (the PNG is identical), without measuring every tick label
            # to find out (a seventh of the figure's time)
            ax.set_title(f"{case}: error vs {'evaluations' if col == 0 else 'wall time'}", fontsize=10, y=1.0)
            ax.grid(True, which="both", alpha=0.3)
    bottom = legend_below(fig, axes, 4)
    fig.suptitle("Work-precision: fixed steps (thin, each point a step) and error control (bold, each point "
                 "an rtol; dashed: kinks not located)", fontsize=12)
    fixed_layout(fig, 2, 2, left=0.9, bottom=bottom, wgap=0.9, hgap=0.8)
    fig.savefig(path)
    plt.close(fig)


def steps_figure(record: dict[str, Any], path: Path) -> None:
    """Accepted step size against time, the truth's contact intervals shaded."""
    fig, ax = plt.subplots(figsize=(11, 5), dpi=DPI)
    for a, b in record["contact"]:
        ax.axvspan(a, b, color="tab:orange", alpha=0.15, linewidth=0)
    t, h = np.asarray(record["t"]), np.asarray(record["h"])
    ax.semilogy(t - h / 2, h, ".-", color="tab:blue", markersize=3, linewidth=0.8, label=plain(record["run"]))
    ax.axvspan(0, 0, color="tab:orange", alpha=0.15, label="the wall pushes (truth)")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("accepted step (s)")
    ax.set_title(plain(f"Where the steps go: {record['run']}, {len(t)} steps, {record['rejected']} rejected, "
                       f"{record['kinks_located']} kinks located"), fontsize=10)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8, loc="lower right")
    fixed_layout(fig, 1, 1, left=1.0, bottom=0.7, top=0.4)
    fig.savefig(path)
    plt.close(fig)


def _fewest(rows: dict[str, Any], key: str, at_most: float) -> tuple[int, float] | None:
    """(evaluations, rtol) of the cheapest run of a curve with error <= at_most."""
    picks = [(n, r) for n, r, e in zip(rows["evaluations"], rows["rtols"], rows[key]) if e is not None and e <= at_most]
    return min(picks) if picks else None


def sayings(sweeps: dict[str, dict], adaptive: dict[str, Any], duration: float) -> list[str]:
    """The section's sentences, each number from the data."""
    say = []
    scenario = adaptive["cases"].get("scenario", {})
    rk4 = sweeps.get("scenario", {}).get("reference:rk4")
    dopri = scenario.get("reference:dopri5")
    if rk4 and dopri:
        errors, evals = rk4["histories"]["wall_force_max"]["errors"], fixed_evaluations("reference:rk4", rk4, duration)
        best = min(range(len(errors)), key=lambda i: errors[i] if errors[i] else np.inf)
        cheap = _fewest(dopri, "wall_force_max", errors[best]) if errors[best] else None  # no contact: no error
        if cheap and evals:
            say.append(f"On the scenario RK4's smallest wall-force error, {errors[best]:.2e}, costs {evals[best]} force "
                       f"evaluations (its step {rk4['steps'][best]:g} s); dopri5 reaches it with {cheap[0]} (rtol "
                       f"{cheap[1]:g}), {evals[best] / cheap[0]:.1f} times fewer: it takes large steps where the "
                       "forces are smooth and small ones only where they change fast.")
    free = adaptive["cases"].get("contact-free", {}).get("reference:dopri5")
    e = np.asarray(free["displacement_max"], dtype=float) if free else np.zeros(0)
    if len(e) >= 2 and np.all(e > 0) and len(set(free["steps"])) >= 2:
        n = np.asarray(free["steps"], dtype=float)
        order = -np.polyfit(np.log(n), np.log(e), 1)[0]
        say.append(f"On the contact-free chain dopri5's displacement error falls as steps^-{order:.2f} (its order is 5) "
                   f"and stays below its rtol: at most {max(e / np.asarray(free['rtols'])):.2f} x rtol.")
    loose = scenario.get("reference:dopri5-noevents")
    ratio = [b / a for a, b in zip(dopri["peak_force_error"], loose["peak_force_error"]) if a and b] \
        if dopri and loose else []
    if ratio:
        say.append(f"Turn the location of the kinks off and the same pair, at the same tolerances, misses the peak "
                   f"force by {min(ratio):.1f} to {max(ratio):.0f} times more (dashed): a step that straddles the "
                   "wall's touch or release carries an error its estimate does not see in proportion, so the error "
                   "no longer follows rtol. Located, each step ends at the kink and the order survives.")
    for name, rows in scenario.items():
        engine, _, variant = name.partition(":")
        if engine == "reference":
            continue
        pair = {"dopri5": "reference:dopri5", "ode23": "reference:bs32"}.get(variant)
        ours = scenario.get(pair) if pair else None
        if not ours:
            continue
        common = [r for r in rows["rtols"] if r in ours["rtols"]]
        if common and None not in rows["peak_force_error"] + ours["peak_force_error"]:
            r = common[len(common) // 2]
            i, k = rows["rtols"].index(r), ours["rtols"].index(r)
            say.append(f"{name} at rtol {r:g}: peak-force error {rows['peak_force_error'][i]:.2e} with "
                       f"{rows['evaluations'][i]} evaluations; {pair} at the same rtol {ours['peak_force_error'][k]:.2e} "
                       f"with {ours['evaluations'][k]} (Exudyn locates no kinks).")
    return say


def section(sweeps: dict[str, dict], adaptive: dict[str, Any], duration: float, folder: Path) -> tuple[str, str, str]:
    """(id, title, html) of the section, its two figures written into `folder`."""
    figure(sweeps, adaptive, duration, folder / "methods_adaptive_work.png")
    html = Html("<p>{}</p>").format("An error-controlled method chooses each step itself: it estimates the error of "
                                    "a step from two solutions of different order, takes the step if that is below "
                                    "rtol, and sizes the next from it. The scenario's step then only samples the output.")
    html += bullets(sayings(sweeps, adaptive, duration))
    html += figure_html(folder / "methods_adaptive_work.png", "Error against force evaluations and wall time.")
    record = adaptive.get("steps_taken")
    if record:
        steps_figure(record, folder / "methods_adaptive_steps.png")
        t, h = np.asarray(record["t"]), np.asarray(record["h"])
        mid = t - h / 2
        inside = np.zeros(len(t), dtype=bool)
        for a, b in record["contact"]:
            inside |= (mid >= a) & (mid <= b)
        words = (f"{record['run']} takes {len(t)} steps from {h.min():.2g} s to {h.max():.2g} s.")
        if inside.any() and (~inside).any():
            words += (f" Median step while the wall pushes: {np.median(h[inside]):.2g} s; in free flight: "
                      f"{np.median(h[~inside]):.2g} s. The smallest steps sit where a contact begins or ends, "
                      "where the located kinks cut the step short.")
        html += Html("<p>{}</p>").format(words) + figure_html(folder / "methods_adaptive_steps.png",
                                                              "Accepted step size over time; shaded: in contact.")
    return ("adaptive", "Error control: adaptive steps", html)
