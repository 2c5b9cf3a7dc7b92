"""Filtered decelerations (SAE J211 CFC) and the Occupant Load Criterion."""

import dataclasses

import numpy as np
import pytest
from conftest import metrics, model, trajectory
from crashmetrics.signals import cfc_filter

from crashval import reference


def test_filtered_peaks_lie_below_the_raw_peak_and_cfc180_nearer_it():
    got = metrics("seed", "reference")
    for where, raw in (("front", got["peak_front_deceleration_g"]),
                       ("rear", max(trajectory("seed", "reference").a[:, -1]) / reference.STANDARD_GRAVITY)):
        cfc60, cfc180 = got[f"peak_{where}_deceleration_cfc60_g"], got[f"peak_{where}_deceleration_cfc180_g"]
        assert cfc60 <= cfc180 <= raw * (1 + 1e-6)
    # The front mass rings on the wall spring at sqrt(k_w/m)/2pi = 37 Hz, inside CFC 60's
    # passband (~100 Hz): the filter takes ~1 %, not more.
    assert got["peak_front_deceleration_cfc60_g"] / got["peak_front_deceleration_g"] == pytest.approx(0.99, abs=0.01)


def test_olc_is_not_defined_when_the_record_ends_mid_crash_or_the_rear_starts_at_rest():
    m, traj = model("seed"), trajectory("seed", "reference")
    values, notes = reference.compute_with_notes(m, traj)
    assert values["olc_rear_g"] is None and "free-flight" in notes["olc_rear_g"]
    front_values, front_notes = reference.compute_with_notes(model("seed-front"), trajectory("seed-front", "reference"))
    assert front_values["olc_rear_g"] is None and "starts at" in front_notes["olc_rear_g"]


def test_olc_of_a_long_enough_record():
    # 0.6 s: the virtual occupant completes its 65 mm free flight and 235 mm restraint. A
    # uniform deceleration from 12 m/s over ~0.3 m of occupant travel is of order
    # v^2 / (2 x 0.3 m) / g = 24 g; the seed's soft car loads it more (measured 64.5 g).
    m = dataclasses.replace(model("seed"), duration=0.6)
    olc = reference.compute(m, reference.solve(m))["olc_rear_g"]
    assert 20 < olc < 100


def test_filtered_peaks_not_defined_at_a_coarse_step():
    m = dataclasses.replace(model("seed"), step=0.004)  # 250 Hz: above CFC 60's 249.3 Hz, below CFC 180's 748 Hz
    values, notes = reference.compute_with_notes(m, reference.solve(m))
    assert values["peak_rear_deceleration_cfc180_g"] is None and "too low for CFC 180" in notes["peak_rear_deceleration_cfc180_g"]
    assert values["peak_rear_deceleration_cfc60_g"] is not None


@pytest.mark.parametrize("preset", ["seed", "seed-plastic", "seed-occupant", "kamal-like"])
def test_the_compiled_filter_is_crashmetrics_bit_for_bit(preset):
    # reference.cfc runs crashmetrics' operations in the same order, so every pinned CFC
    # metric is unchanged: equal to the bit on every mass, class and sampling, and its
    # refusals in crashmetrics' words.
    from crashval.reference.cfc import cfc_filter as compiled

    traj = trajectory(preset, "reference")
    for j in range(traj.a.shape[1]):
        for cfc in (60, 180, 600, 1000):
            assert np.array_equal(compiled(traj.t, traj.a[:, j], cfc), cfc_filter(traj.t, traj.a[:, j], cfc))
    rng = np.random.default_rng(0)
    for _ in range(50):
        n, step, cfc = int(rng.integers(3, 2000)), 10 ** rng.uniform(-6, -3), float(rng.choice([60, 180, 600, 1000]))
        t, y = np.arange(n) * step, rng.normal(size=n).cumsum()
        try:
            theirs = cfc_filter(t, y, cfc)
        except ValueError as exc:
            with pytest.raises(ValueError, match="too low for CFC"):
                compiled(t, y, cfc)
            assert "too low for CFC" in str(exc)
            continue
        assert np.array_equal(compiled(t, y, cfc), theirs)
