"""The one number formatter of every table and sentence crashval writes."""

from __future__ import annotations


def number(value: float | None, digits: int = 6, missing: str = "not defined") -> str:
    """`value` to `digits` significant digits (%g), or `missing` for None."""
    return missing if value is None else f"{value:.{digits}g}"


def shown(rating: float | None) -> str:
    """A rating (0..1) in a table or message: three decimals, or "not defined"."""
    return "not defined" if rating is None else f"{rating:.3f}"
