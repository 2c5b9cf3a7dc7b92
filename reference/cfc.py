"""SAE J211-1 Appendix C channel frequency class (CFC) filter, with its recursion compiled.

The filter crashmetrics.signals.cfc_filter is, operation for operation (the same padding,
coefficients from math.tan and math.sqrt, the same recursion and start): a 2-pole
Butterworth low-pass run forward and then backward (a phaseless 4-pole response) over the
signal with an odd reflection of PAD_MS at each end. With sample interval T,

    wa = tan(pi CFC 2.0775 T),   d = 1 + sqrt(2) wa + wa^2,
    a0 = wa^2 / d,  a1 = 2 a0,  a2 = a0,  b1 = -2 (wa^2 - 1) / d,  b2 = (-1 + sqrt(2) wa - wa^2) / d,
    y_i = a0 x_i + a1 x_{i-1} + a2 x_{i-2} + b1 y_{i-1} + b2 y_{i-2},

started as if the signal had been constant at its first value. crashmetrics runs the
recursion as a Python loop (9 ms a 0.15 s history at 100 kHz), and every metric
computation filters four. tests/test_crash_test_metrics.py holds the two bit-equal.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

J211_FREQUENCY_FACTOR = 2.0775  # the design frequency is CFC x 2.0775 Hz
PAD_MS = 10.0  # odd-reflection padding at each end, ms (crashmetrics' default pad_ms)
UNIFORM_TOLERANCE = 1e-3  # largest step's departure from the mean step, relative (crashmetrics')


@njit(cache=True, nogil=True)  # nogil: callers may filter variants in threads (validation.fit)
def _pass(x: np.ndarray, a0: float, a1: float, a2: float, b1: float, b2: float) -> np.ndarray:
    y = np.empty_like(x)
    x1 = x2 = y1 = y2 = x[0]
    for i in range(x.shape[0]):
        yi = a0 * x[i] + a1 * x1 + a2 * x2 + b1 * y1 + b2 * y2
        y[i] = yi
        x2, x1 = x1, x[i]
        y2, y1 = y1, yi
    return y


def cfc_filter(t: np.ndarray, y: np.ndarray, cfc: float) -> np.ndarray:
    """y(t) filtered to channel frequency class `cfc` (same length and unit); ValueError, with
    crashmetrics' words, for fewer than three samples, values not finite, time not strictly
    increasing or not uniform, or a sampling rate too low for the class."""
    t, x = np.asarray(t, dtype=float), np.ascontiguousarray(y, dtype=float)
    if t.ndim != 1 or x.ndim != 1 or len(t) != len(x) or len(t) < 3:
        raise ValueError("time and signal must be 1D, of equal lengths and contain at least three samples.")
    if not (np.all(np.isfinite(t)) and np.all(np.isfinite(x))):
        raise ValueError("time and signal must contain only finite values.")
    if not (math.isfinite(cfc) and cfc > 0):
        raise ValueError("cfc must be positive and finite.")
    steps = np.diff(t)
    if np.any(steps <= 0):
        raise ValueError("Time values must be strictly increasing.")
    step = (t[-1] - t[0]) / (len(t) - 1)
    if np.max(np.abs(steps - step)) > UNIFORM_TOLERANCE * step:
        raise ValueError("CFC filtering needs uniformly sampled data. Use resample_uniform() first.")
    sample_rate = 1.0 / step
    half_angle = math.pi * cfc * J211_FREQUENCY_FACTOR * step
    if half_angle >= math.pi / 2:
        raise ValueError(f"Sample rate {sample_rate:.6g} Hz is too low for CFC {cfc:g}. "
                         f"It must exceed {2 * cfc * J211_FREQUENCY_FACTOR:.6g} Hz.")
    wa = math.tan(half_angle)
    denominator = 1.0 + math.sqrt(2.0) * wa + wa**2
    a0 = wa**2 / denominator
    a1, a2 = 2.0 * a0, a0
    b1 = -2.0 * (wa**2 - 1.0) / denominator
    b2 = (-1.0 + math.sqrt(2.0) * wa - wa**2) / denominator
    pad = min(len(x) - 1, int(round(PAD_MS * 1.0e-3 * sample_rate)))
    padded = np.concatenate((2.0 * x[0] - x[pad:0:-1], x, 2.0 * x[-1] - x[-2:-pad - 2:-1])) if pad > 0 else x
    forward = _pass(padded, a0, a1, a2, b1, b2)
    backward = _pass(np.ascontiguousarray(forward[::-1]), a0, a1, a2, b1, b2)[::-1]
    return backward[pad:-pad] if pad > 0 else backward
