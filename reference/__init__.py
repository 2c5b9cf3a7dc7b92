"""crashval's reference: the model, its integrators, the trajectory type and the metrics.

Imports nothing else of crashval's; every engine and comparison builds on it.
"""

from .integrators import (
                          DEFAULT_METHOD,
                          METHODS,
                          ORDERS,
                          STABILITY,
                          check_method,
                          family,
                          method_names,
                          solve,
                          staggered_start,
)
from .metrics import (
                          DEFINITIONS,
                          DIVERGENCE_ENERGY_FACTOR,
                          Energies,
                          compute,
                          compute_with_notes,
                          divergence,
                          divergence_time,
                          energies,
                          max_energy_ratio,
                          occupant_load_criterion,
)
from .model import STANDARD_GRAVITY, Model, ModelError, natural_frequencies, stable_step
from .scenario import load_file, load_preset, load_text, preset_names, preset_text
from .trajectory import Trajectory

__all__ = ["DEFAULT_METHOD", "DEFINITIONS", "DIVERGENCE_ENERGY_FACTOR", "METHODS", "ORDERS", "STABILITY",
           "STANDARD_GRAVITY", "Energies", "Model", "ModelError", "Trajectory", "check_method", "compute",
           "compute_with_notes", "divergence", "divergence_time", "energies", "family", "load_file", "load_preset", "load_text",
           "max_energy_ratio", "method_names", "natural_frequencies", "occupant_load_criterion", "preset_names",
           "preset_text", "solve", "stable_step", "staggered_start"]
