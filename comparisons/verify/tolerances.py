"""Tolerances per run and metric, each derived from the run variant's stated cause.

Every engine variant carries its Basis (crashval.engines.Basis): the kind of difference it
has from the reference, and a prediction of the reference's metrics under that cause,
computed by the reference itself. Then per metric

    tolerance = safety x |predicted - reference| + (FLOOR_REL + own) x |reference| + floor

with the floor 1e-9 in the metric's unit, dt/2 for times (the peak must fall on the same
sample), and own the relative error the run's settings allow it (Basis.own: an adaptive
method's 10 rtol; 0 for a fixed step). An IDENTICAL basis predicts the reference's semi-implicit Euler itself: nothing
when the reference runs that method, and when it runs another, that method's difference
from the seed's (which the engine, computing the seed's sequence, must show).
"""

from __future__ import annotations

from crashval import engines
from crashval.reference import DEFAULT_METHOD, Model, ModelError, compute, solve

FLOOR_REL = 1e-6
FLOOR_ABS = 1e-9
TIME_METRICS = ("peak_contact_force_time_s",)


def predicted(model: Model, basis: engines.Basis, reference_method: str = DEFAULT_METHOD) -> dict | None:
    """The reference's reproduction of a run's metrics under `basis`; None where it is the
    reference's own (an identical basis against the seed's method) or cannot be made."""
    if basis.predict is None:
        return None if reference_method == DEFAULT_METHOD else compute(model, solve(model))
    try:
        return basis.predict(model)
    except ModelError:  # dt/2 beyond the history cap: fall back to the floor
        return None


def tolerances(model: Model, basis: engines.Basis, ref: dict[str, float | None],
               prediction: dict | None, settings: dict | None = None) -> dict[str, float]:
    """Absolute tolerance per metric (in its unit) for a run of `basis` with trajectory
    settings `settings` against metrics `ref`."""
    own = basis.own(settings or {}) if basis.own else 0.0
    tol = {}
    for key, value in ref.items():
        if value is None:  # not defined for this run: nothing to bound
            continue
        floor = model.step / 2 if key in TIME_METRICS else FLOOR_ABS
        spread = basis.safety * abs(prediction[key] - value) if prediction and prediction[key] is not None else 0.0
        tol[key] = spread + (FLOOR_REL + own) * abs(value) + floor
    return tol
