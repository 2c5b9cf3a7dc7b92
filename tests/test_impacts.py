"""Per-impact restitution (issue 28, item 1) against a solve written here from the laws'
sources alone: each wall impact's chi from that impact's own closing speed v_i (Hunt &
Crossley 1975; Flores & Lankarani 2016, ch. 5), not from the car's initial speed.

The oracle shares no code with crashval: its own equations of motion, its own damping
factors typed from the papers, scipy's DOP853 restarted at each contact change its event
location finds, and the closing speed at each located onset as that impact's v_i.
"""

import dataclasses

import numpy as np
import pytest
from scipy.integrate import solve_ivp

import crashval
from crashval import engines, reference
from crashval.reference.contact import HUNT_CROSSLEY, RESTING, effective_restitution
from crashval.reference.integrators.forces import DAMPING, WALL, commit_impact, contact_rows

# chi v_i of each law at nominal restitution e, from the sources (reference.contact's table
# is not used: this is the truth it is held to).
FACTORS = {"hunt-crossley": lambda e: 1.5 * (1 - e),                # Hunt & Crossley 1975
           "lankarani-nikravesh": lambda e: 0.75 * (1 - e * e),     # Lankarani & Nikravesh 1990
           "gonthier": lambda e: (1 - e * e) / e,                   # Gonthier et al. 2004
           "flores": lambda e: 1.6 * (1 - e) / e}                   # Flores et al. 2011

# The case: a light front mass on a heavy rear one, undamped, into a stiff
# Hunt-Crossley wall. The front mass bounces, the rear mass brings it back: two impacts, the
# second slower than the first.
TWO_MASS = """
[vehicle]
masses = [50.0, 950.0]
length = 1.0
stiffness = 2.0e6
damping = 0.0
[impact]
speed = 10.0
[wall]
stiffness = 1.0e9
law = "{law}"
exponent = 1.5
restitution = 0.5
gap = 0.0
[time]
duration = 0.06
step = 1.0e-6
"""


def two_mass(law: str = HUNT_CROSSLEY) -> reference.Model:
    return reference.load_text(TWO_MASS.format(law=law), default_name="two-mass")


def oracle(masses, k, speed, K, n, factor, duration, rtol=1e-12):
    """Two masses joined by spring k (N/m), both at `speed` toward a wall the front one
    touches at t = 0: F = K p^n (1 + chi p'), held at F >= 0, chi = factor / v_i of each
    impact. Returns (dense pieces, impacts as (t_onset, v_i, t_end, v_out))."""
    m1, m2 = masses
    state = {"chi": None}

    def rhs(t, z):
        u1, u2, w1, w2 = z
        f = k * (u2 - u1)  # compression pushes the front mass on, the rear one back
        wall = 0.0
        if state["chi"] is not None and u1 > 0:
            wall = max(K * u1**n * (1 + state["chi"] * w1), 0.0)
        return [w1, w2, (f - wall) / m1, -f / m2]

    def surface(t, z):
        return z[0]

    z, t0, pieces, impacts = np.array([0.0, 0.0, speed, speed]), 0.0, [], []
    state["chi"] = factor / speed  # touching and closing at t = 0: the first onset
    impacts.append([0.0, speed])
    while t0 < duration:
        surface.terminal = True
        surface.direction = -1 if state["chi"] is not None else 1
        sol = solve_ivp(rhs, (t0, duration), z, method="DOP853", rtol=rtol, atol=1e-15,
                        events=surface, dense_output=True)
        events = [t for t in sol.t_events[0] if t > t0 + 1e-12]
        end = events[0] if events else duration
        pieces.append((t0, end, sol.sol))
        z = sol.sol(end)
        t0 = end
        if not events:
            break
        if state["chi"] is None:
            state["chi"] = factor / z[2]
            impacts.append([end, z[2]])
        else:
            state["chi"] = None
            impacts[-1] += [end, -z[2]]
        z[0] = 0.0
    return pieces, impacts


@pytest.fixture(scope="module")
def truth():
    model = two_mass()
    factor = FACTORS[HUNT_CROSSLEY](0.5)
    pieces, impacts = oracle(model.masses, model.stiffness[0], model.speed, model.wall_stiffness,
                             model.wall_exponent, factor, model.duration)
    t = np.linspace(0.0, model.duration, 60001)
    z = np.array([next(p for p in pieces if p[0] <= s <= p[1])[2](s) for s in t])
    m = np.array(model.masses)
    return {"model": model, "impacts": impacts, "max_penetration": z[:, 0].max(),
            "v_com": (m @ z[:, 2:].T / m.sum())[-1]}


def test_the_case_has_two_impacts_the_second_slower(truth):
    impacts = truth["impacts"]
    assert len(impacts) == 2 and len(impacts[0]) == 4  # the second is under way at the end
    assert 0.0 < impacts[1][1] < 0.9 * impacts[0][1]  # measured: 10 m/s, then 8.10 m/s


def test_the_continuous_solve_meets_the_oracle_to_1e8(truth):
    run = reference.solve(truth["model"], method="continuous")
    pen = -run.x[:, 0].min()
    m = np.array(truth["model"].masses)
    v_com = -(run.v[-1] @ m) / m.sum()  # crashval's x points away from the wall, the oracle's into it
    # Both at rtol 1e-11 to 1e-12 on a smooth piecewise problem: 1e-8 leaves rounding
    # room of 1000 x their own tolerances.
    assert pen == pytest.approx(truth["max_penetration"], rel=1e-8)
    assert abs(v_com - truth["v_com"]) <= 1e-8 * truth["model"].speed


def test_the_reference_meets_the_oracle_to_its_step(truth):
    run = reference.solve(truth["model"])
    pen = -run.x[:, 0].min()
    # Semi-implicit Euler, first order: each impact's v_i is its first sample in contact's
    # closing speed, off the located onset's by up to a step's change, |a| dt; the peak
    # penetration moves by O(dt) of itself. Bound: the peak's own time scale, p_max / v_i,
    # against dt, twice (measured: 1.1e-4 relative).
    bound = 2 * truth["model"].step * truth["model"].speed / truth["max_penetration"]
    assert pen == pytest.approx(truth["max_penetration"], rel=bound)
    # The old convention (the car's speed at every impact) sat 3.2 % off: far outside.
    assert bound < 0.01


@pytest.mark.slow
def test_every_engine_variant_meets_the_reference_within_its_tolerance(truth):
    runs = [r for r in engines.allowed_runs() if r != "reference:exact"]  # exact: linear models only
    results = crashval.run(truth["model"], engines=runs, extensions=False)
    # Drake's RK3 refuses a wall its contact cannot express (engines.drake_engine), said.
    refused = {n: r.error for n, r in results.runs.items() if n.startswith("drake:rk3")}
    assert all("wall in the rk3 variant" in why for why in refused.values()), refused
    assert [str(r.status) for n, r in results.runs.items() if n not in refused] == ["ok"] * (len(runs) - len(refused)), {
        n: str(r.status) for n, r in results.runs.items()}
    outside = {n: [k for k, c in cmp.items() if not c.ok] for n, cmp in results.comparison.items()}
    # Forward Euler gains energy on an undamped oscillator at any step (stability class
    # none), with or without a restitution law (measured: the same failure on a Hertz wall):
    # it must fail, on its energy. Every other variant holds under its own basis.
    for run in ("exudyn:expliciteuler", "reference:forward-euler"):
        assert "energy_balance_error_pct" in outside.pop(run)
    assert not any(outside.values()), outside


def impacts_of(run):
    """Each wall impact's (closing speed in, speed out) from a trajectory: the front mass's
    velocity at the last sample before and the first after each run of contact (free
    flight on both: the speeds at touch and release)."""
    inside = run.wall_force > 0
    edges = np.flatnonzero(np.diff(inside.astype(int)))
    starts, ends = edges[::2], edges[1::2] + 1
    return [(-run.v[s, 0], run.v[e, 0]) for s, e in zip(starts, ends)]


@pytest.mark.parametrize("law", list(FACTORS))
def test_each_impacts_restitution_is_the_closed_form_at_its_own_speed(law):
    """A front mass the rest of the car barely holds (a 1 N/m spring) bounces off the wall,
    is struck by the rear mass through the stack-up contact, and meets the wall again at
    2.3 to 2.6 x its first speed. Each wall impact alone is the one-mass case, whose
    restitution is the closed form r - ln(1 + r) = a - ln(1 + a), a = chi v_i, e = -r/a
    (Hunt & Crossley 1975; Flores & Lankarani 2016, ch. 5): with chi = factor / v_i of each
    impact, a is the law's factor at both, so both impacts have the same e."""
    e = 0.5
    loose = dataclasses.replace(two_mass(law), stiffness=(1.0,), duration=0.1, step=2e-6)
    run = reference.solve(loose, method="continuous")
    found = impacts_of(run)
    assert len(found) >= 2 and found[1][0] > 2 * found[0][0]
    # The spring's impulse over a contact, k x stretch (< 1 m) x its time (< 1 ms), is under
    # 2e-6 of m v_i; the solve is at rtol 1e-11 (measured: at most 1.0e-6 off).
    bound = 1e-5
    for v_in, v_out in found[:2]:
        assert v_out / v_in == pytest.approx(closed_form(FACTORS[law](e)), rel=bound), (law, v_in, v_out)
    # The car's speed as every impact's v_i (the old convention) gives the second impact
    # a = factor x v_2 / v_1: another restitution, far outside the bound.
    old = closed_form(FACTORS[law](e) * found[1][0] / found[0][0])
    assert abs(old / closed_form(FACTORS[law](e)) - 1) > 100 * bound
    assert closed_form(FACTORS[law](e)) == pytest.approx(effective_restitution(loose.wall_contact), rel=1e-9)


def closed_form(a: float) -> float:
    """e = -r / a, r in (-1, 0) the root of r - ln(1 + r) = a - ln(1 + a): by bisection here,
    not with reference.contact's solver."""
    lo, hi = -1.0 + 1e-15, 0.0
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if (mid - np.log1p(mid)) > (a - np.log1p(a)) else (lo, mid)
    return -lo / a


def test_a_resting_contact_takes_the_stated_floor():
    """A contact that begins at zero closing speed (a resting contact) has no impact speed:
    chi = a / v_i would be infinite. The stated rule: v_i = RESTING x the car's speed."""
    model = two_mass()
    rows = contact_rows(model)
    commit_impact(rows[WALL], 1e-6, 0.0)
    assert rows[WALL, DAMPING] == pytest.approx(FACTORS[HUNT_CROSSLEY](0.5) / (RESTING * model.speed), rel=1e-15)
    commit_impact(rows[WALL], -1e-6, -0.1)  # open: the next impact has its own
    assert rows[WALL, DAMPING] < 0
