"""The exact solution, the family of integrators, their orders, their stability limits."""

import dataclasses
import json

import numpy as np
import pytest
from conftest import model
from ivp import solve_ivp_events

from crashval import engines, reference
from crashval.cli import main
from crashval.comparisons.studies import convergence, stability

SCENARIOS = ["seed", "seed-front", "unequal-gap"]


@pytest.mark.parametrize("scenario", SCENARIOS)
def test_exact_solution_matches_dop853_with_events(scenario):
    # Target 1e-9 relative on peak force and penetration (measured: 3e-14 to 1e-13). Both
    # are sampled on the scenario's grid; unequal-gap has five separate contacts.
    m = model(scenario)
    exact = reference.solve(m, "exact")
    ivp = solve_ivp_events(m, exact.t)
    assert exact.wall_force.max() == pytest.approx(ivp.wall_force.max(), rel=1e-9)
    assert (-exact.x[:, 0]).max() == pytest.approx((-ivp.x[:, 0]).max(), rel=1e-9)
    assert np.abs(exact.wall_force - ivp.wall_force).max() <= 1e-9 * ivp.wall_force.max()
    assert np.abs(exact.x - ivp.x).max() <= 1e-9 * np.abs(ivp.x - m.x0).max()


def test_exact_solution_on_any_grid():
    # Sampled on a coarse, uneven grid (gaps of up to 100 ms, several contacts inside one)
    # it gives the fine grid's values at the same times.
    m = model("unequal-gap")
    fine = reference.solve(m, "exact")
    picks = np.array([0, 1, 7, 500, 1234, 4000, 9999, 20000])
    coarse = reference.exact.solve_exact(m, fine.t[picks])
    assert np.abs(coarse.x - fine.x[picks]).max() < 1e-12
    assert np.abs(coarse.wall_force - fine.wall_force[picks]).max() < 1e-6  # N, of 3.8e5


def test_exact_solution_conserves_energy_to_the_quadrature():
    # The damper work is a trapezoidal integral of the exact velocities: O(dt^2).
    assert reference.compute(model("seed"), reference.solve(model("seed"), "exact"))["energy_balance_error_pct"] < 1e-5


@pytest.mark.parametrize("method", list(reference.METHODS) + ["generalized-alpha-rho0.5"])
def test_contact_free_observed_order_is_the_order_its_module_declares(method):
    # Within 0.15 of each module's ORDER on a contact-free case (measured 1.02, 2.00, 4.01),
    # and the order the engine registry states for the run is the same fact.
    m = convergence.contact_free(model("seed"))
    name = "reference" if method == "semi-implicit-euler" else f"reference:{method}"
    declared = reference.ORDERS[reference.family(method)]
    assert engines.variant_of(name).order == declared
    study = convergence.sweep(m, [name], [4e-5, 8e-5, 1.6e-4])
    assert study[name]["histories"]["displacement_max"]["order"] == pytest.approx(declared, abs=0.15)


@pytest.fixture(scope="module")
def stability_study():
    return stability.study(model("seed"))


@pytest.mark.parametrize("case", ["bonded wall", "free chain"])
@pytest.mark.parametrize("method", ["semi-implicit-euler", "velocity-verlet", "rk4"])
def test_predicted_and_observed_stability_limits_agree(stability_study, case, method):
    row = stability_study["cases"][case]["methods"][method]
    assert row["observed_over_predicted"] == pytest.approx(1, abs=0.05)  # measured: within 0.03 %
    w_h = row["omega_h_at_limit"]
    expected = {"semi-implicit-euler": 2.0, "velocity-verlet": 2.0, "rk4": 2 * np.sqrt(2)}[method]
    assert w_h == pytest.approx(expected, rel=0.05)  # the undamped theory, less a little for damping


@pytest.mark.parametrize("case", ["bonded wall", "free chain"])
def test_mujoco_variants_are_observed_beside_their_methods_predicted_limits(stability_study, case):
    # Each engine run's own edge, found by running it (engine_limit), beside the limit of the
    # reference method its variant names. mujoco:exact is semi-implicit Euler: the same edge
    # as the reference's own run, to the bisections' resolution. Joint damping taken
    # implicitly only widens it (measured +2.4 % bonded, +9.6 % free); RK4 with the wall held
    # over each step has no edge on the bonded wall: it grows at every step tried.
    rows, own = stability_study["cases"][case]["engines"], stability_study["cases"][case]["methods"]
    exact = rows["mujoco:exact"]
    assert exact["observed_s"] == pytest.approx(own["semi-implicit-euler"]["observed_s"], rel=1e-4)
    assert rows["mujoco:implicit-damping"]["observed_over_predicted"] > 1.01
    if case == "bonded wall":
        assert "unsupported" in rows["mujoco"] and "bonded wall" in rows["mujoco"]["unsupported"]
        assert "unbounded at every step tried" in rows["mujoco:rk4"]["note"]
    else:
        assert rows["mujoco"]["observed_s"] == pytest.approx(exact["observed_s"], rel=1e-9)  # no contact: the same
        assert rows["mujoco:rk4"]["observed_s"] == pytest.approx(own["rk4"]["observed_s"], rel=1e-3)


def test_an_engines_two_run_edge_is_the_edge_its_own_bisection_finds(stability_study):
    # engine_limit takes the reference method's observed limit as the engine's edge when two
    # runs bracket it there (+-EDGE): the search that ignores it, bisection from +-2 % about
    # the predicted limit, finds the same edge on its own.
    m = stability.linear_cases(model("seed"))["free chain"]
    own = stability_study["cases"]["free chain"]["methods"]["semi-implicit-euler"]
    quick, _ = stability.engine_limit(m, "mujoco:exact", own["predicted_s"], own["observed_s"])
    searched, _ = stability.engine_limit(m, "mujoco:exact", own["predicted_s"])
    assert quick == pytest.approx(own["observed_s"], rel=2 * stability.EDGE)
    assert quick == pytest.approx(searched, rel=2e-5)  # the bisection's resolution: 4 % / 2^12


@pytest.mark.parametrize("case", ["bonded wall", "free chain"])
def test_each_method_behaves_as_its_declared_stability_class(stability_study, case):
    # The class is the module's fact (reference.integrators.stability); the study observes it.
    from crashval.reference.integrators import stability as classes

    rows = stability_study["cases"][case]["methods"]
    for method, declared in reference.STABILITY.items():
        row = rows[method]
        if declared == classes.CONDITIONAL:
            assert row["observed_over_predicted"] == pytest.approx(1, abs=0.05), method
        elif declared == classes.UNCONDITIONAL:
            assert row["predicted_s"] is None and row["bounded"], method
        else:  # no limit to find: a growth per step that rises with the step (damping holds the smallest)
            growth = resolved_growth(row["growth"])
            assert "predicted_s" not in row and growth == sorted(growth) and growth[-1] > 0, method


def resolved_growth(rows: list[dict]) -> list[float]:
    """Each step's growth per step, with what is within the study's tolerance of rho = 1 as 0.

    At the smallest steps damping holds the fastest mode below 1 and the largest eigenvalue
    is the free chain's rigid-body pair, 1 + a few 1e-12 of LAPACK rounding: an order between
    two such roundings is not a fact of the method.
    """
    return [g["growth_per_step"] if g["growth_per_step"] > stability.RHO_TOLERANCE else 0.0 for g in rows]


def test_implicit_methods_run_at_1ms_and_forward_euler_grows(stability_study):
    for case in stability_study["cases"].values():
        for method in ("newmark", "generalized-alpha"):
            row = case["methods"][method]
            # rho = 1 to the study's tolerance (the free chain's rigid-body Jordan block rounds
            # to 1 + 2e-9).
            assert row["predicted_s"] is None and row["bounded"]
            assert row["spectral_radius_at"] <= 1 + stability.RHO_TOLERANCE
        growth = resolved_growth(case["methods"]["forward-euler"]["growth"])
        assert growth == sorted(growth) and growth[-1] > 1  # grows faster with the step; 170 % at 0.01 s


def test_gci_recovers_a_known_order_and_limit():
    # phi(h) = 7 + 3 h^2 exactly: p = 2, extrapolated 7, asymptotic ratio 1.
    h = [0.1, 0.2, 0.4]
    g = convergence.gci(h, [7 + 3 * x**2 for x in h])
    assert g["p"] == pytest.approx(2, abs=1e-10) and g["extrapolated"] == pytest.approx(7, rel=1e-12)
    # GCI_32 / (r^p GCI_21) is 1 up to the ratio phi1 / phi2 of the relative errors' denominators.
    assert g["asymptotic_ratio"] == pytest.approx(7.03 / 7.12, rel=1e-12)
    assert g["gci_fine21"] == pytest.approx(1.25 * abs((7.03 - 7.12) / 7.03) / 3, rel=1e-12)
    assert convergence.gci(h, [5, 5, 5])["p"] is None


CHAIN = """
name = "chain6"
[vehicle]
masses = 6
total_mass = 600.0
length = 2.5
stiffness = 5.0e5
damping = 200.0
[impact]
speed = 10.0
moving = "front"
[wall]
stiffness = 5.0e6
gap = 5.0
[time]
duration = 0.15
step = 1.0e-4
"""


def test_default_steps_sit_in_the_asymptotic_range(tmp_path, capsys):
    # Issue 28, item 5: the contact-free chain below, with no --steps, once gave steps up to
    # omega_max h = 1.8 and orders 1.11, 1.15 and 0.757 for first-order methods. Now the
    # defaults keep omega_max h in [0.01, 0.1] or so, say it in convergence.json, and every
    # fixed-step run shows its nominal order to 0.1 (measured worst: 0.967 for
    # mujoco:implicit-damping, 4.011 for mujoco:rk4), in the study and its contact-free part.
    scenario = tmp_path / "chain.toml"
    scenario.write_text(CHAIN)
    assert main(["converge", str(scenario), "--out", str(tmp_path / "o")]) == 0
    capsys.readouterr()
    doc = json.loads((tmp_path / "o" / "convergence.json").read_text())
    assert doc["default_steps"] and doc["omega_h_max"] == 0.1
    for part in (doc, doc["contact_free"]):
        assert 0.005 < min(part["omega_max_h"]) and max(part["omega_max_h"]) <= 0.1
        assert part["runs"], "no run studied"
        for name, entry in part["runs"].items():
            nominal = engines.variant_of(name).order
            for key in ("displacement_max", "displacement_rms"):
                got = entry["histories"][key]["order"]
                assert got == pytest.approx(nominal, abs=0.1), (name, key, got)
                assert entry["histories"][key]["asymptotic"] is True, (name, key, entry["histories"][key])


def test_an_order_outside_the_asymptotic_range_is_flagged_with_finer_steps():
    # Issue 39 case 15: `converge --preset seed` printed RK4's -0.657 on the peak force
    # without a word. Errors of the seed's reference peak force (measured, finest first):
    # pairs 0.845, 0.367, -0.263; a clean C h^2; a flat error (MuJoCo's wall force).
    from crashval.comparisons.studies import ConvergenceResult, convergence

    steps = [4e-5, 8e-5, 1.6e-4, 3.2e-4]
    seed = convergence.observed_order(steps, [9.490e-5, 1.7047e-4, 2.1983e-4, 1.8310e-4])
    clean = convergence.observed_order(steps, [3 * h**2 for h in steps])
    flat = convergence.observed_order(steps, [5.84e-5 * (1 + 1e-3 * i) for i in range(4)])
    assert seed["asymptotic"] is False and seed["pair_orders"][1] == pytest.approx(0.367, abs=1e-3)
    assert clean["asymptotic"] is True and clean["pair_orders"] == pytest.approx([2, 2, 2])
    assert flat["asymptotic"] is False  # an error that does not fall is no convergence
    entry = {"histories": {"wall_force_max": clean}, "metrics": {"peak_contact_force_kN": {**seed, "gci": {}}}}
    doc = {"steps": steps, "runs": {"reference": entry}, "contact_free": {"runs": {}}}
    text = ConvergenceResult(doc, None, None, 0.0).order_table()
    assert "| 0.845 (!) " in text and "| 2 " in text
    assert "reference peak force 0.845, next 0.367" in text and "--steps 1e-05,2e-05,4e-05,8e-05" in text


def test_converge_command_writes_the_study(tmp_path, capsys):
    code = main(["converge", "--preset", "seed", "--runs",
                 "reference,reference:rk4,exudyn,pybullet:exact,reference:dopri5-rtol1e-06",
                 "--steps", "1e-5,2e-5,4e-5", "--out", str(tmp_path)])
    assert code == 0
    doc = json.loads((tmp_path / "convergence.json").read_text())
    entry = doc["runs"]["reference"]["metrics"]["peak_contact_force_kN"]
    assert set(entry) >= {"values", "errors", "order", "gci"} and doc["runs"]["reference"]["steps"] == [1e-5, 2e-5, 4e-5]
    assert entry["order"] == pytest.approx(1, abs=0.1)  # the seed's method: first order in the peak force
    assert set(doc["contact_free"]["runs"]) == {"reference", "reference:rk4"}
    assert (tmp_path / "methods.html").stat().st_size > 100_000 and (tmp_path / "stability.json").exists()
    page = (tmp_path / "methods.html").read_text()  # the contact laws: table, restitution, loops at e = 0.5
    assert '<h2 id="contact-laws">' in page and page.count("<code>gonthier</code>") == 5
    assert "methods_restitution.png" in page and "methods_contact_loops.png" in page
    assert (tmp_path / "methods_contact_loops.png").stat().st_size > 10_000
    # Error control: the adaptive curves of the engines asked for (reference, exudyn), with
    # and without located kinks, on the scenario and the contact-free case.
    work = doc["adaptive"]["cases"]
    assert set(work["scenario"]) == set(work["contact-free"]) == {
        "reference:dopri5", "reference:dopri5-noevents", "reference:bs32", "reference:bs32-noevents",
        "exudyn:dopri5", "exudyn:ode23"}
    located, straddled = work["scenario"]["reference:dopri5"], work["scenario"]["reference:dopri5-noevents"]
    assert all(a < b for a, b in zip(located["peak_force_error"], straddled["peak_force_error"]))
    assert np.all(np.diff(located["peak_force_error"]) < 0) and np.all(np.diff(located["evaluations"]) > 0)
    assert '<h2 id="adaptive">' in page and "times fewer" in page
    assert (tmp_path / "methods_adaptive_work.png").stat().st_size > 50_000
    assert (tmp_path / "methods_adaptive_steps.png").stat().st_size > 10_000
    # An error-controlled run named is kept out of the step sweep (swept over the step it only
    # resampled: drake:rk3's "order" was 1e-6 against its nominal 3) and said so; its curve is
    # the work-precision section's above.
    assert "reference:dopri5-rtol1e-06" not in doc["runs"] and "reference:dopri5-rtol1e-06" in doc["error_controlled"]
    assert "Not in the step sweep: reference:dopri5-rtol1e-06: error-controlled" in page
    err = capsys.readouterr().err
    assert "[1/12] reference dt=1e-05 s" in err and "[12/12]" in err  # progress while it runs: 4 runs x 3 steps


@pytest.mark.parametrize("argv, field", [
    (["converge", "--steps", "1e-5,2e-5"], "--steps: give at least 3"),
    (["converge", "--steps", "1e-5,2e-5,0.5"], "--steps: give at least 3"),
    (["converge", "--steps", "a,b,c"], "--steps:"),
    (["converge", "--runs", "nope"], "--runs: unknown run"),
    (["converge", "--runs", "reference:dopri5,reference:bs32-rtol1e-4"], "--runs: reference:dopri5, reference:bs32-rtol1e-4: "
     "error-controlled, it chooses its own steps"),
    (["run", "--method", "leapfrog"], "--method: unknown method 'leapfrog'"),
    (["run", "--method", "generalized-alpha-rho2"], "rho_inf must be a number in [0, 1]"),
])
def test_bad_study_input_is_exit_2(refused, tmp_path, argv, field):
    refused(argv + ["--out", str(tmp_path / "o")], field, tmp_path / "o")


@pytest.mark.parametrize("method", ["exact", "rk4", "newmark", "dopri5"])
def test_run_with_another_reference_method(tmp_path, capsys, method, expected):
    # pybullet:exact computes semi-implicit Euler's sequence; against another reference
    # method its tolerance absorbs that method's difference from the seed's (the identical
    # basis predicts the seed's method), so it passes. It once accepted exit 0 or 1.
    assert main(["run", "--preset", "seed-front", "--engines", "pybullet:exact", "--method", method,
                 "--out", str(tmp_path)]) == 0
    results = json.loads((tmp_path / "results.json").read_text())
    force = results["comparison"]["pybullet:exact"]["peak_contact_force_kN"]
    expected("seed-front.semi-implicit-euler.peak_contact_force_kN", force["predicted"])
    assert force["ok"]
    assert results["runs"]["reference"]["settings"]["method"] == method
    # The continuous model's peak force, to the method's error at dt 1e-5.
    expected("seed-front.exact.peak_contact_force_kN", results["runs"]["reference"]["metrics"]["peak_contact_force_kN"])


def _commit_then_accelerations(m):
    """The seed's method stepped in Python from the shared force code: crush.commit, then
    forces.commit_impacts (each contact's impact speed), then forces.accelerations, once a
    step (the definition semi_implicit_euler writes out)."""
    from crashval.reference.crush import commit
    from crashval.reference.integrators.forces import accelerations, commit_impacts, initial_state, parameters

    x, v = (a.copy() for a in initial_state(m))
    p = parameters(m)
    X, V, A = (np.empty((m.n_steps + 1, x.shape[0])) for _ in range(3))
    W = np.empty(m.n_steps + 1)
    for j in range(m.n_steps + 1):
        if j < m.n_steps:
            commit(x, p[1], p[3], p[7])
        X[j], V[j] = x, v
        commit_impacts(x, v, p[3], p[6], p[9])
        W[j] = accelerations(x, v, *p, A[j])
        v = v + A[j] * m.step
        x = x + v * m.step
    return X, V, A, W


def _tension_plastic():
    law = reference.crush.CrushLaw(compression=((0.01, 8000.0), (0.05, 12000.0), (0.4, 14000.0)),
                                   tension=((0.01, 8000.0), (1.0, 8000.0)))
    m = model("seed")
    # No stack-up contact (min_length None): this soft car crushes onto it, and its stiffness
    # (2.5e8 N/m) amplifies the two paths' rounding past the bound below. The contact's own
    # code path is held to the bit on a linear chain ("soft-stackup").
    return dataclasses.replace(m, stiffness=(8e5,) * (m.n - 1), crush=(law,) * (m.n - 1), name="tension-plastic",
                               min_length=None)


@pytest.mark.parametrize("case", ["seed", "damped-wall", "bonded", "seed-occupant", "seed-plastic", "kamal-like",
                                  "tension-plastic", "soft-stackup", "hunt-crossley", "hunt-crossley-stackup"])
def test_seed_method_writes_out_the_shared_forces(case):
    # semi_implicit_euler has the force code written out in its loop; it must be the
    # shared code's step: to the bit on a linear model, and on a plastic one to rounding
    # (its force at a step's start is the held force the set was committed from, not
    # k_e (d - p) evaluated again with it): 1e-12 of each history's range.
    seed = model("seed")
    m = {"damped-wall": dataclasses.replace(seed, wall_damping=2e4), "bonded": dataclasses.replace(seed, wall_bonded=True),
         "tension-plastic": _tension_plastic(),
         "soft-stackup": dataclasses.replace(seed, stiffness=(8e3,) * (seed.n - 1)),  # engages the stack-up
         "hunt-crossley": dataclasses.replace(seed, wall_law="hunt-crossley", wall_restitution=0.5,
                                              wall_exponent=1.5, wall_stiffness=2e7),
         # each stack-up pair's own impact, committed inline and by forces.commit_impacts
         "hunt-crossley-stackup": dataclasses.replace(
             seed, stiffness=(8e3,) * (seed.n - 1),
             stackup=reference.contact.ContactLaw("hunt-crossley", None, 0.0, 0.5, 1.0))}.get(case) or model(case)
    traj = reference.solve(m)
    n = m.n
    X, V, A, W = _commit_then_accelerations(m)
    got = {"x": traj.x, "v": traj.v, "a": traj.a, "wall": traj.wall_force}
    want = {"x": X[:, :n], "v": V[:, :n], "a": A[:, :n], "wall": W}
    if m.occupant is not None:
        got["occupant_x"], want["occupant_x"] = traj.occupant_x, X[:, n]
    for name in got:
        if m.has_crush:
            scale = np.ptp(want[name]) or 1.0
            assert np.abs(got[name] - want[name]).max() <= 1e-12 * scale, name
        else:
            assert np.array_equal(got[name], want[name]), name
    if m.has_crush:  # the sets moved: the comparison is not of two elastic runs
        assert reference.metrics.permanent_sets(m, traj)[0].max() > 1e-3
    if case == "soft-stackup":  # and the stack-up contact acted
        assert reference.compute(m, traj)["min_segment_length_mm"] < 1e3 * m.min_lengths[0]


@pytest.mark.slow
@pytest.mark.parametrize("law", ["hertz", "hunt-crossley", "lankarani-nikravesh", "gonthier", "flores"])
def test_the_studies_take_every_wall_law(tmp_path, capsys, law):
    # Issue 28, item 4: stability and converge on the seed with a law other than Kelvin-Voigt's
    # were exit 2 ("a bonded wall is kelvin-voigt's linear spring"). The seed's wall as the
    # teaching page makes it (n = 1.5, the same force at the linear wall's undamped
    # penetration, e = 0.5): the studies run, and the bonded case's wall is the law's tangent
    # stiffness n K d^(n-1) at the penetration d holding the kinetic energy, which the
    # observed limit of semi-implicit Euler meets as 2 / omega_max on that spring does.
    # converge writes the stability study of its runs; the stability command, the study of
    # every engine run on the same linear cases (a law enters only through that tangent
    # spring), runs on the first law.
    from crashval.comparisons.teach.lesson import Controls, variant
    from crashval.reference.scenario import to_toml

    seed = model("seed")
    car = variant(seed, Controls(step=seed.step, law=law))
    scenario = tmp_path / f"seed-{law}.toml"
    scenario.write_text(to_toml(dataclasses.replace(car, name=f"seed-{law}")))
    n, k = car.wall_exponent, car.wall_stiffness
    d = ((n + 1) * car.initial_kinetic_energy / k) ** (1 / (n + 1))
    folders = ["c"]
    if law == "hertz":
        assert main(["stability", str(scenario), "--out", str(tmp_path / "s")]) == 0
        assert "the bonded wall is a linear spring of" in capsys.readouterr().out
        folders.append("s")
    assert main(["converge", str(scenario), "--runs", "reference,reference:rk4,reference:newmark,mujoco:exact",
                 "--out", str(tmp_path / "c")]) == 0
    for folder in folders:
        study = json.loads((tmp_path / folder / "stability.json").read_text())
        assert study["bonded_wall"]["stiffness_N_per_m"] == pytest.approx(n * k * d ** (n - 1), rel=1e-12)
        euler = study["cases"]["bonded wall"]["methods"]["semi-implicit-euler"]
        assert euler["observed_over_predicted"] == pytest.approx(1, abs=1e-3)
    doc = json.loads((tmp_path / "c" / "convergence.json").read_text())
    assert doc["runs"]["reference"]["metrics"]["peak_contact_force_kN"]["order"] == pytest.approx(1, abs=0.1)
    assert "| reference:rk4" in capsys.readouterr().out
