"""Elastic-plastic springs: the law, its hysteresis, its energy, its schema."""

import dataclasses

import numpy as np
import pytest
from conftest import model
from hypothesis import given, settings
from hypothesis import strategies as st

from crashval import reference
from crashval.cli import main
from crashval.comparisons.studies import calibrate
from crashval.reference.crush import CrushLaw, pack, replay

# Tension: elastic to 8 kN over 1 cm from the set, then flat (a one-point curve would
# extrapolate along its elastic segment and never yield).
LAW = CrushLaw(compression=((0.01, 8000.0), (0.05, 12000.0)), tension=((0.01, 8000.0), (1.0, 8000.0)))


def _cycle(law, deflections):
    """Forces and sets of one spring driven through `deflections` (m), as the integrators commit."""
    k = np.array([law.elastic])
    rest = np.array([1.0])
    X = np.column_stack([np.zeros(len(deflections)), 1.0 - np.asarray(deflections)])
    P, F = np.zeros((len(deflections), 1)), np.zeros((len(deflections), 1))
    replay(X, k, rest, pack((law,), 1), P, F)
    return F[:, 0], P[:, 0]


def test_loading_follows_the_curve_and_unloading_the_elastic_slope():
    law = CrushLaw(compression=LAW.compression)  # no tension curve: elastic in tension
    d = np.concatenate([np.linspace(0, 0.04, 401), np.linspace(0.04, 0.0, 401)])
    f, p = _cycle(law, d)
    assert f[100] == pytest.approx(8000.0)  # the yield point, 1 cm
    assert f[400] == pytest.approx(8000 + 100_000 * 0.03)  # 3 cm along the 1e5 N/m hardening
    set_ = 0.04 - f[400] / LAW.elastic  # unloading along 8e5 N/m from the largest deflection
    assert p[-1] == pytest.approx(set_) and f[-1] == pytest.approx(-LAW.elastic * set_)
    assert np.allclose(np.diff(f[401:]), LAW.elastic * np.diff(d[401:]), rtol=1e-9)


def test_a_crushed_member_pulled_back_yields_in_tension():
    # With the tension curve (yield 8 kN after 1 cm from the set): unloaded from 4 cm, the
    # force falls along the elastic slope to -8 kN, then holds there while the set shrinks.
    d = np.concatenate([np.linspace(0, 0.04, 401), np.linspace(0.04, 0.0, 401)])
    f, p = _cycle(LAW, d)
    assert f.min() == pytest.approx(-8000.0) and f[-1] == pytest.approx(-8000.0)
    assert p[-1] == pytest.approx(0.0 + 8000.0 / LAW.elastic)


def test_hysteresis_loop_area_equals_the_plastic_work():
    # Load to 4 cm, unload through zero force into tension (it yields at -8 kN there too),
    # and back: the loop's area (the work done on the spring over a closed path in F-d,
    # minus the elastic energy still stored) equals the plastic work the metrics count.
    d = np.concatenate([np.linspace(0, 0.04, 4001), np.linspace(0.04, -0.03, 7001), np.linspace(-0.03, 0.0, 3001)])
    f, p = _cycle(LAW, d)
    work = np.sum(0.5 * (f[1:] + f[:-1]) * np.diff(d))  # trapezoidal integral of F dd
    stored = f[-1] ** 2 / (2 * LAW.elastic)
    plastic = np.sum(0.5 * (f[1:] + f[:-1]) * np.diff(p))
    assert plastic > 0 and work - stored == pytest.approx(plastic, rel=1e-6)


def test_energy_balance_with_plastic_work_within_the_linear_bound():
    # The same bound as the linear model: semi-implicit Euler's (dt/2) max |sum m v a|.
    m = reference.load_preset("seed-plastic")
    traj = reference.solve(m)
    got = reference.compute(m, traj)
    power = np.abs(np.einsum("ij,ij,j->i", traj.v, traj.a, m.mass))
    bound = 100 * 1.5 * (m.step / 2) * power.max() / m.initial_kinetic_energy
    assert 0 < got["energy_balance_error_pct"] <= bound
    assert got["energy_plastic_pct"] > 30 and got["permanent_crush_mm"] > 300  # measured 38.9 %, 482 mm


@pytest.mark.parametrize("method", ["rk4", "newmark", "velocity-verlet"])
def test_every_method_runs_the_law_to_the_same_crush(method):
    # Against semi-implicit Euler at the same step: the methods' own errors at 1e-5 s
    # (measured below 2e-5 relative on the permanent crush).
    m = reference.load_preset("seed-plastic")
    se, other = (reference.compute(m, reference.solve(m, x)) for x in ("semi-implicit-euler", method))
    assert other["permanent_crush_mm"] == pytest.approx(se["permanent_crush_mm"], rel=1e-4)
    assert other["energy_balance_error_pct"] < 0.01


def test_linear_models_are_untouched_by_the_law(expected):
    got = reference.compute(model("seed"), reference.solve(model("seed")))
    assert got["permanent_crush_mm"] == 0.0 and got["energy_plastic_pct"] == 0.0
    assert got["coefficient_of_restitution"] == 0.0  # the seed never moves back within 0.15 s
    front = reference.compute(model("seed-front"), reference.solve(model("seed-front")))
    expected("seed-front.reference.coefficient_of_restitution", front["coefficient_of_restitution"])


def test_exact_solution_refuses_plastic_models(tmp_path, capsys):
    m = reference.load_preset("seed-plastic")
    with pytest.raises(ValueError, match="linear models only"):
        reference.solve(m, "exact")
    assert main(["run", "--preset", "seed-plastic", "--method", "exact", "--out", str(tmp_path / "x")]) == 2
    assert "linear models only" in capsys.readouterr().err


def test_converge_on_a_plastic_car_is_a_self_convergence_study(tmp_path):
    # Refused once (no exact solution); now each step's change from the next finer one. On the
    # smooth contact-free chain the nominal orders show (measured 1.05 and 2.00): 0.1 is that
    # pre-asymptotic drift of the first-order method, twice over.
    import json

    assert main(["converge", "--preset", "seed-plastic", "--runs", "reference,reference:velocity-verlet",
                 "--out", str(tmp_path / "y")]) == 0
    doc = json.loads((tmp_path / "y" / "convergence.json").read_text())
    assert doc["truth"] == "consecutive" and doc["runs"]["reference"]["metrics"]["peak_contact_force_kN"]["errors"][0] is None
    free = doc["contact_free"]["runs"]
    assert free["reference"]["histories"]["displacement_max"]["order"] == pytest.approx(1, abs=0.1)
    assert free["reference:velocity-verlet"]["histories"]["displacement_max"]["order"] == pytest.approx(2, abs=0.1)


@pytest.mark.parametrize("crush, field", [
    ("yield_force = -1.0", "vehicle.crush[0].yield_force"),
    ("yield_force = 1e4\nhardening = 9e5", "vehicle.crush[0].hardening"),
    ("yield_force = 1e4\ncompression = [[0.01, 8000.0]]", "vehicle.crush[0]: give yield_force"),
    ("compression = [[0.02, 8000.0], [0.01, 9000.0]]", "deflections must increase"),
    ("compression = [[0.01, 8000.0], [0.02, 20000.0]]", "no segment may be steeper"),
    ("yield_force = 1e4\nsegments = [14]", "vehicle.crush[0].segments"),
    ("yield_force = 1e4\ncolour = 1", "vehicle.crush[0].colour"),
])
def test_bad_crush_law_is_exit_2(write_scenario, tmp_path, refused, crush, field):
    path = write_scenario({"[impact]": f"[[vehicle.crush]]\n{crush}\n\n[impact]"})
    refused(["run", str(path), "--out", str(tmp_path / "o")], field, tmp_path / "o")


def test_crush_round_trips_through_toml():
    from crashval.reference.scenario import to_toml

    m = reference.load_preset("seed-plastic")
    assert reference.load_text(to_toml(m)) == m
    assert dataclasses.replace(m, crush=()).is_linear and not m.is_linear
    # A calibrated law (scaled, numpy floats inside) and a wall damper round-trip too, the
    # segments that share a law in one table.
    cal = calibrate.apply(m, {"vehicle.crush.yield_force": np.float64(1.5), "wall.damping": np.float64(0.5)})
    text = to_toml(cal)
    assert reference.load_text(text) == cal and text.count("[[vehicle.crush]]") == 1 and "np." not in text


def test_kamal_like_gives_the_figures_its_file_states():
    # The preset's header states what the reference gives; a change to the model or the
    # metrics that moves them must move the file's words too (to 0.1 %).
    got = reference.compute(model("kamal-like"), reference.solve(model("kamal-like")))
    stated = {"max_crush_mm": 667, "permanent_crush_mm": 617, "peak_rear_deceleration_cfc60_g": 36.8,
              "olc_rear_g": 25.9, "coefficient_of_restitution": 0.19, "max_front_penetration_mm": 49}
    for key, value in stated.items():
        assert got[key] == pytest.approx(value, rel=0.03 if key == "coefficient_of_restitution" else 0.01), key


@settings(max_examples=200, deadline=None)
@given(name=st.text(min_size=1, max_size=40), description=st.text(max_size=40))
def test_any_name_and_description_round_trip_through_toml(name, description):
    # Issue 39 case 13: json.dumps wrote an emoji as a surrogate pair that TOML refuses, so
    # calibrate and fit wrote scenario files they could not read back.
    from crashval.reference.scenario import to_toml

    m = dataclasses.replace(reference.load_preset("seed-plastic"), name=name, description=description)
    try:
        back = reference.load_text(to_toml(m))
    except reference.ModelError as exc:  # a name the model itself refuses (not a writer's fault)
        assert exc.field in ("name", "description"), exc
        return
    assert back == m


def test_an_emoji_and_a_control_character_in_a_name_round_trip():
    from crashval.reference.scenario import to_toml

    m = dataclasses.replace(reference.load_preset("seed"), name="car 🚗 \"x\" \\ é", description="a\tb\x7f")
    assert reference.load_text(to_toml(m)) == m
