"""The seed's six figures, every run overlaid, plus difference plots (matplotlib, Agg).

Each function takes the model and the trajectories (run name -> Trajectory, the reference
first) and returns a Figure. Units: s, m, m/s, kN, mm, kJ, N as each axis says.
"""

from __future__ import annotations

import os
from typing import Any

import matplotlib
import matplotlib.ticker

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from crashval.reference import Model, Trajectory, energies  # noqa: E402
from crashval.reference.crush import POINTS, curve_force, pack  # noqa: E402
from crashval.reference.metrics import permanent_sets  # noqa: E402

from .. import forked  # noqa: E402

STYLES = [("black", "-", 2.2), ("tab:blue", "--", 1.6), ("tab:orange", "-.", 1.6), ("tab:green", ":", 2.0),
          ("tab:red", (0, (5, 1, 1, 1)), 1.4), ("tab:purple", (0, (1, 1)), 1.4), ("tab:brown", "--", 1.2)]
MASS_COLOURS = {"front": "tab:red", "middle": "tab:green", "rear": "tab:blue"}  # as the seed's figures
DPI = 100
# A figure is at most 15 in = 1500 px wide at DPI 100: per line, each of this many bins of
# samples keeps its minimum and maximum, so no peak a pixel could show is lost.
BINS = 2000


def keep(*series: np.ndarray, bins: int = BINS) -> np.ndarray:
    """Sample indices, in order, that keep each series' minimum and maximum in each of
    `bins` equal runs of samples, and the first and last sample (all indices when there
    are fewer than 4 bins' worth)."""
    n = len(series[0])
    if n <= 4 * bins:
        return np.arange(n)
    width = n // bins
    start = np.arange(bins) * width
    parts = [np.array([0, n - 1]), np.arange(bins * width, n)]
    for y in series:
        body = np.asarray(y)[:bins * width].reshape(bins, width)
        parts += [start + np.argmin(body, axis=1), start + np.argmax(body, axis=1)]
    return np.unique(np.concatenate(parts))


def _plot(ax, x, *ys, **kw):
    """ax.plot of the samples `keep` keeps of (x, *ys), x monotonic or not."""
    x = np.asarray(x)
    ys = [np.asarray(y) for y in ys]
    idx = keep(*(ys if _monotonic(x) else [x, *ys]))
    return ax.plot(x[idx], *(y[idx] for y in ys), **kw)


def _monotonic(x: np.ndarray) -> bool:
    return len(x) < 2 or bool(np.all(np.diff(x) >= 0))


def plain(text: object) -> str:
    """`text` (from an input: a run's name, a setting, a scenario's or a test's name) drawn as
    it is: a pair of $ in it would be parsed as mathtext, and a name such as "$\\frac$"
    stopped the figure's save with a ParseException. (Mathtext is not turned off: the log
    axes' tick labels are written in it.)"""
    return str(text).replace("$", r"\$")


def label(traj: Trajectory) -> str:
    """Legend text: the run name and the settings that matter."""
    s = traj.settings
    detail = s.get("method") or s.get("solver") or s.get("contact") or ""
    if s.get("start") == "staggered":
        detail += ", staggered start"
    return plain(f"{traj.name} ({detail}, dt {s.get('dt', traj.dt):g} s)")


def style(i: int) -> dict:
    colour, dash, width = STYLES[i % len(STYLES)]
    return {"color": colour, "linestyle": dash, "linewidth": width}


def masses(model: Model) -> dict[str, int]:
    """The seed's three plotted masses: front, middle, rear (indices)."""
    return {"front": 0, "middle": model.n // 2, "rear": model.n - 1}


def fixed_layout(fig, rows: int, cols: int, left: float = 1.05, right: float = 0.15, bottom: float = 0.6,
                 top: float = 0.7, wgap: float = 0.9, hgap: float = 0.4) -> None:
    """Place a rows x cols grid of axes by margins and gaps in inches (labels, tick labels and
    titles live there). tight_layout finds them by measuring every text, a draw's work
    again: fixed, they were read off its layouts of the presets' figures, with room to spare."""
    w, h = fig.get_size_inches()
    width = (w - left - right - (cols - 1) * wgap) / cols
    height = (h - bottom - top - (rows - 1) * hgap) / rows
    fig.subplots_adjust(left=left / w, right=1 - right / w, bottom=bottom / h, top=1 - top / h,
                        wspace=wgap / width, hspace=hgap / height)


def legend_below(fig, axes, columns: int) -> float:
    """One legend below the axes, in `columns` (what the figure's width holds: more ran
    past its edges); returns the bottom margin, in inches, that it and the x label need."""
    handles = {}
    for ax in np.ravel(axes):
        for h, lab in zip(*ax.get_legend_handles_labels()):
            handles.setdefault(lab, h)
    fig.legend(list(handles.values()), list(handles), loc="lower center", ncol=columns, fontsize=8)
    return 0.75 + 0.19 * -(-len(handles) // columns)


def _finish(fig, axes, title: str, **layout):
    fig.suptitle(title, fontsize=13)
    for ax in np.ravel(axes):
        ax.grid(True, alpha=0.3)
    fixed_layout(fig, *np.ravel(axes)[0].get_subplotspec().get_gridspec().get_geometry(), **layout)
    return fig


BASELINE_STYLE = {"color": "grey", "linestyle": (0, (1, 1.5)), "linewidth": 2.6, "alpha": 0.8}


def _baseline(ax, overlay, history: str) -> None:
    """Draw each baseline run's `history` (10 kHz) behind the runs, grey dotted."""
    for name, h in (overlay or {}).items():
        _plot(ax, h["t"], h[history], label=plain(f"baseline: {name}"), zorder=0, **BASELINE_STYLE)


def _per_mass(model, trajs, quantity: str, ylabel: str, title: str, overlay=None):
    fig, axes = plt.subplots(3, 1, figsize=(10, 8.5), sharex=True, dpi=DPI)
    for ax, (where, j) in zip(axes, masses(model).items()):
        if quantity == "x" and where == "front":
            _baseline(ax, overlay, "front_displacement")
        if quantity == "v" and where == "rear":
            _baseline(ax, overlay, "rear_velocity")
        for i, traj in enumerate(trajs.values()):
            y = traj.x[:, j] - traj.x[0, j] if quantity == "x" else traj.v[:, j]
            _plot(ax, traj.t, y, label=label(traj), **style(i))
        ax.set_ylabel(ylabel)
        ax.set_title(f"{where} mass (index {j})", fontsize=10, color=MASS_COLOURS[where])
    for ax in axes:
        if ax.get_legend_handles_labels()[0] and (ax is axes[0] or overlay):
            ax.legend(fontsize=8, loc="best")
    axes[-1].set_xlabel("time (s)")
    return _finish(fig, axes, title)


def displacements(model: Model, trajs: dict[str, Trajectory], overlay=None):
    """Figure 1: displacement of the front, middle and rear masses vs time (m, toward the wall
    < 0); `overlay`: baseline histories (run -> 10 kHz columns) drawn on the front panel."""
    return _per_mass(model, trajs, "x", "displacement (m)", "1. Displacement of the front, middle and rear masses",
                     overlay)


def velocities(model: Model, trajs: dict[str, Trajectory], overlay=None):
    """Figure 2: their velocities vs time (m/s); the baseline's rear velocity on the rear panel."""
    return _per_mass(model, trajs, "v", "velocity (m/s)", "2. Velocity of the front, middle and rear masses", overlay)


def energy(model: Model, trajs: dict[str, Trajectory]):
    """Figure 3: kinetic, elastic, seed-style total (KE + PE) and damper work (kJ), and the balance (J)."""
    fig, axes = plt.subplots(2, 2, figsize=(12, 8), sharex=True, dpi=DPI)
    panels = [("kinetic energy (kJ)", lambda e: e.kinetic / 1e3),
              ("elastic energy: springs + wall (kJ)", lambda e: (e.spring + e.wall) / 1e3),
              ("KE + PE, the seed's \"total\" (kJ)\nthin: damper work (kJ)", None),
              ("balance KE + PE + damper work - KE_0 (J)", lambda e: e.total - e.kinetic[0])]
    for i, traj in enumerate(trajs.values()):
        e = energies(model, traj)
        for ax, (ylabel, f) in zip(axes.flat, panels):
            if f is None:
                _plot(ax, traj.t, (e.kinetic + e.spring + e.wall) / 1e3, label=label(traj), **style(i))
                _plot(ax, traj.t, e.damper_work / 1e3, **{**style(i), "linewidth": 1.0})
            else:
                _plot(ax, traj.t, f(e), label=label(traj), **style(i))
            ax.set_ylabel(ylabel, fontsize=9)
    axes[0, 0].legend(fontsize=8)
    for ax in axes[1]:
        ax.set_xlabel("time (s)")
    return _finish(fig, axes, "3. Energy: kinetic, elastic, total, damper work and the balance", top=0.5, hgap=0.25)


def wall_and_crush(model: Model, trajs: dict[str, Trajectory], overlay=None):
    """Figure 4: wall force (kN), front penetration (mm), crush and shortening (mm) vs time;
    the baseline's wall force on the top panel."""
    fig, axes = plt.subplots(4, 1, figsize=(10, 10), sharex=True, dpi=DPI)
    _baseline(axes[0], overlay, "wall_force")
    for i, traj in enumerate(trajs.values()):
        _plot(axes[0], traj.t, traj.wall_force / 1e3, label=label(traj), **style(i))
        _plot(axes[1], traj.t, np.clip(-traj.x[:, 0], 0, None) * 1e3, **style(i))
        _plot(axes[2], traj.t, (model.length - traj.x[:, -1]) * 1e3, **style(i))
        _plot(axes[3], traj.t, (model.length - (traj.x[:, -1] - traj.x[:, 0])) * 1e3, **style(i))
    for ax, text in zip(axes, ["wall force (kN)", "front penetration\n(mm)", "crush: wall to rear\nmass (mm)",
                               "shortening: front\nto rear (mm)"]):
        ax.set_ylabel(text, fontsize=9)
    axes[0].legend(fontsize=8)
    axes[-1].set_xlabel("time (s)")
    return _finish(fig, axes, "4. Wall force and frontal crush", top=0.5, hgap=0.25)


def space_time(model: Model, trajs: dict[str, Trajectory]):
    """Figure 5: displacement over (time, mass index) as a 3D surface for the reference, and
    (run - reference) displacement as a heat map for each other run (m)."""
    names = list(trajs)
    ref = trajs[names[0]]
    others = names[1:]
    rows = max(1, len(others))
    fig = plt.figure(figsize=(13, max(6.0, 2.6 * rows)), dpi=DPI)
    grid = fig.add_gridspec(rows, 2, width_ratios=[1.25, 1], wspace=0.25, left=0.0, right=0.95, top=0.9,
                            bottom=0.08, hspace=0.55)
    ax = fig.add_subplot(grid[:, 0], projection="3d")
    every = max(1, len(ref.t) // 400)  # a surface of ~400 x n cells: enough to see the wave
    t = ref.t[::every]
    u = (ref.x - ref.x[0])[::every]
    T, J = np.meshgrid(t, np.arange(model.n), indexing="ij")
    ax.plot_surface(T, J + 1, u, cmap="jet", linewidth=0, antialiased=False)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("mass index (1 = front)")
    ax.set_zlabel("displacement (m)")
    ax.set_title(plain(f"{ref.name}: displacement"), fontsize=10)
    for k, name in enumerate(others):
        a = fig.add_subplot(grid[k, 1])
        diff = trajs[name].x - trajs[name].x[0] - (ref.x - ref.x[0])
        scale = float(np.max(np.abs(diff))) or 1e-300
        image = a.imshow(diff.T, aspect="auto", origin="lower", cmap="RdBu_r", vmin=-scale, vmax=scale,
                         extent=[ref.t[0], ref.t[-1], 0.5, model.n + 0.5], interpolation="nearest")
        cbar = fig.colorbar(image, ax=a)
        cbar.set_label("m", fontsize=8)
        a.set_title(plain(f"{name} - {ref.name}: max |diff| {scale:.2e} m"), fontsize=9)
        a.set_ylabel("mass index")
        a.yaxis.set_major_locator(matplotlib.ticker.MaxNLocator(integer=True))
        if k == len(others) - 1:
            a.set_xlabel("time (s)")
    fig.suptitle("5. Space-time displacement surface, and each run's difference from the reference", fontsize=13)
    return fig


def phase_space(model: Model, trajs: dict[str, Trajectory]):
    """Figure 6: 3D phase-space trajectories (displacement m, velocity m/s, time s) of the
    front, middle and rear masses."""
    fig = plt.figure(figsize=(15, 5.5), dpi=DPI)
    for p, (where, j) in enumerate(masses(model).items()):
        ax = fig.add_subplot(1, 3, p + 1, projection="3d")
        for i, traj in enumerate(trajs.values()):
            u, v = traj.x[:, j] - traj.x[0, j], traj.v[:, j]
            idx = keep(u, v)
            ax.plot(u[idx], v[idx], traj.t[idx], label=label(traj), **style(i))
        ax.set_xlabel("displacement (m)", fontsize=8)
        ax.set_ylabel("velocity (m/s)", fontsize=8)
        ax.set_zlabel("time (s)", fontsize=8)
        ax.set_title(f"{where} mass (index {j})", fontsize=10, color=MASS_COLOURS[where])
        ax.tick_params(labelsize=7)
    handles, labels = ax.get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=min(4, len(labels)), fontsize=8)
    fig.suptitle("6. Phase-space trajectories", fontsize=13)
    fixed_layout(fig, 1, 3, left=0.15, right=0.4, bottom=0.55, top=0.5, wgap=0.4)
    return fig


def differences(model: Model, trajs: dict[str, Trajectory]):
    """Run - reference: wall force (N) and front displacement (m) vs time, one row per run,
    each on its own scale (the differences span 1e-13 to 1e3)."""
    names = list(trajs)
    ref = trajs[names[0]]
    others = names[1:] or names[:1]
    fig, axes = plt.subplots(len(others), 2, figsize=(12, 2.4 * len(others) + 1), sharex=True, squeeze=False,
                             dpi=DPI)
    for k, name in enumerate(others):
        traj = trajs[name]
        df = traj.wall_force - ref.wall_force
        dx = traj.x[:, 0] - ref.x[:, 0]
        for ax, d, unit in ((axes[k, 0], df, "N"), (axes[k, 1], dx, "m")):
            _plot(ax, traj.t, d, **style(names.index(name)))
            ax.set_ylabel(plain(f"{name}\n({unit})"), fontsize=9)
            ax.set_title(f"max |diff| {np.max(np.abs(d)):.2e} {unit}", fontsize=9)
            ax.ticklabel_format(axis="y", style="sci", scilimits=(-2, 3))
    axes[0, 0].set_title("wall force: run - reference (N)\n" + axes[0, 0].get_title(), fontsize=9)
    axes[0, 1].set_title("front displacement: run - reference (m)\n" + axes[0, 1].get_title(), fontsize=9)
    for ax in axes[-1]:
        ax.set_xlabel("time (s)")
    return _finish(fig, axes, "Differences from the reference", top=0.9, hgap=0.5)


def crush_curves(model: Model, trajs: dict[str, Trajectory]):
    """Figure 8 (plastic models): force (kN) against deflection (mm) of the front, middle and
    rear springs over the run: loading along the crush curve, unloading along the elastic
    slope; the area a loop encloses is plastic work."""
    springs = {"front spring": 0, "middle spring": (model.n - 1) // 2, "rear spring": model.n - 2}
    fig, axes = plt.subplots(1, 3, figsize=(15, 5), dpi=DPI)
    for ax, (where, j) in zip(axes, springs.items()):
        for i, traj in enumerate(trajs.values()):
            _, held = permanent_sets(model, traj)
            d = -(np.diff(traj.x, axis=1)[:, j] - model.rest_lengths[j])
            _plot(ax, d * 1e3, held[:, j] / 1e3, label=label(traj), **style(i))
        law = model.crush[j]
        if law is not None:
            d_grid = np.linspace(0.0, max(1e-3, ax.get_xlim()[1] / 1e3), 200)
            packed = pack((law,), 1)
            f_grid = [curve_force.py_func(packed, 0, POINTS, len(law.compression), x) for x in d_grid]
            ax.plot(d_grid * 1e3, np.asarray(f_grid) / 1e3, color="grey", linewidth=1, linestyle=(0, (4, 2)),
                    label="crush curve", zorder=0)
        ax.set_xlabel("deflection (mm, > 0 compression)")
        ax.set_ylabel("spring force (kN, > 0 compression)")
        ax.set_title(f"{where} (segment {j})", fontsize=10)
    axes[0].legend(fontsize=7)
    return _finish(fig, axes, "8. Force-deflection of the springs: crush and hysteresis")


FIGURES = [
    ("fig1_displacement.png", displacements), ("fig2_velocity.png", velocities), ("fig3_energy.png", energy),
    ("fig4_wall_force_crush.png", wall_and_crush), ("fig5_space_time.png", space_time),
    ("fig6_phase_space.png", phase_space), ("fig7_differences.png", differences),
]


OVERLAID = (displacements, velocities, wall_and_crush)


def render(model: Model, trajs: dict[str, Trajectory], folder, overlay=None, meanwhile=None) -> tuple[list[str], Any]:
    """Write every figure as PNG into `folder`; return the file names in order, and what
    `meanwhile()` returned (None without it: the caller's other work, done while a child
    draws). `overlay` (run -> baseline histories at 10 kHz) is drawn in the time-history
    figures.

    The figures are independent and each costs matplotlib's fixed work (layout, ticks,
    text, PNG encoding) far more than its lines, so on a machine with two cores or more
    a forked child shares them (see split_draw)."""
    from pathlib import Path

    jobs = FIGURES + ([("fig8_crush_curves.png", crush_curves)] if model.has_crush else [])

    def draw(some) -> None:
        for filename, make in some:
            fig = make(model, trajs, overlay) if make in OVERLAID and overlay else make(model, trajs)
            fig.savefig(Path(folder) / filename)
            plt.close(fig)

    extra = split_draw(jobs, draw, meanwhile or (lambda: None))
    return [filename for filename, _ in jobs], extra


def split_draw(jobs: list, draw, meanwhile):
    """draw(jobs) and meanwhile() (returned). With two cores a forked child (comparisons.forked)
    and this process take the jobs one at a time, this one after meanwhile(), so the two end
    together whatever each job costs; a job the child took and did not finish (it died) is
    drawn here. The jobs' numbers wait in a pipe: a read of one byte takes one, and no other
    reader gets it."""
    import mmap

    if len(jobs) < 2 or len(jobs) > 255 or not forked.worthwhile():
        draw(jobs)
        return meanwhile()
    read, write = os.pipe()
    os.write(write, bytes(range(len(jobs))))
    os.close(write)  # before the fork: once the numbers are taken, both readers see the end
    done = mmap.mmap(-1, len(jobs))  # shared with the child

    def take() -> None:
        while number := os.read(read, 1):
            draw([jobs[number[0]]])
            done[number[0]] = 1

    try:
        with forked.Child(take) as child:
            extra = meanwhile()
            take()
            child.result()
        draw([job for i, job in enumerate(jobs) if not done[i]])
    finally:
        os.close(read)
        done.close()
    return extra
