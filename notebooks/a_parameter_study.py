# A parameter study: the seed's car over its stiffness and its impact speed, through the
# batch kernel and a resumable SQLite store. A marimo app (`marimo edit
# notebooks/a_parameter_study.py`), run as a script by make test.
import marimo

__generated_with = "0.26.0"
app = marimo.App(width="medium")


@app.cell
def _():
    import csv
    import tempfile
    from pathlib import Path

    import marimo as mo
    import matplotlib.pyplot as plt

    import crashval
    return Path, crashval, csv, mo, plt, tempfile


@app.cell
def _(Path, crashval, csv, tempfile):
    folder = Path(tempfile.mkdtemp(prefix="crashval-study-"))
    study = crashval.sweep("seed", ["vehicle.stiffness*=0.5:2:4", "impact.speed=8:16:5"], out=folder / "sweep",
                           csv=folder / "rows.csv")
    with open(study.csv) as _f:
        rows = [r for r in csv.DictReader(_f) if r["status"] == "ok"]
    assert study.counts["variants"] == 20 and len(rows) == 20
    return rows, study


@app.cell
def _(mo, rows, study):
    mo.md(f"""
    # A parameter study

    {study.counts['variants']} variants of the seed (stiffness x 0.5 to 2, speed 8 to 16 m/s), all
    run by the reference's batch kernel into {study.db.name}; the page with every figure is
    {study.index}. Peak deceleration, g, by speed (rows) and stiffness factor (columns):

    """ + "| speed (m/s) | " + " | ".join(sorted({r["vehicle.stiffness*"] for r in rows}, key=float)) + " |\n|---"
          + "|---" * len({r["vehicle.stiffness*"] for r in rows}) + "|\n" + "\n".join(
        f"| {s} | " + " | ".join(f"{float(r['peak_deceleration_g']):.2f}" for r in sorted(
            (r for r in rows if r["impact.speed"] == s), key=lambda r: float(r["vehicle.stiffness*"]))) + " |"
        for s in sorted({r["impact.speed"] for r in rows}, key=float)))
    return


@app.cell
def _(plt, rows):
    fig, ax = plt.subplots(figsize=(8, 4))
    for _k in sorted({r["vehicle.stiffness*"] for r in rows}, key=float):
        _mine = sorted((r for r in rows if r["vehicle.stiffness*"] == _k), key=lambda r: float(r["impact.speed"]))
        _speed = [float(r["impact.speed"]) for r in _mine]
        _peak = [float(r["peak_deceleration_g"]) for r in _mine]
        assert all(b > a for a, b in zip(_peak, _peak[1:]))  # a faster car decelerates harder
        ax.plot(_speed, _peak, "o-", label=f"stiffness x {float(_k):g}")
    ax.set_xlabel("impact speed (m/s)")
    ax.set_ylabel("peak deceleration (g)")
    ax.legend()
    fig
    return


if __name__ == "__main__":
    app.run()
