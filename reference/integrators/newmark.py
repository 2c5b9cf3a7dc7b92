"""Newmark's average acceleration (trapezoidal rule: beta = 1/4, gamma = 1/2), implicit.

Second order, unconditionally stable on linear models, no numerical damping.
"""

from __future__ import annotations

from . import stability
from .implicit import integrate_family

ORDER = 2  # nominal, on smooth damped models
STABILITY = stability.UNCONDITIONAL
EVALUATIONS = None  # implicit: its cost is a tridiagonal solve per Newton iteration, not evaluations


def integrate(x, v, dt, n_steps, m, k, c, rest, kw, cw, bonded, crush, belt, contact, X, V, A, W):
    """Advance (x m, v m/s) n_steps of dt s in place, filling X, V, A (N+1, n) and W (N+1,)."""
    integrate_family(x, v, dt, n_steps, m, k, c, rest, kw, cw, bonded, crush, belt, contact, X, V, A, W, 0.0, 0.0, 0.25, 0.5)
