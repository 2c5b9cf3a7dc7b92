# What the step and the method do: stability limits, orders, and an adaptive step that
# locates the wall's kinks. A marimo app (`marimo edit notebooks/step_and_method.py`), run as a
# script by make test.
import marimo

__generated_with = "0.26.0"
app = marimo.App(width="medium")


@app.cell
def _():
    import dataclasses

    import marimo as mo
    import matplotlib.pyplot as plt

    import crashval
    from crashval import reference
    return crashval, dataclasses, mo, plt, reference


@app.cell
def _(crashval, mo, reference):
    seed = crashval.load("seed")
    limit = reference.stable_step(seed)
    mo.md(f"""
    # What the step and the method do

    Semi-implicit Euler is stable on this model below 2 / omega_max = **{limit:.4g} s**,
    {limit / seed.step:.0f} times the seed's step: below it the run stays bounded (and is far from
    accurate), past it the energy grows without bound. Newmark has no limit.
    """)
    return limit, seed


@app.cell
def _(dataclasses, limit, mo, reference, seed):
    _rows = ["| method | step | largest (KE + PE) / KE_0 | diverged at |", "|---|---|---|---|"]
    outcome = {}
    for _method, _factor in (("semi-implicit-euler", 0.8), ("semi-implicit-euler", 2.0), ("newmark", 2.0)):
        _m = dataclasses.replace(seed, step=_factor * limit)
        _when, _ratio = reference.divergence(_m, reference.solve(_m, _method))
        outcome[_method, _factor] = _when
        _rows.append(f"| {_method} | {_factor:g} x limit | {_ratio:.3g} | {'no' if _when is None else f'{_when:.3g} s'} |")
    assert outcome["semi-implicit-euler", 0.8] is None and outcome["semi-implicit-euler", 2.0] is not None
    assert outcome["newmark", 2.0] is None  # unconditionally stable: no limit to cross
    mo.md("\n".join(_rows))
    return


@app.cell
def _(dataclasses, limit, mo, reference, seed):
    from crashval.comparisons.teach.lesson import stacked_limit

    # At 0.9 x the limit a segment is crushed onto its stack-up contact, a spring far stiffer
    # than the car's, and the run diverges: the limit is the stiffest contact's that acts.
    _near = dataclasses.replace(seed, step=0.9 * limit)
    _when, _ = reference.divergence(_near, reference.solve(_near))
    _free = dataclasses.replace(_near, min_length=None)
    assert _when is not None and reference.divergence(_free, reference.solve(_free))[0] is None
    mo.md(f"At 0.9 x the limit the seed still diverges, at {_when:.3g} s: a segment reaches its stack-up "
          f"length, and that contact's limit is {stacked_limit(seed):.3g} s. Without the stack-up contact the "
          "same run stays bounded. The limit that counts is that of the stiffest contact that acts.")
    return


@app.cell
def _(mo, reference, seed):
    exact = reference.compute(seed, reference.solve(seed, "exact"))["peak_contact_force_kN"]
    costs = {}
    for _name, _per_step in (("semi-implicit-euler", 1), ("rk4", 4)):
        _peak = reference.compute(seed, reference.solve(seed, _name))["peak_contact_force_kN"]
        costs[_name] = (abs(_peak / exact - 1), _per_step * seed.n_steps)
    for _name in ("dopri5-rtol1e-09", "dopri5-rtol1e-09-noevents"):
        _traj = reference.solve(seed, _name)
        _peak = reference.compute(seed, _traj)["peak_contact_force_kN"]
        costs[_name] = (abs(_peak / exact - 1), _traj.settings["function_evaluations"])
    assert costs["dopri5-rtol1e-09"][0] < costs["rk4"][0] and costs["dopri5-rtol1e-09"][1] < costs["rk4"][1]
    mo.md("| method | peak-force error | force evaluations |\n|---|---|---|\n" + "\n".join(
        f"| {k} | {e:.2e} | {n} |" for k, (e, n) in costs.items())
        + "\n\nThe adaptive pair takes large steps in smooth stretches and ends a step exactly at each "
          "touch and release of the wall; without that (noevents) the same tolerance misses by more.")
    return


@app.cell
def _(plt, reference, seed):
    from crashval.reference.integrators import adaptive_run

    _run = adaptive_run(seed, "dopri5-rtol1e-08")
    fig, ax = plt.subplots(figsize=(8, 3.5))
    ax.semilogy(_run.step_t, _run.step_h, ".-", markersize=3)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("accepted step (s)")
    ax.set_title(f"dopri5 at rtol 1e-8: {_run.accepted} steps, {_run.located} kinks located")
    fig
    return


if __name__ == "__main__":
    app.run()
