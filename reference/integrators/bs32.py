"""Bogacki-Shampine 3(2): third-order steps, a second-order embedded error estimate.

Bogacki & Shampine (1989), Appl. Math. Lett. 2, 321-325 (MATLAB's ode23); 4 stages with
the last the next step's first, so 3 new evaluations a step: the cheaper pair, for loose
tolerances. Dense output: the cubic Hermite interpolant on the step's ends and slopes (order
3). Run by reference.integrators.embedded.
"""

from __future__ import annotations

import numpy as np

from . import stability

ORDER = 3
ERROR_ORDER = 2
STABILITY = stability.ADAPTIVE
EVALUATIONS = 3  # a step tried: 4 stages, the first the last step's
BETA = 0.2 / (ERROR_ORDER + 1)  # the PI gain scaled as DOPRI5's 0.04 = 0.2 / 5 (Hairer, Solving ODEs I, IV.2)

C = np.array([0, 1 / 2, 3 / 4])
A = np.array([[0, 0, 0],
              [1 / 2, 0, 0],
              [0, 3 / 4, 0]])
B = np.array([2 / 9, 1 / 3, 4 / 9])
E = np.array([5 / 72, -1 / 12, -1 / 9, 1 / 8])
P = np.array([[1, -4 / 3, 5 / 9],
              [0, 1, -2 / 3],
              [0, 4 / 3, -8 / 9],
              [0, -1, 1]])
