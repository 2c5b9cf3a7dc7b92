"""ISO/TS 18571 objective rating of a comparison curve against a reference curve, compiled
where it is slow (numba, cache=True).

The four sub-ratings and their weights, with the standard's parameters (the defaults of
TU Graz's objective_rating_metrics, the oracle tests/test_ratings.py holds this to 1e-6
on every sub-rating):
- corridor Z: the share of samples inside a corridor around the reference, 1 within
  a_0 max|ref| (a_0 = 0.05), 0 beyond b_0 max|ref| (b_0 = 0.5), ((b - d) / (b - a))^k_z
  between (k_z = 2); weight 0.4;
- phase E_P: the comparison is shifted left and right by up to (1 - 0.8) N samples, and
  the shift with the largest Pearson correlation wins (a shift must be strictly larger to
  win, left is tried before right at each shift); E_P = ((eps N - |shift|) / (eps N))^k_p
  (eps = 0.2, k_p = 1); weight 0.2;
- magnitude E_M: a DTW of the shifted curves (squared differences as the cost, steps
  (1, 0), (0, 1) and (1, 1) of weight 1, a Sakoe-Chiba band |i - j| <= ceil(0.1 N) - 1,
  the path backtracked from the end taking the first smallest of D(i-1, j), D(i, j-1),
  D(i-1, j-1)); e = |warped cae - warped ref|_1 / |warped ref|_1,
  E_M = ((eps_m - e) / eps_m)^k_m (eps_m = 0.5, k_m = 1), 0 beyond eps_m; weight 0.2;
- slope E_S: central differences of the shifted curves, smoothed by a 9-sample moving
  average (1, 3, 5, 7 samples at the ends); e = |d cae - d ref|_1 / |d ref|_1,
  E_S = (e_s - e) / e_s (e_s = 2), 0 beyond; weight 0.2.
Each sub-rating and the overall one are rounded to 3 digits, as the library gives them.

Written here rather than called: the library's import alone takes over a second (dtwalign
brings seaborn and pandas), and its DTW is compiled anew in every process over the full
N x N cost matrix. Here the shift and the DTW are compiled once, into numba's cache, and
the DTW fills only the band (benchmarks/bench_ratings.py times the two).
"""

from __future__ import annotations

from functools import cached_property
from typing import Any

import numpy as np
from numba import njit


@njit(cache=True, error_model="numpy")  # 0/0 is NaN, as np.corrcoef gives, not an exception
def _pearson(a: np.ndarray, b: np.ndarray, constant: bool) -> float:
    """np.corrcoef(a, b)[0, 1]: centred sums, each variance's root taken apart, clipped;
    NaN where either is constant (`constant`, found by the caller). (np.corrcoef gives a
    constant other than 0 a correlation made of rounding: its mean is not exact. The
    standard's correlation is undefined there.) The means are sequential sums, as numba's
    mean is, in one pass for both."""
    n = a.shape[0]
    if constant:
        return np.nan
    sa = sb = 0.0
    for k in range(n):
        sa += a[k]
        sb += b[k]
    ma, mb = sa / n, sb / n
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
def _flat_ends(a: np.ndarray) -> tuple[int, int]:
    """(length of the longest constant prefix, of the longest constant suffix) of a."""
    n, head, tail = a.shape[0], 1, 1
    while head < n and a[head] == a[0]:
        head += 1
    while tail < n and a[n - 1 - tail] == a[n - 1]:
        tail += 1
    return head, tail


@njit(cache=True)
def best_shift(reference: np.ndarray, comparison: np.ndarray, window: int) -> tuple[int, int, float]:
    """(shift in samples, side: 0 none, 1 comparison shifted left, -1 right, the correlation).
    Every window is a prefix or a suffix of its curve, so which are constant follows from
    the curves' constant ends, found once."""
    n = reference.shape[0]
    ref_head, ref_tail = _flat_ends(reference)
    cmp_head, cmp_tail = _flat_ends(comparison)
    best, shift, side = _pearson(reference, comparison, ref_head >= n or cmp_head >= n), 0, 0
    for idx in range(1, window):
        length = n - idx
        left = _pearson(reference[:-idx], comparison[idx:], ref_head >= length or cmp_tail >= length)
        if left > best:
            best, shift, side = left, idx, 1
        right = _pearson(reference[idx:], comparison[:-idx], ref_tail >= length or cmp_head >= length)
        if right > best:
            best, shift, side = right, idx, -1
    return shift, side, best


@njit(cache=True)
def dtw_path(x: np.ndarray, y: np.ndarray, band: int) -> np.ndarray:
    """The warping path (k x 2 indices, from (0, 0) to the ends) of x against y. The
    accumulated cost D(i, j) is kept for the band alone, at P[i + 1, j - i + band + 1], in
    a border of inf that stands for every cell outside the matrix or the band: no bounds
    to test in the loop (the full n x m matrix was 18 MB to fill for 1500 samples)."""
    n, m = x.shape[0], y.shape[0]
    P = np.full((n + 1, 2 * band + 3), np.inf)
    for i in range(n):
        for j in range(max(0, i - band), min(m, i + band + 1)):
            k = j - i + band + 1
            cost = (x[i] - y[j]) ** 2
            if i == 0 and j == 0:
                P[1, k] = cost
                continue
            best = P[i, k + 1]  # D(i - 1, j)
            if P[i + 1, k - 1] < best:  # D(i, j - 1)
                best = P[i + 1, k - 1]
            if P[i, k] < best:  # D(i - 1, j - 1)
                best = P[i, k]
            if best != np.inf:
                P[i + 1, k] = best + cost
    path = np.empty((n + m, 2), dtype=np.int64)
    i, j, c = n - 1, m - 1, 0
    path[0, 0], path[0, 1] = i, j
    while not (i == 0 and j == 0):
        k = j - i + band + 1
        up, left, diagonal = P[i, k + 1], P[i + 1, k - 1], P[i, k]
        if up == np.inf and left == np.inf and diagonal == np.inf:
            break
        if up <= left and up <= diagonal:  # the first smallest, in the library's order
            i -= 1
        elif left <= diagonal:
            j -= 1
        else:
            i, j = i - 1, j - 1
        c += 1
        path[c, 0], path[c, 1] = i, j
    return path[: c + 1][::-1]


class Rating:
    """The ISO/TS 18571 rating of `comparison` against `reference`, both (N, 2) arrays of
    (time s, value) sampled at 1 / dt (10 kHz); the methods of objective_rating_metrics'
    ISO18571, with its parameters fixed at the standard's values."""

    A_0, B_0, K_Z, K_P, K_M, EPS_M, E_S, INIT_MIN = 0.05, 0.5, 2, 1, 1, 0.5, 2.0, 0.8
    WEIGHTS = (0.4, 0.2, 0.2, 0.2)  # corridor, phase, magnitude, slope

    def __init__(self, reference_curve: np.ndarray, comparison_curve: np.ndarray, dt: float = 1e-4):
        if reference_curve.shape != comparison_curve.shape:
            raise ValueError(f"ISO 18571: the curves' shapes differ: {reference_curve.shape}, {comparison_curve.shape}")
        self.reference_curve, self.comparison_curve, self.dt = reference_curve, comparison_curve, dt
        self._max_shift = round(1.0 - self.INIT_MIN, 2)
        self._cae_ts, self._t_ts, self._n_eps, self._rho_e = self._shifted()

    def _shifted(self):
        """(shifted comparison, shifted reference, |shift| in samples, its correlation)."""
        reference, comparison = self.reference_curve, self.comparison_curve
        window = int(np.floor(len(comparison[:, 1]) * self._max_shift) + 1)
        shift, side, rho = best_shift(np.ascontiguousarray(reference[:, 1], dtype=np.float64),
                                      np.ascontiguousarray(comparison[:, 1], dtype=np.float64), window)
        if side == 1:
            return comparison[shift:].copy(), reference[:-shift].copy(), shift, rho
        if side == -1:
            return comparison[:-shift].copy(), reference[shift:].copy(), shift, rho
        return comparison.copy(), reference.copy(), 0, rho

    def corridor_rating(self, ndigits: int = 3) -> float:
        return _rounded(self._corridor, ndigits)

    def phase_rating(self, ndigits: int = 3) -> float:
        return _rounded(self._phase, ndigits)

    def magnitude_rating(self, ndigits: int = 3) -> float:
        return _rounded(self._magnitude, ndigits)

    def slope_rating(self, ndigits: int = 3) -> float:
        return _rounded(self._slope, ndigits)

    @cached_property  # unrounded, computed once: the overall rating uses all four
    def _corridor(self) -> float:
        t_norm = np.max(np.abs(self.reference_curve[:, 1]))
        inner, outer = self.A_0 * t_norm, self.B_0 * t_norm
        diff = np.abs(self.reference_curve[:, 1] - self.comparison_curve[:, 1])
        with np.errstate(over="ignore"):  # a sample far outside: its inf is set to 0 below
            c = ((outer - diff) / (outer - inner)) ** self.K_Z
        c[diff < inner] = 1
        c[diff > outer] = 0
        return sum(c) / len(diff)

    @cached_property
    def _phase(self) -> float:
        threshold = self.reference_curve.shape[0] * self._max_shift
        if self._n_eps == 0:
            return 1
        if abs(self._n_eps) >= threshold:
            return 0
        return ((threshold - abs(self._n_eps)) / threshold) ** self.K_P

    @cached_property
    def _magnitude(self) -> float:
        x, y = self._cae_ts[:, 1], self._t_ts[:, 1]
        band = int(np.ceil(0.1 * x.shape[0])) - 1
        path = dtw_path(np.ascontiguousarray(x, dtype=np.float64), np.ascontiguousarray(y, dtype=np.float64), band)
        cae, ref = x[path[:, 0]], y[path[:, 1]]
        e = np.linalg.norm(cae - ref, ord=1) / np.linalg.norm(ref, ord=1)
        return 1 if e == 0 else 0 if e > self.EPS_M else ((self.EPS_M - e) / self.EPS_M) ** self.K_M

    @cached_property
    def _slope(self) -> float:
        cae, ref = (_smoothed_slope(curve[:, 1], self.dt) for curve in (self._cae_ts, self._t_ts))
        e = np.linalg.norm(cae - ref, ord=1) / np.linalg.norm(ref, ord=1)
        return 1 if e <= 0 else 0 if e >= self.E_S else (self.E_S - e) / self.E_S

    def overall_rating(self, ndigits: int = 3) -> float:
        parts = (self.corridor_rating(-1), self.phase_rating(-1), self.magnitude_rating(-1), self.slope_rating(-1))
        w = self.WEIGHTS
        return _rounded(w[0] * parts[0] + w[1] * parts[1] + w[2] * parts[2] + w[3] * parts[3], ndigits)


def _smoothed_slope(y: np.ndarray, dt: float) -> np.ndarray:
    """Central differences of y (per s), averaged over 9 samples, over 1, 3, 5 and 7 at
    the first and last four."""
    d = np.gradient(y, dt)
    out = np.zeros(len(d))
    for i, count in enumerate((1, 3, 5, 7)):
        out[i] = 1 / count * np.sum(d[0:count])
        out[-i - 1] = 1 / count * np.sum(d[-count:])
    out[4:-4] = np.convolve(d, np.ones(9) / 9, mode="valid")
    return out


def _rounded(value: float, ndigits: int) -> float:
    return value if ndigits < 0 else round(value, ndigits=ndigits)


RATE_HZ = 10_000  # the standard's implementation expects dt = 1e-4 s
GRADES = ((0.94, "excellent"), (0.8, "good"), (0.58, "fair"))
MIN_SAMPLES = 10  # at RATE_HZ: 1 ms; fewer samples define no rating


def grade(rating: float | None) -> str:
    if rating is None:
        return "not defined"
    return next((name for limit, name in GRADES if rating > limit), "poor")


def iso18571(t: np.ndarray, reference: np.ndarray, comparison: np.ndarray) -> dict[str, Any]:
    """ISO/TS 18571 corridor, phase, magnitude, slope and overall ratings (0..1) of
    `comparison` against `reference`, both sampled at RATE_HZ on `t`, with the grade. A
    history rated against itself is 1.0 throughout, flat or not. A rating the histories do
    not define (the slope rating of a flat one is 0/0) is None, and the overall rating
    with it: never a NaN that would read as a failure."""
    names = ("corridor", "phase", "magnitude", "slope", "overall")
    if np.array_equal(reference, comparison):
        ratings = dict.fromkeys(names, 1.0)
    elif len(t) < MIN_SAMPLES:  # the slope rating's gradient needs three, its windows more
        ratings = dict.fromkeys(names, np.nan)
    else:
        # The phase rating correlates shifted windows; where a pulse is over, a window is all
        # zeros and numpy warns of 0/0, which the package then handles (a self-rating stays 1.0).
        with np.errstate(invalid="ignore", divide="ignore"):
            iso = Rating(np.column_stack([t, reference]), np.column_stack([t, comparison]), dt=1.0 / RATE_HZ)
            ratings = {"corridor": iso.corridor_rating(), "phase": iso.phase_rating(),
                       "magnitude": iso.magnitude_rating(), "slope": iso.slope_rating(),
                       "overall": iso.overall_rating()}
    ratings = {k: float(v) if np.isfinite(v) else None for k, v in ratings.items()}
    if None in ratings.values():
        ratings["overall"] = None
    return {**ratings, "grade": grade(ratings["overall"])}
