"""Typed results of a verification run, and their serialisation.

results.json is `Results.to_dict()` (an interface: fields are added, never renamed):

    {"schema_version", "crashval_version", "created", "command", "scenario": {...},
     "stability": {...}, "ok", "runs": {NAME: Run}, "comparison": {NAME: {METRIC:
     MetricComparison}}, "ratings": {NAME: {HISTORY: Rating}}, "explained_ratings": {NAME:
     {HISTORY: Rating}} (schema 3), and each extension's keys
     (the seed's "seed_claims", "seed_calibrated", "seed_parameter_claims": null for
     another car)}

schema_version 2 is the first with typed results, 3 the first with the three-state verdict
(MetricComparison.state and its numbers); a file without the field is version 1,
which has the same fields less those added since, and reads as well.
"""

from __future__ import annotations

import dataclasses
import json
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from crashval.reference import Model, ModelError, Trajectory, reading
from crashval.reference.scenario import from_dict
from crashval.reference.trajectory import load as load_trajectories
from crashval.reference.trajectory import save as save_trajectories

from .. import extensions
from ..publish import publish
from ..render import report, summary
from ..status import Status
from . import shapes
from .verdict import State

SCHEMA_VERSION = 3
MAX_RUNS = 500  # in one results.json: a run is an engine's variant, and crashval's run makes about ten
TRAJECTORIES = "trajectories.npz"


@dataclass(frozen=True)
class ToleranceBasis:
    """What a run's verdict is derived from (engines.Basis, less its prediction); label and
    reproduction (the reproduction's relative error beyond rounding) added in schema 3."""

    kind: str
    reason: str
    safety: float
    label: str = ""
    reproduction: float = 0.0


@dataclass(frozen=True)
class Run:
    """One run: its status, metrics (units as reference.DEFINITIONS) and provenance.

    notes: why a metric is None; error: why a run that is not OK has no metrics;
    trajectory: its histories (not in results.json; in trajectories.npz)."""

    name: str
    engine: str
    variant: str
    status: Status
    metrics: dict[str, float | None] = field(default_factory=dict)
    settings: dict[str, Any] = field(default_factory=dict)
    versions: dict[str, str] = field(default_factory=dict)
    wall_time_s: float | None = None
    max_energy_ratio: float | None = None
    diverged_at_s: float | None = None
    error: str | None = None
    notes: dict[str, str] = field(default_factory=dict)
    tolerance_basis: ToleranceBasis | None = None
    trajectory: Trajectory | None = field(default=None, repr=False, compare=False)

    @property
    def ok(self) -> bool:
        return self.status is Status.OK


@dataclass(frozen=True)
class MetricComparison:
    """A run's metric against the reference's, and its verdict (comparisons.verify.verdict).

    abs_diff = |value - reference| (in the metric's unit), rel_diff = abs_diff / |reference|
    (None when the reference is 0); tolerance: the largest |value - reference| the verdict
    admits, |predicted - reference| + bound (None for a metric not defined in the reference);
    ok: the verdict holds (state not unexplained); predicted: the reference's reproduction of
    the engine's value (None when that is the reference's own); basis: the tolerance basis's
    kind; note: on a fragile value. Added in schema 3 (None in older files): state
    (identical, explained, unexplained), diff = value - reference and predicted_diff =
    predicted - reference (signed), residual = value - predicted (value - reference for a
    band), bound on |residual|, check (reproduction, richardson or band) and bound_basis,
    the bound in words."""

    reference: float | None
    value: float | None
    abs_diff: float | None
    rel_diff: float | None
    tolerance: float | None
    ok: bool
    predicted: float | None = None
    note: str | None = None
    basis: str | None = None
    state: State | None = None
    diff: float | None = None
    predicted_diff: float | None = None
    residual: float | None = None
    bound: float | None = None
    check: str | None = None
    bound_basis: str | None = None

    @property
    def verdict(self) -> str:
        return "ok" if self.ok else "FAIL"

    @property
    def word(self) -> str:
        """The state, or for a file older than schema 3 what its ok said."""
        return self.state or ("ok" if self.ok else "unexplained")


@dataclass(frozen=True)
class Rating:
    """One history of a run against the reference's: the ISO/TS 18571 ratings (0..1) and
    grade, and the max and RMS errors over the reference's largest value."""

    corridor: float | None  # None: not defined for these histories (see ratings.iso18571)
    phase: float | None
    magnitude: float | None
    slope: float | None
    overall: float | None
    grade: str
    max_error: float
    rms_error: float
    unit: str


def _check_document(doc: Any, path: Path) -> None:
    """ModelError naming the file and the field where a results.json is not one: each
    field of the typed results of the type it declares (shapes.mismatch), the scenario a
    valid one."""
    def bad(field: str, why: str) -> None:
        raise ModelError("results_dir", f"{path}: {field} {why}")

    if not isinstance(doc, dict):
        bad("the document", "must be a JSON object")
    runs = doc.get("runs")
    if not isinstance(runs, dict) or "reference" not in runs:
        bad("runs", "must hold the reference's run")
    if len(runs) > MAX_RUNS:  # each is drawn: 20,000 of them (2.5 MB) held the report for minutes
        bad("runs", f"holds {len(runs)} runs; up to {MAX_RUNS}")
    statuses = {s.value for s in Status}
    for name, run in runs.items():
        if not isinstance(run, dict) or run.get("status") not in statuses:
            bad(f"runs.{name}.status", f"must be one of {', '.join(sorted(statuses))}")
        if problem := shapes.mismatch(Run, run, skip=("trajectory",)):
            bad(f"runs.{name}.{problem.split(':')[0]}", f"must be of type {problem.split(': ', 1)[1]}")
    for key, hint in (("comparison", MetricComparison), ("ratings", Rating), ("explained_ratings", Rating)):
        table = doc.get(key, None if key == "comparison" else {})  # ratings came with schema 2, explained with 3
        if not isinstance(table, dict) or not set(table) <= set(runs):
            bad(key, f"must map names of its runs to their {hint.__name__} entries")
        for name, entries in table.items():
            for entry, value in (entries.items() if isinstance(entries, dict) else [("", None)]):
                if not isinstance(value, dict) or (problem := shapes.mismatch(hint, value)):
                    field = f"{key}.{name}.{entry}" + (f".{problem.split(':')[0]}" if isinstance(value, dict) else "")
                    bad(field, f"is not one of crashval's {hint.__name__} entries"
                        + (f" (type {problem.split(': ', 1)[1]})" if isinstance(value, dict) else ""))
    if problem := shapes.mismatch(Results, doc, skip=("runs", "comparison", "ratings", "explained_ratings",
                                                      "extensions")):
        bad(problem.split(":")[0], f"must be of type {problem.split(': ', 1)[1]}")
    try:
        from_dict(doc["scenario"], str(doc["scenario"].get("name", "scenario")))
    except (KeyError, AttributeError):
        bad("scenario", "must be a scenario table")
    except ModelError as exc:
        bad("scenario", f"is not a valid scenario ({exc})")


def _comparison(d: dict[str, Any]) -> MetricComparison:
    known = {f.name for f in dataclasses.fields(MetricComparison)}
    entry = MetricComparison(**{k: v for k, v in d.items() if k in known})
    return dataclasses.replace(entry, state=State(entry.state)) if entry.state is not None else entry


def _run_dict(run: Run) -> dict[str, Any]:
    out = {f.name: getattr(run, f.name) for f in dataclasses.fields(run) if f.name != "trajectory"}
    out["status"] = run.status.value
    out["tolerance_basis"] = dataclasses.asdict(run.tolerance_basis) if run.tolerance_basis else None
    return out


def _run(name: str, d: dict[str, Any]) -> Run:
    basis = d.get("tolerance_basis")
    known = {f.name for f in dataclasses.fields(Run)} - {"name", "status", "tolerance_basis", "trajectory"}
    return Run(name=name, status=Status(d["status"]), tolerance_basis=ToleranceBasis(**basis) if basis else None,
               **{k: v for k, v in d.items() if k in known})


@dataclass(frozen=True, repr=False)
class Results:
    """Everything one verification run found; `Results.read(folder)` reads it back.

    scenario: the scenario table (reference.scenario.to_dict) with its description;
    stability: omega_max with and without the wall spring (rad/s), the stable step and the
    step (s); runs: name -> Run, the reference first; comparison: name -> metric ->
    MetricComparison (empty for a run that is not OK); ratings: name -> history -> Rating;
    explained_ratings: the same against the run's explanation (the reproduction's histories,
    for a variant whose basis makes them: "poor against the reference, excellent against its
    explanation");
    extensions: the keys of scenario-specific material (comparisons.extensions)."""

    scenario: dict[str, Any]
    stability: dict[str, float]
    runs: dict[str, Run]
    comparison: dict[str, dict[str, MetricComparison]]
    ratings: dict[str, dict[str, Rating]]
    crashval_version: str
    created: str
    command: str = ""
    extensions: dict[str, Any] = field(default_factory=dict)
    schema_version: int = SCHEMA_VERSION
    explained_ratings: dict[str, dict[str, Rating]] = field(default_factory=dict)

    def __repr__(self) -> str:  # the scenario and the histories are too long to show
        return f"Results({self.scenario['name']!r}, runs={list(self.runs)}, ok={self.ok})"

    @property
    def ok(self) -> bool:
        """Every run finished and no compared metric is unexplained."""
        return all(r.ok for r in self.runs.values()) and all(e.ok for c in self.comparison.values()
                                                              for e in c.values())

    @property
    def model(self) -> Model:
        return from_dict(self.scenario, self.scenario["name"])

    @property
    def trajectories(self) -> dict[str, Trajectory]:
        """Run name -> Trajectory, of the runs that produced one."""
        return {n: r.trajectory for n, r in self.runs.items() if r.trajectory is not None}

    def states(self) -> dict[str, str]:
        """Each compared run's state: unexplained if any metric is, else explained if any is,
        else identical (runs that did not finish are not compared)."""
        out = {}
        for name, c in self.comparison.items():
            if not self.runs[name].ok or not c:
                continue
            words = {e.word for e in c.values()}
            out[name] = next((w for w in ("unexplained", "explained", "ok") if w in words), "identical")
            out[name] = "explained" if out[name] == "ok" else out[name]
        return out

    def failures(self) -> list[str]:
        """Each run that did not finish, and each run's metric outside its tolerance."""
        out = [f"{name}: {r.status.value}" for name, r in self.runs.items() if not r.ok]
        return out + [f"{name} {key}" for name, c in self.comparison.items() for key, e in c.items() if not e.ok]

    def to_dict(self) -> dict[str, Any]:
        return {"schema_version": self.schema_version, "crashval_version": self.crashval_version,
                "created": self.created, "command": self.command, "scenario": self.scenario,
                "stability": self.stability, "ok": self.ok,
                "runs": {n: _run_dict(r) for n, r in self.runs.items()},
                "comparison": {n: {k: dataclasses.asdict(e) for k, e in c.items()} for n, c in self.comparison.items()},
                "ratings": {n: {h: dataclasses.asdict(r) for h, r in per.items()} for n, per in self.ratings.items()},
                "explained_ratings": {n: {h: dataclasses.asdict(r) for h, r in per.items()}
                                      for n, per in self.explained_ratings.items()},
                **self.extensions}

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), indent=2) + "\n"

    @classmethod
    def from_dict(cls, d: dict[str, Any], trajectories: dict[str, Trajectory] | None = None) -> Results:
        """The Results of a results.json document (any schema version), with `trajectories`."""
        trajectories = trajectories or {}
        core = {"schema_version", "crashval_version", "created", "command", "scenario", "stability", "ok", "runs",
                "comparison", "ratings", "explained_ratings"}
        runs = {n: dataclasses.replace(_run(n, r), trajectory=trajectories.get(n)) for n, r in d["runs"].items()}
        return cls(scenario=d["scenario"], stability=d["stability"], runs=runs,
                   comparison={n: {k: _comparison(e) for k, e in c.items()} for n, c in d["comparison"].items()},
                   ratings={n: {h: Rating(**r) for h, r in per.items()} for n, per in d.get("ratings", {}).items()},
                   explained_ratings={n: {h: Rating(**r) for h, r in per.items()}
                                      for n, per in d.get("explained_ratings", {}).items()},
                   crashval_version=d["crashval_version"], created=d["created"], command=d.get("command", ""),
                   extensions={k: v for k, v in d.items() if k not in core}, schema_version=d.get("schema_version", 1))

    @classmethod
    def read(cls, folder: str | Path) -> Results:
        """What `write` wrote into `folder` (results.json and trajectories.npz); ModelError
        naming results_dir for a folder without them or with an unreadable one."""
        folder = Path(folder)
        for name in ("results.json", TRAJECTORIES):
            if not (folder / name).exists():  # a FIFO or a folder by that name: refused by reading
                raise ModelError("results_dir", f"{folder} has no {name} (a folder that `crashval run` wrote is needed)")
        try:
            # Both files are held to their kind and limits, the arrays by what the .npz
            # declares, before either is parsed.
            text = reading.read_text(folder / "results.json", "results_dir", reading.MAX_RESULTS_BYTES, "results.json")
            with reading.open_file(folder / TRAJECTORIES, "results_dir", reading.MAX_TRAJECTORIES_BYTES,
                                   TRAJECTORIES) as npz:
                reading.check_npz(npz, "results_dir", reading.MAX_TRAJECTORIES_BYTES, str(folder / TRAJECTORIES))
                doc = json.loads(text)
                _check_document(doc, folder / "results.json")
                npz.seek(0)
                results = cls.from_dict(doc, load_trajectories(npz))
        except ModelError:
            raise
        except (ValueError, KeyError, TypeError, OSError, EOFError, zipfile.BadZipFile, RecursionError) as exc:
            raise ModelError("results_dir", f"{folder} holds an unreadable run ({type(exc).__name__}: {exc})") from None
        missing = [n for n, r in results.runs.items() if r.ok and r.trajectory is None]
        if missing:
            raise ModelError("results_dir", f"{TRAJECTORIES} lacks the runs {', '.join(sorted(missing))}")
        return results

    def write(self, folder: str | Path, summary_text: str | None = None, lead_html: str = "",
              baseline: dict[str, Any] | None = None, force: bool = False) -> Path:
        """Write results.json, summary.md, trajectories.npz and the report (index.html and
        its figures) into `folder`, all or none (publish.publish: a folder holding files
        crashval did not write only with `force`); return the index's path.
        summary_text replaces summary.md's (a check writes its own); lead_html leads the
        report and `baseline`'s histories are overlaid in its figures."""
        def data(staging: Path) -> None:
            save_trajectories(staging / TRAJECTORIES, self.trajectories)
            (staging / "results.json").write_text(self.to_json())
            (staging / "summary.md").write_text(summary_text if summary_text is not None else summary.markdown(self))

        publish(folder, {"run": data, "report": lambda staging: self._report(staging, lead_html, baseline)}, force)
        return Path(folder) / "index.html"

    def report(self, folder: str | Path, lead_html: str = "", baseline: dict[str, Any] | None = None) -> Path:
        """Write index.html and its figures into `folder` (no engine runs), replacing the
        report there whole; return its path."""
        # Asked of this very run folder: one an older crashval wrote has no manifest, and its
        # files are then left as they are while the report's are renamed in (publish's force).
        try:
            publish(folder, {"report": lambda staging: self._report(staging, lead_html, baseline)}, force=True,
                    rebuild=True)
        except (TypeError, ValueError, KeyError, AttributeError, IndexError) as exc:
            # Read back from a file (Results.read checks the typed fields; an extension's
            # material and a run's settings are the file's word): nothing is written.
            raise ModelError("results_dir", f"{folder}: results.json holds material crashval did not write "
                             f"({type(exc).__name__}: {str(exc)[:200]})") from None
        return Path(folder) / "index.html"

    def _report(self, folder: Path, lead_html: str, baseline: dict[str, Any] | None) -> None:
        sections = [ext.section for ext in extensions.EXTENSIONS if ext.present(self.extensions)]
        report.build(self, folder, sections=sections, lead_html=lead_html, baseline=baseline)
