"""MuJoCo's variants: the exact one is the reference to rounding, the others are the
mechanisms they state, reproduced step by step with the reference's forces."""

import numpy as np
import pytest
from conftest import metrics, model, trajectory

from crashval import engines, reference
from crashval.engines import mujoco_engine

SCENARIOS = ["seed", "seed-front", "unequal-gap", "seed-plastic", "seed-occupant", "seed-claims", "kamal-like",
             "camry-2018-ncap"]  # every preset and the unequal-gap car
LINEAR = ["seed", "seed-front", "unequal-gap"]  # what the rk4 variant takes


@pytest.mark.parametrize("scenario", SCENARIOS)
def test_exact_is_the_reference_to_1e12_on_peak_force_and_penetration(scenario):
    # Contact off, the wall and the dampers as generalised forces from the step's start:
    # MuJoCo's Euler computes the reference's sequence (measured worst: 2.8e-13 relative,
    # seed-claims' peak force, where the damped wall's force is a difference).
    got, ref = metrics(scenario, "mujoco:exact"), metrics(scenario, "reference")
    for key in ("peak_contact_force_kN", "max_front_penetration_mm"):
        assert got[key] == pytest.approx(ref[key], rel=1e-12, abs=0), key
    assert np.abs(trajectory(scenario, "mujoco:exact").x - trajectory(scenario, "reference").x).max() < 1e-9


@pytest.mark.parametrize("scenario", SCENARIOS)
def test_native_is_its_soft_constraint_solve_to_rounding(scenario):
    # MuJoCo's contact force (K imp p - B v - a_free) / (1 / m_0 + R), reproduced step by
    # step (native_steps). It must differ from the penalty law by far more than rounding:
    # a native run that matched would not be the variant it says.
    # Positions agree to rounding (MuJoCo sums in joint coordinates, the reproduction in
    # absolute ones); the force then to those positions' difference times the stiffnesses it
    # reads them through, the wall's and the front spring's (camry's: 1.9e8 and 9.0e7 N/m on
    # a 0.39 kg node, so 9e-12 m is 1.7e-3 N, 2.2e-9 of its peak; measured), x2.
    m = model(scenario)
    native, ref = trajectory(scenario, "mujoco"), trajectory(scenario, "reference")
    solve = mujoco_engine._steps_trajectory(m, native=True)
    peak = np.abs(ref.wall_force).max()
    dx = np.abs(native.x - solve.x).max()
    assert dx <= 1e-9 * m.length
    stiff = m.wall_stiffness + m.stiffness[0]
    assert np.abs(native.wall_force - solve.wall_force).max() <= 2 * stiff * dx + 1e-9 * np.abs(native.wall_force).max()
    assert np.abs(native.wall_force - ref.wall_force).max() > 1e-2 * peak


@pytest.mark.parametrize("scenario", SCENARIOS)
@pytest.mark.parametrize("run_name", ["mujoco:implicit-damping", "mujoco:implicitfast"])
def test_implicit_damping_is_the_implicit_damper_step_to_rounding(scenario, run_name):
    # (M + dt C) a = F(x, v), the reference's forces (implicit_damping_steps): MuJoCo's Euler
    # with joint damping, and implicitfast, which takes the same step for joint damping;
    # crush sets committed at each step's start, the belt a force from it. The force to the
    # positions' difference times the stiffnesses that read them, as for the native contact.
    m = model(scenario)
    got, ref = trajectory(scenario, run_name), trajectory(scenario, "reference")
    solve = mujoco_engine._steps_trajectory(m, native=False)
    dx = np.abs(got.x - solve.x).max()
    assert dx <= 1e-9 * m.length
    stiff = m.wall_stiffness + m.stiffness[0]
    assert np.abs(got.wall_force - solve.wall_force).max() <= 2 * stiff * dx + 1e-9 * np.abs(ref.wall_force).max()
    assert np.abs(got.a - solve.a).max() <= 1e-9 * np.abs(ref.a).max()
    assert np.abs(got.x - ref.x).max() > 1e-9 * m.length  # another method: not the reference


@pytest.mark.parametrize("scenario", LINEAR)
def test_rk4_is_rk4_with_the_wall_held_over_the_step_to_rounding(scenario):
    # The wall force is set once a step (a generalised force) and MuJoCo's RK4 holds it
    # over its four stages: first order in contact, where the reference's RK4 is fourth.
    m = model(scenario)
    got, ref = trajectory(scenario, "mujoco:rk4"), trajectory(scenario, "reference")
    solve = mujoco_engine._steps_trajectory(m, native=False, rk4=True)
    assert np.abs(got.x - solve.x).max() <= 1e-9 * m.length
    assert np.abs(got.wall_force - solve.wall_force).max() <= 1e-9 * np.abs(ref.wall_force).max()
    assert np.abs(got.a - solve.a).max() <= 1e-9 * np.abs(ref.a).max()


def test_the_contact_parameters_are_the_ones_mujoco_forms():
    # K, B, imp and R as read back from MuJoCo's own constraint row at a penetrating state.
    import mujoco

    m = model("seed-claims")  # a damped wall: B is not 0
    mj = mujoco.MjModel.from_xml_string(mujoco_engine._mjcf(m, engines.parse("mujoco")[2]))
    data = mujoco.MjData(mj)
    data.qpos[0] = -0.01
    mujoco.mj_forward(mj, data)
    K, B, imp, R = mujoco_engine.contact_parameters(m)
    assert data.nefc == 1
    assert data.efc_KBIP[0, :3] == pytest.approx([K, B, imp], rel=1e-12)
    assert data.efc_R[0] == pytest.approx(R, rel=1e-9)


@pytest.mark.parametrize("scenario, run_name, feature", [
    ("bonded", "mujoco", "bonded wall"), ("seed-plastic", "mujoco:rk4", "crush laws"),
    ("seed-occupant", "mujoco:rk4", "an occupant")])
def test_what_a_variant_cannot_express_is_unsupported_with_its_reason(scenario, run_name, feature):
    import dataclasses

    m = dataclasses.replace(model("seed"), wall_bonded=True) if scenario == "bonded" else model(scenario)
    with pytest.raises(NotImplementedError, match=feature):
        engines.run(m, run_name)
    assert reference.compute(m, engines.run(m, "mujoco:exact"))["peak_contact_force_kN"] > 0  # exact has it


def test_each_cause_is_said_with_its_number():
    from crashval.comparisons.verify.compare import compare

    m = model("seed")
    for run_name, words in (("mujoco", "holds back what pushes"), ("mujoco:implicit-damping", "implicitly"),
                            ("mujoco:exact", "generalised forces"), ("mujoco:rk4", "first order")):
        comparison = compare(m, run_name, metrics("seed", "reference"), metrics("seed", run_name),
                             trajectory("seed", "reference"), trajectory("seed", run_name))
        head, detail = engines.variant_of(run_name).cause(m, comparison, trajectory("seed", run_name).settings)
        assert words in head + detail and any(ch.isdigit() for ch in detail), (run_name, head, detail)
        assert all(e.ok for e in comparison.values()), run_name
    assert reference.compute(m, trajectory("seed", "mujoco"))["peak_contact_force_kN"] > 290.0


def test_a_diverging_run_is_not_reset_into_a_bounded_one(tmp_path, monkeypatch):
    # MuJoCo resets the state when an acceleration passes 1e10 and steps on from the start;
    # the adapter ends the history there (NaN), so the run is reported as diverged. Its
    # warning stays with the run, not in a MUJOCO_LOG.TXT where the command was started.
    import dataclasses

    monkeypatch.chdir(tmp_path)
    m = dataclasses.replace(model("seed"), step=0.0085, duration=40.0, wall_bonded=True)  # above 2 / omega_max
    for run_name in ("mujoco:exact", "mujoco:rk4"):
        traj = engines.run(m, run_name)
        diverged, _ = reference.metrics.divergence(m, traj)
        assert diverged is not None and diverged < m.duration, run_name
        assert "unstable" in traj.settings["messages"], traj.settings["messages"]
    assert list(tmp_path.iterdir()) == []


def test_mujocos_integrators_show_their_orders_on_the_contact_free_case():
    # crashval converge sweeps MuJoCo's variants on the contact-free chain too (their
    # `smooth` fact): Euler first order, RK4 fourth (measured 1.00 and 3.95 in the final
    # kinetic energy, steps 4e-5 to 1.28e-3 s, against the exact solution).
    from crashval.comparisons.studies import convergence

    free = convergence.contact_free(model("seed"))
    steps = [4e-5 * 2**i for i in range(6)]
    study = convergence.sweep(free, ["mujoco:exact", "mujoco:rk4", "mujoco:implicit-damping"], steps)
    order = {name: study[name]["metrics"]["final_kinetic_energy_kJ"]["order"] for name in study}
    assert order["mujoco:exact"] == pytest.approx(1, abs=0.1) and order["mujoco:implicit-damping"] == pytest.approx(1, abs=0.1)
    assert order["mujoco:rk4"] == pytest.approx(4, abs=0.2)
    assert all(engines.variant_of(name).smooth for name in study)
