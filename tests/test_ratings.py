"""crashval's ISO/TS 18571 (comparisons.verify.iso18571: the time shift and the DTW compiled)
against TU Graz's objective_rating_metrics, the oracle, on 24 pairs of histories."""

import numpy as np
import pytest
from conftest import trajectory
from objective_rating_metrics.rating import ISO18571

from crashval.comparisons.verify import ratings
from crashval.comparisons.verify.iso18571 import Rating

DT = 1.0 / ratings.RATE_HZ
T = np.arange(1500) * DT  # 0.15 s at 10 kHz, the seed's window


def pulse(t, start=0.01, width=0.06, peak=1.0):
    s = np.clip((t - start) / width, 0, 1)
    return peak * np.sin(np.pi * s) ** 2


rng = np.random.default_rng(18571)
SYNTHETIC = {
    "identical": (pulse(T), pulse(T)),
    "scaled 0.9": (pulse(T), 0.9 * pulse(T)),
    "scaled 1.3": (pulse(T), 1.3 * pulse(T)),
    "shifted 2 ms": (pulse(T), pulse(T, start=0.012)),
    "shifted -5 ms": (pulse(T), pulse(T, start=0.005)),
    "shifted 40 ms (beyond the limit)": (pulse(T), pulse(T, start=0.05)),
    "wider": (pulse(T), pulse(T, width=0.08)),
    "noisy 1 %": (pulse(T), pulse(T) + 0.01 * rng.standard_normal(T.size)),
    "noisy 10 %": (pulse(T), pulse(T) + 0.1 * rng.standard_normal(T.size)),
    "two peaks": (pulse(T) + pulse(T, 0.07, 0.04, 0.6), pulse(T, 0.011) + pulse(T, 0.072, 0.04, 0.5)),
    "offset": (pulse(T), pulse(T) + 0.05),
    "negative": (-pulse(T), -1.1 * pulse(T, start=0.013)),
    "ramp against pulse": (T / T[-1], pulse(T)),
    "square-ish": (np.clip(3 * pulse(T), 0, 1), pulse(T)),
    "decaying oscillation": (np.exp(-20 * T) * np.sin(200 * T), np.exp(-22 * T) * np.sin(205 * T)),
    "short, 300 samples": (pulse(T[:300], 0.005, 0.02), pulse(T[:300], 0.006, 0.02)),
    "flat reference": (np.zeros(T.size), pulse(T)),  # a ZeroDivisionError once, where np.corrcoef gives NaN
    "flat comparison": (pulse(T), np.zeros(T.size)),
}
ENGINE_PAIRS = [("seed", "pybullet", "wall_force"), ("seed", "pybullet", "rear_velocity"),
                ("seed", "exudyn:expliciteuler", "wall_force"), ("seed-plastic", "pybullet", "wall_force"),
                ("seed-front", "exudyn", "front_displacement"), ("kamal-like", "pybullet", "rear_velocity"),
                ("seed-occupant", "exudyn:rk44", "wall_force"), ("seed-claims", "pybullet", "rear_velocity")]
SUB_RATINGS = ("corridor_rating", "phase_rating", "magnitude_rating", "slope_rating", "overall_rating")


def _pairs():
    yield from ((name, a, b) for name, (a, b) in SYNTHETIC.items())
    for scenario, run, history in ENGINE_PAIRS:
        ref, other = ratings.resampled(trajectory(scenario, "reference")), ratings.resampled(trajectory(scenario, run))
        n = min(len(ref["t"]), len(other["t"]))
        yield f"{scenario} {run} {history}", ref[history][:n], other[history][:n]


PAIRS = list(_pairs())


def test_there_are_at_least_20_pairs():
    assert len(PAIRS) >= 20


# The library's first rating takes some 9 s (and its import 2.4 s), whichever test makes it:
# the tests against it are slow as a set (make check leaves them to make test).
AGAINST_THE_LIBRARY = pytest.mark.slow


@AGAINST_THE_LIBRARY
@pytest.mark.parametrize("name, reference, comparison", PAIRS, ids=[p[0] for p in PAIRS])
def test_every_sub_rating_equals_the_library_to_1e6(name, reference, comparison):
    t = np.arange(len(reference)) * DT
    args = (np.column_stack([t, reference]), np.column_stack([t, comparison]))
    with np.errstate(invalid="ignore", divide="ignore"):
        oracle, ours = ISO18571(*args, dt=DT), Rating(*args, dt=DT)
        assert ours._n_eps == oracle._n_eps
        assert ours._rho_e == pytest.approx(oracle._rho_e, abs=1e-12, nan_ok=True)
        for sub in SUB_RATINGS:
            a, b = getattr(oracle, sub)(ndigits=-1), getattr(ours, sub)(ndigits=-1)
            assert (np.isnan(a) and np.isnan(b)) or abs(a - b) <= 1e-6, (sub, a, b)


@AGAINST_THE_LIBRARY
def test_a_constant_other_than_zero_has_no_correlation_where_the_library_finds_one_in_rounding():
    # np.corrcoef of 0.3 everywhere against a pulse: the mean of 0.3 is not exact, so the
    # "correlation" is rounding, and the library shifts the curve by it: by as many samples as
    # the rounding happens to favour (208 on one machine, 233 on another).
    # The standard's correlation of a constant is undefined: crashval's is NaN, no shift.
    reference, comparison = np.column_stack([T, pulse(T)]), np.column_stack([T, np.full(T.size, 0.3)])
    with np.errstate(invalid="ignore", divide="ignore"):
        oracle, ours = ISO18571(reference, comparison, dt=DT), Rating(reference, comparison, dt=DT)
    assert oracle._n_eps != 0 and ours._n_eps == 0 and np.isnan(ours._rho_e)
