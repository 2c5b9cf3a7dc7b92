"""The reference's adaptive methods by name: ADAPTIVE (dopri5, Dormand-Prince 5(4); bs32,
Bogacki-Shampine 3(2)), the AdaptiveMethod a name stands for, and the solve (.embedded runs
it). A name PAIR[-rtolR][-atolA][-noevents] sets the tolerances (default rtol DEFAULT_RTOL,
atol ATOL_PER_RTOL x rtol, in m and m/s) and turns the location of the contacts' kinks
off. The model's step samples their output (dense output); it does not limit their steps.
"""

from __future__ import annotations

import dataclasses
import math
import re
from dataclasses import dataclass

import numba
import numpy as np

from ..model import Model, ModelError
from ..trajectory import Trajectory
from . import bs32, dopri5, embedded
from .forces import initial_state, parameters

ADAPTIVE = {"dopri5": dopri5, "bs32": bs32}
DEFAULT_RTOL = 1e-6
ATOL_PER_RTOL = 1e-3  # atol = 1e-3 rtol (m, m/s): the relative test governs but near a zero crossing
RTOL_RANGE = (1e-13, 1e-2)  # below 1e-13 the error estimate is rounding; above 1e-2 it is not an estimate
_NAME = re.compile(r"^[a-z0-9]+(?:-rtol(?P<rtol>[0-9.eE+-]+?))?(?:-atol(?P<atol>[0-9.eE+-]+?))?"
                   r"(?P<noevents>-noevents)?$")


def checked_rtol(rtol: float, what: str) -> float:
    """`rtol` if it is in RTOL_RANGE; ValueError naming `what` and the range otherwise (nan too)."""
    low, high = RTOL_RANGE
    if not low <= rtol <= high:
        raise ValueError(f"rtol {rtol!r} for {what}: allowed {low:g} to {high:g}")
    return rtol


@dataclass(frozen=True)
class AdaptiveMethod:
    """An adaptive method's settings: pair (a key of ADAPTIVE), rtol, atol (m, m/s), locate
    (the contacts' kinks located). ValueError naming the range for a tolerance outside it."""

    pair: str
    rtol: float = DEFAULT_RTOL
    atol: float | None = None
    locate: bool = True

    def __post_init__(self):
        checked_rtol(self.rtol, self.pair)
        if self.atol is not None and not 0.0 < self.atol < math.inf:
            raise ValueError(f"atol {self.atol!r} for {self.pair}: allowed a finite number > 0 (m, m/s)")

    @property
    def tolerance(self) -> float:
        return float(f"{ATOL_PER_RTOL * self.rtol:.15g}") if self.atol is None else self.atol

    @property
    def name(self) -> str:
        """The canonical method name: PAIR[-rtolR][-atolA][-noevents]."""
        return (self.pair + ("" if self.rtol == DEFAULT_RTOL else f"-rtol{self.rtol:g}")
                + ("" if self.atol is None else f"-atol{self.atol:g}") + ("" if self.locate else "-noevents"))


def adaptive(method: str) -> AdaptiveMethod | None:
    """The AdaptiveMethod a name stands for, None if it is not an adaptive method's;
    ValueError naming the allowed range for a tolerance outside it."""
    pair = method.split("-")[0]
    if pair not in ADAPTIVE:
        return None
    found = _NAME.match(method)
    try:
        values = {} if found is None else {key: float(v) for key, v in found.groupdict().items() if key != "noevents"
                                            and v is not None}
    except ValueError:
        found = None
    if found is None:
        raise ValueError(f"method {method!r}: an adaptive method is PAIR[-rtolR][-atolA][-noevents], "
                         f"PAIR one of {', '.join(ADAPTIVE)}")
    if found["noevents"]:
        values["locate"] = False
    return AdaptiveMethod(pair, **values)


def with_tolerances(method: str, rtol: float | None = None, atol: float | None = None) -> str:
    """`method` with `rtol`, `atol` set (an adaptive method's canonical name); ValueError if
    either is given for a fixed-step method or is out of range."""
    found = adaptive(method)
    if rtol is None and atol is None:
        return method
    if found is None:
        raise ValueError(f"rtol and atol set an adaptive method's error control ({', '.join(ADAPTIVE)}); "
                         f"{method!r} takes fixed steps (time.step)")
    return dataclasses.replace(found, **{k: v for k, v in (("rtol", rtol), ("atol", atol)) if v is not None}).name


def adaptive_run(model: Model, method: str | AdaptiveMethod, times: np.ndarray | None = None) -> embedded.AdaptiveRun:
    """`model` by an adaptive method (a name or an AdaptiveMethod), sampled at `times` (s,
    default the model's step grid), with the controller's counts and steps."""
    found = adaptive(method) if isinstance(method, str) else method
    if found is None:
        raise ValueError(f"{method!r} is not an adaptive method: {', '.join(ADAPTIVE)}")
    if model.has_crush:
        raise ModelError("crush", "an adaptive method cannot keep elastic-plastic springs' sets (a rejected step "
                         "would have committed them): use a fixed-step method")
    if times is None:
        times = np.arange(model.n_steps + 1) * model.step
    x, v = initial_state(model)
    return embedded.run(ADAPTIVE[found.pair], parameters(model), x, v, np.asarray(times, dtype=float), found.rtol,
                        found.tolerance, found.locate)


def adaptive_trajectory(model: Model, method: AdaptiveMethod) -> Trajectory:
    """`model` by `method` on its step grid, as a Trajectory whose settings hold the
    controller's counts (steps, rejected_steps, function_evaluations, kinks_located)."""
    done = adaptive_run(model, method)
    n = model.n
    occupant = {} if model.occupant is None else {"occupant_x": done.X[:, n], "occupant_v": done.V[:, n],
                                                  "occupant_a": done.A[:, n]}
    h = done.step_h
    return Trajectory(t=np.arange(model.n_steps + 1) * model.step, x=done.X[:, :n], v=done.V[:, :n], a=done.A[:, :n],
                      wall_force=done.W, **occupant, engine="reference", variant=method.name,
                      versions={"numba": numba.__version__, "numpy": np.__version__},
                      settings={"method": method.name, "dt": model.step, "rtol": method.rtol, "atol": method.tolerance,
                                "events_located": method.locate, "steps": done.accepted, "rejected_steps": done.rejected,
                                "function_evaluations": done.evaluations, "kinks_located": done.located,
                                "smallest_step": float(h.min()), "largest_step": float(h.max())})
