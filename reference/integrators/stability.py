"""Stability classes of the integrators, each module's STABILITY.

CONDITIONAL: explicit, stable on the linear chain below a step limit (omega_max dt < a
  constant of the method), which crashval stability predicts and observes.
UNCONDITIONAL: implicit, stable on linear models at any step (A-stable).
NONE: grows at every step on an undamped mode (forward Euler): a growth rate, no limit.
ADAPTIVE: an embedded pair whose error control chooses each step; it stays below the
  method's limit where the error estimate sees the growth, and the model's step only samples it.
"""

CONDITIONAL = "conditional"
UNCONDITIONAL = "unconditional"
NONE = "none"
ADAPTIVE = "adaptive"
