"""Material about one scenario, added only when a run is of that scenario's car.

An extension names the preset it is about and the model fields that must equal that
preset's for it to apply (the time settings and the reading of the impact may differ).
Only then is its material computed (`evaluate`, into results.json under its keys, null
otherwise) and its report section drawn. Another car pays nothing for it: the gate is
this module's field comparison, and nothing of the extension's own code runs.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from crashval.reference import Model, load_preset

from . import seed


@dataclass(frozen=True)
class Extension:
    """preset: the scenario it is about; same: the Model fields that must equal the
    preset's; keys: its results.json keys; evaluate: model -> {key: value};
    section: (results, folder) -> (section id, title, HTML) of its report section."""

    preset: str
    same: tuple[str, ...]
    keys: tuple[str, ...]
    evaluate: Callable[[Model], dict[str, Any]]
    section: Callable[[Any, Path], tuple[str, str, str]]

    def applies(self, model: Model) -> bool:
        preset = load_preset(self.preset)
        return all(getattr(model, f) == getattr(preset, f) for f in self.same)

    def present(self, values: dict[str, Any]) -> bool:
        """Whether results hold this extension's material."""
        return any(values.get(k) is not None for k in self.keys)


EXTENSIONS = (Extension("seed", seed.SAME, seed.KEYS, seed.evaluate, seed.section),)


def absent() -> dict[str, Any]:
    """Every extension's keys, null."""
    return {key: None for ext in EXTENSIONS for key in ext.keys}


def evaluate(model: Model) -> dict[str, Any]:
    """Every extension's keys: its material where it applies to `model`, else None."""
    out: dict[str, Any] = {}
    for ext in EXTENSIONS:
        out.update(ext.evaluate(model) if ext.applies(model) else dict.fromkeys(ext.keys))
    return out
