"""The verdict tests the stated cause (comparisons.verify.verdict), and catches what it guards
against: a run that lost its mechanism, mirrored it, went half-way, or overshot it.

The values given to the verdict are made from the prediction itself (no engine runs): for
every variant whose basis is a mechanism, on the seed,
    v = r (the mechanism lost), 2 r - p (its sign flipped), (r + p) / 2, r + 1.001 (p - r);
each metric must be unexplained exactly where |v - p| exceeds the bound the variant states.
"""

import dataclasses
import json
import re

import numpy as np
import pytest
from conftest import model

import crashval
from crashval import engines
from crashval.comparisons.regression.check import _verdict_case
from crashval.comparisons.render.summary import verdict_cell
from crashval.comparisons.studies import detection
from crashval.comparisons.verify import verdict
from crashval.comparisons.verify.compare import compare, prediction_of
from crashval.reference import compute, solve

MECHANISMS = [n for n in engines.allowed_runs() if engines.variant_of(n).basis.kind == engines.MECHANISM]
ROWS = {"lost": lambda r, p: r, "mirrored": lambda r, p: 2 * r - p, "half-way": lambda r, p: (r + p) / 2,
        "1.001 x": lambda r, p: r + 1.001 * (p - r)}
MARGIN = 0.01  # a metric whose |v - p| is within 1 % of its bound is left out: the boundary itself is rounding's


@pytest.fixture(scope="module")
def seed():
    m = model("seed")
    traj = solve(m)
    return m, traj, compute(m, traj)


@pytest.mark.parametrize("run_name", MECHANISMS)
@pytest.mark.parametrize("row", list(ROWS))
def test_a_value_off_its_prediction_is_unexplained_by_the_numbers_its_variant_states(seed, run_name, row):
    m, traj, ref = seed
    guess = prediction_of(m, run_name)
    p = guess[0]
    clean = compare(m, run_name, ref, p, traj, traj, prediction=guess)
    assert all(e.ok for e in clean.values())  # the prediction itself is explained
    values = {k: None if r is None else ROWS[row](r, p[k]) for k, r in ref.items()}
    found = compare(m, run_name, ref, values, traj, traj, prediction=guess)
    checked = 0
    for k, e in found.items():
        if e.bound is None:
            continue
        miss = abs(values[k] - p[k])
        if abs(miss - e.bound) <= MARGIN * e.bound:
            continue
        assert e.ok == (miss <= e.bound), (k, values[k], p[k], e.bound)
        checked += 1
    assert checked >= 20
    if row != "1.001 x":  # lost, mirrored, half-way: the run fails
        assert not all(e.ok for e in found.values())


def test_the_seeds_mujoco_overshoot_of_1e_3_fails_where_it_leaves_its_bound(seed):
    m, traj, ref = seed
    guess = prediction_of(m, "mujoco")
    p = guess[0]
    values = {k: None if r is None else r + 1.001 * (p[k] - r) for k, r in ref.items()}
    force = compare(m, "mujoco", ref, values, traj, traj, prediction=guess)["peak_contact_force_kN"]
    # 1e-3 of +26.76 kN is 0.027 kN, far beyond rounding's 7.8e-9 kN.
    assert force.state == "unexplained" and force.bound < 1e-7 and abs(force.residual) > 0.02


@pytest.fixture
def fake_mujoco():
    """An engine registered through the public API with MuJoCo's facts, whose run returns
    what `make(model)` gives."""
    made = {}

    def register(make):
        facts = engines.variant_of("mujoco")
        engine = crashval.Engine("fake-mujoco", (dataclasses.replace(facts, default=False),), lambda v: v,
                                 lambda model, settings: dataclasses.replace(make(model), engine="fake-mujoco",
                                                                             variant=""))
        made["e"] = crashval.register(engine)
    yield register
    crashval.unregister("fake-mujoco")


def test_an_engine_with_mujocos_facts_that_returns_the_reference_fails_the_run(fake_mujoco):
    fake_mujoco(lambda m: solve(m))
    results = crashval.run("seed", engines=["fake-mujoco"])
    assert not results.ok and results.states()["fake-mujoco"] == "unexplained"
    force = results.comparison["fake-mujoco"]["peak_contact_force_kN"]
    assert force.diff == 0 and force.predicted_diff == pytest.approx(26.76, abs=0.01)


def test_an_engine_with_mujocos_facts_whose_difference_is_mirrored_fails_the_run(fake_mujoco):
    from crashval.engines import mujoco_engine
    from crashval.engines.base import linear_wall

    def mirrored(m):
        ref, p = solve(m), mujoco_engine._steps_trajectory(linear_wall(m, "MuJoCo")[0], native=True)
        return dataclasses.replace(ref, x=2 * ref.x - p.x, v=2 * ref.v - p.v, a=2 * ref.a - p.a,
                                   wall_force=np.maximum(2 * ref.wall_force - p.wall_force, 0.0))
    fake_mujoco(mirrored)
    results = crashval.run("seed", engines=["fake-mujoco"])
    assert not results.ok
    force = results.comparison["fake-mujoco"]["max_front_penetration_mm"]
    assert force.state == "unexplained" and np.sign(force.diff) == -np.sign(force.predicted_diff)


@pytest.mark.parametrize("run_name", ["reference:rk4", "exudyn:rk44"])
def test_another_method_that_computed_the_seeds_sequence_is_unexplained(seed, run_name):
    # The Richardson check: a method of order >= 2 that returned semi-implicit Euler's values
    # misses the extrapolation by the reference's whole error; its clean run is explained.
    m, traj, ref = seed
    guess = prediction_of(m, run_name)
    lost = compare(m, run_name, ref, dict(ref), traj, traj, prediction=guess)
    richardson = [k for k, e in lost.items() if e.check == verdict.RICHARDSON]
    assert len(richardson) >= 10 and all(not lost[k].ok for k in richardson)
    run = engines.run(m, run_name)
    clean = compare(m, run_name, ref, compute(m, run), traj, run, prediction=guess)
    assert all(e.ok for e in clean.values()) and {e.check for e in clean.values() if e.check} >= {"richardson", "band"}


def test_the_rounding_bound_is_derived_from_the_step_count_and_the_mass_spread():
    seed, camry = model("seed"), model("camry-2018-ncap")
    assert verdict.rounding(seed) == pytest.approx(8 * 15000 * np.finfo(float).eps)
    spread = max(camry.masses) / min(camry.masses)
    assert verdict.rounding(camry) == pytest.approx(8 * camry.n_steps * np.finfo(float).eps * spread ** 0.5)


def test_the_seed_report_shows_measured_predicted_and_the_three_counts(seed_report):
    text = (seed_report / "summary.md").read_text()
    line = next(x for x in text.splitlines() if x.startswith("Verdict: "))
    assert re.fullmatch(r"Verdict: 2 identical, 3 explained \(largest: mujoco, \+10\.1 % peak force, soft contact\), "
                        r"0 unexplained\.", line), line
    table = text.split("## Comparison with the reference")[1].split("Verdict:")[0]
    cells = [c.strip() for row in table.splitlines() if row.startswith("| ") and "metric" not in row
             for c in row.strip("|").split("|")[1:]]
    assert len(cells) == 27 * 5
    assert all(c.split()[0] in ("identical", "explained") for c in cells)
    assert all("predicted" in c or "band" in c or "not defined" in c for c in cells)
    assert not re.search(r"\b(\S+) <= \1\b", table)  # no cell bounds a difference by itself
    html = (seed_report / "index.html").read_text()
    assert "explained +10.12 % (predicted +10.12 %, residual" in html and "amber" not in html


def test_an_explained_run_is_poor_against_the_reference_and_excellent_against_its_explanation(seed_report):
    results = crashval.Results.read(seed_report)
    against, explained = results.ratings["mujoco"]["wall_force"], results.explained_ratings["mujoco"]["wall_force"]
    assert against.grade == "poor" and against.overall < 0.5  # measured 0.474: the soft contact's +10 %
    assert explained.grade == "excellent" and explained.max_error < 1e-9  # measured 3.7e-13
    assert "pybullet:exact" not in results.explained_ratings  # an identical basis: its explanation is the reference
    assert "1.000 excellent, max error" in (seed_report / "summary.md").read_text()


def test_results_json_carries_the_verdicts_numbers_and_a_schema_2_file_still_reads(seed_report):
    doc = json.loads((seed_report / "results.json").read_text())
    entry = doc["comparison"]["mujoco"]["peak_contact_force_kN"]
    assert entry["state"] == "explained" and entry["check"] == "reproduction"
    assert abs(entry["residual"]) <= entry["bound"] < 1e-7 and entry["predicted_diff"] == pytest.approx(26.76, abs=0.01)
    for per in doc["comparison"].values():
        for e in per.values():
            for key in ("state", "diff", "predicted_diff", "residual", "bound", "check", "bound_basis"):
                del e[key]
    doc["schema_version"] = 2
    del doc["explained_ratings"]
    old = crashval.Results.from_dict(doc)
    assert old.explained_ratings == {}
    e = old.comparison["mujoco"]["peak_contact_force_kN"]
    assert e.state is None and e.word == "ok" and verdict_cell(e).startswith("ok ")


def test_a_junit_failure_names_measured_predicted_residual_and_bound(seed):
    m, traj, ref = seed
    found = compare(m, "mujoco", ref, dict(ref), traj, traj)
    case = _verdict_case("mujoco", found, "unexplained")
    assert not case.ok and case.ratio > 1
    assert re.search(r"peak_contact_force_kN: unexplained \+0 % \(predicted \+10\.12 %, residual \S+ > \S+\)",
                     case.message), case.message


@pytest.mark.slow
def test_the_detection_study_catches_every_fault_that_moves_a_metric_and_no_clean_run(seed):
    m = seed[0]
    found = detection.detect(m, ["exudyn", "mujoco", "pybullet:exact"])
    assert found.ok and not found.missed and not any(found.false_alarms.values())
    assert len(found.outcomes) == 3 * 28
    # Every parameter caught at 1e-3 on every run; the identical variant's mechanism faults
    # move nothing (its prediction is the reference itself).
    for run in ("exudyn", "mujoco", "pybullet:exact"):
        assert all(found.smallest(run, k) == 1e-3 for k in list(detection.PARAMETERS) + ["step"])
    silent = {(o.run, o.fault) for o in found.outcomes if not o.caught}
    assert silent == {("pybullet:exact", "mechanism removed"), ("pybullet:exact", "mechanism's sign flipped")}


def test_below_the_seeded_faults_the_verdict_sees_a_parameter_off_by_1e_8(seed):
    # The resolution probe of docs/explanation/tolerances.md: on the seed every parameter at
    # 1e-8 still moves some metric by 17 x its bound or more (measured), so each is caught;
    # a fault that moved no metric beyond its bound would not be (seed-claims' dampers, 0.18).
    found = detection.detect(seed[0], ["exudyn"], sizes=(1e-8, -1e-8))
    assert len(found.outcomes) == 7 * 2 + 2 and not found.false_alarms["exudyn"]
    assert all(o.caught for o in found.outcomes), [(o.fault, o.size, o.moved) for o in found.outcomes if not o.caught]
    assert min(o.moved for o in found.outcomes if o.size) > 1.0  # each moved beyond its bound


def test_the_teach_page_says_an_engines_verdict_against_the_reference():
    from crashval.comparisons.teach import lesson

    m = model("seed")
    shown = lesson.lesson(m, lesson.parse({"engine": "mujoco"}, m))
    assert shown["verdict"]["state"] == "explained"
    assert "against the reference: explained, peak force explained +10.12 % (predicted +10.12 %" in shown["message"]
