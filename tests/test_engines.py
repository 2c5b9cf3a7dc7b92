"""Every engine against the reference, within its derived tolerance, on every scenario."""

import re

import numpy as np
import pytest
from conftest import metrics, model, trajectory

from crashval import engines, reference
from crashval.comparisons.verify.compare import compare

SCENARIOS = ["seed", "seed-front", "unequal-gap", "seed-plastic", "seed-occupant", "seed-claims", "kamal-like"]
ENGINE_RUNS = ["exudyn", "exudyn:se-start", "pybullet", "pybullet:exact", "mujoco", "mujoco:exact", "mujoco:implicit-damping"]
NO_STAGGERED_START = {"seed-occupant"}  # the staggered start is for the chain alone


def _compare_model(m, run_name):
    runs = {name: engines.parse(name)[0].run(m, engines.parse(name)[2]) for name in ("reference", run_name)}
    return compare(m, run_name, reference.compute(m, runs["reference"]), reference.compute(m, runs[run_name]),
                   runs["reference"], runs[run_name])


def _compare(scenario, run_name):
    return compare(model(scenario), run_name, metrics(scenario, "reference"), metrics(scenario, run_name),
                   trajectory(scenario, "reference"), trajectory(scenario, run_name))


@pytest.mark.parametrize("scenario", SCENARIOS)
@pytest.mark.parametrize("run_name", ENGINE_RUNS)
def test_engine_within_its_tolerance(scenario, run_name):
    if run_name == "exudyn:se-start" and scenario in NO_STAGGERED_START:
        with pytest.raises(NotImplementedError, match="chain alone"):
            trajectory(scenario, run_name)
        return
    result = _compare(scenario, run_name)
    failed = {k: (e.value, e.reference, e.tolerance) for k, e in result.items() if not e.ok}
    assert not failed


def _position_cases(scenarios, runs):
    # With a wall damper (seed-claims) Exudyn's Force sensor samples the contact at the
    # full-step velocity, so its peak force is not a position alone: penetration only there.
    return [(s, r, k) for s in scenarios for r in runs for k in ("peak_contact_force_kN", "max_front_penetration_mm")
            if not (r.startswith("exudyn") and model(s).wall_damping and k == "peak_contact_force_kN")]


@pytest.mark.parametrize("scenario, run_name, key", _position_cases(
    ["seed", "unequal-gap", "seed-plastic", "seed-occupant", "seed-claims", "kamal-like"], ["exudyn", "pybullet:exact"]))
def test_same_positions_as_the_reference_to_1e6(scenario, run_name, key):
    # Exudyn's velocity Verlet has semi-implicit Euler's positions whenever a_0 = 0 (every
    # mass at one speed: both scenarios); Bullet's multibody step with the URDF contact is
    # semi-implicit Euler itself.
    assert metrics(scenario, run_name)[key] == pytest.approx(metrics(scenario, "reference")[key], rel=1e-6)


@pytest.mark.parametrize("scenario, run_name, key", _position_cases(
    [s for s in SCENARIOS if s not in NO_STAGGERED_START], ["exudyn:se-start", "pybullet:exact"]))
def test_same_model_as_the_reference_to_1e6_on_every_scenario(scenario, run_name, key):
    # Started on semi-implicit Euler's staggered grid, Exudyn's velocity Verlet has the
    # reference's positions even with a_0 != 0 (seed-front): Exudyn's model is the
    # reference's model, and what `exudyn` alone shows there is the method's start.
    assert metrics(scenario, run_name)[key] == pytest.approx(metrics(scenario, "reference")[key], rel=1e-6)


def test_seed_front_exudyn_differs_by_the_velocity_verlet_start_exactly(expected):
    # With only the front mass moving, the dampers give a_0 != 0 and velocity Verlet's first
    # step differs from semi-implicit Euler's by h^2 a_0 / 2: Exudyn's peak force is 2e-5
    # off the reference (outside 1e-6), and the reference's own velocity Verlet reproduces
    # Exudyn's whole history to rounding.
    ref, exu = metrics("seed-front", "reference"), metrics("seed-front", "exudyn")
    rel = abs(exu["peak_contact_force_kN"] / ref["peak_contact_force_kN"] - 1)
    expected("seed-front.exudyn.peak_contact_force_rel_diff", rel)
    vv = reference.solve(model("seed-front"), "velocity-verlet-half-step")
    ex = trajectory("seed-front", "exudyn")
    assert np.abs(ex.x - vv.x).max() < 1e-12
    assert np.abs(ex.wall_force - vv.wall_force).max() < 1e-6  # N, of 2.4e5


@pytest.mark.parametrize("scenario", SCENARIOS)
def test_pybullet_native_is_its_implicit_contact_solve_to_rounding(scenario):
    # Bullet's native contact is reproduced step by step (pybullet_engine.native_steps): the
    # force from the end-of-step penetration, with the wall body's default 0.1 N s/m. It
    # must still differ from the reference (a native run that silently matched would mean
    # the variant is not what it says). The first-order model before it, an extra k_w dt
    # wall damper, was 0.8 % off on the seed and failed runs of one to three steps.
    from crashval.engines.pybullet_engine import native_trajectory

    bullet, ref = trajectory(scenario, "pybullet"), trajectory(scenario, "reference")
    solve = native_trajectory(model(scenario))
    peak = np.abs(ref.wall_force).max()
    assert np.abs(bullet.wall_force - solve.wall_force).max() <= 1e-9 * peak
    assert np.abs(bullet.x - solve.x).max() <= 1e-9 * model(scenario).length
    assert np.abs(bullet.wall_force - ref.wall_force).max() > 1e-4 * peak


@pytest.mark.parametrize("steps", [1, 2, 3, 100])
def test_pybullet_native_passes_on_runs_of_a_few_steps(steps):
    # With the damper model, these failed their tolerance (exit 1) on five metrics at one step.
    m = _seed_with({"duration = 0.15": f"duration = {steps * 1e-5!r}"})
    result = _compare_model(m, "pybullet")
    assert all(e.ok for e in result.values()), {k: (e.value, e.reference) for k, e in result.items() if not e.ok}


def test_pybullet_native_history_differs_from_exact():
    native, exact = trajectory("seed", "pybullet"), trajectory("seed", "pybullet:exact")
    assert np.abs(native.wall_force - exact.wall_force).max() > 1e3  # N
    assert np.abs(exact.wall_force - trajectory("seed", "reference").wall_force).max() < 1e-3  # N


def test_every_trajectory_records_its_engine_versions_and_settings():
    for run_name in ENGINE_RUNS:
        traj = trajectory("seed", run_name)
        assert traj.name == run_name
        assert traj.versions and all(traj.versions.values())
        assert traj.settings["dt"] == model("seed").step
    assert trajectory("seed", "exudyn").settings["solver"] == "VelocityVerlet"
    assert trajectory("seed", "exudyn:se-start").settings["start"] == "staggered"
    assert "implementation detail" in trajectory("seed", "pybullet:exact").settings["note"]


def test_seed_peak_time_is_flagged_as_fragile(expected):
    # Two near-equal peaks (263.3 kN at 7 ms, 264.4 kN at 33 ms): the comparison says so.
    note = _compare("seed", "pybullet")["peak_contact_force_time_s"].note or ""
    assert "two near-equal force peaks" in note
    expected("seed.two_peaks_apart_pct", float(re.search(r"\(([0-9.]+) % apart\)", note).group(1)))


def test_an_exudyn_method_with_a_large_error_fails():
    # Forward Euler gains energy: outside the reference's own discretisation error.
    m = model("seed-front")
    traj = engines.run(m, "exudyn:expliciteuler")
    result = compare(m, "exudyn:expliciteuler", metrics("seed-front", "reference"), reference.compute(m, traj),
                     trajectory("seed-front", "reference"), traj)
    assert engines.variant_of("exudyn:expliciteuler").basis.kind == "discretisation"
    assert not result["energy_balance_error_pct"].ok


def test_unknown_runs_are_refused():
    with pytest.raises(engines.UnknownRun, match="allowed: reference"):
        engines.parse("ansys")
    with pytest.raises(engines.UnknownRun, match="native, exact"):
        engines.parse("pybullet:hard")
    assert engines.canonical("exudyn:velocityverlet") == "exudyn"
    assert engines.canonical("pybullet:native") == "pybullet"


def test_plastic_springs_in_exudyn_are_the_reference_half_step_verlet_exactly():
    # The held force in a springForceUserFunction, the sets committed in a pre-step
    # function: the reference's velocity-verlet-half-step with the same law, to rounding.
    vv = reference.solve(model("seed-plastic"), "velocity-verlet-half-step")
    ex = trajectory("seed-plastic", "exudyn")
    assert np.abs(ex.x - vv.x).max() < 1e-11
    assert metrics("seed-plastic", "exudyn")["permanent_crush_mm"] == pytest.approx(
        metrics("seed-plastic", "reference")["permanent_crush_mm"], rel=1e-9)


@pytest.mark.parametrize("run_name", ["exudyn", "pybullet:exact"])
@pytest.mark.parametrize("key", ["belt_peak_force_kN", "occupant_travel_mm", "peak_occupant_deceleration_g"])
def test_occupant_metrics_agree_to_1e6(run_name, key):
    # Bullet's belt is the occupant link's joint force, semi-implicit Euler itself. Exudyn's
    # is a limit stop at -slack: positions equal the reference's, velocities half a step
    # apart, so its belt force (which has a damper) equals the reference's half-step
    # velocity Verlet's, the integrator Exudyn's VelocityVerlet is.
    expected = metrics("seed-occupant", "reference")[key]
    if run_name == "exudyn" and key == "belt_peak_force_kN":
        m = model("seed-occupant")
        expected = reference.compute(m, reference.solve(m, "velocity-verlet-half-step"))[key]
    assert metrics("seed-occupant", run_name)[key] == pytest.approx(expected, rel=1e-6)


@pytest.mark.parametrize("run_name", ["reference", "exudyn", "pybullet", "pybullet:exact"])
def test_a_damped_wall_never_pulls(run_name):
    # seed-claims leaves the wall at 3.9 m/s with a 22.9 kN s/m damper: an unclamped
    # k p - c v (Exudyn's limit-stop law) would pull the car back with up to 82 kN (measured).
    traj = trajectory("seed-claims", run_name)
    m = model("seed-claims")
    leaving = (traj.v[:, 0] > 0) & (traj.x[:, 0] < 0)
    # Where the clamp holds, the contact and the held damper cancel to rounding (pybullet:exact:
    # -3e-10 N of 2.7e5 N). Bullet's native contact is k_w p at the step's end, the damper
    # is held at -k_w p of its start: they may leave about -k_w dt v (measured -17.9 N),
    # which its reproduced contact solve (native_steps) shows too.
    slack = 1e-12 * traj.wall_force.max()
    if run_name == "pybullet":
        from crashval.engines.pybullet_engine import native_trajectory

        slack += -native_trajectory(m).wall_force.min()
    assert leaving.any() and traj.wall_force.min() >= -slack


def test_a_damped_wall_in_exudyn_is_the_reference_half_step_verlet_exactly():
    ref = reference.solve(model("seed-claims"), "velocity-verlet-half-step")
    assert np.max(np.abs(trajectory("seed-claims", "exudyn").x - ref.x)) < 1e-9  # measured 1.3e-13 m


@pytest.mark.parametrize("run_name, method", [("exudyn", "velocity-verlet-half-step"),
                                              ("pybullet:exact", "semi-implicit-euler")])
def test_an_occupant_belted_to_a_front_mass_is_the_reference_exactly(run_name, method):
    # Belted to mass 3 the belt goes slack and taut again with its damper holding the
    # tension at 0, where Exudyn's limit-stop damper would push the occupant (measured:
    # 9.9 mm off before the belt became a symbolic user function with the held law).
    import dataclasses

    m = model("seed-occupant")
    m = dataclasses.replace(m, occupant=dataclasses.replace(m.occupant, anchor=3))
    ref, got = reference.solve(m, method), engines.run(m, run_name)
    assert np.max(np.abs(got.occupant_x - ref.occupant_x)) < 1e-9  # measured 3e-13 and 2e-13 m
    assert np.max(np.abs(got.x - ref.x)) < 1e-9


def _seed_with(replace: dict[str, str]):
    text = reference.preset_text("seed")
    for old, new in replace.items():
        assert old in text, old
        text = text.replace(old, new)
    return reference.load_text(text)


@pytest.mark.parametrize("masses", [60, 64, 100, 127])
def test_pybullet_builds_long_chains_and_matches_the_reference(masses):
    # 60-65 and 100+ masses once failed with "Cannot load URDF file": Bullet corrupted the
    # one-line URDF past about 20 kB. 127 links is the most its API reports (MAX_JOINTS).
    m = _seed_with({"masses = 15": f"masses = {masses}", "duration = 0.15": "duration = 0.004"})
    ref = engines.parse("reference")[0].run(m, engines.parse("reference")[2])
    engine, _, config = engines.parse("pybullet:exact")
    traj = engine.run(m, config)
    scale = np.abs(ref.wall_force).max()
    assert scale > 0 and np.abs(traj.wall_force - ref.wall_force).max() <= 1e-9 * scale  # the same equations


@pytest.mark.parametrize("masses, occupant", [(128, False), (127, True), (reference.scenario.MAX_MASSES, False)])
def test_pybullet_says_which_chains_it_cannot_hold(masses, occupant):
    text = reference.preset_text("seed-occupant" if occupant else "seed")
    m = reference.load_text(text.replace("masses = 15", f"masses = {masses}"))
    engine, _, config = engines.parse("pybullet")
    with pytest.raises(NotImplementedError, match=r"of 128 links|of 1000 links") as info:
        engine.run(m, config)
    assert "127 joints" in str(info.value)


def test_pybullet_exact_with_a_very_stiff_wall_is_the_reference():
    # A 1e12 N/m wall made k_w dt (1e7) outweigh the URDF damping -1000: Bullet then solved
    # its contact implicitly, 52 % off in peak force. The damping now follows k_w dt.
    m = _seed_with({"stiffness = 5.0e6": "stiffness = 1.0e12", "duration = 0.15": "duration = 0.02"})
    ref = engines.parse("reference")[0].run(m, engines.parse("reference")[2])
    engine, _, config = engines.parse("pybullet:exact")
    traj = engine.run(m, config)
    assert np.abs(traj.wall_force - ref.wall_force).max() <= 1e-9 * np.abs(ref.wall_force).max()
    assert traj.settings["contactDamping"] == -20 * 1e12 * m.step


def test_the_schema_limit_is_what_the_reference_and_exudyn_build():
    # 1000 masses (reference.scenario.MAX_MASSES): both build and agree; PyBullet's own limit
    # is 127 links, said as unsupported above.
    m = _seed_with({"masses = 15": f"masses = {reference.scenario.MAX_MASSES}", "duration = 0.15": "duration = 0.002"})
    ref, exu = engines.run(m, "reference"), engines.run(m, "exudyn")
    assert ref.x.shape[1] == 1000 and np.abs(exu.wall_force - ref.wall_force).max() <= 1e-9 * ref.wall_force.max()
