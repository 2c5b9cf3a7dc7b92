"""The occupant on a belt: the law, its energy, its schema."""

import numpy as np
import pytest
from conftest import metrics, model, trajectory

from crashval import reference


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


@pytest.mark.parametrize("method", ["newmark", "generalized-alpha", "velocity-verlet", "rk4"])
def test_every_method_carries_an_occupant_belted_to_any_mass(method):
    # Belted to mass 3 the belt couples two masses that are not neighbours; the implicit
    # methods eliminate the occupant's row (solve_bordered) and agree with semi-implicit
    # Euler as they do on the rear anchor.
    import dataclasses

    m = model("seed-occupant")
    m = dataclasses.replace(m, occupant=dataclasses.replace(m.occupant, anchor=3))
    se = reference.compute(m, reference.solve(m))
    got = reference.compute(m, reference.solve(m, method))
    assert se["belt_peak_force_kN"] > 0
    for key in ("peak_occupant_deceleration_g", "occupant_travel_mm", "belt_peak_force_kN"):
        assert got[key] == pytest.approx(se[key], rel=1e-3), key
    assert got["energy_balance_error_pct"] < 0.01


def test_the_exact_solution_refuses_an_occupant():
    with pytest.raises(ValueError, match="an occupant on a belt"):
        reference.solve(model("seed-occupant"), "exact")


@pytest.mark.parametrize("text, field", [
    ("mass = 0.0\nslack = 0.05\nstiffness = 1e5", "occupant.mass"),
    ("mass = 75.0\nslack = -1.0\nstiffness = 1e5", "occupant.slack"),
    ("mass = 75.0\nslack = 0.05\nstiffness = 1e5\nanchor = 15", "occupant.anchor"),
    ("mass = 75.0\nslack = 0.05", "occupant.stiffness: missing"),
    ("mass = 75.0\nslack = 0.05\nstiffness = 1e5\nseat = 1", "occupant.seat"),
])
def test_bad_occupant_is_exit_2(write_scenario, tmp_path, refused, text, field):
    path = write_scenario({"[time]": f"[occupant]\n{text}\n\n[time]"})
    refused(["run", str(path), "--out", str(tmp_path / "o")], field, tmp_path / "o")


@pytest.mark.parametrize("scenario", ["seed-claims", "seed-occupant-anchor-3"])
def test_velocity_verlet_holds_the_wall_and_the_belt_to_pushing_and_pulling(scenario):
    # A damped wall only pushes and a belt only pulls. Velocity Verlet's implicit damper
    # solve once ignored that hold, so it integrated another model: its energy error
    # stayed at 0.16 % (seed-claims) and 0.048 % (belt at mass 3) as dt halved. Holding
    # them (the active set) restores second order: halving dt divides the error by 4
    # (measured 3.995 and 4.000).
    import dataclasses

    if scenario == "seed-claims":
        m = model("seed-claims")
    else:
        m = model("seed-occupant")
        m = dataclasses.replace(m, occupant=dataclasses.replace(m.occupant, anchor=3))
    half = dataclasses.replace(m, step=m.step / 2)
    err = [reference.compute(x, reference.solve(x, "velocity-verlet"), names=["energy_balance_error_pct"])
           ["energy_balance_error_pct"] for x in (m, half)]
    assert err[0] < 1e-4 and err[0] / err[1] == pytest.approx(4, rel=0.05)
