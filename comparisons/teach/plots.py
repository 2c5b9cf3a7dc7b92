"""The teaching page's six figures, as Bokeh figures whose data the page replaces after each
change (a named ColumnDataSource a figure, columns as lesson.columns gives them): the
report's six (displacements, velocities, energy, wall force and crush, space-time, phase
space), zoomable, drawn by BokehJS in the browser from the copy in Bokeh's own package.
"""

from __future__ import annotations

import base64
from pathlib import Path
from typing import Any

import numpy as np

from crashval.reference import Model

SOURCES = ("displacement", "velocity", "energy", "force", "position", "phase")
PALETTE = ("#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2", "#7f7f7f", "#bcbd22",
           "#17becf")


def static_folder() -> Path:
    """Bokeh's own BokehJS files (js/bokeh.min.js), the same version as the Python side."""
    from bokeh.util.paths import bokehjs_path

    return Path(bokehjs_path())


def layout(model: Model, columns: dict[str, dict[str, str]]) -> dict[str, Any]:
    """The six figures in a grid, as Bokeh's json_item, their sources holding `columns`
    (lesson.columns: base64 float32)."""
    from bokeh.embed import json_item
    from bokeh.layouts import gridplot
    from bokeh.models import ColumnDataSource, DataRange1d, LinearAxis
    from bokeh.plotting import figure

    sources = {name: ColumnDataSource({k: np.frombuffer(base64.b64decode(v), dtype="<f4")
                                       for k, v in columns[name].items()}, name=f"source-{name}") for name in SOURCES}
    tools = "pan,wheel_zoom,box_zoom,reset,save"

    def fig(title: str, x: str, y: str):
        f = figure(title=title, x_axis_label=x, y_axis_label=y, tools=tools, width=560, height=330,
                   output_backend="canvas")
        f.toolbar.logo = None
        return f

    def per_mass(name: str, title: str, y: str):
        f = fig(title, "time (s)", y)
        for i in range(model.n):
            f.line("t", f"m{i}", source=sources[name], color=PALETTE[i % len(PALETTE)], line_width=1.2)
        return f

    energy = fig("Energy", "time (s)", "kJ")
    for key, color in (("kinetic", "#1f77b4"), ("stored", "#2ca02c"), ("dissipated", "#d62728")):
        energy.line("t", key, source=sources["energy"], color=color, legend_label=key, line_width=1.5)
    energy.legend.location = "center_right"
    force = fig("Wall force and crush", "time (s)", "wall force (kN)")
    force.line("t", "force", source=sources["force"], color="#d62728", legend_label="wall force", line_width=1.5)
    crush = force.line("t", "crush", source=sources["force"], color="#1f77b4", legend_label="crush (mm, right)",
                       line_width=1.5, y_range_name="crush")
    force.extra_y_ranges = {"crush": DataRange1d(renderers=[crush])}
    force.add_layout(LinearAxis(y_range_name="crush", axis_label="crush (mm)"), "right")
    phase = fig("Phase space of the front mass", "penetration (mm)", "velocity (m/s)")
    phase.line("p", "v", source=sources["phase"], color="#9467bd", line_width=1.2)
    grid = gridplot([[per_mass("displacement", "Displacements", "displacement (mm)"),
                      per_mass("velocity", "Velocities", "velocity (m/s)")],
                     [energy, force],
                     [per_mass("position", "Space-time: positions (the wall at x = 0)", "x (m)"), phase]],
                    toolbar_location="right")
    return json_item(grid)
