"""ISO/TS 18571 with its two slow steps compiled (numba, cache=True), the rest TU Graz's.

objective_rating_metrics (TU Graz's implementation) is the oracle, and its class does
everything but these two steps:
- the time shift: the comparison is shifted left and right by up to (1 - 0.8) N samples,
  and the shift with the largest Pearson correlation wins. A shift must be strictly larger
  to win, and left is tried before right at each shift;
- the magnitude's warping: a DTW of the shifted curves with squared differences as the
  cost, steps (1, 0), (0, 1) and (1, 1) of weight 1, and a Sakoe-Chiba band
  |i - j| <= ceil(0.1 N) - 1. The path is backtracked from the end, taking the first
  smallest of D(i-1, j), D(i, j-1), D(i-1, j-1).

The library does these with np.corrcoef per shift and with dtwalign, whose numba code is
compiled anew in every process and whose cost matrix is the full N x N. Here both are
compiled once, into numba's cache, and the DTW fills only the band
(benchmarks/bench_ratings.py times the two). tests/test_ratings.py holds them equal to
the library on every sub-rating.
"""

from __future__ import annotations

import numpy as np
from numba import njit
from objective_rating_metrics.rating import ISO18571


@njit(cache=True, error_model="numpy")  # 0/0 is NaN, as np.corrcoef gives, not an exception
def _pearson(a: np.ndarray, b: np.ndarray) -> float:
    """np.corrcoef(a, b)[0, 1]: centred sums, each variance's root taken apart, clipped;
    NaN where either is constant. (np.corrcoef gives a constant other than 0 a correlation
    made of rounding: its mean is not exact. The standard's correlation is undefined there.)"""
    n = a.shape[0]
    if a.min() == a.max() or b.min() == b.max():
        return np.nan
    ma, mb = a.mean(), b.mean()
    sab = saa = sbb = 0.0
    for k in range(n):
        da, db = a[k] - ma, b[k] - mb
        sab += da * db
        saa += da * da
        sbb += db * db
    r = (sab / (n - 1)) / np.sqrt(saa / (n - 1)) / np.sqrt(sbb / (n - 1))
    if r > 1.0:
        return 1.0
    if r < -1.0:
        return -1.0
    return r


@njit(cache=True)
def best_shift(reference: np.ndarray, comparison: np.ndarray, window: int) -> tuple[int, int, float]:
    """(shift in samples, side: 0 none, 1 comparison shifted left, -1 right, the correlation)."""
    best, shift, side = _pearson(reference, comparison), 0, 0
    for idx in range(1, window):
        left = _pearson(reference[:-idx], comparison[idx:])
        if left > best:
            best, shift, side = left, idx, 1
        right = _pearson(reference[idx:], comparison[:-idx])
        if right > best:
            best, shift, side = right, idx, -1
    return shift, side, best


@njit(cache=True)
def dtw_path(x: np.ndarray, y: np.ndarray, band: int) -> np.ndarray:
    """The warping path (k x 2 indices, from (0, 0) to the ends) of x against y."""
    n, m = x.shape[0], y.shape[0]
    D = np.full((n, m), np.inf)
    for i in range(n):
        for j in range(max(0, i - band), min(m, i + band + 1)):
            cost = (x[i] - y[j]) ** 2
            if i == 0 and j == 0:
                D[i, j] = cost
                continue
            best = np.inf
            if i > 0:
                best = D[i - 1, j]
            if j > 0 and D[i, j - 1] < best:
                best = D[i, j - 1]
            if i > 0 and j > 0 and D[i - 1, j - 1] < best:
                best = D[i - 1, j - 1]
            if best != np.inf:
                D[i, j] = best + cost
    path = np.empty((n + m, 2), dtype=np.int64)
    i, j, k = n - 1, m - 1, 0
    path[0, 0], path[0, 1] = i, j
    while not (i == 0 and j == 0):
        up = D[i - 1, j] if i > 0 else np.inf
        left = D[i, j - 1] if j > 0 else np.inf
        diagonal = D[i - 1, j - 1] if i > 0 and j > 0 else np.inf
        if up == np.inf and left == np.inf and diagonal == np.inf:
            break
        if up <= left and up <= diagonal:  # the first smallest, in the library's order
            i -= 1
        elif left <= diagonal:
            j -= 1
        else:
            i, j = i - 1, j - 1
        k += 1
        path[k, 0], path[k, 1] = i, j
    return path[: k + 1][::-1]


class Rating(ISO18571):
    """ISO18571 with the time shift and the DTW compiled; the same arguments and methods."""

    def _get_shifted_curve_and_pr(self):
        reference, comparison = self.reference_curve, self.comparison_curve
        window = int(np.floor(len(comparison[:, 1]) * self._max_shift) + 1)
        shift, side, rho = best_shift(np.ascontiguousarray(reference[:, 1], dtype=np.float64),
                                      np.ascontiguousarray(comparison[:, 1], dtype=np.float64), window)
        if side == 1:
            return comparison[shift:].copy(), reference[:-shift].copy(), shift, rho
        if side == -1:
            return comparison[:-shift].copy(), reference[shift:].copy(), shift, rho
        return comparison.copy(), reference.copy(), 0, rho

    @staticmethod
    def _compute_magnitude(x, y, window_size):
        band = int(np.ceil(window_size * x.shape[0])) - 1
        path = dtw_path(np.ascontiguousarray(x, dtype=np.float64), np.ascontiguousarray(y, dtype=np.float64), band)
        return x[path[:, 0]], y[path[:, 1]]

    def magnitude_rating(self, ndigits: int = 3):
        # The library's own lines, but for the call: it names ISO18571._compute_magnitude.
        cae_ts_w, t_ts_w = self._compute_magnitude(self._cae_ts[:, 1], self._t_ts[:, 1], window_size=0.1)
        e_mag = np.linalg.norm(cae_ts_w - t_ts_w, ord=1) / np.linalg.norm(t_ts_w, ord=1)
        if e_mag == 0:
            score = 1
        elif e_mag > self._eps_m:
            score = 0
        else:
            score = ((self._eps_m - e_mag) / self._eps_m) ** self._k_m
        return score if ndigits < 0 else round(score, ndigits=ndigits)
