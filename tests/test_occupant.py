"""The occupant on a belt: the law, its energy, its schema."""

import numpy as np
import pytest

import reference
from comparisons.cli import main
from conftest import metrics, model, trajectory


def test_belt_only_pulls_past_its_slack():
    m, traj = model("seed-occupant"), trajectory("seed-occupant", "reference")
    e, _, tension = reference.metrics.belt_state(m, traj)
    assert np.all(tension[e <= 0] == 0) and np.all(tension >= 0) and tension.max() > 0
    got = metrics("seed-occupant", "reference")
    assert got["occupant_travel_mm"] > 1e3 * m.occupant.slack  # it took up the slack
    assert got["belt_peak_force_kN"] == pytest.approx(tension.max() / 1e3)


def test_energy_balance_with_the_occupant_within_the_semi_implicit_euler_bound():
    m, traj = model("seed-occupant"), trajectory("seed-occupant", "reference")
    mass = np.append(m.mass, m.occupant.mass)
    v = np.column_stack([traj.v, traj.occupant_v])
    a = np.column_stack([traj.a, traj.occupant_a])
    bound = 100 * 1.5 * (m.step / 2) * np.abs(np.einsum("ij,ij,j->i", v, a, mass)).max() / m.initial_kinetic_energy
    got = metrics("seed-occupant", "reference")
    assert 0 < got["energy_balance_error_pct"] <= bound
    assert got["initial_kinetic_energy_kJ"] == pytest.approx(0.5 * (1400 + 75) * 144 / 1e3)


def test_occupant_metrics_are_null_without_one():
    got, notes = reference.compute_with_notes(model("seed"), trajectory("seed", "reference"))
    assert got["belt_peak_force_kN"] is None and notes["belt_peak_force_kN"] == "no occupant in this scenario"


@pytest.mark.parametrize("method", ["newmark", "generalized-alpha", "velocity-verlet", "rk4"])
def test_every_method_carries_the_occupant(method):
    # Against semi-implicit Euler at the same step: the methods' own errors at dt 1e-5 s.
    m = model("seed-occupant")
    got = reference.compute(m, reference.solve(m, method))
    se = metrics("seed-occupant", "reference")
    for key in ("peak_occupant_deceleration_g", "occupant_travel_mm", "belt_peak_force_kN"):
        assert got[key] == pytest.approx(se[key], rel=1e-3), key
    assert got["energy_balance_error_pct"] < 0.01


def test_banded_methods_need_the_rear_anchor_and_the_exact_solution_refuses():
    import dataclasses

    m = model("seed-occupant")
    front_belted = dataclasses.replace(m, occupant=dataclasses.replace(m.occupant, anchor=3))
    with pytest.raises(ValueError, match="belted to the rear mass only"):
        reference.solve(front_belted, "newmark")
    assert reference.compute(front_belted, reference.solve(front_belted))["belt_peak_force_kN"] > 0
    with pytest.raises(ValueError, match="an occupant on a belt"):
        reference.solve(m, "exact")


@pytest.mark.parametrize("text, field", [
    ("mass = 0.0\nslack = 0.05\nstiffness = 1e5", "occupant.mass"),
    ("mass = 75.0\nslack = -1.0\nstiffness = 1e5", "occupant.slack"),
    ("mass = 75.0\nslack = 0.05\nstiffness = 1e5\nanchor = 15", "occupant.anchor"),
    ("mass = 75.0\nslack = 0.05", "occupant.stiffness: missing"),
    ("mass = 75.0\nslack = 0.05\nstiffness = 1e5\nseat = 1", "occupant.seat"),
])
def test_bad_occupant_is_exit_2(write_scenario, tmp_path, capsys, text, field):
    path = write_scenario({"[time]": f"[occupant]\n{text}\n\n[time]"})
    assert main(["run", str(path), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert field in err and err.count("\n") == 1 and not (tmp_path / "o").exists()
