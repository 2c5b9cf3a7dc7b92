"""Generalized-alpha (Chung & Hulbert 1993), implicit: second order, unconditionally stable
on linear models, with numerical damping of the highest frequencies set by the spectral
radius at infinite frequency rho_inf (1: none, as Newmark; 0: the most).
"""

from __future__ import annotations

from . import stability
from .implicit import alpha_parameters, integrate_family

ORDER = 2  # nominal, on smooth damped models
STABILITY = stability.UNCONDITIONAL
EVALUATIONS = None  # implicit: its cost is a tridiagonal solve per Newton iteration, not evaluations

RHO_INF = 0.9  # the default, as Exudyn's generalized-alpha
NUMERICAL_DISSIPATION = True  # rho_inf < 1: its error at dt is not small beside a first-order method's


def integrate(x, v, dt, n_steps, m, k, c, rest, kw, cw, bonded, crush, belt, contact, X, V, A, W,
              rho_inf: float = RHO_INF):
    """Advance (x m, v m/s) n_steps of dt s in place, filling X, V, A (N+1, n) and W (N+1,)."""
    integrate_family(x, v, dt, n_steps, m, k, c, rest, kw, cw, bonded, crush, belt, contact, X, V, A, W,
                     *alpha_parameters(rho_inf))
