"""Contact force laws: the wall's on the front mass, and the stack-up contact between neighbours.

With penetration delta >= 0 (m) and its rate delta' (m/s, > 0 closing), stiffness K in N/m^n
and exponent n, every law gives F = 0 for delta <= 0 and is held at F >= 0 (a contact only
pushes). Surveyed in Flores & Lankarani, Contact Force Models for Multibody Dynamics
(Springer 2016), the seed's reference [26]:

    kelvin-voigt         F = K delta + c delta'                    (n = 1; c the damping, N s/m)
    hertz                F = K delta^n                             (Hertz 1882; no dissipation, e = 1)
    hunt-crossley        F = K delta^n (1 + chi delta'),  chi = 3 (1 - e) / (2 v_i)
                                                                   (Hunt & Crossley 1975)
    lankarani-nikravesh  chi = 3 (1 - e^2) / (4 v_i)               (Lankarani & Nikravesh 1990)
    gonthier             chi = (1 - e^2) / (e v_i)                 (Gonthier et al. 2004)
    flores               chi = 8 (1 - e) / (5 e v_i)               (Flores et al. 2011)

e is the nominal coefficient of restitution and v_i the closing speed at the onset of that
impact (Hunt & Crossley 1975; Flores & Lankarani 2016, ch. 5): each contact (the wall, each
stack-up pair) keeps its own, a state like a crush law's set. A fixed-step run commits it
once a step, from the step's start, as the closing speed of the first state in contact;
it is cleared when the contact opens, so each impact has its own. An evaluation inside a
step that begins out of contact (a Runge-Kutta stage, a Newton iterate) takes its own
closing speed until the next step commits one; the continuous solve takes the exact speed
its event location finds. A resting contact has no impact speed (chi = a / v_i grows
without bound as v_i -> 0): an onset speed below RESTING x the car's initial speed counts
as that speed (`onset_speeds`), a rule that scales with the model, so similarity and time
scaling hold. Kelvin-Voigt jumps to c v at first touch; the others start from 0.

Effective restitution of one mass on the wall (no other force), exactly: in the phase plane
v dv/d delta = -(K/m) delta^n (1 + chi v), and the integral of delta^n over the closed
contact is zero, so r - ln(1 + r) = a - ln(1 + a) with a = chi v_i and r = chi v_out,
e_eff = -r / a, whatever K, n and m (`effective_restitution`). For Kelvin-Voigt held at
F >= 0, Schwager & Poeschel (Granular Matter 9, 2007, eqs. 19-21) give e_eff in closed form.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

KELVIN_VOIGT, HERTZ, HUNT_CROSSLEY, LANKARANI_NIKRAVESH, GONTHIER, FLORES = (
    "kelvin-voigt", "hertz", "hunt-crossley", "lankarani-nikravesh", "gonthier", "flores")
# Law name -> (its code in the compiled kernels, the smallest restitution it takes, its source).
LAWS = {
    KELVIN_VOIGT: (0, None, "Kelvin-Voigt: a linear spring and damper in parallel"),
    HERTZ: (1, None, "Hertz (1882), J. reine angew. Math. 92"),
    HUNT_CROSSLEY: (2, 0.0, "Hunt & Crossley (1975), J. Appl. Mech. 42"),
    LANKARANI_NIKRAVESH: (3, 0.0, "Lankarani & Nikravesh (1990), J. Mech. Des. 112"),
    GONTHIER: (4, 0.0, "Gonthier, McPhee, Lange & Piedboeuf (2004), Multibody Syst. Dyn. 11"),
    FLORES: (5, 0.0, "Flores, Machado, Silva & Martins (2011), Multibody Syst. Dyn. 25"),
}
DISSIPATIVE = (HUNT_CROSSLEY, LANKARANI_NIKRAVESH, GONTHIER, FLORES)  # F = K delta^n (1 + chi delta')
# Stack-up: a segment's shortest length, as a fraction of its rest length, before its
# neighbours meet. A lumped segment stands for a stretch of structure that crushes to a
# stack of material, not to nothing; 0.1 keeps it clear of the chain's working range (the
# seed's segments shorten by under 20 %).
MIN_LENGTH_FRACTION = 0.1
# A resting contact's impact speed, as a fraction of the car's initial speed (the module
# docstring): far below any impact a crash model meets (the seed's later wall contacts
# close at 0.1 to 2 m/s, 1e-3 of 12 m/s is 12 mm/s).
RESTING = 1e-3
# A state closing at rate v within TOUCH * v of touching is at its onset (s): rounding of a
# located event, or a first state at penetration 0.
TOUCH = 1e-12


def onset_speeds(delta, rate, floor: float) -> np.ndarray:
    """Per sample (axis 0) of a history, the impact speed v_i (m/s) of the contact each
    sample is in: the closing rate at the first sample of its run of delta > 0 (or of a
    touch: closing, within TOUCH of the onset), at least `floor`; NaN out of contact. The rule a fixed-step
    run commits by (module docstring)."""
    delta, rate = np.asarray(delta, dtype=float), np.asarray(rate, dtype=float)
    inside = (delta > 0) | ((rate > 0) & (delta > -rate * TOUCH))  # touching and closing: an onset too
    before = np.concatenate((np.zeros_like(inside[:1]), inside[:-1]))
    index = np.arange(len(delta)).reshape((-1,) + (1,) * (delta.ndim - 1))
    first = np.maximum.accumulate(np.where(inside & ~before, index, 0), axis=0)  # each run's first sample
    return np.where(inside, np.maximum(np.take_along_axis(rate, first, axis=0), floor), np.nan)


def damping_factor(law: str, restitution: float) -> float:
    """chi v_i, dimensionless, of a law of the Hunt-Crossley family at restitution e."""
    e = restitution
    if law == HUNT_CROSSLEY:
        return 1.5 * (1.0 - e)
    if law == LANKARANI_NIKRAVESH:
        return 0.75 * (1.0 - e * e)
    if law == GONTHIER:
        return (1.0 - e * e) / e
    if law == FLORES:
        return 1.6 * (1.0 - e) / e
    return 0.0


@dataclass(frozen=True)
class ContactLaw:
    """A contact force law (see the module docstring). stiffness: N/m^exponent (None: left
    to the model, the stack-up contact's default); damping: N s/m, Kelvin-Voigt's only;
    restitution: e, the Hunt-Crossley family's only."""

    law: str = KELVIN_VOIGT
    stiffness: float | None = 0.0
    damping: float = 0.0
    restitution: float | None = None
    exponent: float = 1.0

    def problem(self, where: str) -> tuple[str, str] | None:
        """(field, message) of the first parameter outside its range, or None."""
        if self.law not in LAWS:
            return f"{where}.law", f"unknown law {self.law!r}; allowed: {', '.join(LAWS)}"
        if not (math.isfinite(self.exponent) and 0 < self.exponent <= 10):
            return f"{where}.exponent", f"must be > 0 and <= 10 (1 a linear penalty, 1.5 Hertz), got {self.exponent!r}"
        if self.law == KELVIN_VOIGT and self.exponent != 1.0:
            return f"{where}.exponent", f"kelvin-voigt is linear: must be 1, got {self.exponent!r} (hertz and the " \
                "hunt-crossley family take any n > 0)"
        if self.law != KELVIN_VOIGT and self.damping:
            return f"{where}.damping", f"only kelvin-voigt takes a damping; {self.law} dissipates by its restitution"
        lowest = LAWS[self.law][1]
        if lowest is None:
            if self.restitution is not None:
                return f"{where}.restitution", f"{self.law} takes none (" + (
                    "it is elastic, e = 1)" if self.law == HERTZ else "set its damping)")
        elif self.restitution is None:
            return f"{where}.restitution", f"missing: {self.law} needs e in {self.restitution_range}"
        else:
            e = self.restitution
            ok = math.isfinite(e) and e <= 1 and (e > 0 if self.law in (GONTHIER, FLORES) else e >= 0)
            if not ok:
                return f"{where}.restitution", f"{self.law} takes e in {self.restitution_range}, got {e!r}"
        return None

    @property
    def restitution_range(self) -> str:
        return "(0, 1]" if self.law in (GONTHIER, FLORES) else "[0, 1]"

    @property
    def code(self) -> int:
        return LAWS[self.law][0]

    def row(self, impact_speed: float) -> np.ndarray:
        """The law at one impact speed v_i (m/s): (code, K, n, c or chi) with chi = factor / v_i."""
        d = self.damping if self.law == KELVIN_VOIGT else damping_factor(self.law, self.e) / impact_speed
        return np.array([float(self.code), float(self.stiffness), float(self.exponent), float(d)])

    def force(self, delta, rate, impact_speed):
        """F (N) at penetration delta (m) and its rate (m/s), numpy arrays or floats, for an
        impact at `impact_speed` v_i (m/s, a float or an array like delta: onset_speeds)."""
        delta = np.asarray(delta, dtype=float)
        rate = np.asarray(rate, dtype=float)
        p = np.where(delta > 0, delta, 0.0)
        k, n = float(self.stiffness), float(self.exponent)
        spring = k * p if n == 1.0 else k * p**n
        if self.law == KELVIN_VOIGT:
            f = spring + self.damping * rate
        elif self.law == HERTZ:
            f = spring
        else:
            with np.errstate(invalid="ignore"):  # v_i is NaN out of contact, where F is 0
                f = spring * (1.0 + damping_factor(self.law, self.e) / np.asarray(impact_speed, dtype=float) * rate)
        return np.where(delta > 0, np.maximum(f, 0.0), 0.0)

    def elastic_energy(self, delta):
        """J stored at penetration delta (m): K delta^(n+1) / (n + 1), the part of F that is K delta^n."""
        p = np.clip(np.asarray(delta, dtype=float), 0.0, None)
        return self.stiffness * p ** (self.exponent + 1.0) / (self.exponent + 1.0)

    def elastic_force(self, delta):
        p = np.clip(np.asarray(delta, dtype=float), 0.0, None)
        return self.stiffness * (p if self.exponent == 1.0 else p**self.exponent)

    @property
    def dissipates(self) -> bool:
        return (self.law in DISSIPATIVE and self.e < 1.0) or (self.law == KELVIN_VOIGT and self.damping > 0)

    @property
    def e(self) -> float:
        """The nominal restitution (1 for a law that takes none)."""
        return 1.0 if self.restitution is None else float(self.restitution)

    def describe(self) -> str:
        """One line: the law and its parameters."""
        if self.law == KELVIN_VOIGT:
            return f"kelvin-voigt, k {self.stiffness:.4g} N/m, c {self.damping:.4g} N s/m".replace(", c 0 N s/m", "")
        unit = "N/m" if self.exponent == 1.0 else f"N/m^{self.exponent:g}"
        tail = "" if self.law == HERTZ else f", e {self.restitution:g}"
        return f"{self.law}, K {self.stiffness:.4g} {unit}, n {self.exponent:g}{tail}"


def effective_restitution(law: ContactLaw, mass: float = 1.0) -> float:
    """The exact restitution of one mass (kg) meeting the contact at the impact speed the
    law's damping is set by (see the module docstring for the equations)."""
    from scipy.optimize import brentq

    if law.law == HERTZ:
        return 1.0
    if law.law == KELVIN_VOIGT:
        return _kelvin_voigt_restitution(law.stiffness, law.damping, mass)
    a = damping_factor(law.law, law.restitution)
    if a == 0.0:
        return 1.0
    target = a - math.log1p(a)

    def g(r):
        return r - math.log1p(r) - target
    if g(-1.0 + 1e-15) <= 0:  # the root is closer to -1 than doubles resolve there: r = -1
        return 1.0 / a
    return -brentq(g, -1.0 + 1e-15, -1e-300, xtol=1e-17, rtol=1e-15) / a


def _kelvin_voigt_restitution(k: float, c: float, m: float) -> float:
    """Schwager & Poeschel (2007) eqs. 19-21: the linear dashpot held at F >= 0 (the mass
    leaves where k delta + c delta' reaches zero, before delta does)."""
    w0 = math.sqrt(k / m)
    beta = c / (2.0 * m)
    if beta == 0.0:
        return 1.0
    if beta < w0 / math.sqrt(2.0):
        w = math.sqrt(w0 * w0 - beta * beta)
        return math.exp(-beta / w * (math.pi - math.atan(2 * beta * w / (w * w - beta * beta))))
    if beta < w0:
        w = math.sqrt(w0 * w0 - beta * beta)
        return math.exp(-beta / w * math.atan(2 * beta * w / (beta * beta - w * w)))
    if beta == w0:
        return math.exp(-2.0)
    big = math.sqrt(beta * beta - w0 * w0)
    return math.exp(-beta / big * math.log((beta + big) / (beta - big)))


def kelvin_voigt_damping(k: float, m: float, restitution: float) -> float:
    """c (N s/m) that gives a linear oscillator of k (N/m) and m (kg) restitution e when it is
    not held at F >= 0: zeta = -ln e / sqrt(pi^2 + ln^2 e), c = 2 zeta sqrt(k m)."""
    if restitution >= 1.0:
        return 0.0
    ln = math.log(restitution)
    return 2.0 * (-ln / math.sqrt(math.pi**2 + ln * ln)) * math.sqrt(k * m)


def closest_kelvin_voigt(law: ContactLaw, mass: float, speed: float) -> tuple[float, float]:
    """(k N/m, c N s/m) of the linear spring-damper closest to `law` for `mass` (kg) meeting
    it at `speed` (m/s): k the law's secant stiffness K d^(n-1) at the undamped peak
    penetration d (K d^(n+1) / (n+1) = m v^2 / 2), c the damping that gives the linear
    oscillator (k, mass) the law's effective restitution (kelvin_voigt_damping). What an
    engine whose contact is a linear spring-damper can come closest with."""
    if law.law == KELVIN_VOIGT:
        return law.stiffness, law.damping
    n = law.exponent
    d = ((n + 1.0) * 0.5 * mass * speed**2 / law.stiffness) ** (1.0 / (n + 1.0))
    k = law.stiffness * d ** (n - 1.0)
    return k, kelvin_voigt_damping(k, mass, effective_restitution(law, mass))
