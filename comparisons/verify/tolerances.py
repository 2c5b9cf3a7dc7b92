"""The reference's prediction of a run under its variant's basis, and a plain tolerance.

`predicted` is what the verdict (comparisons.verify.verdict) holds a run to. `tolerances`
is the older plain band, (FLOOR_REL + own) x |reference| + floor (plus safety x |predicted -
reference| when given a prediction), which the relation tests (tests/test_relations.py) hold
a scaled run to: no longer a run's verdict.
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
