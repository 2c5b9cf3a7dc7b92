"""The adaptive pairs (dopri5, bs32): order, tolerance proportionality, located contacts, counts."""

import dataclasses

import numpy as np
import pytest
from conftest import model

from crashval import reference
from crashval.comparisons.studies.convergence import contact_free, history_errors
from crashval.reference.integrators import ADAPTIVE, adaptive, adaptive_run, with_tolerances

RTOLS = [1e-6, 1e-7, 1e-8, 1e-9, 1e-10]


@pytest.fixture(scope="module")
def smooth():
    """The contact-free seed, its exact solution and each pair's runs over RTOLS."""
    m = contact_free(model("seed"))
    exact = reference.solve(m, "exact")
    runs = {pair: [reference.solve(m, f"{pair}-rtol{r:g}") for r in RTOLS] for pair in ADAPTIVE}
    return m, exact, runs


@pytest.fixture(scope="module")
def seed():
    m = model("seed")
    exact = reference.compute(m, reference.solve(m, "exact"))
    runs = {(r, locate): reference.solve(m, f"dopri5-rtol{r:g}" + ("" if locate else "-noevents"))
            for r in RTOLS for locate in (True, False)}
    return m, exact, runs


def _peak_error(m, exact, traj):
    return abs(reference.compute(m, traj)["peak_contact_force_kN"] / exact["peak_contact_force_kN"] - 1)


@pytest.mark.parametrize("pair", list(ADAPTIVE))
def test_order_and_tolerance_on_the_contact_free_case(smooth, pair):
    # Observed order: the slope of log(error) against log(steps) over rtol 1e-6 to 1e-10,
    # the pair's ORDER within 0.2 (measured: dopri5 5.02, bs32 2.98). The whole displacement
    # history within rtol of the exact solution, relative to the largest displacement
    # (measured: dopri5 0.087-0.114 rtol, bs32 0.77-0.80 rtol).
    m, exact, runs = smooth
    errors = [history_errors(m, t, exact)["displacement_max"] for t in runs[pair]]
    steps = [t.settings["steps"] for t in runs[pair]]
    order = -np.polyfit(np.log(steps), np.log(errors), 1)[0]
    assert order == pytest.approx(ADAPTIVE[pair].ORDER, abs=0.2), (errors, steps)
    assert all(e <= r for e, r in zip(errors, RTOLS)), errors


def test_located_contacts_keep_the_seed_within_ten_rtol(seed):
    # Peak force within 10 rtol of the exact solution with the kinks located (measured
    # 1.25-1.51 rtol). Without location the error no longer follows rtol: 4.5 to 46 times
    # the located run's (tested > 3), 6.9 to 57 rtol, past 10 rtol at most of these.
    m, exact, runs = seed
    located = [_peak_error(m, exact, runs[r, True]) for r in RTOLS]
    straddled = [_peak_error(m, exact, runs[r, False]) for r in RTOLS]
    assert all(e <= 10 * r for e, r in zip(located, RTOLS)), located
    assert all(s > 3 * e for s, e in zip(straddled, located)), (straddled, located)
    assert sum(e > 10 * r for e, r in zip(straddled, RTOLS)) >= 3, straddled
    assert all(runs[r, True].settings["kinks_located"] > 0 for r in RTOLS)
    assert all(runs[r, False].settings["kinks_located"] == 0 for r in RTOLS)


def test_dopri5_needs_fewer_evaluations_than_rk4_at_the_same_error(seed):
    # RK4 at the seed's step: 4 evaluations a step. dopri5 reaches no larger an error with
    # fewer evaluations (measured: RK4 1.2e-8 with 60000, dopri5 at rtol 1e-9 1.5e-9 with 4592).
    m, exact, runs = seed
    rk4_error = _peak_error(m, exact, reference.solve(m, "rk4"))
    rk4_evaluations = 4 * m.n_steps
    fewest = min(t.settings["function_evaluations"] for (r, on), t in runs.items()
                 if on and _peak_error(m, exact, t) <= rk4_error)
    assert fewest < rk4_evaluations / 5, (fewest, rk4_evaluations)


def test_the_counts_are_the_controllers(seed):
    # Each step tried (accepted, rejected, or cut short at a located kink) is 6 new
    # evaluations (7 stages, the first the last's), plus the start's 2.
    m, _, runs = seed
    s = runs[1e-8, True].settings
    assert s["function_evaluations"] == 2 + 6 * (s["steps"] + s["rejected_steps"] + s["kinks_located"])
    done = adaptive_run(m, "dopri5-rtol1e-08")
    assert done.accepted == s["steps"] and len(done.step_h) == s["steps"]
    assert done.step_t[-1] == pytest.approx(m.duration, rel=1e-12)
    assert done.step_h.sum() == pytest.approx(m.duration, rel=1e-12)


def test_steps_are_small_in_contact_and_large_in_free_flight():
    # unequal-gap: 5 cm of free flight, then contacts and free flights in turn. The steps
    # whose middle falls while the wall acts (exact solution) against the others: medians
    # 0.66 and 1.20 ms measured.
    m = model("unequal-gap")
    done = adaptive_run(m, "dopri5-rtol1e-08")
    exact = reference.solve(m, "exact")
    inside = np.interp(done.step_t - done.step_h / 2, exact.t, (exact.wall_force > 0).astype(float)) > 0.5
    assert 0 < inside.sum() < len(inside)
    assert np.median(done.step_h[inside]) < np.median(done.step_h[~inside]) / 1.5


def test_the_belt_is_located_too():
    # The occupant's belt (slack, then one-sided): its kinks located like the wall's. Peak
    # wall force within 10 rtol of the event-located DOP853; the belt's force is k_b e of a
    # stretch e much smaller than the displacements the error control is relative to, so its
    # bound is 10 rtol x (the occupant's largest displacement / the belt's peak stretch).
    m = model("seed-occupant")
    rtol = 1e-8
    truth_traj = reference.solve(m, "continuous")
    truth = reference.compute(m, truth_traj)
    traj = reference.solve(m, f"dopri5-rtol{rtol:g}")
    got = reference.compute(m, traj)
    assert got["peak_contact_force_kN"] == pytest.approx(truth["peak_contact_force_kN"], rel=10 * rtol)
    stretch = 1e3 * truth["belt_peak_force_kN"] / m.occupant.stiffness
    travel = np.abs(truth_traj.occupant_x - truth_traj.occupant_x[0]).max()
    for key in ("belt_peak_force_kN", "peak_occupant_deceleration_g"):
        assert got[key] == pytest.approx(truth[key], rel=10 * rtol * travel / stretch), key
    assert traj.settings["kinks_located"] >= 3  # the wall's touch and release, the belt's pull


def test_adaptive_names_and_refusals():
    assert adaptive("dopri5") == adaptive("dopri5-rtol1e-6")
    assert adaptive("bs32-rtol1e-4-atol1e-9-noevents") == reference.integrators.AdaptiveMethod("bs32", 1e-4, 1e-9, False)
    assert adaptive("rk4") is None
    assert with_tolerances("dopri5", 1e-8) == "dopri5-rtol1e-08"
    for bad in ("dopri5-rtol0.5", "dopri5-rtol1e-14", "dopri5-fast", "dopri5-atol-1", "dopri5-rtolx"):
        with pytest.raises(ValueError, match="dopri5"):
            reference.check_method(bad)
    with pytest.raises(ValueError, match="fixed steps"):
        with_tolerances("rk4", 1e-8)
    with pytest.raises(reference.ModelError, match="crush"):
        reference.solve(model("seed-plastic"), "bs32")


@pytest.mark.parametrize("argv,field", [
    (["--method", "dopri5", "--rtol", "1"], "--rtol"),
    (["--method", "dopri5", "--rtol", "nan"], "--rtol"),
    (["--method", "bs32", "--atol", "0"], "--atol"),
    (["--method", "dopri5-rtol1e-3", "--atol", "inf"], "--atol"),
    (["--method", "rk4", "--rtol", "1e-8"], "--rtol"),
    (["--method", "bs32", "--preset", "seed-plastic"], "--method"),
])
def test_bad_tolerances_are_one_line_exit_2(refused, tmp_path, argv, field):
    refused(["run", *argv, "--engines", "reference", "--out", str(tmp_path / "out")], field, tmp_path / "out")


def test_the_model_step_only_samples(seed):
    # The same tolerance sampled on a 10x coarser grid: the same solution at the shared times.
    m, _, runs = seed
    coarse = dataclasses.replace(m, step=10 * m.step)
    traj = reference.solve(coarse, "dopri5-rtol1e-08")
    assert traj.settings["steps"] == runs[1e-8, True].settings["steps"]
    assert np.abs(traj.x - runs[1e-8, True].x[::10]).max() < 1e-13


@pytest.fixture(scope="module")
def exudyn_runs():
    """Exudyn's DOPRI5 (rtol 1e-6, 1e-8) and ODE23 (1e-5, 1e-7: its 1e-8 takes 6.6 s) and the
    reference's pairs at the same rtols, on the seed and its contact-free case."""
    from crashval import engines

    out = {}
    for name in ("seed", "contact-free"):
        m = model("seed") if name == "seed" else contact_free(model("seed"))
        exact = reference.solve(m, "exact")
        for solver, pair, rtols in (("dopri5", "dopri5", (1e-6, 1e-8)), ("ode23", "bs32", (1e-5, 1e-7))):
            for r in rtols:
                out[name, solver, r] = (m, exact, engines.run(m, f"exudyn:{solver}-rtol{r:g}"),
                                        reference.solve(m, f"{pair}-rtol{r:g}"))
    return out


@pytest.mark.slow
def test_exudyns_automatic_step_size_against_the_references_pairs(exudyn_runs):
    # Contact-free (no kink): Exudyn's DOPRI5 and ODE23 within 10 rtol of the exact solution,
    # the reference's pairs' bound (measured 0.05-0.61 rtol). The seed: the wall's kink is not
    # located in Exudyn, held to its variant's KINK_FACTOR (100) rtol on the peak force
    # (measured 6-12 rtol). Their step counts within a factor 3 of the reference's pair at the
    # same tolerance (measured 1.05-1.41).
    from crashval.engines.exudyn_engine import KINK_FACTOR

    for (name, solver, r), (m, exact, theirs, ours) in exudyn_runs.items():
        assert theirs.settings["automaticStepSize"] and theirs.settings["relativeTolerance"] == r
        if name == "contact-free":
            assert history_errors(m, theirs, exact)["displacement_max"] <= 10 * r, (solver, r)
        else:
            truth = exact.wall_force.max()
            assert abs(reference.compute(m, theirs)["peak_contact_force_kN"] * 1e3 / truth - 1) <= KINK_FACTOR * r
        ratio = theirs.settings["steps"] / ours.settings["steps"]
        assert 1 / 3 < ratio < 3, (name, solver, r, ratio)
