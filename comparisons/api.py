"""crashval's Python API: the functions the `crashval` command calls, returning typed results.

    import crashval
    model = crashval.load("seed")                       # a preset, a file, or TOML text
    results = crashval.run(model, engines=["exudyn"])    # -> Results
    results.ok, results.runs["exudyn"].metrics["peak_contact_force_kN"]
    results.write("reports/seed")                        # results.json, summary.md, trajectories.npz, index.html

Bad input raises ModelError, whose message names the field (or the command's option) and
the allowed range; the command turns it into its one-line error and exit 2.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from pathlib import Path

from crashval import engines as registry
from crashval.reference import (
    DEFAULT_METHOD,
    Model,
    ModelError,
    check_method,
    load_file,
    load_preset,
    load_text,
    preset_names,
)
from crashval.reference.integrators import adaptive, with_tolerances
from crashval.reference.scenario import to_toml

from . import regression, studies
from . import sweep as sweeps
from .files import default_out, output_file, output_folder
from .publish import write_text
from .studies import detection
from .studies.calibrate import Calibration, check_request
from .studies.calibrate import calibrate as find_factors
from .verify.results import Results
from .verify.runs import check_step, run_all, run_names

Progress = Callable[[str], None]


def _quiet(text: str) -> None:
    pass


def load(source: str | Path | Model) -> Model:
    """A Model from a preset name, a scenario file's path, or scenario TOML text."""
    if isinstance(source, Model):
        return source
    if isinstance(source, Path):
        return load_file(source)
    if "\n" in source or "=" in source:
        return load_text(source)
    if source in preset_names():
        return load_preset(source)
    if source.endswith(".toml") or Path(source).exists():
        return load_file(source)
    raise ModelError("scenario", f"{source!r} is neither a preset ({', '.join(preset_names())}), a scenario file "
                     "nor TOML text")


def _runs(requested: list[str] | None, option: str = "--engines") -> list[str]:
    try:
        return run_names(requested)
    except registry.UnknownRun as exc:
        raise ModelError(option, str(exc)) from None


def _scenario_out(given: str | Path | None, default: Path) -> Path:
    """The file a command writes a scenario to (--out), checked before any work: a regular
    file's name (a device such as /dev/full would take the scenario and give nothing back)
    in a folder that exists or can be made."""
    out = Path(given) if given else default
    if out.is_dir():
        raise ModelError("--out", f"{out} is a folder; give a file name")
    output_folder(str(out.parent), out.parent)
    output_file(str(out), "--out", special=False)
    return out


def run(model_or_name: str | Path | Model, engines: list[str] | None = None, method: str = DEFAULT_METHOD,
        step: float | None = None, allow_unstable: bool = False, progress: Progress = _quiet,
        command: str = "", extensions: bool = True, rtol: float | None = None, atol: float | None = None) -> Results:
    """Run a model (see `load`) on the reference (with `method`) and `engines` (default:
    every engine's default runs), at its own step or `step` s, and compare every run with
    the reference under its derived tolerance. A run that diverges or goes unstable (only
    with `allow_unstable`) is reported with its stability limit, never as a result.
    `extensions`: add scenario-specific material (the seed's claims for the seed's car:
    comparisons.extensions); leave it out of a study that runs the seed many times.
    `rtol`, `atol` (m, m/s): an adaptive method's tolerances (method dopri5 or bs32)."""
    model = load(model_or_name)
    if step is not None:
        model = dataclasses.replace(model, step=step)
    check_step(model, allow_unstable)
    names = _runs(engines)
    try:
        check_method(method)
    except ValueError as exc:
        raise ModelError("--method", str(exc)) from None
    try:
        method = with_tolerances(method, rtol, atol)
    except ValueError as exc:
        raise ModelError("--atol" if str(exc).startswith("atol") else "--rtol", str(exc)) from None
    if adaptive(method) is not None and model.has_crush:
        raise ModelError("--method", f"{method} cannot keep elastic-plastic springs' sets (a rejected step would have "
                         "committed them): use a fixed-step method")
    if method == "exact" and not model.is_linear:
        raise ModelError("--method", "exact covers linear models only (no crush laws, no occupant, a kelvin-voigt "
                         f"wall; this one's is {model.wall_law}): --method continuous solves it by event-located DOP853")
    if method == "continuous" and model.has_crush:
        raise ModelError("--method", "continuous does not cover elastic-plastic springs (their sets are a history)")
    return run_all(model, names, progress=progress, reference_method=method, command=command,
                   with_extensions=extensions)


def converge(model_or_name: str | Path | Model, runs: list[str] | None = None, steps: list[float] | str | None = None,
             out: str | Path | None = None, progress: Progress = _quiet, force: bool = False) -> studies.ConvergenceResult:
    """The convergence study (studies.converge), writing convergence.json, stability.json
    and methods.html into `out` (into a folder holding files crashval did not write only
    with `force`, as every command)."""
    model = load(model_or_name)
    studies.stability.check_size(model)  # before check_step's eigenvalues, which a chain too long for the study makes slow
    return studies.converge(check_step(model), runs, steps, out, progress, force)


def stability(model_or_name: str | Path | Model, out: str | Path | None = None,
              force: bool = False) -> studies.StabilityResult:
    """Predicted and observed stability limits of every reference method (studies.stability)."""
    model = load(model_or_name)
    studies.stability.check_size(model)  # as converge
    return studies.stability_study(check_step(model), out, force)


def detect(models: list[str | Path | Model] | str | Path | Model, engines: list[str] | None = None,
           progress: Progress = _quiet, sizes: list[float] | None = None) -> list[detection.Detection]:
    """The verdict's power to detect a fault (studies.detection): every fault seeded into each
    of `engines` (default: `crashval run`'s) on each model (a preset's name, "all": every
    preset), each given `crashval run`'s verdict; `sizes`: the faults' relative sizes
    (default +-1e-3, +-1e-2; the step +-1e-3), each 1e-12 <= |e| <= 0.5."""
    if sizes is not None:
        try:
            sizes = [float(e) for e in sizes]
        except (TypeError, ValueError):
            raise ModelError("--sizes", "give comma-separated numbers, each 1e-12 <= |e| <= 0.5") from None
        if not sizes or not all(1e-12 <= abs(e) <= 0.5 for e in sizes):
            raise ModelError("--sizes", f"each size must be 1e-12 <= |e| <= 0.5, got {sizes}")
    names = _runs(engines)[1:]
    models = models if isinstance(models, list) else [models]
    models = [p for m in models for p in (preset_names() if m == "all" else [m])]
    return [detection.detect(check_step(load(m)), names, progress, sizes) for m in models]


def calibrate(model_or_name: str | Path | Model, targets: dict[str, float], vary: list[str],
              out: str | Path | None = None, verify: bool = True, progress: Progress = _quiet) -> Calibration:
    """The factors on the `vary` keys that give the `targets` (metric -> value), on the
    reference; the calibrated scenario is written to `out` (default
    reports/<name>-calibrated.toml) and, when every target is met and `verify`, run on the
    default engines (Calibration.verification)."""
    model = check_step(load(model_or_name))
    if not targets:
        raise ModelError("--target", "give at least one METRIC=VALUE")
    check_request(model, targets, vary)
    out = _scenario_out(out, default_out(model.name, suffix="-calibrated.toml"))
    described = ", ".join(f"{k}={v:g}" for k, v in targets.items())
    progress(f"calibrating {', '.join(vary)} of {model.name} to {described} ...")
    result = find_factors(model, targets, vary)
    calibrated = dataclasses.replace(result.model, name=f"{model.name}-calibrated",
                                     description=f"{model.name} calibrated to {described}")
    write_text(out, to_toml(calibrated))
    verification = run_all(calibrated, run_names(None), progress=progress) if verify and result.all_met else None
    return dataclasses.replace(result, model=calibrated, verification=verification)


def sweep(model_or_name: str | Path | Model, vary: list[str], sample: str = "grid", **options) -> sweeps.SweepResult:
    """Variants of a model over `vary` (KEY=START:STOP:COUNT, KEY*=... for a factor) on a
    grid or a Latin hypercube (`sample` lhs:N), through the reference's batch kernel, into
    a resumable SQLite store, with its page; options as sweep.sweep takes them."""
    return sweeps.sweep(load(model_or_name), vary, sample, **options)


def baseline(model_or_name: str | Path | Model, engines: list[str] | None = None, out: str | Path | None = None,
             progress: Progress = _quiet, force: bool = False) -> Results:
    """Run and write a regression baseline (regression.baseline) of `engines` on a model;
    into a folder holding other files only with `force` (its files are kept)."""
    return regression.baseline(check_step(load(model_or_name)), _runs(engines), out, progress, force)


def check(baseline_dir: str | Path, scenario: str | Path | None = None, tolerances: str | Path | None = None,
          progress: Progress = _quiet, command: str = "", out: str | Path | None = None,
          force: bool = False, engines_file: str | Path | None = None,
          trust_engines_file: bool = False) -> regression.CheckResult:
    """Run a baseline's scenario (or `scenario`) and runs again and compare
    (regression.check); `out` and `force`, the report's folder, are checked before. An
    external program among the baseline's runs runs only when the caller defines it:
    in `engines_file`, or, with `trust_engines_file`, in the engines.toml beside `scenario`
    (or in the baseline's folder). A baseline is a received file: the runs it names are
    never enough to start a program (regression.check refuses one not defined)."""
    beside = (scenario or Path(baseline_dir) / "baseline.json") if trust_engines_file else None
    define_engines(engines_file, beside=beside)
    return regression.check(baseline_dir, scenario, tolerances, progress, command, out, force)


def define_engines(path: str | Path | None = None, beside: str | Path | None = None) -> list[str]:
    """Register the external programs [engines.NAME] of the TOML file `path` as the runs
    external:NAME (crashval.engines.external: the protocol); their run names. `beside`, a
    scenario file's path: also trust the engines.toml in that file's folder, if there is
    one (the command's --trust-engines-file; a file found there is never read unasked,
    since a scenario's folder may come from anyone). ModelError naming the field for a
    definition that is wrong."""
    from crashval.engines import define_external, external

    if path is None and beside is not None and (Path(beside).parent / external.DEFINITIONS_FILE).is_file():
        path = Path(beside).parent / external.DEFINITIONS_FILE
    return define_external(external.load(path)) if path is not None else []


def report(results_dir: str | Path, progress: Progress = _quiet) -> Path:
    """Rebuild index.html and its figures from the finished run in `results_dir` (no engine
    runs); the folder's other files stay. Read and rewritten while no other crashval
    command writes there (publish.held), so the report is of the results it sits beside.
    Returns the index's path."""
    from .publish import held

    output_folder(results_dir, Path(results_dir), "results_dir")  # a read-only folder stays as it is
    with held(results_dir):
        results = Results.read(results_dir)
        progress(f"rendering the report of {results_dir} ...")  # after the read: a bad folder is one line
        return results.report(results_dir)


def read_test(source: str | Path, mass_kg: float | None = None, speed_kmh: float | None = None):
    """A crash test (validation.testdata.CrashTest): a shipped test's name (nhtsa-10146), an
    NHTSA folder or archive (EV5 + ASCII channels), or a CSV pulse with its mass and speed."""
    from .validation.testdata import read

    return read(source, mass_kg, speed_kmh)


def validate(model_or_name: str | Path | Model, test, engine_mass: int | None = None, threshold: float | None = None,
             out: str | Path | None = None, command: str = "", force: bool = False, progress: Progress = _quiet,
             inputs=None):
    """Hold a model against a crash test (`test`: a CrashTest or what read_test takes), run
    at the test's mass and speed (validation.validate), each measure with its V&V 20
    validation uncertainty under `inputs` (validation.uncertainty.stated(...); default its
    defaults); with `out`, write validation.json, the figures and index.html there, whole.
    Returns the ValidationResult."""
    from .publish import publish
    from .validation import page
    from .validation.validate import THRESHOLD
    from .validation.validate import validate as hold

    model = check_step(load(model_or_name))
    test = read_test(test) if isinstance(test, (str, Path)) else test
    result = hold(model, test, engine_mass, THRESHOLD if threshold is None else threshold, progress=progress,
                  inputs=inputs)
    if out is not None:
        publish(out, {"validate": lambda folder: page.write(result, folder, command)}, force)
    return result


def fit(model_or_name: str | Path | Model, test, vary: list[str], engine_mass: int | None = None,
        out: str | Path | None = None, starts: int | None = None, progress: Progress = _quiet,
        fit_on: tuple[str, ...] | list[str] | None = None, sensitivity: int | None = None):
    """Fit a model's `vary` keys to a crash test's `fit_on` channels (default the barrier
    force and the pulse; validation.fit) and write the fitted scenario, with what it was
    fitted to, to `out` (default reports/<model>-fitted.toml), and the Sobol' indices of the
    fitted ratings at the fitted car (`sensitivity` base points, a power of 2, default 64;
    0 none) beside it as OUT.sensitivity.json. Returns the FitResult."""
    from .validation import fit as fitting

    model = check_step(load(model_or_name))
    test = read_test(test) if isinstance(test, (str, Path)) else test
    keys = fitting.expand(model, vary)
    if starts is not None and not 1 <= starts <= 100:
        raise ModelError("--starts", f"{starts}: from 1 to 100")
    out = _scenario_out(out, default_out(model.name, suffix="-fitted.toml"))
    if fit_on is not None:  # refused before any run, as --vary is
        fitting.fit_channels(test, processing_histories(test), fit_on)
    n = fitting.fit_sensitivity.N if sensitivity is None else sensitivity
    if n and (n < 2 or n & (n - 1) or n > fitting.fit_sensitivity.MAX_N):
        raise ModelError("--sensitivity", f"{n}: the base points of Saltelli's scheme, a power of 2 from 2 to "
                         f"{fitting.fit_sensitivity.MAX_N} (0: none)")
    result = fitting.fit(model, test, keys, engine_mass, starts or fitting.STARTS, tuple(fit_on or fitting.FIT_ON),
                         progress=progress, sensitivity=n)
    fitted = dataclasses.replace(result.model, name=f"{model.name}-fitted", duration=model.duration,
                                 description=f"{model.name} fitted to {test.name} ({test.title})")
    write_text(out, to_toml(fitted))
    if result.sensitivity is not None:
        result.sensitivity.write(out.with_name(out.name + ".sensitivity.json"))
    return dataclasses.replace(result, model=fitted)


def processing_histories(test):
    """The test's Histories (validation.processing.test_histories)."""
    from .validation.processing import test_histories

    return test_histories(test)


def car_from_test(test, out: str | Path | None = None) -> Model:
    """The direct route (validation.direct): a two-mass car on the test's own force-crush
    characteristic, nothing fitted; written to `out` if given."""
    from .validation.direct import from_test

    test = read_test(test) if isinstance(test, (str, Path)) else test
    model = from_test(test)
    if out is not None:
        write_text(_scenario_out(out, Path(out)), to_toml(model))
    return model


def teach(model_or_name: str | Path | Model = "seed", host: str = "127.0.0.1", port: int = 8765,
          browser: bool = True, progress: Progress = _quiet) -> None:
    """Serve the teaching page (comparisons.teach) for a model on host:port (port 0: a free
    one) until Ctrl-C, which stops it (KeyboardInterrupt, the socket closed); `browser` opens
    it. ModelError naming --port or --host if it cannot listen there."""
    from .teach import TeachServer

    model = load(model_or_name)
    if not 0 <= port <= 65535:
        raise ModelError("--port", f"{port}: allowed 0 (a free one) to 65535")
    try:
        server = TeachServer(model, host, port)
    except OSError as exc:
        field = "--port" if getattr(exc, "errno", None) in (98, 13) else "--host"
        raise ModelError(field, f"cannot listen on {host}:{port} ({exc.strerror or exc}); allowed: a free port "
                         "(0 picks one) on an address of this machine") from None
    progress(f"crashval teach: {server.url} (Ctrl-C stops it)")
    if browser:
        import webbrowser

        webbrowser.open(server.url)
    try:
        server.serve()
    finally:
        server.stop()
