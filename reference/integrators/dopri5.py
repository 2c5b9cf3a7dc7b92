"""Dormand-Prince 5(4): fifth-order steps, a fourth-order embedded error estimate.

Dormand & Prince (1980), J. Comput. Appl. Math. 6, 19-26; 7 stages with the last the next
step's first (first same as last), so 6 new evaluations a step; the continuous extension
of order 4 is Shampine's (1986), Math. Comp. 46, 135-150, as in Hairer, Norsett & Wanner,
Solving ODEs I, II.6. Run by reference.integrators.embedded (error control, PI step
controller, located contacts); ORDER is the order of the steps taken (local extrapolation).
"""

from __future__ import annotations

import numpy as np

from . import stability

ORDER = 5
ERROR_ORDER = 4  # of the embedded solution: the local error estimate is O(h^5)
STABILITY = stability.ADAPTIVE
EVALUATIONS = 6  # a step tried: 7 stages, the first the last step's (first same as last)
BETA = 0.04  # Hairer's PI gain for DOPRI5 (Solving ODEs I, IV.2: beta = 0.04)

C = np.array([0, 1 / 5, 3 / 10, 4 / 5, 8 / 9, 1])
A = np.array([[0, 0, 0, 0, 0, 0],
              [1 / 5, 0, 0, 0, 0, 0],
              [3 / 40, 9 / 40, 0, 0, 0, 0],
              [44 / 45, -56 / 15, 32 / 9, 0, 0, 0],
              [19372 / 6561, -25360 / 2187, 64448 / 6561, -212 / 729, 0, 0],
              [9017 / 3168, -355 / 33, 46732 / 5247, 49 / 176, -5103 / 18656, 0]])
B = np.array([35 / 384, 0, 500 / 1113, 125 / 192, -2187 / 6784, 11 / 84])
# The fifth-order minus the fourth-order weights, over the 7 stages (the 7th: f at the step's end).
E = np.array([-71 / 57600, 0, 71 / 16695, -71 / 1920, 17253 / 339200, -22 / 525, 1 / 40])
# Dense output: z(t + s h) = z + h sum_i K_i sum_j P[i, j] s^(j+1).
P = np.array([[1, -8048581381 / 2820520608, 8663915743 / 2820520608, -12715105075 / 11282082432],
              [0, 0, 0, 0],
              [0, 131558114200 / 32700410799, -68118460800 / 10900136933, 87487479700 / 32700410799],
              [0, -1754552775 / 470086768, 14199869525 / 1410260304, -10690763975 / 1880347072],
              [0, 127303824393 / 49829197408, -318862633887 / 49829197408, 701980252875 / 199316789632],
              [0, -282668133 / 205662961, 2019193451 / 616988883, -1453857185 / 822651844],
              [0, 40617522 / 29380423, -110615467 / 29380423, 69997945 / 29380423]])
