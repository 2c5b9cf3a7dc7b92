"""The verdict's power to detect a fault, measured: faults seeded into each engine's build
of the model, each run given `crashval run`'s verdict (comparisons.verify.verdict).

A fault is what a wrong engine adapter would do, unknown to crashval: it builds the model
with one parameter off (every spring, every damper, the wall, one mass, one segment's
spring, the speed; by +-1e-3 and +-1e-2), integrates at a mismatched step (+-1e-3, its
samples labelled with the nominal times), loses its mechanism (returns the reference's
metrics) or flips its sign (2 r - p). The faulty run is compared with the nominal model's
reference and prediction, as `crashval run` would. A fault counts as `must` where it moves
some compared metric of the clean run by more than MUST x that metric's bound; the target
is every such fault caught, and no clean run flagged. A fault that moves no metric beyond
its bound cannot be caught by any verdict: said with its number.
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from crashval import engines
from crashval.reference import Model, ModelError, compute, solve
from crashval.reference.crush import CrushLaw

from ..publish import publish
from ..verify.compare import compare, prediction_of

MUST = 100.0
SIZES = (1e-3, -1e-3, 1e-2, -1e-2)


def _scaled(field_name: str, index: int | None = None) -> Callable[[Model, float], Model]:
    def apply(model: Model, e: float) -> Model:
        value = getattr(model, field_name)
        if isinstance(value, tuple):
            items = list(value)
            for i in range(len(items)) if index is None else [min(index, len(items) - 1)]:
                items[i] = items[i] * (1 + e)
            return dataclasses.replace(model, **{field_name: tuple(items)})
        return dataclasses.replace(model, **{field_name: value * (1 + e)})
    return apply


def _stiffer(index: int | None = None) -> Callable[[Model, float], Model]:
    """Every spring (or the segment `index`'s) stiffer by 1 + e, its crush law's forces with it
    (a law's elastic slope is its spring's stiffness)."""
    def apply(model: Model, e: float) -> Model:
        picked = range(model.n - 1) if index is None else [min(index, model.n - 2)]
        k = list(model.stiffness)
        for i in picked:
            k[i] *= 1 + e
        if not model.has_crush:
            return dataclasses.replace(model, stiffness=tuple(k))
        laws = list(model.crush)
        for i in picked:
            if laws[i] is not None:
                laws[i] = CrushLaw(tuple((d, f * (1 + e)) for d, f in laws[i].compression),
                                   tuple((d, f * (1 + e)) for d, f in laws[i].tension))
        return dataclasses.replace(model, stiffness=tuple(k), crush=tuple(laws))
    return apply


def _step(model: Model, e: float) -> Model:
    return dataclasses.replace(model, step=model.step * (1 + e), duration=model.duration * (1 + e))


# Parameter kind -> how a faulty build applies it (the middle mass, the middle segment).
PARAMETERS: dict[str, Callable[[Model, float], Model]] = {
    "spring": _stiffer(), "damper": _scaled("damping"), "wall": _scaled("wall_stiffness"),
    "one mass": lambda m, e: _scaled("masses", m.n // 2)(m, e),
    "one segment": lambda m, e: _stiffer((m.n - 1) // 2)(m, e),
    "speed": _scaled("speed"),
}


@dataclass(frozen=True)
class Outcome:
    """One seeded fault on one run: caught (some metric unexplained), by which metrics, and how
    far it moved the clean run's metrics (the largest |faulty - clean| / bound)."""

    run: str
    fault: str
    size: float | None
    caught: bool
    by: tuple[str, ...]
    moved: float

    @property
    def must(self) -> bool:
        return self.moved > MUST


@dataclass(frozen=True)
class Detection:
    """Every fault's outcome on every run of one scenario, and the clean runs' false alarms
    (run -> the metrics a clean run had unexplained)."""

    scenario: str
    outcomes: list[Outcome]
    false_alarms: dict[str, tuple[str, ...]] = field(default_factory=dict)
    refused: dict[str, str] = field(default_factory=dict)  # fault -> why the model cannot be built so

    @property
    def missed(self) -> list[Outcome]:
        """The faults that moved a metric beyond MUST x its bound and were not caught."""
        return [o for o in self.outcomes if o.must and not o.caught]

    @property
    def ok(self) -> bool:
        return not self.missed and not any(self.false_alarms.values())

    def smallest(self, run: str, fault: str) -> float | None:
        """The smallest |size| of `fault` caught on `run` (the suite's resolution)."""
        sizes = [abs(o.size) for o in self.outcomes if o.run == run and o.fault == fault and o.caught
                 and o.size is not None]
        return min(sizes, default=None)

    def rows(self) -> list[list[str]]:
        """Per run: faults caught of seeded, the must-catch ones caught, false alarms, and the
        smallest fault caught per parameter."""
        out = []
        for run in dict.fromkeys(o.run for o in self.outcomes):
            mine = [o for o in self.outcomes if o.run == run]
            must = [o for o in mine if o.must]
            smallest = ", ".join(f"{k} {s:.0e}" if (s := self.smallest(run, k)) else f"{k} none"
                                 for k in list(PARAMETERS) + ["step"])
            silent = [f"{o.fault} {o.size:+.0e}" if o.size else o.fault for o in mine if not o.caught]
            out.append([self.scenario, run, f"{sum(o.caught for o in mine)} of {len(mine)}",
                        f"{sum(o.caught for o in must)} of {len(must)}", str(len(self.false_alarms.get(run, ()))),
                        smallest, "; ".join(silent) or "-"])
        return out


HEADER = ["scenario", "run", "caught", "caught of must-catch", "false alarms", "smallest caught",
          "not caught (moved no metric beyond 100 x its bound)"]


def _moved(clean: dict, faulty: dict, bounds: dict) -> float:
    ratios = [abs(faulty[k] - clean[k]) / bounds[k] for k in bounds
              if clean.get(k) is not None and faulty.get(k) is not None and bounds[k]]
    return max(ratios, default=0.0)


def detect(model: Model, runs: list[str], progress: Callable[[str], None] = lambda s: None,
           sizes: tuple[float, ...] | None = None) -> Detection:
    """Seed every fault into each of `runs` (engine variants) on `model` and give each its
    verdict; `sizes` (relative, e.g. 1e-8) instead of SIZES, for the step too, to probe the
    suite's resolution below the seeded faults."""
    parameter_sizes, step_sizes = (SIZES, SIZES[:2]) if sizes is None else (tuple(sizes), tuple(sizes))
    ref_traj = solve(model)
    ref = compute(model, ref_traj)
    outcomes, alarms, refused = [], {}, {}
    for name in runs:
        progress(f"detect: {model.name} {name} ...")
        engine, _, config = engines.parse(name)
        try:
            clean_traj = engine.run(model, config)
        except NotImplementedError:
            continue
        clean = compute(model, clean_traj)
        guess = prediction_of(model, name)
        verdicts = compare(model, name, ref, clean, ref_traj, clean_traj, prediction=guess)
        alarms[name] = tuple(k for k, e in verdicts.items() if not e.ok)
        bounds = {k: e.bound for k, e in verdicts.items() if e.bound}
        prediction = {k: e.predicted if e.predicted is not None else e.reference for k, e in verdicts.items()}

        def judge(fault: str, size: float | None, metrics: dict, traj, name=name, guess=guess, clean=clean,
                  bounds=bounds) -> None:
            found = compare(model, name, ref, metrics, ref_traj, traj, prediction=guess)
            by = tuple(k for k, e in found.items() if not e.ok)
            outcomes.append(Outcome(name, fault, size, bool(by), by, _moved(clean, metrics, bounds)))

        for kind, apply in list(PARAMETERS.items()) + [("step", _step)]:
            for e in parameter_sizes if kind != "step" else step_sizes:
                try:
                    faulty = apply(model, e)
                except ModelError as exc:  # a crush curve's elastic slope is its spring's stiffness
                    refused[f"{kind} {e:+.0e}"] = str(exc)
                    continue
                traj = engine.run(faulty, config)
                traj = dataclasses.replace(traj, t=ref_traj.t)  # its samples labelled as the model's
                judge(kind, e, compute(model, traj), traj)
        judge("mechanism removed", None, dict(ref), clean_traj)
        mirrored = {k: None if r is None or prediction.get(k) is None else 2 * r - prediction[k] for k, r in ref.items()}
        judge("mechanism's sign flipped", None, mirrored, clean_traj)
    return Detection(model.name, outcomes, alarms, refused)


def table_rows(detections: list[Detection]) -> list[list[str]]:
    return [row for d in detections for row in d.rows()]


def summary(detections: list[Detection]) -> str:
    """The headline: detection rate, must-catch faults caught, false alarms."""
    outcomes = [o for d in detections for o in d.outcomes]
    must = [o for o in outcomes if o.must]
    alarms = sum(len(a) for d in detections for a in d.false_alarms.values())
    refused = sorted({f"{d.scenario}: {k}" for d in detections for k in d.refused})
    return (f"{sum(o.caught for o in outcomes)} of {len(outcomes)} seeded faults caught "
            f"({100 * np.mean([o.caught for o in outcomes]) if outcomes else 0:.1f} %); "
            f"{sum(o.caught for o in must)} of {len(must)} that moved a metric by more than {MUST:g} x its bound; "
            f"{alarms} false alarms on the clean runs."
            + (f" Not seeded, the model refusing such a build: {', '.join(refused)}." if refused else ""))


def write(detections: list[Detection], out: Path, force: bool = False) -> Path:
    """detection.json (every outcome, and the clean runs' false alarms) into the folder `out`."""
    doc = [{"scenario": d.scenario, "false_alarms": d.false_alarms, "refused": d.refused,
            "outcomes": [dataclasses.asdict(o) | {"must": o.must} for o in d.outcomes]} for d in detections]
    publish(out, {"detection": lambda staging: (staging / "detection.json").write_text(json.dumps(doc, indent=1))},
            force)
    return Path(out) / "detection.json"
