"""Engines across a sweep's space: variants spread over the finished ones, each run on the
engines and compared with the reference's single run under the derived tolerances."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from crashval import engines
from crashval.reference import Model, compute, solve
from crashval.reference.scenario import to_dict

from ..render.html import escape, html_table
from ..render.summary import table
from ..status import Status
from ..verify.compare import compare
from .spec import Vary, build


@dataclass(frozen=True)
class Spread:
    """One run and metric over the verified variants: the largest relative difference, the
    largest difference / tolerance, the variant where that ratio peaks, and how many
    variants were outside tolerance."""

    rel: float
    ratio: float
    at: str
    outside: int


@dataclass(frozen=True)
class Verification:
    runs: tuple[str, ...]
    picked: int
    spreads: dict[tuple[str, str], Spread]

    @property
    def outside(self) -> int:
        return sum(s.outside for s in self.spreads.values())

    HEADER = ("run", "metric", "largest relative difference", "largest difference / tolerance", "at",
              "outside tolerance")

    def rows(self) -> list[list[str]]:
        return [[name, key, f"{s.rel:.2e}", f"{s.ratio:.3g}", s.at, f"{s.outside} of {self.picked}"]
                for (name, key), s in sorted(self.spreads.items())]

    def intro(self) -> str:
        return (f"Verified {self.picked} variants spread over the sweep on {', '.join(self.runs)} against the "
                "reference's single run, each under its derived tolerance: per run and metric the largest "
                "difference, and where its ratio to the tolerance peaks. "
                + (f"{self.outside} metric values outside tolerance." if self.outside else "Every value within tolerance."))

    def text(self) -> str:
        return self.intro() + "\n\n" + table(list(self.HEADER), self.rows())

    def html(self) -> str:
        return f"<p>{escape(self.intro())}</p>" + html_table(
            list(self.HEADER), [[escape(c) for c in row] for row in self.rows()], numeric_from=2)


def verify(model: Model, varies: list[Vary], rows: list[dict], count: int, runs: list[str]) -> Verification:
    """Run `count` finished variants spread over the sweep on `runs` (engines other than the
    reference) and compare each with the reference's single run."""
    ok = [r for r in rows if r["status"] == Status.OK]
    picks = [ok[int(i)] for i in np.unique(np.linspace(0, len(ok) - 1, min(count, len(ok))).round())] if ok else []
    base = to_dict(model)
    worst: dict[tuple[str, str], dict] = {}
    for row in picks:
        params = {v.name: row[v.name] for v in varies}
        variant = build(base, varies, params)
        ref_traj = solve(variant)
        ref = compute(variant, ref_traj)
        for name in runs:
            traj = engines.run(variant, name)
            for key, e in compare(variant, name, ref, compute(variant, traj), ref_traj, traj).items():
                if e.tolerance is None:
                    continue
                w = worst.setdefault((name, key), {"rel": 0.0, "ratio": -1.0, "at": "", "outside": 0})
                w["rel"] = max(w["rel"], e.rel_diff or 0.0)
                w["outside"] += not e.ok
                ratio = e.abs_diff / e.tolerance
                if ratio > w["ratio"]:
                    w.update(ratio=ratio, at=", ".join(f"{k} = {v:.4g}" for k, v in params.items()))
    return Verification(tuple(runs), len(picks), {k: Spread(**w) for k, w in worst.items()})
