"""crashval: verification and validation of lumped-mass vehicle crash models.

A model (a chain of point masses, springs and dampers meeting a penalty wall) runs on a
hand-written reference and on multibody engines; every difference is compared under a
tolerance derived from its stated cause. The API (crashval.comparisons.api):

    load(preset | path | TOML text) -> Model
    run(model_or_name, engines=..., method=..., step=...) -> Results
    define_engines(engines.toml): any program as the engine external:NAME
    converge, stability, calibrate, sweep, baseline, check: the studies, typed results
    read_test, validate, fit: the model held against a physical crash test
    teach: a local page whose controls rerun the model (the step, the method, the engine)

Subpackages: crashval.reference (the model, integrators, exact solution, metrics),
crashval.engines (the engine registry and its contract), crashval.comparisons (runs,
tolerances, studies, sweeps, regression checks, rendering). `crashval` on the command
line, or `python -m crashval`, is a thin layer over this API.
"""

from .comparisons.api import (
    baseline,
    calibrate,
    car_from_test,
    check,
    check_step,
    converge,
    define_engines,
    fit,
    load,
    read_test,
    run,
    stability,
    sweep,
    teach,
    validate,
)
from .comparisons.regression import CheckResult
from .comparisons.studies import ConvergenceResult, StabilityResult
from .comparisons.studies.calibrate import Calibration
from .comparisons.sweep import SweepResult
from .comparisons.verify.results import MetricComparison, Rating, Results, Run, Status, ToleranceBasis
from .engines import Basis, Engine, Variant, register, unregister
from .reference import DEFINITIONS, Model, ModelError, Trajectory, preset_names

__all__ = ["DEFINITIONS", "Basis", "Calibration", "CheckResult", "ConvergenceResult", "Engine", "MetricComparison",
           "Model", "ModelError", "Rating", "Results", "Run", "StabilityResult", "Status", "SweepResult",
           "ToleranceBasis", "Trajectory", "Variant", "baseline", "calibrate", "car_from_test", "check", "check_step", "converge",
           "define_engines",
           "fit", "load", "preset_names", "read_test", "register", "run", "stability", "sweep", "teach", "unregister", "validate"]
