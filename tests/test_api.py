"""crashval as a library: the README's example, typed results, an engine registered from
outside crashval, and the package as it installs."""

import json
import re
import shlex
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest
from conftest import ROOT, model

import crashval
from crashval import engines
from crashval.reference import Trajectory


def _readme_example() -> tuple[str, str]:
    """The README's API example and the output it shows."""
    text = (ROOT / "README.md").read_text()
    found = re.search(r"## The Python API.*?```python\n(.*?)```.*?```\n(.*?)```", text, re.S)
    return found.group(1), found.group(2)


NUMBER = r"[-+]?\d+\.?\d*(?:e[-+]?\d+)?"


def test_the_readme_example_runs_and_prints_what_it_says(tmp_path, monkeypatch, capsys):
    code, shown = _readme_example()
    monkeypatch.chdir(tmp_path)
    exec(compile(code, "README.md", "exec"), {})
    printed = capsys.readouterr().out
    # The same words, and the same numbers to 1e-9 (the last digits of a float may differ
    # between machines; the metrics are pinned to their own tolerances elsewhere).
    assert re.sub(NUMBER, "#", printed) == re.sub(NUMBER, "#", shown)
    for got, want in zip(re.findall(NUMBER, printed), re.findall(NUMBER, shown)):
        assert float(got) == pytest.approx(float(want), rel=1e-9)
    assert (tmp_path / "reports" / "seed-api" / "index.html").exists()
    again = crashval.Results.read(tmp_path / "reports" / "seed-api")
    assert again.ok and again.runs["exudyn"].status is crashval.Status.OK
    assert again.runs["exudyn"].trajectory.x.shape == (15001, 15)


def test_results_are_typed_and_results_json_is_their_serialisation(seed_report):
    results = crashval.Results.read(seed_report)
    doc = json.loads((seed_report / "results.json").read_text())
    assert doc["schema_version"] == 3 and doc == json.loads(results.to_json())
    entry = results.comparison["pybullet"]["peak_contact_force_kN"]
    assert isinstance(entry, crashval.MetricComparison) and entry.basis == "mechanism" and entry.ok
    assert results.runs["pybullet"].tolerance_basis.safety == 1.0  # an exact reproduction of its contact solve
    assert isinstance(results.ratings["exudyn"]["wall_force"], crashval.Rating)
    assert results.ok is doc["ok"] is True and results.failures() == []


def test_an_old_results_json_reads_as_schema_version_1(seed_report):
    doc = json.loads((seed_report / "results.json").read_text())
    del doc["schema_version"]
    for run in doc["runs"].values():
        del run["name"], run["diverged_at_s"]
    assert crashval.Results.from_dict(doc).schema_version == 1


def _numpy_semi_implicit_euler(m: crashval.Model, settings) -> Trajectory:
    """The seed's loop in numpy: the reference's discrete equations, summed in another order."""
    if not m.is_linear or m.wall_damping:
        raise NotImplementedError("the numpy loop has linear springs and an undamped wall only")
    k, c, rest = np.asarray(m.stiffness), np.asarray(m.damping), m.rest_lengths
    x, v = m.x0.copy(), m.v0.copy()
    X, V, A = (np.empty((m.n_steps + 1, m.n)) for _ in range(3))
    W = np.empty(m.n_steps + 1)
    for j in range(m.n_steps + 1):
        f = k * (np.diff(x) - rest) + c * np.diff(v)
        force = np.zeros(m.n)
        force[:-1] += f
        force[1:] -= f
        wall = m.wall_stiffness * max(0.0, -x[0])
        force[0] += wall
        a = force / m.mass
        X[j], V[j], A[j], W[j] = x, v, a, wall
        v = v + a * m.step
        x = x + v * m.step
    return Trajectory(t=np.arange(m.n_steps + 1) * m.step, x=X, v=V, a=A, wall_force=W, engine="numpy-loop",
                      versions={"numpy": np.__version__}, settings={"dt": m.step})


def _settings(variant: str) -> None:
    if variant:
        raise ValueError(f"the numpy loop has no variant {variant!r}")


NUMPY_LOOP = crashval.Engine("numpy-loop", (crashval.Variant("", 1, engines.SAME_EQUATIONS),), _settings,
                             _numpy_semi_implicit_euler)


@pytest.fixture
def numpy_loop():
    crashval.register(NUMPY_LOOP)
    yield NUMPY_LOOP
    crashval.unregister(NUMPY_LOOP.name)


def test_an_engine_registered_from_outside_is_compared_under_its_derived_tolerance(numpy_loop):
    results = crashval.run("seed", engines=["numpy-loop"])
    assert list(results.runs) == ["reference", "numpy-loop"] and results.ok
    force = results.comparison["numpy-loop"]["peak_contact_force_kN"]
    # Its basis says "the same discrete equations": within rounding, 8 n_steps eps of the peak.
    assert force.basis == "identical" and force.state == "identical"
    assert force.bound == pytest.approx(8 * 15000 * np.finfo(float).eps * force.reference)  # equal masses
    assert force.rel_diff < 1e-12  # measured: the same sums in another order
    assert results.runs["numpy-loop"].tolerance_basis.kind == "identical"


def test_a_registered_engine_says_unsupported_and_fails_the_run(numpy_loop):
    results = crashval.run("seed-plastic", engines=["numpy-loop"])
    run = results.runs["numpy-loop"]
    assert run.status is crashval.Status.UNSUPPORTED and "linear springs" in run.error and not results.ok


def test_an_engine_registered_through_the_entry_point_group(monkeypatch, tmp_path):
    # An installed distribution that declares the engine in its entry points, as a plugin
    # package's pyproject.toml would: [project.entry-points."crashval.engines"].
    info = tmp_path / "crashval_numpy_loop-0.1.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: crashval-numpy-loop\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text(f"[{engines.ENTRY_POINT_GROUP}]\nnumpy-loop = test_api:NUMPY_LOOP\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setattr(engines, "_PLUGINS", [])  # discovered afresh, as in a new process
    try:
        assert "numpy-loop" in engines.allowed_runs()
        assert engines.variant_of("numpy-loop").basis is engines.SAME_EQUATIONS
    finally:
        crashval.unregister("numpy-loop")


def test_a_broken_plugin_costs_its_engine_not_every_run(monkeypatch, tmp_path, capsys):
    info = tmp_path / "crashval_broken-0.1.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: crashval-broken\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text(f"[{engines.ENTRY_POINT_GROUP}]\nbroken = no_such_module:ENGINE\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setattr(engines, "_PLUGINS", [])
    monkeypatch.setattr(engines, "_BROKEN", {})
    from crashval.cli import main

    assert "broken" not in engines.allowed_runs()
    assert main(["run", "--preset", "seed", "--engines", "broken", "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "could not be registered: no_such_module:ENGINE: ModuleNotFoundError" in err and err.count("\n") == 1
    assert crashval.run("seed", engines=["reference"], extensions=False).ok  # every other run goes on


def test_the_seed_material_only_when_asked_for(tmp_path):
    results = crashval.run("seed", engines=["reference"], extensions=False)
    assert repr(results) == "Results('seed', runs=['reference'], ok=True)"  # short, for a notebook
    assert all(results.extensions[k] is None for k in ("seed_claims", "seed_calibrated", "seed_parameter_claims"))
    results.write(tmp_path)
    assert "The seed's claims" not in (tmp_path / "index.html").read_text()


def test_load_takes_a_preset_a_path_or_toml_text():
    seed = model("seed")
    assert crashval.load("seed") == seed
    assert crashval.load(ROOT / "scenarios" / "unequal-gap.toml") == model("unequal-gap")
    assert crashval.load(crashval.reference.preset_text("seed")) == seed
    with pytest.raises(crashval.ModelError, match="scenario: 'nope' is neither a preset"):
        crashval.load("nope")


def test_run_at_another_step_and_above_the_limit():
    assert crashval.run("seed", engines=["reference"], step=2e-5).runs["reference"].settings["dt"] == 2e-5
    with pytest.raises(crashval.ModelError, match="time.step: 0.01 s is above the stability limit"):
        crashval.run("seed", engines=["reference"], step=0.01)


def test_python_m_crashval_writes_what_the_crashval_command_writes(tmp_path):
    argv = ["run", "--preset", "seed-front", "--engines", "reference"]
    commands = {"a": [sys.executable, "-m", "crashval"], "b": [str(Path(sys.executable).with_name("crashval"))]}
    procs = [subprocess.Popen(command + argv + ["--out", out], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                              text=True, cwd=tmp_path) for out, command in commands.items()]  # both at once: 2 cores
    for proc in procs:
        err = proc.communicate()[1]
        assert proc.returncode == 0, err

    def settled(out):  # less what differs between any two runs
        doc = json.loads((tmp_path / out / "results.json").read_text())
        for run in doc["runs"].values():
            run.pop("wall_time_s")
        return {k: v for k, v in doc.items() if k not in ("created", "command")}
    assert settled("a") == settled("b")
    assert sorted(p.name for p in (tmp_path / "a").iterdir()) == sorted(p.name for p in (tmp_path / "b").iterdir())


@pytest.mark.slow
def test_the_wheel_installs_one_top_level_package(tmp_path):
    # The acceptance line's first half: one import name in a built wheel (not only editable).
    subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w", str(tmp_path), str(ROOT)],
                   check=True, capture_output=True)
    wheel = next(tmp_path.glob("crashval-*.whl"))
    with zipfile.ZipFile(wheel) as z:
        top = next(n for n in z.namelist() if n.endswith("top_level.txt"))
        names = z.namelist()
        assert z.read(top).decode().split() == ["crashval"]
        entry = z.read(next(n for n in names if n.endswith("entry_points.txt"))).decode()
    assert {n.split("/")[0] for n in names if not n.startswith("crashval-")} == {"crashval"}
    assert "crashval/reference/presets/seed.toml" in names and "crashval/comparisons/render/templates/page.html" in names
    assert "crashval = crashval.cli:main" in entry


def test_the_readmes_make_run_is_the_seed_run_the_suite_makes(seed_report):
    # README's first command: `make run`'s recipe, read from make itself, is the seed run the
    # session's seed_report fixture made (exit 0) but for its --out; `make test` is CI's own.
    # Here beside the README's example, whose module shares that run.
    recipe = subprocess.run(["make", "-n", "-s", "run"], cwd=ROOT, capture_output=True, text=True, timeout=60).stdout
    runs = [shlex.split(line) for line in recipe.splitlines() if " run " in f"{line} " and "crashval" in line]
    assert len(runs) == 1 and runs[0][0].endswith("bin/crashval"), recipe
    assert runs[0][1:] == ["run", "--preset", "seed"], runs
    assert (seed_report / "results.json").is_file() and (seed_report / "index.html").is_file()
