"""Engines across a sweep's space: variants spread over the finished ones, each run on the
engines and given the verdict `crashval run` gives (comparisons.verify.verdict). An
engine that does not finish a variant (it fails, as an external program can, is
unsupported or diverges) is a result of the verification, as in `crashval run`."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np

from crashval.reference import Model, compute, solve
from crashval.reference.scenario import to_dict

from ..render.html import Html, bullets, html_table
from ..render.summary import table
from ..status import Status
from ..verify.compare import compare
from ..verify.runs import run_one
from .spec import Vary, build


@dataclass(frozen=True)
class Spread:
    """One run and metric over the verified variants: the largest relative difference from
    the reference, the largest residual / bound (the residual: measured - predicted
    difference; > 1 unexplained), the variant where that ratio peaks, and how many variants
    were unexplained."""

    rel: float
    ratio: float
    at: str
    outside: int


@dataclass(frozen=True)
class Failure:
    """A run that did not finish some of the verified variants: how it ended on the first,
    at which variant and why, and on how many."""

    status: str
    at: str
    reason: str
    count: int


@dataclass(frozen=True)
class Verification:
    """failures: run -> Failure, for each run that did not finish a verified variant."""

    runs: tuple[str, ...]
    picked: int
    spreads: dict[tuple[str, str], Spread]
    failures: dict[str, Failure] = field(default_factory=dict)

    @property
    def outside(self) -> int:
        return sum(s.outside for s in self.spreads.values())

    @property
    def ok(self) -> bool:
        """Every verified variant finished on every run, every value identical or explained."""
        return self.outside == 0 and not self.failures

    HEADER = ("run", "metric", "largest relative difference", "largest residual / bound", "at",
              "unexplained")

    def rows(self) -> list[list[str]]:
        return [[name, key, f"{s.rel:.2e}", f"{s.ratio:.3g}", s.at, f"{s.outside} of {self.picked}"]
                for (name, key), s in sorted(self.spreads.items())]

    def intro(self) -> str:
        return (f"Verified {self.picked} variants spread over the sweep on {', '.join(self.runs)} against the "
                "reference's single run, each given its verdict: per run and metric the largest difference from "
                "the reference, and where the residual (measured - predicted difference) peaks against its bound. "
                + (f"{self.outside} metric values unexplained." if self.outside
                   else "Every value identical or explained.")
                + (f" {len(self.failures)} of the runs did not finish every variant." if self.failures else ""))

    def failed(self) -> list[str]:
        """A line per run that did not finish a variant: how, where first, and why."""
        return [f"{name}: {f.status} on {f.count} of {self.picked} variants, first at {f.at}: {f.reason}"
                for name, f in sorted(self.failures.items())]

    def text(self) -> str:
        lines = "".join(f"\n- {line}" for line in self.failed())
        return self.intro() + lines + "\n\n" + table(list(self.HEADER), self.rows())

    def html(self) -> Html:
        return (Html("<p>{}</p>").format(self.intro()) + (bullets(self.failed()) if self.failures else "")
                + html_table(list(self.HEADER), self.rows(), numeric_from=2))


def verify(model: Model, varies: list[Vary], rows: list[dict], count: int, runs: list[str]) -> Verification:
    """Run `count` finished variants spread over the sweep on `runs` (engines other than the
    reference) and compare each with the reference's single run."""
    ok = [r for r in rows if r["status"] == Status.OK]
    picks = [ok[int(i)] for i in np.unique(np.linspace(0, len(ok) - 1, min(count, len(ok))).round())] if ok else []
    base = to_dict(model)
    worst: dict[tuple[str, str], dict] = {}
    failures: dict[str, Failure] = {}
    for row in picks:
        params = {v.name: row[v.name] for v in varies}
        at = ", ".join(f"{k} = {v:.4g}" for k, v in params.items())
        variant = build(base, varies, params)
        ref_traj = solve(variant)
        ref = compute(variant, ref_traj)
        for name in runs:
            run = run_one(variant, name)
            if not run.ok:
                first = failures.get(name)
                failures[name] = (Failure(run.status.value, at, run.error or "", 1) if first is None
                                  else dataclasses.replace(first, count=first.count + 1))
                continue
            for key, e in compare(variant, name, ref, run.metrics, ref_traj, run.trajectory).items():
                if e.bound is None:
                    continue
                w = worst.setdefault((name, key), {"rel": 0.0, "ratio": -1.0, "at": "", "outside": 0})
                w["rel"] = max(w["rel"], e.rel_diff or 0.0)
                w["outside"] += not e.ok
                ratio = abs(e.residual) / e.bound if e.bound else 0.0
                if ratio > w["ratio"]:
                    w.update(ratio=ratio, at=at)
    return Verification(tuple(runs), len(picks), {k: Spread(**w) for k, w in worst.items()}, failures)
