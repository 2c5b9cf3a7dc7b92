"""The HTML report: what it holds, for both presets and a one-engine run, and its rebuild."""

import dataclasses
import json
import re
import sys

import numpy as np
import pytest
from conftest import ROOT

from crashval import engines
from crashval.cli import main
from crashval.comparisons.render.figures import FIGURES
from crashval.comparisons.render.report import SECTIONS

# The seed extension's figures (its parameter claims; its car beside NHTSA test 10146), on
# every report of the seed's car.
SEED_FIGURES = ["fig9_parameter_claims.png", "fig10_seed_against_test.png"]


def _images(page: str) -> list[str]:
    return re.findall(r"<img src='data:image/png;base64,([A-Za-z0-9+/=]+)'", page)


def test_seed_report_holds_every_section_figure_and_claim(seed_report, expected):
    page = (seed_report / "index.html").read_text()
    for key in list(SECTIONS) + ["claims"]:  # the report's sections, and the seed's
        assert f'<h2 id="{key}">' in page, key
    # The seed's figures, the difference plots, and the parameter claims' panels (seed scenarios).
    assert len(_images(page)) == len(FIGURES) + len(SEED_FIGURES) and all(len(b) > 10_000 for b in _images(page))
    for filename in [f for f, _ in FIGURES] + SEED_FIGURES:
        assert (seed_report / filename).stat().st_size > 10_000
    assert "So front-soft trades a lower peak for more crush" in page and "it rises, not falls" in page
    assert "And without the first-touch jump?" in page and "needs the jump, by whatever name" in page
    # Every engine named in the figures' legends, the claims checked under both readings.
    results = json.loads((seed_report / "results.json").read_text())
    claims = results["seed_claims"]
    assert {c["claim"] for c in claims} >= {"maximum crush depth 350-450 mm", "peak contact force 180-250 kN",
                                             "peak deceleration 15-25 g", "initial kinetic energy ~100.8 kJ",
                                             "more than 95 % of the energy absorbed"}
    crush = [c for c in claims if c["claim"].startswith("maximum crush depth")]
    assert len(crush) == 3 and not any(any(c["inside"].values()) for c in crush)
    assert "No reading and no definition reproduces" in page and "maximum crush depth 350-450 mm" in page
    force = next(c for c in claims if c["claim"] == "peak contact force 180-250 kN")
    assert force["inside"] == {"all": False, "front": True}
    expected("seed.claims.peak_contact_force_all_kN", force["values"]["all"])
    # The known causes, each with its number.
    assert "extra wall damper k_w dt = 50 N s/m" in page
    assert "velocity Verlet samples velocities half a step" in page
    assert "implementation detail" in page
    # Nothing from a network: no external scripts, styles, fonts or images.
    assert not re.search(r"(src|href)=['\"]https?:", page) and "<script" not in page
    assert "name = &quot;seed&quot;" in page and results["command"] in page


def test_seed_front_report_builds(tmp_path):
    assert main(["run", "--preset", "seed-front", "--out", str(tmp_path)]) == 0
    page = (tmp_path / "index.html").read_text()
    assert len(_images(page)) == len(FIGURES) + len(SEED_FIGURES)  # the seed's car: its extension's too
    assert "moving = &quot;front&quot;" in page


@pytest.mark.parametrize("runs", ["reference", "exudyn"])
def test_one_engine_report_builds(tmp_path, runs):
    assert main(["run", "--preset", "seed", "--engines", runs, "--out", str(tmp_path)]) == 0
    page = (tmp_path / "index.html").read_text()
    assert len(_images(page)) == len(FIGURES) + len(SEED_FIGURES)
    if runs == "reference":
        assert "Only the reference ran: nothing to compare." in page


def _refuse_everything_in(monkeypatch, modules, why):
    """Make every function defined in `modules` raise, wherever it is called from."""
    import inspect

    def refuse(*args, **kwargs):
        raise AssertionError(why)

    for module in modules:
        for name, value in vars(module).items():
            if inspect.isfunction(value) and value.__module__ == module.__name__:
                monkeypatch.setattr(module, name, refuse)


def test_another_car_calls_nothing_of_the_seed_material(tmp_path, monkeypatch):
    # The seed's claims, calibrated car and parameter claims are an extension: a car that is
    # not the seed's gets none of it computed or drawn, and results.json says null for it.
    from crashval.comparisons import seed

    _refuse_everything_in(monkeypatch, [seed, seed.claims, seed.parameter_claims, seed.sections],
                          "the seed's material ran for another car")
    assert main(["run", str(ROOT / "scenarios" / "unequal-gap.toml"), "--engines", "exudyn",
                 "--out", str(tmp_path)]) == 0
    results = json.loads((tmp_path / "results.json").read_text())
    assert all(results[key] is None for key in seed.KEYS)
    page = (tmp_path / "index.html").read_text()
    assert "The seed's claims" not in page and not any((tmp_path / f).exists() for f in SEED_FIGURES)


def test_report_rebuilds_without_running_any_engine(seed_report, tmp_path, monkeypatch, capsys):
    import shutil

    folder = tmp_path / "copy"
    shutil.copytree(seed_report, folder)
    (folder / "index.html").unlink()
    for name, _ in FIGURES:
        (folder / name).unlink()

    # Every integrator, the exact solution, the batch kernel and every engine refuse to run,
    # under every name a module imported them by.
    from crashval.reference import batch, exact, integrators

    forbidden = {integrators.solve, integrators.integrate, exact.solve_exact, batch.run, engines.run}
    forbidden |= {e.run for e in engines.registry().values()}

    def refuse(*args, **kwargs):
        raise AssertionError("crashval report ran an engine")

    for module in list(sys.modules.values()):
        if getattr(module, "__name__", "").startswith("crashval"):
            for name, value in list(vars(module).items()):
                if callable(value) and any(value is f for f in forbidden):
                    monkeypatch.setattr(module, name, refuse)
    for engine in engines.registry().values():
        monkeypatch.setitem(engines.registry(), engine.name, dataclasses.replace(engine, run=refuse))
    assert main(["report", str(folder)]) == 0
    assert (folder / "index.html").read_text() == (seed_report / "index.html").read_text()


@pytest.mark.parametrize("damage", ["missing", "corrupt"])
def test_report_of_a_bad_folder_is_exit_2(tmp_path, capsys, damage):
    if damage == "corrupt":
        (tmp_path / "results.json").write_text("{not json")
        (tmp_path / "trajectories.npz").write_bytes(b"junk")
    assert main(["report", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("crashval: error: results_dir:") and err.count("\n") == 1


def _damaged(doc, how):
    if how == "a list":
        return [doc]
    if how == "no comparison":
        del doc["comparison"]
    elif how == "no runs":
        doc["runs"] = {}
    elif how == "a metric that is text":
        doc["runs"]["exudyn"]["metrics"]["peak_contact_force_kN"] = "big"
    elif how == "an unknown status":
        doc["runs"]["exudyn"]["status"] = "great"
    return doc


@pytest.mark.parametrize("how, words", [
    ("a list", "the document must be a JSON object"), ("no comparison", "comparison must map"),
    ("no runs", "runs must hold the reference's run"),
    ("a metric that is text", "runs.exudyn.metrics must be of type dict[str, float | None]"),
    ("an unknown status", "runs.exudyn.status must be one of"), ("a truncated npz", "BadZipFile"),
])
def test_report_of_a_damaged_run_folder_names_what_is_wrong_and_writes_nothing(seed_report, tmp_path, refused,
                                                                               how, words):
    # Each was a traceback, some after writing seven figures (issue 12).
    import shutil

    folder = tmp_path / "copy"
    shutil.copytree(seed_report, folder, ignore=shutil.ignore_patterns("*.png", "index.html"))
    if how == "a truncated npz":
        data = (folder / "trajectories.npz").read_bytes()
        (folder / "trajectories.npz").write_bytes(data[: len(data) // 3])
    else:
        doc = json.loads((folder / "results.json").read_text())
        (folder / "results.json").write_text(json.dumps(_damaged(doc, how)))
    refused(["report", str(folder)], words, folder / "index.html")
    assert not list(folder.glob("*.png"))


def test_plastic_report_plots_the_hysteresis_loops(tmp_path):
    assert main(["run", "--preset", "seed-plastic", "--engines", "pybullet:exact", "--out", str(tmp_path)]) == 0
    page = (tmp_path / "index.html").read_text()
    assert len(_images(page)) == len(FIGURES) + 1 + len(SEED_FIGURES) and "fig8_crush_curves.png" in page
    assert (tmp_path / "fig8_crush_curves.png").stat().st_size > 10_000


def test_decimated_lines_keep_every_extremum_a_pixel_can_show():
    # figures.keep thins a 15001-sample history to a few thousand points: each of BINS runs
    # of samples keeps its minimum and maximum, so the peaks (a 1-sample spike included)
    # stay exactly where they were.
    from crashval.comparisons.render.figures import BINS, keep

    rng = np.random.default_rng(5)
    y = np.cumsum(rng.normal(size=15001))
    y[7777] = 1e3  # a one-sample spike
    idx = keep(y)
    assert len(idx) <= 2 * BINS + 2 + 15001 % BINS and np.all(np.diff(idx) > 0)
    assert idx[0] == 0 and idx[-1] == 15000 and 7777 in idx
    width = 15001 // BINS
    bins = y[:BINS * width].reshape(BINS, width)
    kept = np.zeros(15001, bool)
    kept[idx] = True
    for b in range(BINS):  # every bin's extremes are kept
        assert kept[b * width + np.argmax(bins[b])] and kept[b * width + np.argmin(bins[b])]
    short = np.arange(100.0)
    assert np.array_equal(keep(short), np.arange(100))
