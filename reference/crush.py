"""Elastic-plastic springs: loading along a piecewise-linear force-deflection curve,
unloading and reloading along the elastic slope from the largest deflection reached.

Deflection d = -stretch (m, > 0 in compression); force F (N, > 0 pushing the two masses
apart). A law is its compression curve, points (d_i, F_i) after (0, 0) with the elastic
slope k_e = F_1 / d_1 as its first segment, extrapolated beyond the last point along the
last segment; and optionally a tension curve of the same form (the same k_e). With the
permanent set p (m) the spring's force is the elastic trial k_e (d - p), held to the
curves:
    F = min(k_e (d - p), F_c(d))        in compression (d > 0): the crush curve of the
                                        total deflection
    F = max(k_e (d - p), -F_t(p - d))   when it pulls (d < p), if a tension curve is given:
                                        the tension curve of the extension from the set,
                                        so a crushed member pulled back yields in tension
and p is committed once a step, from the state at its start: p = d - F / k_e where F is
held to a curve (elsewhere p is kept as it is: recomputing it as d - k_e (d - p) / k_e
gives p only to rounding, at a division per spring and step). Every
force evaluation (a Runge-Kutta stage, a Newton iterate) applies the same hold with the
step's committed p. The plastic work is the force times the growth of p.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit


@dataclass(frozen=True)
class CrushLaw:
    """compression, tension: ((d m, F N), ...) after (0, 0), deflection increasing."""

    compression: tuple[tuple[float, float], ...]
    tension: tuple[tuple[float, float], ...] = ()

    @property
    def elastic(self) -> float:
        """k_e, N/m: the first segment's slope."""
        d, f = self.compression[0]
        return f / d

    def check(self, where: str) -> str | None:
        """What is wrong with the law, or None."""
        for name, curve in (("compression", self.compression), ("tension", self.tension)):
            if name == "compression" and not curve:
                return f"{where}.compression: needs at least one point (deflection m, force N)"
            if not curve:  # no tension curve: elastic in tension
                continue
            d = [p[0] for p in curve]
            f = [p[1] for p in curve]
            if any(not (np.isfinite(x) and x > 0) for x in d + f):
                return f"{where}.{name}: deflections and forces must be > 0"
            if any(b <= a for a, b in zip(d, d[1:])):
                return f"{where}.{name}: deflections must increase"
            slopes = [f[0] / d[0]] + [(f[i + 1] - f[i]) / (d[i + 1] - d[i]) for i in range(len(d) - 1)]
            if name == "tension" and abs(slopes[0] / self.elastic - 1) > 1e-9:
                return f"{where}.tension: its first slope {slopes[0]:g} N/m must be the elastic slope {self.elastic:g} N/m"
            if any(s > slopes[0] * (1 + 1e-12) for s in slopes[1:]):
                return f"{where}.{name}: no segment may be steeper than the first (the elastic slope {slopes[0]:g} N/m)"
        return None

    @staticmethod
    def bilinear(stiffness: float, yield_force: float, hardening: float = 0.0) -> CrushLaw:
        """The one-number form: elastic to `yield_force` N, then `hardening` N/m."""
        d_y = yield_force / stiffness
        return CrushLaw(compression=((d_y, yield_force), (d_y + 1.0, yield_force + hardening)))


# Columns of the packed crush state, one row per spring (see pack).
COUNT_C, COUNT_T, SET, POINTS = 0, 1, 2, 3


def pack(laws: tuple[CrushLaw | None, ...], n_springs: int, size: int = 0) -> np.ndarray:
    """The one array the compiled force code takes, a row per spring: the compression and
    tension point counts (0: a linear spring / no tension curve), the permanent set (m,
    zero), then each curve padded to a common length s, point j as the triple (deflection
    m, force N, slope N/m of the segment ending there) at columns offset + 3 j + (0, 1, 2):
    compression at offset POINTS, tension at POINTS + 3 s (tension_column). One 2-D
    array, not seven: each array a compiled function takes costs reference counting per
    call. The stored slope makes F = f_{j-1} + slope_j (d - d_{j-1}) the very expression
    Exudyn's symbolic law evaluates."""
    size = max(size, points(laws))
    crush = np.zeros((max(n_springs, 1), POINTS + 6 * size))
    for i, law in enumerate(laws):
        if law is None:
            continue
        crush[i, COUNT_C], crush[i, COUNT_T] = len(law.compression), len(law.tension)
        for offset, curve in ((POINTS, law.compression), (POINTS + 3 * size, law.tension)):
            d0, f0 = 0.0, 0.0
            for j, (d, f) in enumerate(curve):
                crush[i, offset + 3 * j:offset + 3 * j + 3] = d, f, (f - f0) / (d - d0)
                d0, f0 = d, f
    return crush


def points(laws: tuple[CrushLaw | None, ...]) -> int:
    """The padded curve length `pack` gives these laws (a larger `size` packs several
    models into one shape)."""
    return max([1] + [len(law.compression) for law in laws if law] + [len(law.tension) for law in laws if law])


def sets(crush: np.ndarray) -> np.ndarray:
    """The permanent sets (m) in the packed state, a view."""
    return crush[:, SET]


@njit(cache=True, inline="always")
def curve_force(crush, i, offset, count, d):
    """F(d), N, of spring i's curve at column `offset` (through (0, 0) and its points,
    extrapolated along its last segment)."""
    if d <= crush[i, offset] or count == 1:  # the first segment, from (0, 0): most evaluations
        return crush[i, offset + 2] * d
    if count == 2:  # a bilinear law: the loop's first iteration, the same expression, without the loop
        return crush[i, offset + 1] + crush[i, offset + 5] * (d - crush[i, offset])
    last = offset + 3 * (count - 1)
    for j in range(offset + 3, last + 3, 3):
        if d <= crush[i, j] or j == last:
            return crush[i, j - 2] + crush[i, j + 2] * (d - crush[i, j - 3])
    return 0.0


@njit(cache=True, inline="always")
def curve_slope(crush, i, offset, count, d):
    """dF/dd of spring i's curve at column `offset`, at d, N/m."""
    for j in range(offset, offset + 3 * count, 3):
        if d <= crush[i, j] or j == offset + 3 * (count - 1):
            return crush[i, j + 2]
    return 0.0


@njit(cache=True)
def held_force(i, d, ke, crush):
    """(F N, held: 0 elastic, 1 on the compression curve, -1 on the tension curve) of
    spring i at deflection d m with its committed set crush[i, SET]. For the code outside
    the step loop; inside it, `accelerations` and `commit` write the same hold in their
    own loops (see commit)."""
    p = crush[i, SET]
    force = ke * (d - p)
    cn, tn = int(crush[i, COUNT_C]), int(crush[i, COUNT_T])
    if cn > 0 and d > 0.0:
        limit = curve_force(crush, i, POINTS, cn, d)
        if force > limit:
            return limit, 1
    if tn > 0 and force < 0.0:
        limit = curve_force(crush, i, tension_column(crush), tn, p - d)
        if -force > limit:
            return -limit, -1
    return force, 0


@njit(cache=True, inline="always")
def tension_column(crush):
    """The column where the tension curves start."""
    return POINTS + 3 * ((crush.shape[1] - POINTS) // 6)


@njit(cache=True)
def commit(x, k, rest, crush):
    """Commit each plastic spring's permanent set from the state x (m): p = d - F / k_e.

    The hold is held_force's, written out here and in forces.accelerations rather than
    called: a call per force evaluation, even one numba inlines, cost 3x the hold itself
    (a seed-plastic run 6.6 -> 1.9 ms in the measurement that chose this; the benchmark is
    benchmarks/bench_engines.py). held > 0 in the compression test changes nothing: a
    curve's force is positive, so only a positive trial can exceed it, and it makes the
    two tests exclusive."""
    if crush is None:  # a linear model
        return
    tension = tension_column(crush)
    for i in range(k.shape[0]):
        if crush[i, COUNT_C] > 0:
            d = -(x[i + 1] - x[i] - rest[i])
            p = crush[i, SET]
            held = k[i] * (d - p)
            if held > 0.0 and d > 0.0:
                limit = curve_force(crush, i, POINTS, int(crush[i, COUNT_C]), d)
                if held > limit:
                    crush[i, SET] = d - limit / k[i]
            elif held < 0.0 and crush[i, COUNT_T] > 0:
                limit = curve_force(crush, i, tension, int(crush[i, COUNT_T]), p - d)
                if -held > limit:
                    crush[i, SET] = d + limit / k[i]


@njit(cache=True)
def tangent(x, k, rest, crush, kt):
    """Tangent stiffness of each spring at x (N/m): the curve's slope where the force is
    held to it, else the elastic slope."""
    for i in range(k.shape[0]):
        kt[i] = k[i]
    if crush is None:  # a linear model
        return
    tension = tension_column(crush)
    for i in range(k.shape[0]):
        if crush[i, COUNT_C] > 0:
            d = -(x[i + 1] - x[i] - rest[i])
            _, held = held_force(i, d, k[i], crush)
            if held == 1:
                kt[i] = curve_slope(crush, i, POINTS, int(crush[i, COUNT_C]), d)
            elif held == -1:
                kt[i] = curve_slope(crush, i, tension, int(crush[i, COUNT_T]), crush[i, SET] - d)


@njit(cache=True)
def replay(X, k, rest, crush, P, F):
    """The permanent sets P (m) and held forces F (N, compression > 0) of every spring at
    every sample of the positions X (N+1, n), committing at each sample in turn as the
    integrators do at each step's start: engine-agnostic, from positions alone."""
    for j in range(X.shape[0]):
        x = X[j]
        for i in range(k.shape[0]):
            d = -(x[i + 1] - x[i] - rest[i])
            plastic = crush[i, COUNT_C] > 0
            if plastic:
                force, held = held_force(i, d, k[i], crush)
                if held != 0:
                    crush[i, SET] = d - force / k[i]
            else:
                force = k[i] * d
            P[j, i] = crush[i, SET] if plastic else 0.0
            F[j, i] = force


def scaled(law: CrushLaw, elastic: float = 1.0, yield_: float = 1.0, hardening: float = 1.0) -> CrushLaw:
    """The law with its elastic slope, its yield force (the first point's force, the curve
    beyond moved with it) and its post-yield slopes scaled by the given factors."""
    def curve(points):
        if not points:
            return points
        (d1, f1), rest = points[0], points[1:]
        f1n = float(f1 * yield_)
        d1n = float(f1n / (elastic * f1 / d1))
        out = [(d1n, f1n)]
        for d, f in rest:
            out.append((float(d - d1 + d1n), float(f1n + hardening * (f - f1))))
        return tuple(out)

    return CrushLaw(compression=curve(law.compression), tension=curve(law.tension))


@njit(cache=True)
def step_forces(s, k, crush, out):
    """For an engine that applies the springs itself once a step: commit each plastic
    spring's set from its stretch s (m) at the step's start, and write every spring's
    stretch-convention force k s, held to its curves (N, > 0 pulling), into `out`."""
    for i in range(k.shape[0]):
        if crush[i, COUNT_C] > 0:
            force, held = held_force(i, -s[i], k[i], crush)
            if held != 0:
                crush[i, SET] = -s[i] - force / k[i]
            out[i] = -force
        else:
            out[i] = k[i] * s[i]
