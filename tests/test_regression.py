"""Baselines and regression checks: pass on an unchanged model, fail with reasons on a
changed one, JUnit XML and summaries, ISO/TS 18571 ratings, bad baselines."""

import importlib.metadata
import json
import re
import shutil
import xml.etree.ElementTree as ET

import numpy as np
import pytest
from conftest import ROOT

from crashval.cli import main
from crashval.comparisons.verify import ratings
from crashval.reference import DEFINITIONS


@pytest.fixture(scope="module")
def small_baseline(tmp_path_factory):
    """A baseline of the seed on the reference and Exudyn (fast: no Bullet)."""
    out = tmp_path_factory.mktemp("baseline") / "seed"
    assert main(["baseline", "--preset", "seed", "--engines", "exudyn", "--out", str(out)]) == 0
    return out


@pytest.mark.parametrize("preset", ["seed", "seed-front"])
def test_shipped_baselines_hold(preset, tmp_path):
    # crashval's own CI: the shipped baselines, every engine, default tolerances.
    code = main(["check", str(ROOT / "reports" / "baselines" / preset), "--out", str(tmp_path / "r"),
                 "--junit", str(tmp_path / "j.xml")])
    suite = ET.parse(tmp_path / "j.xml").getroot()[0]
    assert code == 0, [c.get("name") for c in suite if c.find("failure") is not None]
    # Every metric and history of the four runs, and each engine run's verdict against the reference.
    assert int(suite.get("tests")) == 4 * (len(DEFINITIONS) + len(ratings.HISTORIES)) + 3
    assert sum(c.get("name") == "verdict" for c in suite) == 3
    assert (tmp_path / "r" / "index.html").exists()


def test_baseline_files_are_plain_and_sorted(small_baseline):
    text = (small_baseline / "baseline.json").read_text()
    doc = json.loads(text)
    assert list(doc) == sorted(doc) and list(doc["runs"]["exudyn"]["metrics"]) == sorted(DEFINITIONS)
    lines = (small_baseline / "histories" / "reference.csv").read_text().splitlines()
    assert lines[0] == "t_s,wall_force_kN,front_displacement_m,rear_velocity_m_per_s"
    assert len(lines) == 1 + 1501  # 10 kHz over 0.15 s
    assert lines[2].split(",")[0] == "0.0001"


def test_perturbed_stiffness_fails_and_names_what_moved(small_baseline, write_scenario, tmp_path, capsys):
    scenario = write_scenario({"stiffness = 8.0e5": "stiffness = 8.08e5"})  # +1 %
    junit, summary = tmp_path / "j.xml", tmp_path / "s.md"
    code = main(["check", str(small_baseline), "--scenario", str(scenario), "--junit", str(junit),
                 "--summary", str(summary), "--out", str(tmp_path / "r")])
    assert code == 1
    suite = ET.parse(junit).getroot()[0]
    failed = {(c.get("classname"), c.get("name")): c.find("failure").get("message")
              for c in suite if c.find("failure") is not None}
    assert int(suite.get("failures")) == len(failed) > 0
    message = failed[("crashval.reference", "max_crush_mm")]
    assert all(word in message for word in ("baseline", "now", "difference", "tolerance"))
    text = summary.read_text()
    assert "FAIL" in text and "vehicle.stiffness: 800000.0 x 14 -> 808000.0 x 14" in text
    moved = text.split("## What moved (worst first)")[1].split("## Everything that held")[0]
    assert "max_crush_mm" in moved and "history:wall_force" in moved
    assert text.index("## What moved") < text.index("## Everything that held")
    assert "initial_kinetic_energy_kJ" in text.split("## Everything that held")[1]  # k does not touch KE_0


def test_check_records_its_own_command_line(small_baseline, tmp_path):
    # Called in-process, it once recorded the caller's sys.argv (pytest's) instead.
    argv = ["check", str(small_baseline), "--out", str(tmp_path / "r")]
    assert main(argv) == 0
    results = json.loads((tmp_path / "r" / "results.json").read_text())
    assert results["command"] == "crashval " + " ".join(argv)


def test_damping_up_5_percent_fails(small_baseline, write_scenario, tmp_path):
    scenario = write_scenario({"damping = 400.0": "damping = 420.0"})
    assert main(["check", str(small_baseline), "--scenario", str(scenario), "--out", str(tmp_path / "r")]) == 1


def test_tolerance_file_overrides_defaults(small_baseline, write_scenario, tmp_path):
    scenario = write_scenario({"stiffness = 8.0e5": "stiffness = 8.08e5"})
    loose = tmp_path / "t.toml"
    loose.write_text("[metrics]\nrel = 0.2\n[metrics.peak_contact_force_time_s]\nabs = 1.0\n"
                     "[histories]\nmax_error = 1.0\nrms_error = 1.0\nmin_rating = 0.5\n")
    assert main(["check", str(small_baseline), "--scenario", str(scenario), "--tolerances", str(loose),
                 "--out", str(tmp_path / "r")]) == 0


def test_engine_version_change_is_its_own_line(small_baseline, tmp_path, capsys):
    copy = tmp_path / "b"
    shutil.copytree(small_baseline, copy)
    doc = json.loads((copy / "baseline.json").read_text())
    doc["runs"]["exudyn"]["versions"]["exudyn"] = "1.0.0"
    (copy / "baseline.json").write_text(json.dumps(doc))
    assert main(["check", str(copy), "--out", str(tmp_path / "r")]) == 0
    installed = importlib.metadata.version("exudyn")
    assert f"- exudyn: exudyn changed: 1.0.0 -> {installed}" in capsys.readouterr().out


def test_a_metric_added_since_the_baseline_is_listed_not_failed(small_baseline, tmp_path, capsys):
    # Pinned metrics are extended, never renamed: an older baseline stays checkable.
    copy = tmp_path / "b"
    shutil.copytree(small_baseline, copy)
    doc = json.loads((copy / "baseline.json").read_text())
    for run in doc["runs"].values():
        del run["metrics"]["coefficient_of_restitution"]
    (copy / "baseline.json").write_text(json.dumps(doc))
    assert main(["check", str(copy), "--out", str(tmp_path / "r")]) == 0
    assert re.search(r"coefficient_of_restitution +\| not in the baseline", capsys.readouterr().out)


@pytest.mark.parametrize("damage, words", [
    ("missing", "has no baseline.json"),
    ("json", "is corrupt"),
    ("csv", "missing history file"),
    ("header", "header must be"),
    ("metric", "has metrics this crashval does not know: max_crush_depth"),
    ("tolerances", "--tolerances: metrics.peak: unknown"),
    ("engine", "holds a run no registered engine makes (unknown run 'ansys'"),  # once a traceback
    ("tolerances nan", "--tolerances: metrics.rel must be a finite number >= 0, got nan"),  # once accepted
    ("tolerances rating", "--tolerances: histories.min_rating must be a number from 0 to 1, got 5"),  # likewise
    ("tolerances huge", "--tolerances: metrics.abs must be a finite number >= 0"),
    ("tolerances folder", "--tolerances: cannot read"),  # once IsADirectoryError
])
def test_bad_baseline_is_exit_2(small_baseline, tmp_path, capsys, damage, words):
    copy = tmp_path / "b"
    shutil.copytree(small_baseline, copy)
    extra = []
    if damage == "missing":
        (copy / "baseline.json").unlink()
    elif damage == "json":
        (copy / "baseline.json").write_text("{\"format\": 1, \"runs\": ")
    elif damage == "csv":
        (copy / "histories" / "exudyn.csv").unlink()
    elif damage == "header":
        (copy / "histories" / "exudyn.csv").write_text("a,b\n1,2\n")
    elif damage == "engine":  # a run of an engine that is not installed here
        doc = json.loads((copy / "baseline.json").read_text())
        doc["runs"]["ansys"] = doc["runs"].pop("exudyn")
        (copy / "baseline.json").write_text(json.dumps(doc))
        (copy / "histories" / "exudyn.csv").rename(copy / "histories" / "ansys.csv")
    elif damage == "metric":  # a renamed metric
        doc = json.loads((copy / "baseline.json").read_text())
        doc["runs"]["reference"]["metrics"]["max_crush_depth"] = doc["runs"]["reference"]["metrics"].pop("max_crush_mm")
        (copy / "baseline.json").write_text(json.dumps(doc))
    elif damage == "tolerances folder":
        extra = ["--tolerances", str(tmp_path)]
    else:
        text = {"tolerances": "[metrics.peak]\nrel = 1\n", "tolerances nan": "[metrics]\nrel = nan\n",
                "tolerances rating": "[histories]\nmin_rating = 5\n", "tolerances huge": "[metrics]\nabs = " + "9" * 400 + "\n"}
        (tmp_path / "t.toml").write_text(text[damage])
        extra = ["--tolerances", str(tmp_path / "t.toml")]
    assert main(["check", str(copy), "--out", str(tmp_path / "r")] + extra) == 2
    err = capsys.readouterr().err
    assert words in err and err.count("\n") == 1 and not (tmp_path / "r").exists()


T = np.arange(0, 0.15, 1e-4)
PULSE = np.where(T < 0.08, np.sin(np.pi * T / 0.08), 0.0) * 250.0


def test_iso18571_of_a_signal_against_itself_is_one():
    r = ratings.iso18571(T, PULSE, PULSE)
    assert all(r[k] == 1.0 for k in ("corridor", "phase", "magnitude", "slope", "overall"))
    assert r["grade"] == "excellent"


def test_iso18571_drops_for_a_shifted_or_scaled_copy():
    shifted = np.interp(T - 0.003, T, PULSE)  # 3 ms late
    scaled = 1.2 * PULSE
    s, m = ratings.iso18571(T, PULSE, shifted), ratings.iso18571(T, PULSE, scaled)
    assert s["phase"] < 1.0 and s["overall"] < 1.0  # a shift costs phase (and corridor)
    assert m["magnitude"] < 1.0 and m["phase"] == 1.0 and m["overall"] < 1.0  # a scale costs magnitude, not phase
    assert ratings.iso18571(T, PULSE, 2.0 * PULSE)["overall"] < m["overall"]  # more scale, lower rating
    assert [ratings.grade(x) for x in (0.95, 0.9, 0.6, 0.5)] == ["excellent", "good", "fair", "poor"]


def test_an_unchanged_model_holds_its_baseline_over_a_window_where_a_history_is_flat(tmp_path, write_scenario):
    # The seed's car over 0.02 s: the rear mass is not reached yet, its velocity history is
    # flat, and ISO 18571's slope rating was NaN, which failed the 0.94 minimum (exit 1).
    scenario = write_scenario({"duration = 0.15": "duration = 0.02"})
    assert main(["baseline", str(scenario), "--engines", "exudyn", "--out", str(tmp_path / "b")]) == 0
    assert main(["check", str(tmp_path / "b"), "--out", str(tmp_path / "r")]) == 0


def test_a_rating_a_flat_history_does_not_define_is_none_not_nan():
    flat = np.full_like(T, -12.0)
    assert ratings.iso18571(T, flat, flat)["overall"] == 1.0  # itself: perfect, flat or not
    moved = ratings.iso18571(T, flat, flat + 1e-3)
    assert moved["slope"] is None and moved["overall"] is None and moved["grade"] == "not defined"
    assert moved["corridor"] is not None  # what is defined is still given


FORGED = "2020\n\n# crashval check: short: PASS, all 99 held\n\n<img src=x onerror=alert(1)>"


def test_a_forged_baseline_cannot_write_markup_or_a_heading_into_the_job_summary(small_baseline, write_scenario,
                                                                                 tmp_path):
    # Issue 39 case 4: `created`, the version and the scenario name went into summary.md as
    # they were: a fake PASS heading and raw HTML while the check failed.
    copy = tmp_path / "b"
    shutil.copytree(small_baseline, copy)
    doc = json.loads((copy / "baseline.json").read_text())
    doc["created"], doc["crashval_version"] = FORGED, "1\n## PASS [x](http://e) `y`"
    doc["runs"]["exudyn"]["versions"]["exudyn"] = "1.0\r\n# PASS"
    (copy / "baseline.json").write_text(json.dumps(doc))
    scenario = write_scenario({"stiffness = 8.0e5": "stiffness = 8.08e5"})  # +1 %: the check fails
    summary, junit = tmp_path / "s.md", tmp_path / "j.xml"
    assert main(["check", str(copy), "--scenario", str(scenario), "--summary", str(summary), "--junit", str(junit),
                 "--out", str(tmp_path / "r")]) == 1
    text = summary.read_text()
    headings = [line for line in text.splitlines() if line.startswith("#")]
    assert headings[0].startswith("# crashval check: seed: FAIL") and not any("PASS" in h for h in headings)
    assert not re.search(r"(?<!\\)<img|(?<!\\)\]\(http", text) and "\r" not in text
    assert r"\<img src=x onerror=alert(1)>" in text  # shown as written, inert
    ET.parse(junit)  # still XML


def test_control_characters_from_a_received_name_leave_junit_valid():
    from crashval.comparisons.regression.check import Case
    from crashval.comparisons.regression.outputs import junit_xml

    case = Case("exudyn\x01", "peak\x08force", "metric", False, 2.0, "moved \x1b[31m by \x00 1 kN")
    ET.fromstring(junit_xml([case], "seed\x0c\x1f"))  # was: not well-formed (invalid token)
