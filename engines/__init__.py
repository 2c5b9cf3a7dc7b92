"""Engine adapters, registered by name: each one function (model, settings) -> Trajectory.

A run is named `engine` or `engine:variant` (for example `exudyn:rk44`, `pybullet:exact`).
The reference is registered too, so every run goes through the same door. The engines'
own packages are imported only when a run starts.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable

from reference import DEFAULT_METHOD, METHODS, Model, Trajectory, check_method, solve

from . import exudyn_engine, pybullet_engine


@dataclass(frozen=True)
class ReferenceSettings:
    """method: a key of reference.METHODS."""

    method: str = DEFAULT_METHOD


def _reference_settings(variant: str) -> ReferenceSettings:
    return ReferenceSettings(method=check_method(variant or DEFAULT_METHOD))


@dataclass(frozen=True)
class Engine:
    """name; variants: accepted variant names ("" is the default); settings: variant ->
    settings object; run: (model, settings) -> Trajectory."""

    name: str
    variants: tuple[str, ...]
    settings: Callable[[str], Any]
    run: Callable[[Model, Any], Trajectory]


REGISTRY: dict[str, Engine] = {
    "reference": Engine("reference", tuple(m for m in METHODS if m != DEFAULT_METHOD),
                        _reference_settings, lambda model, s: solve(model, s.method)),
    "exudyn": Engine("exudyn", tuple(s for s in exudyn_engine.SOLVERS if s != exudyn_engine.DEFAULT_SOLVER)
                     + (exudyn_engine.SE_START,),
                     exudyn_engine.settings, exudyn_engine.run),
    "pybullet": Engine("pybullet", ("exact",), pybullet_engine.settings, pybullet_engine.run),
}

DEFAULT_RUNS = ("reference", "exudyn", "pybullet", "pybullet:exact")


class UnknownRun(ValueError):
    """A run name that no registered engine and variant answers to."""


def allowed_runs() -> list[str]:
    """Every accepted run name."""
    return [name for e in REGISTRY.values() for name in [e.name] + [f"{e.name}:{v}" for v in e.variants]]


def parse(run_name: str) -> tuple[Engine, str, Any]:
    """`engine[:variant]` -> (engine, variant, settings); UnknownRun if not registered."""
    engine_name, _, variant = run_name.partition(":")
    if engine_name not in REGISTRY:
        raise UnknownRun(f"unknown run {run_name!r}; allowed: {', '.join(allowed_runs())}")
    engine = REGISTRY[engine_name]
    try:
        return engine, variant, engine.settings(variant)
    except ValueError as exc:
        raise UnknownRun(f"{run_name!r}: {exc}") from None


def canonical(run_name: str) -> str:
    """The run's name with a default variant dropped (`exudyn:velocityverlet` -> `exudyn`)."""
    engine, variant, config = parse(run_name)
    default = engine.settings("")
    return engine.name if config == default else f"{engine.name}:{variant}"


def run(model: Model, run_name: str) -> Trajectory:
    """Run `model` on the engine and variant named `run_name`."""
    engine, _, config = parse(run_name)
    return engine.run(model, config)
