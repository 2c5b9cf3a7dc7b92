"""The seed tutorial's material, an extension (comparisons.extensions): only for the seed's
car (its vehicle, impact speed and wall under either reading, at any time settings).

- claims: every result the seed quotes, evaluated under both readings of its text and
  every definition its words allow; and what its car would need for its 400 mm at 20 g
  (the calibrated preset seed-claims);
- parameter_claims: its three parameter claims, swept with the batch kernel;
- against_test: its claim to match real crash tests, against NHTSA test 10146;
- sections: their section of the report.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from crashval.reference import Model

from . import against_test, claims, parameter_claims, sections

SAME = ("masses", "length", "stiffness", "damping", "speed", "wall_stiffness", "gap", "wall_damping", "wall_law",
        "wall_restitution", "wall_exponent", "min_length", "stackup")
KEYS = ("seed_claims", "seed_calibrated", "seed_parameter_claims", "seed_against_test")


def evaluate(model: Model) -> dict[str, Any]:
    """results.json's seed keys for the seed's car `model`."""
    return {"seed_claims": claims.evaluate(model), "seed_calibrated": claims.calibrated(),
            "seed_parameter_claims": parameter_claims.evaluate(model), "seed_against_test": against_test.evaluate(model)}


def section(results: Any, folder: Path) -> tuple[str, str, str]:
    return sections.section(results, folder)
