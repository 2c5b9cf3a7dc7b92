"""Every registered engine and variant keeps the contract written in crashval.engines.Engine."""

import dataclasses
import os
import shutil
from functools import cache

import numpy as np
import pytest
from conftest import SMALL

from crashval import engines, reference

RUNS = engines.allowed_runs()
# The shipped Octave engine needs GNU Octave: .ci/run installs it, and in CI it must run.
NO_OCTAVE = not shutil.which("octave-cli") and not os.environ.get("CI")


@cache
def _run(run_name: str):
    if run_name == "octave" and NO_OCTAVE:
        pytest.skip("GNU Octave is not installed here (.ci/run installs it; in CI this fails)")
    return engines.run(SMALL, run_name)


def test_every_engine_lists_its_default_first_and_facts_for_each_variant():
    for engine in engines.registry().values():
        assert engine.variants[0].name == "" and engine.settings("") == engine.settings(engine.variants[0].name)
        for v in engine.variants:
            assert v.order is None or v.order >= 1
            assert v.basis.kind in (engines.IDENTICAL, engines.MECHANISM, engines.DISCRETISATION) and v.basis.reason
            assert (v.basis.predict is None) == (v.basis.kind == engines.IDENTICAL)
        with pytest.raises(engines.UnknownRun):
            engines.parse(f"{engine.name}:no-such-variant")


@pytest.mark.parametrize("run_name", RUNS)
def test_every_variant_samples_every_step_and_says_what_made_it(run_name):
    traj = _run(run_name)
    assert traj.t.shape == (SMALL.n_steps + 1,) and np.allclose(traj.t, np.arange(SMALL.n_steps + 1) * SMALL.step)
    assert traj.x.shape == traj.v.shape == traj.a.shape == (SMALL.n_steps + 1, SMALL.n)
    assert np.allclose(traj.x[0], SMALL.x0) and np.all(traj.wall_force >= 0)
    assert traj.name == engines.canonical(run_name) and traj.versions and traj.settings["dt"] == SMALL.step
    assert traj.wall_force.max() > 0  # it reached the wall


@pytest.mark.parametrize("run_name", RUNS)
def test_every_variant_agrees_with_the_reference_under_its_basis(run_name):
    from crashval.comparisons.verify.compare import compare

    ref = _run("reference")
    traj = _run(run_name)
    result = compare(SMALL, run_name, reference.compute(SMALL, ref), reference.compute(SMALL, traj), ref, traj)
    outside = {k: (e.value, e.reference, e.tolerance) for k, e in result.items() if not e.ok}
    if run_name in ("exudyn:expliciteuler", "reference:forward-euler"):
        assert "energy_balance_error_pct" in outside  # forward Euler gains energy: it must fail
    else:
        assert not outside


def test_an_unsupported_feature_raises_not_implemented():
    # The staggered start is defined for the chain alone: with an occupant it is refused.
    m = dataclasses.replace(SMALL, occupant=reference.model.Occupant(75.0, 2, 0.05, 1e5, 0.0))
    with pytest.raises(NotImplementedError, match="chain alone"):
        engines.run(m, "exudyn:se-start")
