"""crashval: verification and validation of lumped-mass vehicle crash models.

A model (a chain of point masses, springs and dampers meeting a penalty wall) runs on a
hand-written reference and on multibody engines; every difference is compared under a
tolerance derived from its stated cause. The API (crashval.comparisons.api):

    load(preset | path | TOML text) -> Model
    run(model_or_name, engines=..., method=..., step=...) -> Results
    define_engines(engines.toml): any program as the engine external:NAME
    converge, stability, calibrate, sweep, baseline, check, detect: the studies, typed results
    read_test, validate, fit: the model held against a physical crash test
    teach: a local page whose controls rerun the model (the step, the method, the engine)

Subpackages: crashval.reference (the model, integrators, exact solution, metrics),
crashval.engines (the engine registry and its contract), crashval.comparisons (runs,
tolerances, studies, sweeps, regression checks, rendering). `crashval` on the command
line, or `python -m crashval`, is a thin layer over this API.
"""

import importlib

# Each public name and the module that defines it. They are imported on first use (PEP 562),
# so that `crashval` on the command line can take Ctrl-C before numpy, numba and the engines
# load (crashval.cli); `import crashval` itself costs nothing.
_WHERE = {
    **dict.fromkeys(["baseline", "calibrate", "car_from_test", "check", "check_step", "converge", "define_engines",
                     "detect", "fit", "load", "read_test", "report", "run", "stability", "sweep", "teach", "validate"],
                    "crashval.comparisons.api"),
    "CheckResult": "crashval.comparisons.regression",
    "ConvergenceResult": "crashval.comparisons.studies", "StabilityResult": "crashval.comparisons.studies",
    "Calibration": "crashval.comparisons.studies.calibrate", "SweepResult": "crashval.comparisons.sweep",
    "Sensitivity": "crashval.comparisons.sweep",
    **dict.fromkeys(["MetricComparison", "Rating", "Results", "Run", "Status", "ToleranceBasis"],
                    "crashval.comparisons.verify.results"),
    **dict.fromkeys(["Basis", "Engine", "Variant", "register", "unregister"], "crashval.engines"),
    **dict.fromkeys(["DEFINITIONS", "Model", "ModelError", "Trajectory", "preset_names"], "crashval.reference"),
}

__all__ = sorted(_WHERE)


def __getattr__(name: str):
    if name not in _WHERE:
        raise AttributeError(f"module 'crashval' has no attribute {name!r}")
    value = getattr(importlib.import_module(_WHERE[name]), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted({*globals(), *__all__})
