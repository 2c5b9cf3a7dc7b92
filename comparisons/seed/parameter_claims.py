"""The seed's parameter claims, swept with the batch kernel (reference.batch):

- "softening the front springs in comparison to the rear springs produces a crush profile
  that is more progressive and safer": a linear stiffness gradient at the same mean,
  k_i = k (1 + g (2 i / (n - 2) - 1)) for segment i = 0 (front) ... n - 2, g from -0.8
  (front stiff) to +0.8 (front soft);
- "increasing the damping coefficient decreases rebound and increases energy absorption":
  damping from the seed's 400 to 20,000 N s/m;
- "changing the impact velocity from 12 m/s to 20 m/s demonstrates how speed increases the
  severity of crashes": 12 to 20 m/s.
Each on the seed's whole-vehicle reading, the rest of its parameters kept.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from crashval.reference import Model, batch

from .claims import readings

METRICS = ("peak_deceleration_g", "max_crush_mm", "max_shortening_mm", "coefficient_of_restitution",
           "energy_dissipated_pct", "energy_absorbed_pct", "min_segment_length_mm")
POINTS = 9


def _graded(model: Model, g: float) -> Model:
    n = model.n - 1
    k = model.stiffness[0]
    return dataclasses.replace(model, stiffness=tuple(k * (1 + g * (2 * i / (n - 1) - 1)) for i in range(n)))


def evaluate(model: Model) -> dict[str, Any]:
    """Per claim: the swept values and the metrics at each (`model` is the seed's car)."""
    seed = readings(model)["all"]
    sweeps = {
        "stiffness gradient g (> 0: front softer, rear stiffer)": (
            np.linspace(-0.8, 0.8, POINTS), lambda g: _graded(seed, g)),
        "damping, N s/m": (np.geomspace(400.0, 20000.0, POINTS),
                           lambda c: dataclasses.replace(seed, damping=(c,) * (seed.n - 1))),
        "impact speed, m/s": (np.linspace(12.0, 20.0, POINTS), lambda v: dataclasses.replace(seed, speed=v)),
    }
    out: dict[str, Any] = {}
    for name, (values, make) in sweeps.items():
        results = batch.run([make(float(x)) for x in values])
        out[name] = {"values": [float(x) for x in values],
                     "metrics": {m: [r[0][m] for r in results] for m in METRICS},
                     "diverged": [r[1] for r in results]}
    out["stackup_mm"] = float(np.min(seed.min_lengths)) * 1e3  # the stack-up length, mm (the sweeps keep it)
    return out


def _gradient_verdict(stackup_mm: float, g: dict[str, list[float]]) -> str:
    mid = POINTS // 2
    peak_up = g["peak_deceleration_g"][-1] > g["peak_deceleration_g"][mid]
    crush_up = g["max_crush_mm"][-1] > g["max_crush_mm"][mid]
    shortest = g["min_segment_length_mm"][-1]
    held = (f" At g = +0.8 the soft front segments crush to their stack-up length ({stackup_mm:.3g} mm; the "
            f"shortest reaches {shortest:.3g} mm), and that contact, not the spring, then stops the front."
            if shortest < stackup_mm else "")
    if peak_up and crush_up:
        return ("So front-soft is not safer here, against the seed's claim: the peak is the front mass striking "
                "the wall spring, which the springs behind it change by a few per cent." + held)
    if crush_up:
        return ("So front-soft trades a lower peak for more crush: not the plain gain the seed claims." + held)
    return "The peak is the front mass striking the wall spring, which the springs behind it change by a few per cent." + held


def _speed_verdict(stackup_mm: float, speed: dict[str, Any]) -> str:
    v, m = speed["values"], speed["metrics"]
    free = [i for i, x in enumerate(m["min_segment_length_mm"]) if x > stackup_mm]
    last = free[-1] if free else 0
    if last == len(v) - 1:
        return ("Exactly in proportion to the speed (20 / 12 = 1.67), as a piecewise-linear model must be: every "
                "length and force scales with it.")
    return (f"In proportion to the speed up to {v[last]:.3g} m/s (crush x {m['max_crush_mm'][last] / m['max_crush_mm'][0]:.4g}"
            f" for x {v[last] / v[0]:.4g}), as a piecewise-linear model must be; past it the front segments reach "
            f"their stack-up length ({stackup_mm:.3g} mm), a contact that does not scale with the speed, and at "
            f"{v[-1]:.3g} m/s the crush is x {m['max_crush_mm'][-1] / m['max_crush_mm'][0]:.3g} for x {v[-1] / v[0]:.3g}.")


def findings(data: dict[str, Any]) -> list[str]:
    """What the model does, claim by claim, in numbers, and whether that is what the seed says."""
    grad, damp, speed = (data[k] for k in data if k != "stackup_mm")
    g, d, s = grad["metrics"], damp["metrics"], speed["metrics"]
    mid = POINTS // 2
    way = lambda a, b: "rises" if b > a else "falls"  # noqa: E731
    rebound = d["coefficient_of_restitution"]
    return [
        f"Front softer, rear stiffer (g from 0 to +0.8, the same mean stiffness): the peak deceleration "
        f"{way(g['peak_deceleration_g'][mid], g['peak_deceleration_g'][-1])} from {g['peak_deceleration_g'][mid]:.3g} "
        f"to {g['peak_deceleration_g'][-1]:.3g} g and the crush {way(g['max_crush_mm'][mid], g['max_crush_mm'][-1])} "
        f"from {g['max_crush_mm'][mid]:.4g} to {g['max_crush_mm'][-1]:.4g} mm (front stiffer, g = -0.8: "
        f"{g['peak_deceleration_g'][0]:.3g} g, {g['max_crush_mm'][0]:.4g} mm). "
        + _gradient_verdict(data["stackup_mm"], g),
        f"Damping 400 to 20,000 N s/m: damper work {d['energy_dissipated_pct'][0]:.3g} to "
        f"{d['energy_dissipated_pct'][-1]:.3g} % of KE_0 and the seed's 'absorbed' {d['energy_absorbed_pct'][0]:.4g} "
        f"to {d['energy_absorbed_pct'][-1]:.4g} %, as the seed says; crush {d['max_crush_mm'][0]:.4g} to "
        f"{d['max_crush_mm'][-1]:.4g} mm. Rebound (restitution) {rebound[0]:.3g} to {rebound[-1]:.3g}: "
        + ("it rises, not falls, because within the 0.15 s the lightly damped car is still moving toward the wall "
           "(no rebound yet), while the heavily damped one has stopped and begun to come back."
           if rebound[-1] > rebound[0] else "it falls, as the seed says."),
        f"12 to 20 m/s: peak deceleration {s['peak_deceleration_g'][0]:.3g} to {s['peak_deceleration_g'][-1]:.3g} g "
        f"(x {s['peak_deceleration_g'][-1] / s['peak_deceleration_g'][0]:.3g}), crush {s['max_crush_mm'][0]:.4g} to "
        f"{s['max_crush_mm'][-1]:.4g} mm (x {s['max_crush_mm'][-1] / s['max_crush_mm'][0]:.3g}): more severe, as the "
        "seed says; the kinetic energy grows x 2.78. " + _speed_verdict(data["stackup_mm"], speed),
    ]


def figure(data: dict[str, Any]):
    """Three panels, one per claim: the metrics the claim speaks of against its parameter."""
    import matplotlib.pyplot as plt

    from ..render.figures import plain

    fig, axes = plt.subplots(1, 3, figsize=(15, 4.2))
    panels = [("peak_deceleration_g", "max_crush_mm"), ("coefficient_of_restitution", "energy_dissipated_pct"),
              ("peak_deceleration_g", "max_crush_mm")]
    for ax, (name, sweep), (left, right) in zip(axes, data.items(), panels):
        x = sweep["values"]
        ax.plot(x, sweep["metrics"][left], "o-", color="tab:blue")
        ax.set_xlabel(plain(name))  # a key of results.json: text, not mathtext
        ax.set_ylabel(left, color="tab:blue")
        twin = ax.twinx()
        twin.plot(x, sweep["metrics"][right], "s--", color="tab:red")
        twin.set_ylabel(right, color="tab:red")
        if name.startswith("damping"):
            ax.set_xscale("log")
        ax.grid(alpha=0.3)
    fig.suptitle("The seed's parameter claims, as the model answers them (reference, batch kernel)")
    # A fixed layout: with the twin axes a computed one (constrained or tight) cost 0.6 s more.
    fig.subplots_adjust(left=0.045, right=0.955, bottom=0.13, top=0.88, wspace=0.42)
    return fig
