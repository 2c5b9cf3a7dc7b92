"""Baselines and regression checks for CI: `baseline` writes one (regression.baseline),
`check` runs its scenario and runs again and compares (regression.check), with JUnit XML,
a Markdown summary and a report (regression.outputs)."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from crashval import engines
from crashval.reference import Model, load_file

from ..files import REPORTS, check_out, default_out, inside, output_folder
from ..publish import claim, publish, write_text
from ..verify.results import Results
from ..verify.runs import check_step, run_all
from . import outputs
from .baseline import BaselineError, baseline_model, read, write
from .check import (
    Case,
    Tolerances,
    compare_runs,
    default_tolerances,
    load_tolerances,
    scenario_changes,
    version_changes,
)

__all__ = ["BaselineError", "Case", "CheckResult", "Tolerances", "baseline", "check", "default_tolerances",
           "load_tolerances", "read"]


class NotFinished(RuntimeError):
    """A baseline asked of runs that did not all finish: nothing is written."""


def baseline(model: Model, runs: list[str], out: str | Path | None = None,
             progress: Callable[[str], None] = lambda s: None, force: bool = False) -> Results:
    """Run `runs` on `model` and write their baseline to `out` (default
    reports/baselines/<name>) whole (publish.publish: a folder holding files crashval did not
    write is refused unless `force`, and a user's file is never deleted); NotFinished if a
    run did not finish."""
    out = output_folder(out, default_out(model.name, under=REPORTS / "baselines"))
    check_out(out, force)
    results = run_all(model, runs, progress=progress)
    failed = [n for n, r in results.runs.items() if not r.ok]
    if failed:
        raise NotFinished(f"no baseline written: {', '.join(failed)} did not finish")
    publish(out, {"baseline": lambda staging: write(staging, results)}, force)
    return results


@dataclass(frozen=True)
class CheckResult:
    """The new run's Results, every checked Case (worst first), and what changed around
    the model: engine and crashval versions, scenario fields."""

    results: Results
    cases: list[Case]
    baseline_path: str
    baseline: dict[str, Any]
    versions: list[str]
    scenario: list[str]

    @property
    def ok(self) -> bool:
        return all(c.ok for c in self.cases)

    @property
    def moved(self) -> list[Case]:
        return [c for c in self.cases if not c.ok]

    def markdown(self) -> str:
        return outputs.markdown(self.cases, self.baseline_path, self.baseline, self.versions, self.scenario)

    def junit(self) -> str:
        return outputs.junit_xml(self.cases, f"crashval check {self.results.scenario['name']}")

    def html(self) -> str:
        return outputs.check_html(self.cases, self.baseline_path, self.versions, self.scenario)

    def write(self, out: str | Path | None = None, junit: str | Path | None = None,
              summary: str | Path | None = None, force: bool = False) -> Path:
        """The new run's folder (default reports/check-<name>) with the check's summary.md
        and its verdict leading the report, the baseline overlaid; and, if named, the
        summary and the JUnit XML as files too. Returns the report's index path."""
        out = Path(out) if out else default_out(self.results.scenario["name"], prefix="check-")
        text = self.markdown()
        index = self.results.write(out, summary_text=text, lead_html=self.html(), baseline=self.baseline, force=force)
        for path, content in ((summary, text), (junit, self.junit() if junit else "")):
            if path:
                write_text(path, content)
                if (name := inside(path, out)) is not None:  # check --out o --junit o/j.xml, run again
                    claim(out, [name], "check-file")
        return index


def check(baseline_dir: str | Path, scenario: str | Path | None = None, tolerances: str | Path | None = None,
          progress: Callable[[str], None] = lambda s: None, command: str = "", out: str | Path | None = None,
          force: bool = False) -> CheckResult:
    """Run the baseline's scenario (or the file `scenario`, the model as it now stands) on
    the baseline's runs and compare with it, under the default tolerances or those of the
    TOML file `tolerances`. BaselineError (or ModelError) for a bad baseline or file, or
    for a report folder `out` (default reports/check-<name>) that CheckResult.write would
    refuse."""
    doc = read(baseline_dir)
    model = check_step(load_file(scenario) if scenario else baseline_model(doc))
    check_out(output_folder(out, default_out(model.name, prefix="check-")), force)
    tol = load_tolerances(tolerances, model.step) if tolerances else default_tolerances(model.step)
    undefined = [n for n in doc["runs"] if n.partition(":")[0] == "external" and n not in engines.registry()]
    if undefined:  # a baseline may come from anyone: the runs it names never start a program by themselves
        raise BaselineError(f"BASELINE: {baseline_dir} names the external program {undefined[0]}, which this command "
                            "does not define; crashval runs a program only when you name it: pass --engines-file FILE "
                            "defining it (or --trust-engines-file for the engines.toml beside --scenario)")
    try:
        names = list(dict.fromkeys(["reference"] + [engines.canonical(n) for n in doc["runs"]]))
    except engines.UnknownRun as exc:
        raise BaselineError(f"BASELINE: {baseline_dir} holds a run no registered engine makes ({exc})") from None
    results = run_all(model, names, progress=progress, command=command)
    return CheckResult(results, compare_runs(doc, results, tol), str(baseline_dir), doc,
                       version_changes(doc, results), scenario_changes(doc, model))
