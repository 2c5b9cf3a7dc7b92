"""Calibration: find parameters that give chosen metric values, on the compiled reference.

Each varied key is a positive factor on the scenario's value (per-segment lists scaled as
a whole, or a group of segments alone: KEY@A:B, segments A to B-1, 0 the front), or, for a
wall damping of 0, on the critical damping of the front mass on the wall,
2 sqrt(k_w m_front) (N s/m, at the scenario's k_w). The factors are found by
scipy.optimize.least_squares on their logarithms, with residuals metric / target - 1, so
every target counts in relative terms. A point where the model is invalid (a hardening
above the elastic slope) or its run diverges is infeasible, never an error: every residual
is INFEASIBLE there, larger than any a valid point gives in practice (a metric 1000 times
its target), and the search ends at the best valid point, the scenario's own values at worst.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from crashval.reference import DEFINITIONS, Model, ModelError, batch, compute, compute_with_notes, solve
from crashval.reference.crush import scaled

KEYS = ("vehicle.stiffness", "vehicle.damping", "wall.stiffness", "wall.damping", "impact.speed",
        "vehicle.crush.yield_force", "vehicle.crush.hardening", "wall.restitution", "wall.exponent")
# The keys whose values have a range of their own: their factors' upper bound keeps them in it.
CEILINGS = {"wall.restitution": 1.0, "wall.exponent": 10.0}
TOLERANCE = 0.01  # each target within 1 %
BOUNDS = (1e-3, 1e3)  # the factors searched
SOBOL_STARTS = 16
DIFF_STEP = 1e-4  # the finite differences' relative step on the log factors
POLISH_EVALUATIONS = 300  # Nelder-Mead's, from an end where least squares stalled
POLISHED = 3  # the best stalled ends polished, when no start met every target
INFEASIBLE = 1e3  # each residual of an invalid model or a diverged run


def wall_damping_scale(model: Model) -> float:
    """N s/m: what a wall.damping factor multiplies: the scenario's value, or if that is 0
    the critical damping of the front mass on the wall spring."""
    return model.wall_damping or 2.0 * (model.wall_stiffness * model.masses[0]) ** 0.5


PER_SEGMENT = ("vehicle.stiffness", "vehicle.damping", "vehicle.crush.yield_force", "vehicle.crush.hardening")


def split(key: str) -> tuple[str, slice | None]:
    """(the base key, the segments it covers: None for all) of KEY or KEY@A:B."""
    base, sep, group = key.partition("@")
    if not sep:
        return base, None
    a, colon, b = group.partition(":")
    if not (colon and a.isdigit() and b.isdigit() and int(a) < int(b)):
        raise ModelError("--vary", f"{key!r}: a group is KEY@A:B, segments A to B-1 with A < B")
    return base, slice(int(a), int(b))


def _segment_factors(model: Model, factors: dict[str, float], base: str) -> np.ndarray:
    """Per segment, the product of the factors of every key on `base` that covers it."""
    out = np.ones(model.n - 1)
    for key, factor in factors.items():
        name, group = split(key)
        if name == base:
            out[group if group is not None else slice(None)] *= factor
    return out


def apply(model: Model, factors: dict[str, float]) -> Model:
    """`model` with each key's value times its factor (wall.damping: see wall_damping_scale)."""
    return dataclasses.replace(model, **changes(model, factors))


def changes(model: Model, factors: dict[str, float]) -> dict:
    """apply's new field values, for a caller that changes more fields in the same
    replace (each Model is validated whole)."""
    f = lambda key: factors.get(key, 1.0)  # noqa: E731
    k, c, y, h = (_segment_factors(model, factors, base) for base in PER_SEGMENT)
    crush = model.crush
    if crush:
        crush = tuple(None if law is None else scaled(law, elastic=k[i], yield_=y[i], hardening=h[i])
                      for i, law in enumerate(crush))
    return dict(stiffness=tuple(float(v) for v in np.asarray(model.stiffness) * k),
                damping=tuple(float(v) for v in np.asarray(model.damping) * c),
                wall_stiffness=model.wall_stiffness * f("wall.stiffness"),
                **({"wall_restitution": model.wall_restitution * factors["wall.restitution"]}
                   if "wall.restitution" in factors else {}),
                wall_exponent=model.wall_exponent * f("wall.exponent"),
                wall_damping=wall_damping_scale(model) * factors["wall.damping"]
                if "wall.damping" in factors else model.wall_damping,
                speed=model.speed * f("impact.speed"), crush=crush)


def key_bounds(model: Model, keys: list[str]) -> tuple[np.ndarray, np.ndarray]:
    """The log factors' bounds per key: BOUNDS, and for a key with a range of its own
    (CEILINGS) an upper bound that keeps its value in it (e <= 1, n <= 10)."""
    lower, upper = np.full(len(keys), np.log(BOUNDS[0])), np.full(len(keys), np.log(BOUNDS[1]))
    values = {"wall.restitution": model.wall_restitution, "wall.exponent": model.wall_exponent}
    for i, key in enumerate(keys):
        if key in CEILINGS:
            upper[i] = min(upper[i], np.log(CEILINGS[key] / values[key]))
    return lower, upper


def parse_targets(texts: list[str]) -> dict[str, float]:
    """METRIC=VALUE texts (the command's --target) as metric -> value; ModelError naming
    --target for one that is not."""
    targets = {}
    for text in texts:
        metric, sep, value = text.partition("=")
        try:
            targets[metric] = float(value) if sep else float("nan")
        except ValueError:
            raise ModelError("--target", f"{text!r} is not METRIC=NUMBER") from None
    return targets


def check_request(model: Model, targets: dict[str, float], keys: list[str]) -> None:
    """ModelError naming the option if a target or key cannot be calibrated."""
    for metric, value in targets.items():
        if metric not in DEFINITIONS:
            raise ModelError("--target", f"unknown metric {metric!r}; allowed: {', '.join(DEFINITIONS)}")
        if not np.isfinite(value) or value == 0:
            raise ModelError("--target", f"{metric}: the target must be a non-zero number, got {value!r}")
    for key in keys:
        base, group = split(key)
        if base not in KEYS:
            raise ModelError("--vary", f"unknown key {key!r}; allowed: {', '.join(KEYS)}, and KEY@A:B for a "
                             f"group of segments of {', '.join(PER_SEGMENT)}")
        if group is not None and (base not in PER_SEGMENT or group.stop > model.n - 1):
            raise ModelError("--vary", f"{key!r}: groups are for {', '.join(PER_SEGMENT)}, segments 0 to "
                             f"{model.n - 2}")
        if key.startswith("vehicle.crush") and not model.has_crush:
            raise ModelError("--vary", f"{key}: this scenario has no [[vehicle.crush]] law to vary")
        if key == "wall.restitution" and not model.wall_restitution:
            raise ModelError("--vary", f"wall.restitution: this scenario's {model.wall_law} wall has no restitution "
                             "above 0 to vary (the hunt-crossley family's laws take one)")
        if key == "wall.exponent" and model.wall_law == "kelvin-voigt":
            raise ModelError("--vary", "wall.exponent: a kelvin-voigt wall is linear; set [wall] law to hertz or "
                             "the hunt-crossley family to vary its exponent")
    if len(set(keys)) != len(keys) or not keys:
        raise ModelError("--vary", "give each key once, at least one")
    got, why = compute_with_notes(model, solve(model), names=list(targets))
    for metric in targets:  # a residual of None / target is not a number: least_squares raised ValueError
        if got[metric] is None:
            raise ModelError("--target", f"{metric} is not defined for this scenario "
                             f"({why.get(metric, 'no value')}): there is nothing to calibrate it to")
        if got[metric] * targets[metric] < 0:  # e.g. a negative peak force
            raise ModelError("--target", f"{metric}={targets[metric]:g} has the opposite sign of the scenario's "
                             f"{got[metric]:.6g}; the search scales the varied keys from the scenario's values: "
                             "give a target of the same sign")


@dataclass(frozen=True)
class Calibration:
    """factors: key -> factor on the scenario's value; model: the calibrated model; metrics:
    all its metrics (reference); met: per target, within TOLERANCE; evaluations: reference
    runs it took; status: the last search's message; verification: the calibrated model on
    the default engines (Results), when every target was met and it was asked for."""

    factors: dict[str, float]
    model: Model
    targets: dict[str, float]
    metrics: dict[str, float | None]
    met: dict[str, bool]
    evaluations: int
    status: str
    verification: Any = None

    @property
    def all_met(self) -> bool:
        return all(self.met.values())

    @property
    def ok(self) -> bool:
        """Every target met, and (if it ran) the verification passed."""
        return self.all_met and (self.verification is None or self.verification.ok)


def forward_differences(x: np.ndarray, f0: np.ndarray, evaluate: Callable[[list[np.ndarray]], list[np.ndarray]],
                        lower: np.ndarray, upper: np.ndarray, step: float) -> np.ndarray:
    """The Jacobian of f at x (f(x) = f0) by forward differences of step x max(1, |x_i|) on
    each coordinate, turned back where a step would leave [lower, upper]; `evaluate` gives f
    at a list of points at once (a batch call, or a map over threads)."""
    h = step * np.where(x >= 0, 1.0, -1.0) * np.maximum(1.0, np.abs(x))
    h = np.where((x + h < lower) | (x + h > upper), -h, h)
    points = [x + h[i] * np.eye(len(x))[i] for i in range(len(x))]
    columns = evaluate(points)
    return np.column_stack([(f - f0) / (p[i] - x[i]) for i, (f, p) in enumerate(zip(columns, points))])


def calibrate(model: Model, targets: dict[str, float], keys: list[str]) -> Calibration:
    """The factors on `keys` that give the `targets` (metric -> value), found on the reference."""
    check_request(model, targets, keys)
    evaluations = []
    histories = not set(targets) <= set(batch.METRICS)  # only a CFC or OLC target needs them kept
    lower, upper = key_bounds(model, keys)

    def evaluate(points: list[np.ndarray]) -> list[np.ndarray]:
        """Residuals metric / target - 1 at each point (log factors), in one call of the
        batch kernel (a single run's metrics to 1e-9, the variants in parallel)."""
        evaluations.extend(points)
        rows, candidates = [], []
        for point in points:
            try:
                candidates.append(apply(model, dict(zip(keys, np.exp(point)))))
                rows.append(len(candidates) - 1)
            except ModelError:  # outside what the model allows (a hardening above the elastic slope)
                rows.append(None)
        got = batch.run(candidates, histories)
        out = []
        for row in rows:
            metrics, diverged = got[row] if row is not None else ({}, 0.0)
            r = np.array([(metrics.get(m) if metrics.get(m) is not None else np.nan) / t - 1
                          for m, t in targets.items()])
            out.append(r if diverged is None and np.all(np.isfinite(r)) else np.full(len(targets), INFEASIBLE))
        return out

    last: dict = {}

    def residuals(log_factors: np.ndarray) -> np.ndarray:
        last["x"], last["f"] = log_factors.copy(), evaluate([log_factors])[0]
        return last["f"]

    def jacobian(log_factors: np.ndarray) -> np.ndarray:
        """Every column in one batch call."""
        f0 = last["f"] if np.array_equal(last.get("x"), log_factors) else evaluate([log_factors])[0]
        return forward_differences(log_factors, f0, evaluate, lower, upper, DIFF_STEP)

    # Starts: the scenario's own values, then each key three times larger or smaller in
    # turn, then scrambled-Sobol points (seeded: the search is deterministic) over the
    # bounds; the metrics are peaks over samples, so a local search can stall. The first
    # start that meets every target, or else the best, wins.
    import scipy.optimize  # on use, as qmc: every other command would pay for their import at start-up
    from scipy.stats import qmc

    n = len(keys)
    starts = [np.zeros(n)] + [np.clip(np.log(3.0) * sign * np.eye(n)[i], lower, upper)
                              for i in range(n) for sign in (1, -1)]
    sobol = qmc.Sobol(n, seed=0).random(SOBOL_STARTS)
    starts += list(lower + sobol * (upper - lower))
    def worst(log_factors: np.ndarray) -> float:
        return float(np.max(np.abs(residuals(np.clip(log_factors, lower, upper)))))

    ends = []  # (largest |residual|, log factors, how the search ended), one per start
    for start in starts:
        solution = scipy.optimize.least_squares(residuals, start, jac=jacobian, bounds=(lower, upper),
                                                xtol=1e-10, ftol=1e-10, max_nfev=100)
        ends.append((float(np.max(np.abs(solution.fun))), solution.x, solution.message))
        if ends[-1][0] <= TOLERANCE / 2:
            break
    best = min(ends, key=lambda end: end[0])
    # Every start stalled: the metrics are peaks, and where a peak moves from one event to
    # another (the wall's jump at first touch, the crush) the residuals have a kink that
    # Gauss-Newton steps do not cross. A derivative-free polish of the largest residual,
    # from the best ends.
    for end in sorted(ends, key=lambda end: end[0])[:POLISHED] if best[0] > TOLERANCE / 2 else []:
        polish = scipy.optimize.minimize(worst, end[1], method="Nelder-Mead",
                                         options={"maxfev": POLISH_EVALUATIONS, "xatol": 1e-8, "fatol": TOLERANCE / 100})
        if polish.fun < best[0]:
            best = (float(polish.fun), np.clip(polish.x, lower, upper), f"{end[2]}; then Nelder-Mead")
        if best[0] <= TOLERANCE / 2:
            break
    if best[0] >= INFEASIBLE:  # no search left the infeasible points: the scenario as it is
        best = (best[0], np.zeros(n), f"{best[2]}; every end infeasible, the scenario's own values kept")
    factors = dict(zip(keys, np.exp(best[1])))
    calibrated = apply(model, factors)
    got = compute(calibrated, solve(calibrated))
    met = {m: abs(got[m] / t - 1) <= TOLERANCE for m, t in targets.items()}
    return Calibration({k: float(v) for k, v in factors.items()}, calibrated, dict(targets), got, met, len(evaluations),
                       best[2])
