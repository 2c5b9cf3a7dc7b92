"""The reference integrator against closed forms and its own energy balance."""

import dataclasses
import math

import numpy as np
import pytest
from conftest import ONE_MASS, metrics, model, trajectory

from crashval import reference
from crashval.reference.contact import ContactLaw


def test_one_mass_on_the_wall_spring_is_a_half_sine_pulse():
    # Closed form: x = -(V/w) sin(w t) while in contact, so the peak force is V sqrt(m k) and
    # the contact lasts pi sqrt(m/k). Semi-implicit Euler's positions obey the Stormer-Verlet
    # recurrence x_{j+1} - 2 x_j + x_{j-1} = -(w h)^2 x_j, whose solution is
    # A sin(W j h) with sin(W h / 2) = w h / 2 and A = V / (w sqrt(1 - (w h)^2 / 4)):
    # amplitude and frequency are off by O((w h)^2), and sampling the peak costs at most
    # 1 - cos(W h / 2) ~ (w h)^2 / 8. The contact end is known to half a sample.
    m = reference.load_text(ONE_MASS)
    traj = reference.solve(m)
    mass, k, v, h = m.masses[0], m.wall_stiffness, m.speed, m.step
    w = math.sqrt(k / mass)
    peak = traj.wall_force.max()
    assert peak == pytest.approx(v * math.sqrt(mass * k), rel=(w * h) ** 2 / 4)
    in_contact = np.flatnonzero(traj.wall_force > 0)
    assert in_contact[0] == 1 and np.all(np.diff(in_contact) == 1)  # one pulse, from the first step
    contact_time = traj.t[in_contact[-1]] + h / 2
    assert contact_time == pytest.approx(math.pi / w, abs=h / 2 + (math.pi / w) * (w * h) ** 2 / 24)
    # Undamped and elastic: it leaves at the speed it came, to O((w h)^2).
    assert traj.v[-1, 0] == pytest.approx(v, rel=(w * h) ** 2)


def test_seed_matches_the_figures_measured_with_a_tight_ode_solve(expected):
    # shared/notes/engines.md: the continuous model's figures; the seed's method at dt 1e-5
    # is first order (~2e-5 relative). The kinetic energies are exact: m v^2 / 2.
    got = metrics("seed", "reference")
    for key in ("peak_contact_force_kN", "max_front_penetration_mm", "peak_contact_force_time_s"):
        expected(f"seed.reference.{key}", got[key])
    assert got["initial_kinetic_energy_kJ"] == pytest.approx(0.5 * 1400 * 12**2 / 1e3, rel=1e-12)
    front = metrics("seed-front", "reference")
    expected("seed-front.reference.peak_contact_force_kN", front["peak_contact_force_kN"])
    assert front["initial_kinetic_energy_kJ"] == pytest.approx(0.5 * 1400 / 15 * 12**2 / 1e3, rel=1e-12)


@pytest.mark.parametrize("scenario", ["seed", "seed-front", "unequal-gap", "seed-claims"])
def test_energy_balance_within_the_semi_implicit_euler_bound(scenario):
    # Semi-implicit Euler conserves a modified energy H - (h/2) v.F + O(h^2), so the
    # balance error is bounded by (h/2) max |sum m v a| (+ the damper work's O(h^2)
    # quadrature): a first-order bound the run must meet, and one it does not meet by
    # orders of magnitude (so a broken force or energy term fails it). A wall damper's
    # force jumps to c_w v at first touch, and the trapezoidal rule books half a step of
    # it: c_w v^2 h / 2 more (seed-claims: 16.5 J of its 17.1 J).
    m, traj = model(scenario), trajectory(scenario, "reference")
    power = np.abs(np.einsum("ij,ij,j->i", traj.v, traj.a, m.mass))
    onset = m.wall_damping * m.speed**2 * m.step / 2
    bound = 100 * (1.5 * (m.step / 2) * power.max() + onset) / m.initial_kinetic_energy
    error = metrics(scenario, "reference")["energy_balance_error_pct"]
    assert 0 < error <= bound


@pytest.mark.parametrize("method, damped, ratio", [
    ("semi-implicit-euler", False, 2), ("semi-implicit-euler", True, 2),
    ("velocity-verlet", False, 4), ("velocity-verlet", True, 4),
    # Exudyn's scheme evaluates the damper at the half-step velocity: first order.
    ("velocity-verlet-half-step", False, 4), ("velocity-verlet-half-step", True, 2)])
def test_energy_error_order_on_a_contact_free_chain(method, damped, ratio):
    # Halving dt divides a method of order p's energy error by 2^p. Contact-free (the wall
    # 10 m away), so no kink in the force spoils the order; 2 % covers the O(dt) drift of
    # the ratio itself (measured 2.0006 and 3.99999 at these steps).
    m = dataclasses.replace(model("seed-front"), gap=10.0, damping=model("seed").damping if damped else (0.0,) * 14)
    half = dataclasses.replace(m, step=m.step / 2)
    err = [reference.compute(x, reference.solve(x, method))["energy_balance_error_pct"] for x in (m, half)]
    assert err[0] / err[1] == pytest.approx(ratio, rel=0.02)


def test_a_damped_wall_energy_error_is_first_order():
    m = model("seed-claims")
    half = dataclasses.replace(m, step=m.step / 2)
    err = [reference.compute(x, reference.solve(x), names=["energy_balance_error_pct"])["energy_balance_error_pct"]
           for x in (m, half)]
    assert err[0] / err[1] == pytest.approx(2.0, rel=0.02)


def test_undamped_chain_dissipates_nothing():
    m = dataclasses.replace(model("seed"), damping=(0.0,) * 14)
    got = reference.compute(m, reference.solve(m))
    assert got["energy_dissipated_pct"] == 0.0
    assert got["energy_balance_error_pct"] < 0.05


def test_momentum_change_equals_the_wall_impulse():
    # Only the wall acts from outside: M (v_com(end) - v_com(0)) = wall impulse. The
    # trapezoidal impulse differs from the integrator's rectangle sum by h/2 (F_0 - F_N).
    m = model("seed")
    got = metrics("seed", "reference")
    traj = trajectory("seed", "reference")
    dp = m.total_mass * (got["final_com_velocity_m_per_s"] + m.speed)
    slack = m.step / 2 * (traj.wall_force[0] + traj.wall_force[-1])
    assert got["wall_impulse_Ns"] == pytest.approx(dp, abs=slack + 1e-9 * dp)


def test_metrics_definitions_cover_every_metric():
    assert set(metrics("seed", "reference")) == set(reference.DEFINITIONS)


def test_stability_limit_is_two_over_the_largest_natural_frequency():
    m = model("seed")
    # 15 masses of 93.3 kg, 8e5 N/m springs and the 5e6 N/m wall: omega_max from the
    # generalized eigenproblem, checked against the dense eigenvalues of M^-1 K.
    K = np.diag([8e5 * 2] * 15) - np.diag([8e5] * 14, 1) - np.diag([8e5] * 14, -1)
    K[0, 0] -= 8e5 - 5e6
    K[-1, -1] -= 8e5
    w_max = math.sqrt(np.linalg.eigvals(K / (1400 / 15)).real.max())
    assert reference.stable_step(m) == pytest.approx(2 / w_max, rel=1e-12)


def test_run_past_the_stability_limit_is_detected_as_divergence():
    limit = reference.stable_step(model("seed"))
    m = dataclasses.replace(model("seed"), step=1.5 * limit, duration=0.5)
    assert reference.divergence_time(m, reference.solve(m)) is not None
    # Just past the limit the seed stays bounded: the wall spring that sets omega_max acts
    # only in contact, and the growing mode throws the front mass off the wall. Its energy
    # still rises well above KE_0, which a passive model cannot do.
    # (The stack-up contacts are made as soft as the springs: at the default, stiff enough
    # to hold the whole kinetic energy, they engage in the growing mode and diverge too.)
    bounded = dataclasses.replace(m, step=1.05 * limit, stackup=ContactLaw("kelvin-voigt", 8e5))
    traj = reference.solve(bounded)
    assert reference.divergence_time(bounded, traj) is None
    assert reference.max_energy_ratio(bounded, traj) > 2
    stable = dataclasses.replace(m, step=0.5 * limit)
    assert reference.divergence_time(stable, reference.solve(stable)) is None
