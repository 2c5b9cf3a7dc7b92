"""Global sensitivity of every metric to the swept factors, with SALib.

--sample saltelli:N: Saltelli's scheme on a scrambled Sobol' sequence, N (D + 2) variants for
D factors (first-order and total indices, no second order), analysed by Jansen's and
Saltelli's estimators (SALib.analyze.sobol): S1, the share of the metric's variance a
factor explains alone, and ST, its share with all its interactions, each with its bootstrap
95 % confidence half-width (Saltelli et al. 2010, Comput. Phys. Commun. 181, 259-270).
--sample morris:N: N Morris trajectories on a 4-level grid, N (D + 1) variants (screening:
mu* the mean absolute elementary effect, in the metric's unit per factor range, with its
bootstrap confidence half-width, and sigma its spread; Campolongo et al. 2007).

The factors' ranges are the --vary specs' START..STOP (COUNT unused, as for lhs); each
variant is looked up by its parameters, so a point the design repeats is run once. A metric
is left out, with why, where a variant did not finish (the estimators need every one) or
where it does not vary.
"""

from __future__ import annotations

import json
import warnings
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from crashval.reference import DEFINITIONS

from ..status import Status
from .spec import LEVELS, Vary, design, kind, problem
from .store import variant_key

CONFIDENCE = 0.95
# The bootstrap's seed, so that the same command gives the same intervals. Not 0: SALib's
# sobol.analyze takes a seed only `if seed:`, and 0 left its resamples unseeded (measured:
# two analyses of one output gave ST_conf 0.140 and 0.183).
BOOTSTRAP_SEED = 1
KINDS = {"saltelli": ("S1", "S1_conf", "ST", "ST_conf"), "morris": ("mu", "mu_star", "mu_star_conf", "sigma")}


@dataclass(frozen=True)
class Sensitivity:
    """The indices of every analysed metric: indices, metric -> factor -> index name (those
    of KINDS for the method) -> value; left_out: metric -> why it has none."""

    method: str
    n: int
    factors: list[str]
    indices: dict[str, dict[str, dict[str, float]]]
    left_out: dict[str, str] = field(default_factory=dict)
    spread: float | None = None  # a fit's: each factor within x/spread to x spread of its fitted value

    def to_json(self) -> dict[str, Any]:
        return {"method": self.method, "N": self.n, "factors": self.factors, "confidence": CONFIDENCE,
                "sensitivity": self.indices, "left_out": self.left_out,
                **({} if self.spread is None else {"spread": self.spread})}

    def headers(self) -> list[str]:
        return headers(self)

    def table_rows(self, metrics: tuple[str, ...] | None = None) -> list[list[str]]:
        """The terminal's rows: SHOWN's metrics, or `metrics`."""
        return table_rows(self, SHOWN if metrics is None else metrics)

    def write(self, path) -> None:
        from ..publish import write_text

        write_text(path, json.dumps(self.to_json(), indent=1, allow_nan=False) + "\n")


def analyse(rows: list[dict[str, Any]], varies: list[Vary], how: str) -> Sensitivity:
    """Every metric's indices from the stored rows of the design `how` (its variants looked
    up by their parameters)."""
    from SALib.analyze import morris, sobol

    name = kind(how)
    points = design(varies, how)
    by_key = {r["key"]: r for r in rows}
    wanted = [by_key.get(variant_key({v.name: float(x) for v, x in zip(varies, p)})) for p in points]
    missing = sum(r is None for r in wanted)
    unfinished = sum(r is not None and r["status"] != Status.OK for r in wanted)
    indices, left_out = {}, {}
    spec = problem(varies)
    for metric in DEFINITIONS:
        if missing or unfinished:
            left_out[metric] = (f"{unfinished} of its {len(points)} variants did not finish" if unfinished
                                else f"{missing} of its {len(points)} variants are not in the store")
            continue
        y = np.array([np.nan if r[metric] is None else r[metric] for r in wanted], dtype=float)
        if not np.all(np.isfinite(y)):
            left_out[metric] = "not defined on every variant"
            continue
        if np.ptp(y) <= 1e-12 * max(np.abs(y).max(), 1e-300):
            left_out[metric] = "does not vary over the design"
            continue
        with warnings.catch_warnings():  # SALib's about its own conventions: the results say what they are
            warnings.simplefilter("ignore")
            if name == "saltelli":
                got = sobol.analyze(spec, y, calc_second_order=False, conf_level=CONFIDENCE, seed=BOOTSTRAP_SEED)
            else:
                got = morris.analyze(spec, points, y, num_levels=LEVELS, conf_level=CONFIDENCE, seed=BOOTSTRAP_SEED)
        indices[metric] = {f: {k: float(got[k][i]) for k in KINDS[name]} for i, f in enumerate(spec["names"])}
    return Sensitivity(name, int(how.partition(":")[2]), spec["names"], indices, left_out)


SHOWN = ("peak_contact_force_kN", "max_crush_mm", "peak_deceleration_g", "energy_absorbed_pct")  # the terminal's


def table_rows(result: Sensitivity, metrics: tuple[str, ...] = SHOWN) -> list[list[str]]:
    """[metric, factor, then each index with its interval] as text, for the terminal."""
    pairs = (("S1", "S1_conf"), ("ST", "ST_conf")) if result.method == "saltelli" else (("mu_star", "mu_star_conf"),)
    return [[metric, factor, *(f"{values[k]:.3g} +- {values[c]:.2g}" for k, c in pairs)]
            + ([] if result.method == "saltelli" else [f"{values['sigma']:.3g}"])
            for metric in metrics if metric in result.indices for factor, values in result.indices[metric].items()]


def headers(result: Sensitivity) -> list[str]:
    return ["metric", "factor"] + (["S1 (95 %)", "ST (95 %)"] if result.method == "saltelli"
                                   else ["mu* (95 %)", "sigma"])


def figure(result: Sensitivity, metrics: list[str] | None = None):
    """A bar chart a metric: S1 and ST (or mu*) of each factor with their intervals."""
    import matplotlib.pyplot as plt

    shown = [m for m in (metrics or list(result.indices)) if m in result.indices]
    cols = 4
    lines = max(1, -(-len(shown) // cols))
    fig, axes = plt.subplots(lines, cols, figsize=(4 * cols, 0.9 + (0.35 * len(result.factors) + 0.9) * lines),
                             squeeze=False, layout="constrained")
    y = np.arange(len(result.factors))
    pairs = (("S1", "S1_conf", "first order S1"), ("ST", "ST_conf", "total ST")) if result.method == "saltelli" \
        else (("mu_star", "mu_star_conf", "mu*"),)
    height = 0.8 / len(pairs)
    for ax, metric in zip(axes.flat, shown):
        for i, (key, conf, label) in enumerate(pairs):
            values = [result.indices[metric][f][key] for f in result.factors]
            errors = [result.indices[metric][f][conf] for f in result.factors]
            ax.barh(y + (i - (len(pairs) - 1) / 2) * height, values, height, xerr=errors, label=label, capsize=2)
        ax.set_yticks(y, result.factors, fontsize=7)
        ax.invert_yaxis()
        unit = DEFINITIONS[metric][0]
        ax.set_title(f"{metric}" + ("" if result.method == "saltelli" else f" ({unit})"), fontsize=8)
        if result.method == "saltelli":
            ax.axvline(0.0, color="k", lw=0.5)
        ax.grid(alpha=0.3, axis="x")
    for ax in list(axes.flat)[len(shown):]:
        ax.set_visible(False)
    if shown:
        axes.flat[0].legend(fontsize=7)
    what = ("Sobol' indices (bars: S1 and ST, lines: 95 % intervals)" if result.method == "saltelli"
            else "Morris screening (mu*: mean absolute elementary effect, lines: 95 % intervals)")
    fig.suptitle(f"{what}, {result.method}:{result.n}")
    return fig
