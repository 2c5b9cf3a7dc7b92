"""The contact laws verified on their own: one mass striking the wall, for each law and a range
of nominal restitution e.

Per (law, e): the effective restitution e_eff = -v_out / v_in from the law's closed form
(reference.contact.effective_restitution), from the event-located DOP853 solve (the
continuous model's truth, reference.continuous), and from the reference's semi-implicit
Euler at the seed's step and at half of it; the energy balance with the contact's
dissipation booked; and the force at the first sample in contact, as a fraction of the peak.

What the laws are known to do, and where it is said:
- hertz: elastic, e_eff = 1 (Hertz 1882).
- kelvin-voigt, its damping set from e by the linear oscillator, c = 2 zeta sqrt(k m): held
  at F >= 0 it lets go before p = 0 and keeps more speed, e_eff > e (Schwager & Poeschel,
  Granular Matter 9, 2007, eqs. 19-21, the closed form used).
- hunt-crossley and lankarani-nikravesh: chi comes from linearising the energy lost for e
  near 1 (Hunt & Crossley 1975; Lankarani & Nikravesh 1990, who state it for e close to 1;
  Flores & Lankarani 2016, ch. 5): they hold near e = 1 and return far more than e at low e.
- flores and gonthier: built to hold over the whole range (Flores et al. 2011; Gonthier et
  al. 2004).
The closed form e_eff(chi v_in) (reference.contact) holds for every law of the family exactly;
what each law does with it is measured here.
"""

from __future__ import annotations

import dataclasses
import functools
from dataclasses import dataclass

import numpy as np

from crashval.reference import Model, compute, solve
from crashval.reference.contact import (
    DISSIPATIVE,
    KELVIN_VOIGT,
    LAWS,
    ContactLaw,
    effective_restitution,
    kelvin_voigt_damping,
)
from crashval.reference.metrics import first_contact_force_ratio

NOMINAL = (0.1, 0.3, 0.5, 0.7, 0.9)
MASS, SPEED = 1400.0 / 15, 12.0  # the seed's front mass, at the seed's speed
STEP = 1e-5  # s, the seed's
# The Hertzian exponent, and a stiffness that gives the seed's wall's peak penetration for
# this mass (K d^2.5 / 2.5 = m v^2 / 2 at d = v sqrt(m / k_w), k_w = 5e6 N/m).
EXPONENT, LINEAR_STIFFNESS = 1.5, 5.0e6
HERTZ_STIFFNESS = LINEAR_STIFFNESS / (1.25 * SPEED * (MASS / LINEAR_STIFFNESS) ** 0.5) ** 0.5
DURATION = 0.1  # s: every law's mass has let go of the wall by then (checked: it moves freely)


def law_at(law: str, e: float) -> ContactLaw:
    """`law` at nominal restitution e for the single mass (kelvin-voigt linear, its c from e)."""
    if law == KELVIN_VOIGT:
        return ContactLaw(law, LINEAR_STIFFNESS, kelvin_voigt_damping(LINEAR_STIFFNESS, MASS, e))
    return ContactLaw(law, HERTZ_STIFFNESS, 0.0, e if law in DISSIPATIVE else None, EXPONENT)


def single_mass(law: ContactLaw, step: float = STEP) -> Model:
    """One mass of MASS kg at SPEED m/s onto the wall with `law`, from first touch."""
    return Model(masses=(MASS,), length=0.0, stiffness=(), damping=(), speed=SPEED, moving="all",
                 wall_stiffness=law.stiffness, wall_damping=law.damping, gap=0.0, duration=DURATION, step=step,
                 name=f"single-mass-{law.law}", wall_law=law.law, wall_restitution=law.restitution,
                 wall_exponent=law.exponent)


@dataclass(frozen=True)
class RestitutionRow:
    """One law at one nominal e. closed_form, continuous, reference, reference_half: e_eff
    (-v_out / v_in) by the law's closed form, DOP853, semi-implicit Euler at STEP and STEP / 2;
    tolerance: the reference's stated error bound, 2 x its Richardson estimate 2 |e(dt) -
    e(dt/2)| (first order); energy_balance_error_pct: the reference's, dissipation booked (and
    at STEP / 2: a first-order method halves it);
    continuous_balance_error_pct: DOP853's sampled at STEP; first_force_ratio: the force at the
    first sample in contact over the peak force (the reference's)."""

    law: str
    nominal: float
    closed_form: float
    continuous: float
    reference: float
    reference_half: float
    tolerance: float
    energy_balance_error_pct: float
    energy_balance_error_half_pct: float
    continuous_balance_error_pct: float
    first_force_ratio: float

    @property
    def reference_error(self) -> float:
        return abs(self.reference - self.closed_form)


def _released(traj) -> float:
    """e_eff of a single-mass run: its final velocity (it has let go) over the impact speed."""
    if traj.wall_force[-1] != 0.0 or traj.x[-1, 0] < 0.0:
        raise RuntimeError("the mass is still on the wall at the end of the run: lengthen DURATION")
    return float(traj.v[-1, 0]) / SPEED


BALANCE = ["energy_balance_error_pct"]


def row(law_name: str, e: float) -> RestitutionRow:
    law = law_at(law_name, e)
    model = single_mass(law)
    fine, exact = solve(model), solve(model, "continuous")
    halved = dataclasses.replace(model, step=STEP / 2)
    half = solve(halved)
    r, h = _released(fine), _released(half)
    return RestitutionRow(law=law_name, nominal=e, closed_form=effective_restitution(law, MASS),
                          continuous=_released(exact), reference=r, reference_half=h, tolerance=2 * 2 * abs(r - h),
                          energy_balance_error_pct=compute(model, fine, BALANCE)["energy_balance_error_pct"],
                          energy_balance_error_half_pct=compute(halved, half, BALANCE)["energy_balance_error_pct"],
                          continuous_balance_error_pct=compute(model, exact, BALANCE)["energy_balance_error_pct"],
                          first_force_ratio=first_contact_force_ratio(fine))


@functools.lru_cache(maxsize=4)
def table(laws=tuple(LAWS), nominal=NOMINAL) -> tuple[RestitutionRow, ...]:
    """Every law at every nominal e. Kept once computed: it depends on crashval's laws and
    constants alone, not on a scenario, and each methods page shows it (1.8 s of every
    converge)."""
    return tuple(row(law, e) for law in laws for e in nominal)


def loops(e: float = 0.5) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Per law, the single mass's (penetration m, force N) over its contact at nominal e,
    from the DOP853 solve: the force-penetration loop whose area is the energy lost."""
    out = {}
    for law_name in LAWS:
        model = single_mass(law_at(law_name, e))
        traj = solve(model, "continuous")
        touching = traj.wall_force > 0
        last = int(np.flatnonzero(touching)[-1]) + 2
        out[law_name] = (-traj.x[:last, 0], traj.wall_force[:last])
    return out


__all__ = ["NOMINAL", "RestitutionRow", "law_at", "loops", "row", "single_mass", "table"]
