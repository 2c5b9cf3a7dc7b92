"""Predictions kept apart from fits: crashval fit --fit-on picks the test's channels a fit
uses, the fitted scenario records them ([fitted]), and crashval validate labels each pair
and measure "fitted", "partly fitted" or "predicted" from that record.

A prediction's rating must come from a channel the fit never saw: each is recomputed here
from the test's own channel (ISO/TS 18571 of the un-fitted side against the model's rear
mass). The fits are small (two factors, one start); what is held is the bookkeeping, not
how good a two-factor car is."""

import pytest

import crashval
from crashval import reference
from crashval.comparisons.validation import processing
from crashval.comparisons.validation.validate import FITTED, PARTLY, PREDICTED, model_histories
from crashval.comparisons.verify.iso18571 import iso18571

VARY = ["wall.stiffness", "vehicle.crush.yield_force"]


@pytest.fixture(scope="module")
def fits(tmp_path_factory, test10146):
    folder = tmp_path_factory.mktemp("fits")
    out = {}
    for channels in (["barrier"], ["left"], ["right"]):
        path = folder / f"{channels[0]}.toml"
        result = crashval.fit("kamal-like", test10146, VARY, out=path, starts=1, fit_on=channels,
                              sensitivity=64 if channels == ["barrier"] else 0)
        fitted = reference.load_file(path)
        out[channels[0]] = fitted, crashval.validate(fitted, test10146)
        out[channels[0], "fit"] = result, path
    return out


def _roles(result) -> dict[str, str]:
    return {r.name: r.role for r in result.ratings}


def _model_pulse(result):
    run = result.model
    return model_histories(run, reference.solve(run)).cfc60("pulse_g")


@pytest.mark.slow  # the module's fits fixture: several seconds of runs, built once
def test_the_fitted_file_records_what_it_was_fitted_to(fits):
    for channel in ("barrier", "left", "right"):
        fitted, _ = fits[channel]
        assert fitted.fitted.test == "nhtsa-10146" and fitted.fitted.channels == (channel,)
        assert fitted.fitted.window_s == (0.0, processing.WINDOW_S)


@pytest.mark.slow  # the module's fits fixture: several seconds of runs, built once
def test_a_fit_on_the_barrier_force_predicts_the_pulse(fits, test10146):
    _, result = fits["barrier"]
    assert _roles(result) == {"barrier_force": FITTED, "pulse": PREDICTED, "pulse_left": PREDICTED,
                              "pulse_right": PREDICTED}
    theirs = processing.test_histories(test10146)
    pulse = next(r for r in result.ratings if r.name == "pulse")
    assert pulse.ratings["overall"] == iso18571(theirs.t, theirs.cfc60("pulse_g"), _model_pulse(result))["overall"]
    # crashval validate holds the barrier force and the pulse to the threshold whatever was
    # fitted: a prediction is held to it too, and labelled so.
    assert pulse.threshold == 0.8 and pulse.met is (pulse.ratings["overall"] >= 0.8)
    assert result.role("delta_v_kmh") == PREDICTED and result.role("peak_barrier_force_kN") == FITTED
    assert result.role("energy_absorbed_kJ") == PARTLY  # force over the pulse's crush


@pytest.mark.slow  # the module's fits fixture: several seconds of runs, built once
@pytest.mark.parametrize("fitted, predicted", [("left", "right"), ("right", "left")])
def test_a_fit_on_one_crossmember_predicts_the_other(fits, test10146, fitted, predicted):
    _, result = fits[fitted]
    roles = _roles(result)
    assert roles[f"pulse_{fitted}"] == FITTED and roles[f"pulse_{predicted}"] == PREDICTED
    assert roles["pulse"] == PARTLY and roles["barrier_force"] == PREDICTED
    theirs = processing.test_histories(test10146)
    other = next(r for r in result.ratings if r.name == f"pulse_{predicted}")
    want = iso18571(theirs.t, theirs.cfc60(f"{predicted}_g"), _model_pulse(result))["overall"]
    assert other.ratings["overall"] == want and other.threshold is None  # a side alone is reported


@pytest.mark.slow  # the module's fits fixture: several seconds of runs, built once
def test_on_a_test_it_was_not_fitted_to_everything_is_a_prediction(fits, test10146):
    import dataclasses

    fitted, _ = fits["barrier"]
    elsewhere = dataclasses.replace(test10146, name="nhtsa-10147")  # the same data under another test's name
    result = crashval.validate(fitted, elsewhere)
    assert {r.role for r in result.ratings} == {PREDICTED} and result.role("peak_barrier_force_kN") == PREDICTED


def test_a_model_with_no_fit_record_says_so(test10146):
    result = crashval.validate("kamal-like", test10146)
    assert {r.role for r in result.ratings} == {None} and result.role("delta_v_kmh") is None
    shipped = crashval.validate("camry-2018-ncap", test10146, engine_mass=2)  # fitted to both, its file says
    assert _roles(shipped)["barrier_force"] == FITTED and _roles(shipped)["engine"] == PREDICTED


@pytest.mark.parametrize("fit_on, field", [
    ("wheel", "--fit-on: 'wheel': allowed barrier, pulse, left, right"),
    ("pulse,left", "--fit-on: pulse is the mean of left and right"),
    ("barrier,barrier", "--fit-on: give each channel once"),
    (" barrier", "--fit-on: ' barrier': allowed"),
])
def test_a_fit_on_channel_it_cannot_use_is_one_line_exit_2(tmp_path, refused, fit_on, field):
    refused(["fit", "nhtsa-10146", "--preset", "kamal-like", "--vary", "wall.stiffness", "--fit-on", fit_on,
             "--out", str(tmp_path / "f.toml")], field, tmp_path / "f.toml")


def test_a_fit_on_a_channel_the_test_lacks_is_one_line_exit_2(tmp_path, refused, test10146):
    theirs = processing.test_histories(test10146)
    csv = tmp_path / "pulse.csv"
    csv.write_text("t_s,accel_g\n" + "".join(f"{float(t)!r},{float(a)!r}\n" for t, a in zip(theirs.t, theirs.pulse_g)))
    refused(["fit", str(csv), "--mass-kg", "1719", "--speed-kmh", "57.09", "--preset", "kamal-like", "--vary",
             "wall.stiffness", "--fit-on", "barrier", "--out", str(tmp_path / "f.toml")],
            "--fit-on: barrier: pulse has no barrier load cells", tmp_path / "f.toml")


def test_a_fitted_table_that_is_not_whole_or_names_an_unknown_channel_is_refused():
    text = reference.preset_text("kamal-like")
    for table, field in (('[fitted]\ntest = "x"\n', "fitted.channels: missing"),
                         ("[fitted]\n", "fitted.test: missing"),
                         ('[fitted]\ntest = ""\nchannels = ["barrier"]\nwindow_s = [0.0, 0.15]\n', "fitted.test"),
                         ('[fitted]\ntest = "x"\nchannels = ["pulse", "left"]\nwindow_s = [0.0, 0.15]\n',
                          "fitted.channels: pulse is the mean"),
                         ('[fitted]\ntest = "x"\nchannels = ["wheel"]\nwindow_s = [0.0, 0.15]\n', "fitted.channels"),
                         ('[fitted]\ntest = "x"\nchannels = ["barrier"]\nwindow_s = [0.2, 0.1]\n', "fitted.window_s")):
        with pytest.raises(reference.ModelError, match=field):
            reference.load_text(text + "\n" + table)


@pytest.mark.slow  # the module's fits fixture: several seconds of runs, built once
def test_the_fit_says_which_factor_its_rating_rests_on(fits):
    import json

    result, path = fits["barrier", "fit"]
    s = result.sensitivity
    assert s.method == "saltelli" and s.n == 64 and s.factors == VARY
    assert set(s.indices) >= {"rating:barrier", "max_dynamic_crush_mm", "peak_barrier_force_kN"}
    # The car's crush is its kinetic energy over its crush force: the yield force sets it, the
    # rigid wall's stiffness hardly (Huang 2002, ch. 2); measured ST 0.999 against 0.003.
    crush = s.indices["max_dynamic_crush_mm"]
    by_yield, by_wall = crush["vehicle.crush.yield_force"], crush["wall.stiffness"]
    assert by_yield["ST"] - by_yield["ST_conf"] > by_wall["ST"] + by_wall["ST_conf"]
    saved = json.loads(path.with_name(path.name + ".sensitivity.json").read_text())
    assert saved["sensitivity"] == s.indices and saved["spread"] == s.spread == 1.1  # every car valid at once
    assert fits["left", "fit"][0].sensitivity is None  # --sensitivity 0


@pytest.mark.parametrize("n", ["3", "8192", "1099511627776"])
def test_a_sensitivity_that_is_not_a_power_of_2_up_to_4096_is_one_line_exit_2(tmp_path, refused, n):
    refused(["fit", "nhtsa-10146", "--preset", "kamal-like", "--vary", "wall.stiffness", "--sensitivity", n,
             "--out", str(tmp_path / "f.toml")], f"--sensitivity: {n}", tmp_path / "f.toml")


def test_a_fitted_car_on_an_edge_of_the_model_says_why_it_has_no_indices(test10146):
    # Issue 39 case 14: the documented fit printed an empty Sobol' table, its file saying
    # "1051 of 1536 cars invalid or not finished" and nothing more. A car on an edge (here:
    # the wall any stiffer builds no car, as the documented fit's crush curve any steeper)
    # is narrowed while that halves the refusals, then the reason is said.
    from crashval.comparisons.validation import fit, fit_sensitivity

    model = reference.load_preset("kamal-like")

    def edge(m, factors):
        if factors["wall.stiffness"] > 1.0:
            raise reference.ModelError("wall.stiffness", "past the edge")
        return fit.apply(m, factors)
    s = fit_sensitivity.indices(model, test10146, {"wall.stiffness": 1.0, "vehicle.crush.yield_force": 1.0},
                                ("barrier",), edge, fit.at_test, model_histories, fit.CHANNELS, n=4)
    assert not s.indices and s.spread == 1.05  # 1.1, then 1.05 refused as many: no narrower
    why = s.left_out["rating:barrier"]
    assert "refused as 'wall.stiffness: past the edge' within x/1.05 to x1.05, and as many at x1.1" in why, why
    assert "the fitted car sits on that edge" in why
