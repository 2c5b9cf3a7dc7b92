"""Run a model on several engines, compute the metrics, compare each run with the reference."""

from __future__ import annotations

import datetime
import time
from collections.abc import Callable
from importlib.metadata import PackageNotFoundError, version

from crashval import engines
from crashval.reference import (
    DEFAULT_METHOD,
    DIVERGENCE_ENERGY_FACTOR,
    Model,
    ModelError,
    compute_with_notes,
    divergence,
    natural_frequencies,
    stable_step,
)
from crashval.reference.scenario import to_dict

from .. import extensions, forked
from . import ratings
from .compare import compare, prediction_of
from .results import Results, Run, Status, ToleranceBasis


def check_step(model: Model, allow_unstable: bool = False) -> Model:
    """`model`, or ModelError naming time.step if its step is above semi-implicit Euler's
    stability limit (2 / omega_max, the wall spring included) and that is not allowed."""
    limit = stable_step(model)
    if model.step > limit and not allow_unstable:
        raise ModelError("time.step", f"{model.step:g} s is above the stability limit {limit:.6g} s of "
                         "semi-implicit Euler (2 / omega_max, the wall spring included); allowed: "
                         f"0 < step <= {limit:.6g} s, or pass --allow-unstable to watch it diverge")
    return model


def crashval_version() -> str:
    try:
        return version("crashval")
    except PackageNotFoundError:  # running from a source tree
        return "0+unknown"


def run_names(requested: list[str] | None) -> list[str]:
    """Canonical, de-duplicated run names, the reference first (every comparison needs it);
    engines.UnknownRun for a name no engine answers to."""
    names = ["reference"] + [engines.canonical(n) for n in (requested or engines.default_runs())]
    return list(dict.fromkeys(names))


def stability(model: Model) -> dict[str, float]:
    """The seed integrator's stability facts for `model`."""
    return {"omega_max_rad_per_s": float(natural_frequencies(model)[-1]),
            "omega_max_without_wall_rad_per_s": float(natural_frequencies(model, wall=False)[-1]),
            "stable_step_s": stable_step(model), "step_s": model.step}


def run_one(model: Model, name: str, reference_method: str = DEFAULT_METHOD,
            progress: Callable[[str], None] = lambda s: None, limit: float | None = None) -> Run:
    """Run `name` on `model` (the reference with `reference_method`); a run that diverges,
    goes unstable (its step above `limit`, default stable_step(model)), is unsupported or
    fails is a Run with that status and why."""
    engine, variant, config = engines.parse(f"reference:{reference_method}" if name == "reference" else name)
    basis = None if name == "reference" else engines.variant_of(name).basis
    tolerance_basis = basis and ToleranceBasis(basis.kind, basis.reason, basis.safety, basis.label, basis.reproduction)
    progress(f"running {name} ...")
    start = time.perf_counter()
    try:
        traj = engine.run(model, config)
    except NotImplementedError as exc:  # said plainly, never counted as a pass
        progress(f"  {name}: UNSUPPORTED ({exc})")
        return Run(name, engine.name, variant, Status.UNSUPPORTED, error=str(exc), tolerance_basis=tolerance_basis)
    except Exception as exc:  # an engine's failure is a result to report, not a crash
        error = f"{type(exc).__name__}: {exc}"
        progress(f"  {name}: FAILED ({error})")
        return Run(name, engine.name, variant, Status.FAILED, error=error, tolerance_basis=tolerance_basis)
    wall_time = time.perf_counter() - start
    common = dict(name=name, engine=traj.engine, variant=traj.variant, settings=traj.settings, versions=traj.versions,
                  wall_time_s=wall_time, tolerance_basis=tolerance_basis, trajectory=traj)
    diverged, ratio = divergence(model, traj)
    limit = stable_step(model) if limit is None else limit
    where = (f"step {model.step:g} s is above the stability limit {limit:.6g} s of semi-implicit "
             f"Euler (2 / omega_max)" if model.step > limit else f"step {model.step:g} s")
    if diverged is not None:
        error = (f"diverged at t = {diverged:.6g} s (energy above {DIVERGENCE_ENERGY_FACTOR:g} x KE_0 or not finite): "
                 f"{where}")
        progress(f"  {name}: DIVERGED ({error})")
        return Run(status=Status.DIVERGED, max_energy_ratio=ratio, diverged_at_s=diverged, error=error, **common)
    if model.step > limit:
        # Bounded only because the wall spring acts in contact alone: not a result.
        error = (f"{where}; the run stayed bounded (energy up to {ratio:.3g} x KE_0) only because the wall spring "
                 "acts in contact alone: its numbers are not a result")
        progress(f"  {name}: UNSTABLE ({error})")
        return Run(status=Status.UNSTABLE, max_energy_ratio=ratio, error=error, **common)
    metrics, notes = compute_with_notes(model, traj)
    progress(f"  {name}: {wall_time:.3f} s")
    return Run(status=Status.OK, metrics=metrics, notes=notes, max_energy_ratio=ratio, **common)


def run_all(model: Model, names: list[str], progress: Callable[[str], None] = lambda s: None,
            reference_method: str = DEFAULT_METHOD, command: str = "", with_extensions: bool = True) -> Results:
    """Run every named run on `model` (names[0] the reference, integrated with
    `reference_method`), compare each with it, rate their histories, and (with
    `with_extensions`) add the material of each extension that applies to `model` (null
    keys where it does not, or when not asked for)."""
    facts = stability(model)

    def each(some: list[str], tell: Callable[[str], None]) -> dict[str, Run]:
        return {n: run_one(model, n, reference_method, tell, facts["stable_step_s"]) for n in some}

    runs = each(names[:1], progress)
    # The engines' steps hold the GIL (PyBullet's stepSimulation): the later half of the other
    # runs go to a forked child (its progress lines told when it is done), the earlier half
    # and the extensions' material run here meanwhile.
    others = names[1:]
    mine, theirs = others[:len(others) // 2], others[len(others) // 2:]
    with forked.Child(forked.telling(lambda tell: each(theirs, tell)), fork=bool(theirs)) as child:
        runs |= each(mine, progress)
        extras = extensions.evaluate(model) if with_extensions else extensions.absent()
        done, lines = child.result()
    for line in lines:
        progress(line)
    runs |= done
    runs = {name: runs[name] for name in names}
    ref = runs["reference"]
    comparison, history_ratings, explained = {}, {}, {}
    for name in names[1:]:
        comparison[name] = {}
        if runs[name].ok and ref.ok:
            guess = prediction_of(model, name, reference_method)
            comparison[name] = compare(model, name, ref.metrics, runs[name].metrics, ref.trajectory,
                                       runs[name].trajectory, reference_method, guess)
            progress(f"rating {name}'s histories (ISO/TS 18571) ...")
            mine = ratings.resampled(runs[name].trajectory)
            history_ratings[name] = ratings.rate(ratings.resampled(ref.trajectory), mine)
            if guess[2] is not None:  # against its explanation too: the reproduction's histories
                explained[name] = ratings.rate(ratings.resampled(guess[2]), mine)
    scenario = to_dict(model)
    scenario["description"] = model.description
    return Results(scenario=scenario, stability=facts, runs=runs, comparison=comparison,
                   ratings=history_ratings, explained_ratings=explained, crashval_version=crashval_version(),
                   created=datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
                   command=command, extensions=extras)
