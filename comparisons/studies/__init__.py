"""Studies of a scenario: convergence against the exact solution (orders, GCI,
work-precision), stability limits predicted and observed, and calibration to target
metrics (studies.calibrate). `converge` and `stability_study` are the whole studies, as
the commands run them."""

from __future__ import annotations

import dataclasses
import json
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from crashval import engines
from crashval.reference import Model, ModelError, stable_step
from crashval.reference.scenario import to_dict

from ..files import check_out, default_out
from ..publish import publish
from ..render.numbers import number
from ..render.summary import table
from ..verify.runs import crashval_version
from . import adaptive, convergence, stability

CONTROLLED = "error-controlled, it chooses its own steps (the work-precision section sweeps its tolerances)"

__all__ = ["ConvergenceResult", "StabilityResult", "converge", "stability_study"]


@dataclass(frozen=True)
class StabilityResult:
    """stability.json's content (studies.stability.study) and where it was written."""

    study: dict[str, Any]
    path: Path | None = None

    def table(self) -> str:
        rows = []
        for case, c in self.study["cases"].items():
            for method, r in c["methods"].items():
                if "observed_s" in r:
                    rows.append([case, method, f"{r['predicted_s']:.6g}", f"{r['observed_s']:.6g}",
                                 f"{100 * (r['observed_over_predicted'] - 1):+.3f} %"])
                elif "bounded" in r:
                    rows.append([case, method, "none", f"bounded at {r['bounded_at_s']:g} s: {r['bounded']}", ""])
                else:
                    rows.append([case, method, "none", "growth per step: " + ", ".join(
                        f"{g['growth_per_step']:+.2e} at {g['step_s']:g} s" for g in r["growth"]), ""])
            for run, r in c.get("engines", {}).items():  # each engine run beside its method's prediction
                rows.append([case, f"{run} (as {r['predicted_as']})", _limit(r.get("predicted_s")),
                             _limit(r.get("observed_s")) if "observed_s" in r
                             else r.get("unsupported", r.get("failed", r.get("note"))),
                             f"{100 * (r['observed_over_predicted'] - 1):+.3f} %" if "observed_s" in r else ""])
        bonded = self.study.get("bonded_wall", {})
        spring = "" if bonded.get("scenario_law", "kelvin-voigt") == "kelvin-voigt" else (
            f"; the bonded wall is a linear spring of {bonded['stiffness_N_per_m']:.6g} N/m: {bonded['as']}")
        return (f"omega_max {self.study['omega_max_rad_per_s']:.2f} rad/s with the wall spring, "
                f"{self.study['omega_max_without_wall_rad_per_s']:.2f} rad/s without{spring}\n\n"
                + table(["case", "method", "predicted limit s", "observed limit s", "observed - predicted"], rows))


def _limit(value: float | None) -> str:
    return "-" if value is None else f"{value:.6g}"


def stability_study(model: Model, out: str | Path | None = None, force: bool = False) -> StabilityResult:
    """Predicted and observed stability limits of the reference's methods on `model`; with
    `out`, written to OUT/stability.json (publish.publish; `force` as there)."""
    stability.check_size(model)
    if out is not None:
        check_out(Path(out), force)
    study = stability.study(model)
    if out is None:
        return StabilityResult(study, None)
    text = json.dumps(study, indent=2) + "\n"
    return StabilityResult(study, publish(out, {"stability": lambda f: (f / "stability.json").write_text(text)},
                                          force) / "stability.json")


@dataclass(frozen=True)
class ConvergenceResult:
    """The convergence study (convergence.json's content), the stability study beside it,
    and the page; `runs` and `contact_free["runs"]`: run -> steps, errors, orders, GCI."""

    document: dict[str, Any]
    stability: StabilityResult
    page: Path
    seconds: float

    @property
    def runs(self) -> dict[str, Any]:
        return self.document["runs"]

    def order_table(self) -> str:
        smooth = self.document["contact_free"]["runs"]

        from ..render import methods_page  # matplotlib on use

        flagged = []

        def f(x: dict, what: str, name: str) -> str:
            """An order, marked (!) where it is not in the asymptotic range (convergence.observed_order)."""
            if x.get("asymptotic") is False:
                flagged.append(f"{name} {what} {number(x['order'], 3)}, next {number(x['pair_orders'][1], 3)}")
                return number(x["order"], 3, "-") + " (!)"
            return number(x.get("order"), 3, "-")
        rows = [[name, methods_page.nominal_order(name),
                 f(smooth.get(name, {}).get("histories", {}).get("displacement_max", {}), "contact-free", name),
                 f(e["histories"]["wall_force_max"], "wall force", name),
                 f(e["metrics"]["peak_contact_force_kN"], "peak force", name),
                 number(e["metrics"]["peak_contact_force_kN"]["gci"].get("gci_fine21"), 3, "-")]
                for name, e in self.runs.items()]
        text = table(["run", "nominal", "order contact-free", "order wall force", "order peak force",
                      "GCI_fine peak force"], rows)
        if flagged:
            steps = ",".join(f"{h:g}" for h in convergence.finer_steps(self.document["steps"]))
            text += (f"\n\n(!) not in the asymptotic range: the next coarser pair of steps gives an order more "
                     f"than {convergence.ASYMPTOTIC:g} away, or the error does not fall (order <= "
                     f"{convergence.ASYMPTOTIC:g}): {'; '.join(flagged)}. Finer "
                     f"steps may reach it (crashval converge --steps {steps}), unless the error sits at a floor "
                     "that no step removes: rounding, an engine's own contact model, the grid's sampling of a peak.")
        return text


def check_steps(model: Model, steps: list[float] | str | None) -> list[float]:
    """The study's steps, s, sorted: the defaults, or `steps` (a list, or the command's
    comma-separated text) if they are at least 3 different ones in (0, the stability
    limit]; ModelError naming --steps otherwise."""
    if not steps:
        steps = convergence.default_steps(model)
    if isinstance(steps, str):
        try:
            steps = [float(s) for s in steps.split(",")]
        except ValueError:
            raise ModelError("--steps", f"{steps!r} is not a comma-separated list of numbers (s)") from None
    steps = sorted(steps)
    limit = stable_step(model)
    top = min(limit, model.duration)
    if len(steps) < 3 or len(set(steps)) != len(steps) or steps[0] <= 0 or steps[-1] > top:
        raise ModelError("--steps", f"give at least 3 different steps in (0, {top:.6g}] s (the stability limit "
                         "and the duration)")
    for h in steps:  # each must make a valid model (history cap)
        dataclasses.replace(model, step=h)
    ratios = [b / a for a, b in zip(steps, steps[1:])]
    if not model.is_linear and any(abs(r - round(r)) > 1e-9 * r for r in ratios):
        raise ModelError("--steps", "this model has no exact solution, so its errors are the changes between "
                         "consecutive steps on the coarser grid: give steps that are whole multiples of each other "
                         "(the default doubles them)")
    return steps


def converge(model: Model, runs: list[str] | None = None, steps: list[float] | str | None = None,
             out: str | Path | None = None, progress: Callable[[str], None] = lambda s: None,
             force: bool = False) -> ConvergenceResult:
    """Step sweeps of `runs` (default: engines.study_runs()) on `model` and on its
    contact-free version against the exact solution (or, for a model without one, by
    self-convergence: convergence.truth_of), and the stability study; writes
    OUT/convergence.json, OUT/stability.json and OUT/methods.html (OUT default
    reports/<name>). Runs an engine cannot make are listed as unsupported. ModelError for
    bad steps, an unknown run, or runs none of which can make the model."""
    given = steps or None
    steps = check_steps(model, steps)
    stability.check_size(model)
    try:
        runs = list(dict.fromkeys(engines.canonical(n) for n in (runs or engines.study_runs())))
    except engines.UnknownRun as exc:
        raise ModelError("--runs", str(exc)) from None
    # An error-controlled run chooses its own steps: swept over the step, it only resamples
    # (drake:rk3 showed "order" 1e-6 against its nominal 3). Its tolerances are swept in the
    # work-precision section instead, which takes the runs named here.
    controlled = {n: CONTROLLED for n in runs if engines.variant_of(n).rtols}
    runs = [n for n in runs if n not in controlled]
    if not runs:
        raise ModelError("--runs", f"{', '.join(controlled)}: {CONTROLLED}; a step study needs at least one "
                         "fixed-step run beside them (e.g. reference)")
    out = Path(out) if out else default_out(model.name)
    check_out(out, force)
    start = time.perf_counter()
    finest: dict = {}
    progress(f"convergence of {model.name}: {len(runs)} runs x {len(steps)} steps")
    for name in controlled:
        progress(f"  {name}: not in the step sweep: {CONTROLLED}")
    unsupported: dict[str, str] = {}
    seed = convergence.sweep(model, runs, steps, progress, keep=finest, unsupported=unsupported)
    if not seed:
        raise ModelError("--runs", "none of them can make this model: " + "; ".join(
            f"{name}: {why}" for name, why in unsupported.items()))
    free_model = convergence.contact_free(model)
    free_steps = convergence.default_steps(free_model, wall=False)  # its own asymptotic range: no wall there
    free_runs = [n for n in runs if engines.variant_of(n).smooth]
    progress(f"contact-free version: {len(free_runs)} runs x {len(free_steps)} steps")
    smooth = convergence.sweep(free_model, free_runs, free_steps, progress)
    progress("stability study ...")
    stab = stability.study(model, runs)
    progress("error-controlled runs over their tolerances ...")
    work = adaptive.study(model, progress, [*runs, *controlled])
    document = {"crashval_version": crashval_version(), "scenario": to_dict(model), "steps": steps,
                "omega_max_h": convergence.omega_h(model, steps), "default_steps": given is None,
                "omega_h_max": convergence.OMEGA_H_MAX,
                "truth": convergence.truth_of(model), "runs": seed, "unsupported": unsupported,
                "error_controlled": controlled,
                "contact_free": {"scenario": to_dict(free_model), "steps": free_steps,
                                 "omega_max_h": convergence.omega_h(free_model, free_steps, wall=False),
                                 "truth": convergence.truth_of(free_model), "runs": smooth},
                "adaptive": work}

    def fill(folder: Path) -> None:
        from ..render import methods_page  # matplotlib on use: the study alone needs no figure

        (folder / "convergence.json").write_text(json.dumps(document, indent=2) + "\n")
        (folder / "stability.json").write_text(json.dumps(stab, indent=2) + "\n")
        methods_page.build(model, seed, smooth, stab, finest, folder, unsupported, work, controlled)

    publish(out, {"converge": fill}, force)
    return ConvergenceResult(document, StabilityResult(stab, out / "stability.json"), out / "methods.html",
                             time.perf_counter() - start)
