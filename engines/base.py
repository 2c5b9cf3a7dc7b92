"""The engine contract, and the facts each engine variant carries.

An engine is anything that integrates a `Model` to a `Trajectory`. crashval runs it,
computes the same metrics from its trajectory as from the reference's, and compares the
two under a tolerance derived from the variant's stated cause of difference (its Basis).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from crashval.reference import Model, Trajectory, compute, solve
from crashval.reference.contact import KELVIN_VOIGT, closest_kelvin_voigt
from crashval.reference.integrators.forces import without_wall

IDENTICAL, MECHANISM, DISCRETISATION = "identical", "mechanism", "discretisation"


@dataclass(frozen=True)
class Basis:
    """A variant's stated cause of difference from the reference, and what checks it
    (comparisons.verify.verdict writes out each check):

    kind: IDENTICAL (the engine computes the reference's discrete sequence: only rounding
    differs; predict None), MECHANISM (one identified mechanism, which `predict` reproduces
    with the reference: the run must equal that reproduction within the reproduction's own
    error) or DISCRETISATION (another method for the same continuous model: `predict` is the
    reference's Richardson extrapolation, which the run must approach);
    reason: one line said in every report; predict: model -> the reference's metrics under
    that cause; reproduce: model -> the reproduction's Trajectory, where the prediction has
    histories (the run's histories are then rated against it too); reproduction: the
    relative error of the prediction beyond float64 rounding, of each metric's scale (0 for
    an exact reproduction; an iterative solver's tolerance), and reproduction_why its words;
    safety: the factor on the predicted difference in a band (a first-order discretisation);
    closer: a DISCRETISATION basis's Richardson check, |v - R| <= |R - r| / closer + U + ...
    (the run removes at least 1 - 1/closer of the reference's error; None: a band instead,
    for a method whose own error at dt is not small beside the reference's); label: a few
    words for the headline ("soft contact");
    own: the relative error a run's own settings (its trajectory's) allow it, as an adaptive
    method's rtol (None: none beyond its prediction)."""

    kind: str
    reason: str
    predict: Callable[[Model], dict[str, float | None]] | None = None
    safety: float = 1.0
    own: Callable[[dict[str, Any]], float] | None = None
    reproduce: Callable[[Model], Trajectory] | None = None
    reproduction: float = 0.0
    reproduction_why: str = ""
    closer: float | None = 4.0
    label: str = ""


@dataclass(frozen=True)
class Variant:
    """One named setting of an engine, and its facts.

    name: "" for the engine's default; order: nominal order of the method on smooth
    models (None: no discretisation error, as the exact solution); basis: its tolerance
    basis; cause: (model, comparison, settings) -> (headline, detail), the known
    difference from the reference said with its numbers (comparison: metric -> an entry
    with value, reference, predicted, rel_diff; settings: the trajectory's); default: in
    `crashval run`'s default runs; study: in `crashval converge`'s default runs; smooth:
    also swept on the study's contact-free case (where a method shows its nominal order);
    stability_as: the reference method whose predicted stability limit the variant's method
    is held to in the stability study, which observes the variant's own (None: not in it);
    rtols: an error-controlled variant's relative tolerances that the work-precision study
    (comparisons.studies.adaptive) runs it at, as NAME-rtolR (() for a fixed step); taught:
    on the teach page's engine list (`crashval teach`), as every default run is."""

    name: str
    order: int | None
    basis: Basis
    cause: Callable[[Model, dict[str, Any], dict[str, Any]], tuple[str, str]] | None = None
    default: bool = False
    study: bool = True
    smooth: bool = False
    stability_as: str | None = None
    rtols: tuple[float, ...] = ()
    taught: bool = False


@dataclass(frozen=True)
class Engine:
    """A simulation engine behind one door: `run(model, settings(variant))`.

    The contract every engine keeps (tests/test_engine_contract.py checks it for every
    registered engine and variant):

    - settings(variant) -> a frozen settings object for variant "" (the default) or any
      name in `variants`; ValueError naming the allowed ones for any other name.
    - run(model, settings) -> Trajectory with fixed steps of model.step s, every step
      recorded: t_j = j model.step for j = 0 ... model.n_steps. x holds absolute positions
      (m, the wall face at x = 0), v and a the engine's own velocities and accelerations at
      its sample times (never corrected to look like another engine's), wall_force the
      compressive force on the front mass (N >= 0) as the engine computed it. Sampling: a
      force that acted over the step from t_j to t_j+1 is sample j, as the reference's
      F(x_j). With model.occupant, occupant_x, occupant_v and occupant_a too.
    - The trajectory's engine is this engine's name and its variant the canonical variant
      name ("" for the default); versions names every package that shapes the result;
      settings holds every setting that does, "dt" among them.
    - A model feature the engine cannot express raises NotImplementedError with a sentence
      naming the feature: the run is reported "unsupported", never counted as a pass. Any
      other exception is a "failed" run. Nothing is printed on stdout.

    name: the run name's engine part; variants: the variants it accepts by name (the first
    is the default, named ""); lookup: maps an accepted variant name that is not listed
    (a parameterised family) to the listed variant whose facts it shares."""

    name: str
    variants: tuple[Variant, ...]
    settings: Callable[[str], Any]
    run: Callable[[Model, Any], Trajectory]
    lookup: Callable[[str], str] = field(default=lambda name: name)

    def variant(self, name: str) -> Variant:
        """The facts of variant `name` ("" the default); KeyError if none is listed."""
        wanted = self.lookup(name)
        for v in self.variants:
            if v.name == wanted:
                return v
        raise KeyError(f"{self.name}:{name}")


def said(value: float | None, spec: str, scale: float = 1.0) -> str:
    """A number in a cause's sentence (times `scale`), or "not defined": a relative
    difference from a reference of 0, a prediction that could not be made."""
    return "not defined" if value is None else format(scale * value, spec)


def minus(a: float | None, b: float | None) -> float | None:
    return None if a is None or b is None else a - b


def float32_said(comparison: dict[str, Any], settings: dict[str, Any], spec: str) -> str:
    """A float32 variant's numbers in its cause: the peak force's and the front penetration's
    differences from the reference (formatted by `spec`), the peak the loop repeated in float32
    predicts, and the run's contact."""
    f, p = comparison["peak_contact_force_kN"], comparison["max_front_penetration_mm"]
    return (f"Peak force {said(minus(f.value, f.reference), spec)} kN ({said(f.rel_diff, '.2e')} relative), "
            f"penetration {said(minus(p.value, p.reference), spec)} mm; the loop repeated in float32 predicts "
            f"{said(minus(f.predicted, f.reference), spec)} kN. Its contact: {settings.get('contact', '')}.")


def another_method(model: Model, comparison: dict[str, Any], settings: dict[str, Any]) -> tuple[str, str]:
    """The cause of a variant that is another method for the same model."""
    f, bal = comparison["peak_contact_force_kN"], comparison["energy_balance_error_pct"]
    return ("another method for the same model.",
            f"It differs by its own and the reference's discretisation error: peak force "
            f"{said(minus(f.value, f.reference), '+.4g')} kN, energy balance error {said(bal.value, '.3g')} % "
            f"(reference {said(bal.reference, '.3g')} %).")


def richardson(model: Model) -> dict[str, float | None]:
    """Reference metrics moved by twice the estimated error of the reference at its dt:
    first order, err(dt) ~ 2 |m(dt) - m(dt/2)| (Richardson extrapolation)."""
    fine = dataclasses.replace(model, step=model.step / 2)
    coarse_m, fine_m = compute(model, solve(model)), compute(fine, solve(fine))
    return {k: None if coarse_m[k] is None or fine_m[k] is None else coarse_m[k] + 2.0 * (fine_m[k] - coarse_m[k])
            for k in coarse_m}


SAME_EQUATIONS = Basis(IDENTICAL, "same discrete equations as the reference's semi-implicit Euler: "
                       "agreement to rounding (8 n_steps eps sqrt(m_max / m_min) of each metric's scale)")
ANOTHER_METHOD = Basis(DISCRETISATION, "another method for the same continuous model: may differ by "
                       "the reference's own discretisation error: the run approaches the reference's Richardson "
                       "extrapolation from dt and dt/2 (a band of 2 x that error for a first-order method)",
                       richardson, 2.0)

# Generalized-alpha with rho_inf < 1 damps the high frequencies on purpose: its own error at
# dt reaches 0.7 of the reference's on the seed's CFC 60 peaks (measured), so it is held to
# the band, and says so on every cell.
DISSIPATIVE_METHOD = dataclasses.replace(
    ANOTHER_METHOD, closer=None, reason="another method for the same continuous model that damps the high "
    "frequencies (generalized-alpha, rho_inf < 1): within a band of 2 x the reference's own discretisation error "
    "(Richardson estimate from dt and dt/2), its own error being as large")

ADAPTIVE_FACTOR = 10.0  # a metric of an error-controlled run within 10 rtol (the located seed: 1.25-1.51 rtol)
UNDER_CONTROL = Basis(DISCRETISATION, "another method for the same continuous model under error control: may "
                      "differ by the reference's own discretisation error (Richardson estimate from dt and dt/2), x2, "
                      f"and by {ADAPTIVE_FACTOR:g} x its rtol", richardson, 2.0,
                      lambda settings: ADAPTIVE_FACTOR * settings["rtol"])


def linear_wall(model: Model, engine: str) -> tuple[Model, str]:
    """(the model an engine whose native contact is a linear spring-damper runs, and the
    sentence its settings say): `model` itself for a Kelvin-Voigt wall; for another law the
    closest Kelvin-Voigt wall (reference.contact.closest_kelvin_voigt, for the front mass at
    the car's speed), the stack-up law kept as it was."""
    law = model.wall_contact
    if law.law == KELVIN_VOIGT or model.wall_bonded:
        return model, ""
    k, c = closest_kelvin_voigt(law, float(model.masses[0]), model.speed)
    m0 = float(model.masses[0])
    zeta = c / (2.0 * (k * m0) ** 0.5)
    closest = dataclasses.replace(model, wall_law=KELVIN_VOIGT, wall_stiffness=k, wall_damping=c,
                                  wall_restitution=None, wall_exponent=1.0, stackup=model.stackup_contact)
    return closest, (f"{engine}'s contact is a linear spring-damper and cannot express the {law.law} wall "
                     f"({law.describe()}); it ran the closest: k {k:.6g} N/m (the law's secant stiffness at the "
                     f"front mass's undamped peak penetration), c {c:.6g} N s/m (damping ratio {zeta:.4g}, the "
                     f"law's effective restitution for the front mass); the difference is measured against the "
                     f"reference's {law.law} wall")


def closest_wall_cause(engine: str, model: Model, comparison: dict[str, Any], settings: dict[str, Any]) -> tuple[str, str]:
    """The cause of a native variant that ran the closest Kelvin-Voigt wall (linear_wall)
    for another law: that wall is the difference, its reproduction the prediction."""
    f = comparison["peak_contact_force_kN"]
    return (f"{engine}'s contact cannot express the {model.wall_law} wall: it ran the closest Kelvin-Voigt wall.",
            f"{settings.get('wall', '')}. Peak force {said(minus(f.value, f.reference), '+.4g')} kN "
            f"({said(f.value / f.reference - 1 if f.reference else None, '+.3g', 100)} %); that contact, "
            f"reproduced with the reference's forces, predicts {said(minus(f.predicted, f.reference), '+.4g')} kN.")


def plastic_segments(model: Model) -> np.ndarray:
    """Whether each segment's spring has a crush law (bool, one a segment)."""
    if not model.has_crush:
        return np.zeros(model.n - 1, dtype=bool)
    return np.array([law is not None for law in model.crush])


def applied_arguments(model: Model, params: tuple, native: bool) -> tuple[np.ndarray, tuple]:
    """(plastic_segments, the arguments of forces.accelerations after (x, v)) for an engine
    whose own elements carry the linear springs and every damper, and the wall when `native`:
    unit masses (forces in N), the crush springs' stiffness alone, no dampers, and the wall's
    law unless the engine's contact is the wall. Every force the engine has no element for.
    `params`: the run's forces.parameters(model), whose crush sets and contact rows the run
    commits into, so the forces must take these same arrays."""
    m, k, c, rest, kw, cw, bonded, crush, belt, rows = params
    plastic = plastic_segments(model)
    kw_a, cw_a, rows_a = (0.0, 0.0, without_wall(rows)) if native else (kw, cw, rows)
    return plastic, (np.ones(len(m)), np.where(plastic, k, 0.0), np.zeros(model.n - 1), rest, kw_a, cw_a, bonded,
                     crush, belt, rows_a)
