# The seed, three ways: the tutorial's car in the hand-written reference and in two multibody
# engines, every difference given with its tolerance and its cause. A marimo app: open it with
# `marimo edit notebooks/the_seed_three_ways.py`, or run it as a script (make test does).
import marimo

__generated_with = "0.26.0"
app = marimo.App(width="medium")


@app.cell
def _():
    import marimo as mo
    import matplotlib.pyplot as plt

    import crashval
    return crashval, mo, plt


@app.cell
def _(crashval, mo):
    seed = crashval.load("seed")
    mo.md(f"""
    # The seed, three ways

    {seed.description}: {seed.n} masses of {seed.masses[0]:.1f} kg, springs {seed.stiffness[0]:g} N/m,
    a penalty wall of {seed.wall_stiffness:g} N/m, semi-implicit Euler at {seed.step:g} s.
    The same model runs in the reference, in Exudyn and in MuJoCo.
    """)
    return (seed,)


@app.cell
def _(crashval, seed):
    results = crashval.run(seed, ["exudyn", "mujoco"], extensions=False)
    assert results.ok, results.failures()  # every difference identical or explained by its stated cause
    return (results,)


@app.cell
def _(mo, results):
    _rows = ["| run | peak force (kN) | difference | predicted | residual | its bound | verdict |",
             "|---|---|---|---|---|---|---|"]
    for _name, _comparison in results.comparison.items():
        _c = _comparison["peak_contact_force_kN"]
        _rows.append(f"| {_name} | {_c.value:.3f} | {_c.diff:+.3g} | {_c.predicted_diff:+.3g} | {abs(_c.residual):.1e} | "
                     f"{_c.bound:.1e} | {_c.state} |")
    mo.md(f"Reference peak force: {results.runs['reference'].metrics['peak_contact_force_kN']:.3f} kN.\n\n"
          + "\n".join(_rows)
          + "\n\nMuJoCo's contact is its own law: it also holds back the springs' push, so its peak is higher; "
            "the reference reproduces that law, and the run is held to that reproduction within rounding, "
            "not to a band as wide as the difference.")
    return


@app.cell
def _(plt, results):
    fig, ax = plt.subplots(figsize=(8, 4))
    for _name, _traj in results.trajectories.items():
        ax.plot(_traj.t, _traj.wall_force / 1e3, label=_name)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("wall force (kN)")
    ax.legend()
    fig
    return


if __name__ == "__main__":
    app.run()
