"""A crash test's channels processed as the field processes them, and the same processing of
a model's histories, so that test and model meet as one type (Histories) and one set of
measures.

- Filtering: SAE J211-1 CFC (reference.cfc: crashmetrics.signals.cfc_filter compiled) over
  the whole record, the pre-contact samples included, then cut at time zero (first
  contact). CFC 60 for the structure's pulses and the barrier force (J211 and the ISO/TS
  18571 practice for vehicle-level comparison).
- The compartment pulse: the mean of the left and right rear-seat crossmember X
  accelerometers (their spread beside it: the test's own scatter).
- Velocity and dynamic crush: the pulse integrated from first contact at the closing speed
  (crashmetrics.energy.integrate_acceleration, trapezoids): the compartment's travel after
  contact is the car's dynamic crush against a rigid barrier (Huang, Vehicle Crash
  Mechanics, 2002, ch. 2). Raw pulse: integration is itself the low-pass.
- The barrier force: the sum of the load-cell Fx channels.
- The force-crush characteristic: barrier force (CFC 60, compression > 0) against dynamic
  crush, as Kamal (SAE 700414) and Huang derive a car's crush springs from a test.
- OLC: crashmetrics.pulse.olc of the raw pulse.

Units: s, g (acceleration, on NHTSA's X: negative while the car decelerates), N (force on
the car, NHTSA X: negative), m/s, m.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from crashval.reference import ModelError
from crashval.reference.cfc import cfc_filter

from .testdata import STANDARD_GRAVITY, Channel, CrashTest

RATE_HZ = 10_000.0  # the histories' common sampling (NHTSA's, and ratings')
WINDOW_S = 0.15  # the window compared: the structural event and the rebound's start
CFC_STRUCTURE = 60
CROSSMEMBER = ("FLLR", "FLRR")  # floor, left / right rear: the rear-seat crossmember


def cfc(t: np.ndarray, y: np.ndarray, cfc_class: float) -> np.ndarray:
    """SAE J211-1 Appendix C CFC filter of y(t), uniformly sampled: reference.cfc, the filter
    crashmetrics.signals.cfc_filter is with its recursion compiled (a fit filters thousands of
    histories); ModelError naming CFC where it refuses the signal."""
    try:
        return cfc_filter(t, y, cfc_class)
    except ValueError as exc:
        raise ModelError("CFC", str(exc)) from None


@dataclass(frozen=True)
class Histories:
    """What a test and a model are compared on, sampled at RATE_HZ from first contact (t = 0)
    to the window's end: the compartment pulse (g, NHTSA X, raw), its left and right parts
    where the test has two (else None), the barrier force on the car (N, NHTSA X), the engine
    and the occupant chest X accelerations (g) where recorded or modelled; mass kg, speed m/s.
    Filtered versions are made from `raw_t` / `raw_*` (the record from before contact, so
    the filter starts settled)."""

    t: np.ndarray
    pulse_g: np.ndarray
    mass_kg: float
    speed_mps: float
    left_g: np.ndarray | None = None
    right_g: np.ndarray | None = None
    barrier_n: np.ndarray | None = None
    engine_g: np.ndarray | None = None
    chest_g: np.ndarray | None = None
    filtered: dict | None = None

    def cfc60(self, name: str) -> np.ndarray | None:
        """The history `name` (pulse_g, barrier_n, ...) after CFC 60, on `t`."""
        return (self.filtered or {}).get(name)


def _window(t: np.ndarray, y: np.ndarray, end: float) -> tuple[np.ndarray, np.ndarray]:
    """(t, y) resampled at RATE_HZ from 0 to `end` (s); the record must reach `end`."""
    grid = np.arange(0.0, end + 0.5 / RATE_HZ, 1.0 / RATE_HZ)
    return grid, np.interp(grid, t, y)


def histories(t: np.ndarray, series: dict[str, np.ndarray | None], mass_kg: float, speed_mps: float,
              end: float = WINDOW_S) -> Histories:
    """Histories from raw series on the time base `t` (s, contact at 0; earlier samples
    welcome): each filtered with CFC 60 over the whole record, then both raw and filtered
    cut to 0..end at RATE_HZ."""
    if t[-1] < end - 0.5 / RATE_HZ or t[0] > 0.5 / RATE_HZ:
        raise ModelError("TEST", f"the record runs {t[0]:g} to {t[-1]:g} s; the comparison needs 0 to {end:g} s")
    raw, filtered = {}, {}
    grid = None
    for name, y in series.items():
        if y is None:
            raw[name] = None
            continue
        if not np.all(np.isfinite(y)):
            raise ModelError(name, "not finite: the run diverged or the record is damaged")
        grid, raw[name] = _window(t, y, end)
        filtered[name] = _window(t, cfc(t, y, CFC_STRUCTURE), end)[1]
    return Histories(t=grid, mass_kg=mass_kg, speed_mps=speed_mps, filtered=filtered, **raw)


def _one_grid(channels: list[Channel], what: str) -> np.ndarray:
    t = channels[0].t
    for c in channels[1:]:
        if c.t.shape != t.shape or np.max(np.abs(c.t - t)) > 1e-9:
            raise ModelError("TEST", f"{what}: channel {c.number} is sampled on another time base than {channels[0].number}")
    return t


def _needed(found: list[Channel], what: str, test: CrashTest) -> list[Channel]:
    if not found:
        raise ModelError("TEST", f"{test.name}: no {what} channel (missing from the files read)")
    return found


def pulse_channels(test: CrashTest) -> list[Channel]:
    """The channels whose mean is the compartment pulse: the crossmember X accelerometers
    as measured (status P), or a CSV's pulse."""
    pair = [c for c in test.find(attachment=CROSSMEMBER, status="P", vehicle=1) if c.axis.startswith("X")]
    return pair or _needed(test.find(attachment="PULSE"), "crossmember X or pulse", test)


def test_histories(test: CrashTest, end: float = WINDOW_S) -> Histories:
    """The test's Histories: the crossmember pair's mean (or a CSV's pulse), the barrier
    sum, the engine (top) and driver chest X where recorded with data as measured."""
    test.require("the compartment pulse", vehicle=1, attachment=CROSSMEMBER, axis="X", status="P")
    test.require("the barrier force", vehicle=0, axis="X", unit="N")
    pair = pulse_channels(test)
    t = _one_grid(pair, "the compartment pulse")
    pulse = np.mean([c.values for c in pair], axis=0)
    left = next((c for c in pair if c.attachment == "FLLR"), None)
    right = next((c for c in pair if c.attachment == "FLRR"), None)
    cells = [c for c in test.find(vehicle=0, unit="N") if c.axis.startswith("X")]
    engine = [c for c in test.find(attachment="ENGN", status="P", vehicle=1) if c.axis.startswith("X")
              and c.data_status == "AM"]
    chest = [c for c in test.find(attachment="CHST", location="01", status="P") if c.axis.startswith("X")]

    def on_pulse_grid(found: list[Channel]) -> np.ndarray | None:
        if not found:
            return None
        y = np.sum([c.values for c in found], axis=0) if found is cells else found[0].values
        return np.interp(t, found[0].t, y) if found[0].t.shape != t.shape or np.any(found[0].t != t) else y

    if cells:
        _one_grid(cells, "the barrier load cells")
    series = {"pulse_g": pulse, "left_g": left.values if left and right else None,
              "right_g": right.values if left and right else None, "barrier_n": on_pulse_grid(cells),
              "engine_g": on_pulse_grid(engine), "chest_g": on_pulse_grid(chest)}
    return histories(t, series, test.mass_kg, test.speed_mps, end)


def kinematics(h: Histories, a_g: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(velocity m/s, displacement m) of the compartment from first contact, forward
    (NHTSA X), integrating `a_g` (default: the pulse) from the closing speed."""
    from crashmetrics.energy import integrate_acceleration

    a = h.pulse_g if a_g is None else a_g
    return integrate_acceleration(h.t, a * STANDARD_GRAVITY, v0=h.speed_mps)


def measures(h: Histories) -> dict[str, float | None]:
    """The numbers a test and a model are compared on (MEASURES: name -> unit, meaning)."""
    from crashmetrics.pulse import olc

    v, x = kinematics(h)
    i_crush = int(np.argmax(x))
    pulse60 = h.cfc60("pulse_g")
    i_peak = int(np.argmin(pulse60))
    out: dict[str, float | None] = {
        "delta_v_kmh": 3.6 * float(h.speed_mps - np.min(v)),
        "max_dynamic_crush_mm": 1e3 * float(x[i_crush]),
        "max_dynamic_crush_time_ms": 1e3 * float(h.t[i_crush]),
        "restitution": float(max(0.0, -np.min(v)) / h.speed_mps),
        "pulse_cfc60_peak_g": float(-pulse60[i_peak]),
        "pulse_cfc60_peak_time_ms": 1e3 * float(h.t[i_peak]),
    }
    try:
        out["olc_g"] = float(olc(h.t, h.pulse_g * STANDARD_GRAVITY, h.speed_mps, gravity=STANDARD_GRAVITY).value)
    except ValueError:  # the virtual occupant does not finish its free flight in the window: no OLC
        out["olc_g"] = None
    if h.barrier_n is not None:
        force60 = -h.cfc60("barrier_n")  # the force on the barrier, compression > 0
        j = int(np.argmax(force60))
        from crashmetrics.energy import absorbed_energy

        end = i_crush + 1  # the loading branch: barrier force over dynamic crush up to its maximum
        out |= {"peak_barrier_force_kN": 1e-3 * float(force60[j]), "peak_barrier_force_time_ms": 1e3 * float(h.t[j]),
                "barrier_impulse_Ns": float(np.trapezoid(-h.barrier_n, h.t)),
                "energy_absorbed_kJ": 1e-3 * float(absorbed_energy(x[:end], force60[:end])[-1])}
    return out


MEASURES = {
    "peak_barrier_force_kN": ("kN", "peak barrier force, CFC 60"),
    "peak_barrier_force_time_ms": ("ms", "its time"),
    "barrier_impulse_Ns": ("N s", "barrier impulse, raw, over the window"),
    "energy_absorbed_kJ": ("kJ", "the area under the force-crush characteristic up to maximum crush (crashmetrics): "
                                 "the kinetic energy for a car that crushes as one spring, more where parts of it "
                                 "stop before the compartment (test 10146: 248 kJ of its 216 kJ)"),
    "delta_v_kmh": ("km/h", "velocity change, impact plus rebound (the raw pulse integrated)"),
    "max_dynamic_crush_mm": ("mm", "maximum dynamic crush (the pulse integrated twice)"),
    "max_dynamic_crush_time_ms": ("ms", "its time"),
    "restitution": ("", "rebound speed / closing speed"),
    "olc_g": ("g", "occupant load criterion (crashmetrics)"),
    "pulse_cfc60_peak_g": ("g", "peak compartment deceleration, CFC 60"),
    "pulse_cfc60_peak_time_ms": ("ms", "its time"),
}


def force_crush(h: Histories) -> tuple[np.ndarray, np.ndarray]:
    """(dynamic crush m, barrier force N, compression > 0, CFC 60) up to maximum crush: the
    loading branch of the car's force-crush characteristic."""
    if h.barrier_n is None:
        raise ModelError("TEST", "no barrier force: a force-crush curve needs the load cells")
    _, x = kinematics(h)
    end = int(np.argmax(x)) + 1
    return x[:end], -h.cfc60("barrier_n")[:end]


def side_measures(h: Histories) -> dict[str, dict[str, float | None]] | None:
    """measures() of the left and the right pulse alone (the test's own scatter), or None."""
    if h.left_g is None:
        return None
    out = {}
    for side in ("left_g", "right_g"):
        one = Histories(t=h.t, pulse_g=getattr(h, side), mass_kg=h.mass_kg, speed_mps=h.speed_mps,
                        filtered={"pulse_g": h.cfc60(side)})
        out[side[:-2]] = measures(one)
    return out
