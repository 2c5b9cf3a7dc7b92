"""crashval calibrate: reaches reachable targets, says so when targets are out of reach."""

import pytest

from crashval import reference
from crashval.cli import main
from crashval.comparisons.studies.calibrate import calibrate


@pytest.mark.slow
def test_calibrates_stiffness_to_a_crush_and_verifies_on_every_engine(tmp_path, capsys, expected):
    out = tmp_path / "cal.toml"
    code = main(["calibrate", "--preset", "seed", "--vary", "vehicle.stiffness", "--target", "max_crush_mm=1000",
                 "--out", str(out)])
    assert code == 0
    m = reference.load_file(out)
    got = reference.compute(m, reference.solve(m))
    assert got["max_crush_mm"] == pytest.approx(1000, rel=0.01)
    expected("calibrate.seed_stiffness_factor_for_1000mm", m.stiffness[0] / 8e5)
    assert ", 0 unexplained." in capsys.readouterr().out


def test_calibrates_a_plastic_car_to_its_permanent_crush():
    m = reference.load_preset("seed-plastic")
    result = calibrate(m, {"permanent_crush_mm": 300.0}, ["vehicle.crush.yield_force"])
    assert result.all_met and result.metrics["permanent_crush_mm"] == pytest.approx(300, rel=0.01)
    assert result.factors["vehicle.crush.yield_force"] > 1  # less permanent crush needs a higher yield


@pytest.mark.slow
def test_the_seed_claims_calibration_meets_both_and_verifies_on_every_engine(tmp_path, capsys):
    # The acceptance line (some 3000 runs of the plastic chain, through the batch kernel).
    # The answer it gives is degenerate, and the shipped preset seed-claims says
    # why: the wall's penalty spring does the crushing.
    out = tmp_path / "claims.toml"
    code = main(["calibrate", "--preset", "seed-plastic", "--vary", "vehicle.stiffness",
                 "--vary", "vehicle.crush.yield_force", "--vary", "wall.stiffness", "--vary", "wall.damping",
                 "--target", "max_crush_mm=400", "--target", "peak_deceleration_g=20", "--out", str(out)])
    assert code == 0 and ", 0 unexplained." in capsys.readouterr().out
    m = reference.load_file(out)
    got = reference.compute(m, reference.solve(m))
    assert got["max_crush_mm"] == pytest.approx(400, rel=0.01)
    assert got["peak_deceleration_g"] == pytest.approx(20, rel=0.01)
    # Not the shipped point itself: the four keys trade along a valley of equal (crush, peak),
    # and where the search ends on it moves with the arithmetic's rounding (seed-claims says
    # so: the same libraries on an AMD EPYC machine end at 4.4e8 N/m, the shipped point lies at
    # the 8e8 bound). The finding is what every end of the valley shares:
    assert got["max_front_penetration_mm"] > 300  # the wall, not the car, takes the crush


def test_unreachable_targets_are_said_so_and_exit_1(tmp_path, capsys):
    # A linear chain cannot crush 400 mm at 20 g: a_max x_max >= v^2 for a linear spring.
    code = main(["calibrate", "--preset", "seed", "--vary", "vehicle.stiffness", "--target", "max_crush_mm=400",
                 "--target", "peak_deceleration_g=20", "--out", str(tmp_path / "c.toml")])
    assert code == 1
    assert "NOT met" in capsys.readouterr().out


@pytest.mark.slow
def test_a_group_of_segments_is_scaled_alone_and_calibrated():
    from crashval.comparisons.studies.calibrate import apply

    m = reference.load_preset("seed-plastic")
    front = apply(m, {"vehicle.crush.yield_force@0:5": 2.0, "vehicle.stiffness@10:14": 3.0})
    yields = [law.compression[0][1] for law in front.crush]
    assert yields == pytest.approx([1.6e5] * 5 + [8e4] * 9)
    assert front.stiffness == pytest.approx((8e5,) * 10 + (2.4e6,) * 4)
    # Raising the front five alone reaches 400 mm (482 mm as shipped); not 300 mm: the best is 368 mm,
    # with the rear nine still crushing (measured).
    result = calibrate(m, {"permanent_crush_mm": 400.0}, ["vehicle.crush.yield_force@0:5"])
    assert result.all_met and result.factors["vehicle.crush.yield_force@0:5"] > 1


@pytest.mark.parametrize("argv, field", [
    (["--vary", "vehicle.stiffness", "--target", "crush=400"], "--target: unknown metric 'crush'"),
    (["--vary", "vehicle.stiffness", "--target", "max_crush_mm=abc"], "--target"),
    (["--vary", "wheels", "--target", "max_crush_mm=400"], "--vary: unknown key 'wheels'"),
    (["--vary", "vehicle.crush.yield_force", "--target", "max_crush_mm=400"], "no [[vehicle.crush]] law"),
    (["--target", "max_crush_mm=400"], "--vary: give each key once, at least one"),
    (["--vary", "vehicle.stiffness@3:2", "--target", "max_crush_mm=400"], "a group is KEY@A:B"),
    (["--vary", "vehicle.stiffness@0:20", "--target", "max_crush_mm=400"], "segments 0 to 13"),
    (["--vary", "impact.speed@0:2", "--target", "max_crush_mm=400"], "groups are for"),
    # Once ValueError: Residuals are not finite (issue 12).
    (["--vary", "vehicle.stiffness", "--target", "olc_rear_g=20"], "--target: olc_rear_g is not defined for this scenario"),
])
def test_bad_calibration_request_is_exit_2(tmp_path, refused, argv, field):
    refused(["calibrate", "--preset", "seed", *argv, "--out", str(tmp_path / "c.toml")], field, tmp_path / "c.toml")


def test_a_stalled_search_is_polished_on_its_largest_residual(monkeypatch):
    # Nine least-squares starts stall at kinks of the peak metrics; the Nelder-Mead polish of
    # their best ends lowers the largest residual (measured: 8.8 % -> 7.5 %; 8.4 % -> 4.3 %
    # before the stack-up contacts, when the front masses of seed-plastic passed each other).
    from crashval.comparisons.studies import calibrate as module

    m = reference.load_preset("seed-plastic")
    keys = ["vehicle.stiffness", "vehicle.crush.yield_force", "wall.stiffness", "wall.damping"]
    targets = {"max_crush_mm": 400.0, "peak_deceleration_g": 20.0}
    monkeypatch.setattr(module, "SOBOL_STARTS", 0)
    worst = {}
    for polished in (0, module.POLISHED):
        monkeypatch.setattr(module, "POLISHED", polished)
        result = calibrate(m, targets, keys)
        worst[polished] = max(abs(result.metrics[k] / t - 1) for k, t in targets.items())
    assert worst[module.POLISHED] < worst[0] - 0.01, worst  # a percentage point lower, at least


def test_a_diverged_run_is_infeasible_never_the_answer():
    # Issue 28, item 2: at a step of 2 ms the seed's wall diverges once its stiffness is about
    # 30 times larger (omega dt past 2), and a diverged run's metrics are numbers (3600 kN at
    # 30 times, 12000 at 100). A search that took them ended on a diverged car (its peak
    # force 6.8e91 kN); it must end on the best car that runs, here below the target.
    import dataclasses

    coarse = dataclasses.replace(reference.load_preset("seed"), step=2e-3)
    result = calibrate(coarse, {"peak_contact_force_kN": 3600.0}, ["wall.stiffness"])
    from crashval.reference.metrics import divergence_time

    assert divergence_time(result.model, reference.solve(result.model)) is None
    assert not result.all_met and 0 < result.metrics["peak_contact_force_kN"] < 3600
