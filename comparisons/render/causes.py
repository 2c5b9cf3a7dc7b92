"""Why each run differs from the reference: the cause its engine variant states
(crashval.engines.Variant.cause), with this run's numbers."""

from __future__ import annotations

from typing import Any

from crashval import engines


def causes(results: Any) -> list[tuple[str, str, str]]:
    """(run, headline, detail) per compared run whose variant states a cause, then per run
    that did not finish its status and why."""
    model = results.model
    out = []
    for name, comparison in results.comparison.items():
        try:
            cause = engines.variant_of(name).cause if comparison else None
        except engines.UnknownRun:  # a folder written with an engine that is not installed here
            cause = None
        if cause is not None:
            out.append((name, *cause(model, comparison, results.runs[name].settings)))
    return out + [(n, f"{r.status.value}.", r.error or "") for n, r in results.runs.items() if not r.ok]
