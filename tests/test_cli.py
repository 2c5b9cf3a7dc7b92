"""The crashval command: outputs, exit codes, and one-line errors for bad input."""

import json
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

from crashval import engines, reference
from crashval.cli import main
from crashval.reference import DEFINITIONS

RESULT_KEYS = {"engine", "variant", "settings", "versions", "wall_time_s", "metrics"}
ENTRY_KEYS = {"reference", "value", "abs_diff", "rel_diff", "tolerance", "ok"}


def run(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def test_seed_front_run_writes_results_and_summary(capsys, tmp_path):
    out = tmp_path / "front"
    code, stdout, _ = run(capsys, "run", "--preset", "seed-front", "--out", str(out))
    assert code == 0
    results = json.loads((out / "results.json").read_text())
    assert set(results) >= {"scenario", "runs", "comparison"}
    assert list(results["runs"]) == engines.default_runs() and "mujoco:exact" in results["runs"]
    for name, r in results["runs"].items():
        assert RESULT_KEYS <= set(r), name
        assert set(r["metrics"]) == set(DEFINITIONS)
    for name, c in results["comparison"].items():
        assert set(c) == set(DEFINITIONS)
        assert all(ENTRY_KEYS <= set(e) and e["ok"] for e in c.values()), name
    assert results["scenario"]["impact"]["moving"] == "front"
    assert results["runs"]["reference"]["metrics"]["initial_kinetic_energy_kJ"] == pytest.approx(0.5 * 1400 / 15 * 12**2 / 1e3)
    summary = (out / "summary.md").read_text()
    assert "## Comparison with the reference" in summary and "## Metric definitions" in summary
    assert re.search(r"Verdict: \d+ identical, \d+ explained.*, 0 unexplained", stdout) and "| peak_contact_force_kN" in stdout


def test_difference_outside_tolerance_exits_1(capsys, tmp_path):
    code, stdout, _ = run(capsys, "run", "--preset", "seed-front", "--engines", "exudyn:expliciteuler",
                          "--out", str(tmp_path / "out"))
    assert code == 1
    assert "unexplained" in stdout and ", 1 unexplained: exudyn:expliciteuler (" in stdout
    results = json.loads((tmp_path / "out" / "results.json").read_text())
    assert results["ok"] is False and not results["comparison"]["exudyn:expliciteuler"]["energy_balance_error_pct"]["ok"]


def test_allow_unstable_reports_divergence_not_a_result(capsys, write_scenario, tmp_path):
    path = write_scenario({"step = 1.0e-5": "step = 0.012", "duration = 0.15": "duration = 0.5"})
    code, _, err = run(capsys, "run", str(path), "--engines", "reference", "--out", str(tmp_path / "x"))
    limit = f"stability limit {reference.stable_step(reference.load_file(path)):.6g} s"  # 2 / omega_max
    assert code == 2 and "time.step" in err and limit in err
    assert not (tmp_path / "x").exists()
    code, stdout, err = run(capsys, "run", str(path), "--engines", "reference", "--out", str(tmp_path / "x"),
                            "--allow-unstable")
    assert code == 1
    run_entry = json.loads((tmp_path / "x" / "results.json").read_text())["runs"]["reference"]
    assert run_entry["status"] == "diverged" and run_entry["metrics"] == {}
    assert limit in run_entry["error"]
    assert re.search(r"\| peak_contact_force_kN +\| kN +\| diverged", stdout)


def test_presets_are_listed(capsys):
    code, out, _ = run(capsys, "presets")
    names = [line.split()[0] for line in out.splitlines() if line.strip()]
    assert code == 0 and {"seed", "seed-front", "seed-plastic", "seed-occupant", "seed-claims", "kamal-like"} <= set(names)


BAD = [
    ({"masses = 15 ": "masses = 0 "}, "vehicle.masses"),
    ({"masses = 15 ": "masses = [100.0, -5.0] "}, "vehicle.masses"),
    ({"masses = 15 ": "masses = [100.0, 0.0, 200.0]"}, "vehicle.masses"),
    ({"total_mass = 1400.0": "total_mass = -1400.0"}, "vehicle.total_mass"),
    ({"stiffness = 8.0e5": "stiffness = 0.0"}, "vehicle.stiffness"),
    ({"stiffness = 8.0e5": "stiffness = -8.0e5"}, "vehicle.stiffness"),
    ({"stiffness = 8.0e5": "stiffness = [8.0e5, 8.0e5]"}, "vehicle.stiffness"),
    ({"damping = 400.0": "damping = [400.0]"}, "vehicle.damping"),
    ({"damping = 400.0": "damping = -1.0"}, "vehicle.damping"),
    ({"length = 4.0": "length = 0.0"}, "vehicle.length"),
    ({"speed = 12.0": "speed = 0.0"}, "impact.speed"),
    ({"speed = 12.0": "speed = -12.0"}, "impact.speed"),
    ({'moving = "all"': 'moving = "rear"'}, "impact.moving"),
    ({"stiffness = 5.0e6": "stiffness = 0.0"}, "wall.stiffness"),
    ({"gap = 0.0": "gap = -0.1"}, "wall.gap"),
    ({"gap = 0.0": "gap = 0.0\ndamping = -1.0"}, "wall.damping"),
    ({"step = 1.0e-5": "step = 0.0"}, "time.step"),
    ({"step = 1.0e-5": "step = -1.0e-5"}, "time.step"),
    ({"step = 1.0e-5": "step = 1.0e-9"}, "time.step"),
    ({"step = 1.0e-5": "step = 0.01"}, "time.step"),
    ({"duration = 0.15": "duration = 0.0"}, "time.duration"),
    ({"duration = 0.15": "duration = -0.15"}, "time.duration"),
    ({"[wall]": "[wall]\nfriction = 0.3"}, "wall.friction"),
    ({"[time]": "colour = \"red\"\n[time]"}, "wall.colour"),
    ({"[time]": "[crash]\nangle = 30\n[time]"}, "crash: unknown key"),
    ({"speed = 12.0": "speed = \"fast\""}, "impact.speed"),
    ({"total_mass = 1400.0": ""}, "vehicle.total_mass"),
    ({"[vehicle]": "[vehicle\n"}, "malformed TOML"),
    # Numbers that overflowed what is built from them: tracebacks once (issue 12).
    ({"stiffness = 8.0e5": "stiffness = 1e308"}, "vehicle.stiffness: must be <= 1e+15 N/m"),
    ({"stiffness = 8.0e5": "stiffness = 1" + "0" * 400}, "vehicle.stiffness: must be a finite number"),
    ({"duration = 0.15": "duration = 1e308"}, "time.step"),
    ({"stiffness = 5.0e6": "stiffness = 1e16"}, "wall.stiffness: must be <= 1e+15 N/m"),
]


@pytest.mark.parametrize("replace, field", BAD, ids=[f for _, f in BAD])
def test_bad_scenario_is_one_line_exit_2_and_writes_nothing(capsys, write_scenario, tmp_path, replace, field):
    path = write_scenario(replace)
    out = tmp_path / "out"
    code, stdout, err = run(capsys, "run", str(path), "--out", str(out))
    assert code == 2
    assert err.count("\n") == 1 and err.startswith("crashval: error: ") and field in err
    assert stdout == "" and not out.exists()


@pytest.mark.parametrize("argv, field", [
    (["run", "missing.toml"], "no such scenario file"),
    (["run", "--preset", "nope"], "--preset: unknown preset 'nope'; allowed: camry-2018-ncap, kamal-like, seed, seed-claims"),
    (["run", "--engines", "reference,ansys"], "--engines: unknown run 'ansys'"),
    (["run", "--engines", "exudyn:rk5"], "unknown Exudyn solver"),
    (["run", "--frobnicate"], "unrecognized arguments"),
    (["walk"], "invalid choice"),
    (["detect", "--sizes", "1e-3,x"], "--sizes: give comma-separated numbers, each 1e-12 <= |e| <= 0.5"),
    (["detect", "--sizes", "0"], "--sizes: each size must be 1e-12 <= |e| <= 0.5, got [0.0]"),
    (["detect", "--sizes", "1e-3,-1"], "--sizes: each size must be 1e-12 <= |e| <= 0.5"),
])
def test_bad_command_line_is_one_line_exit_2(capsys, tmp_path, argv, field):
    with_out = argv[0] in ("run", "detect")
    code, stdout, err = run(capsys, *argv, "--out", str(tmp_path / "o")) if with_out else run(capsys, *argv)
    assert code == 2 and err.count("\n") == 1 and field in err and stdout == ""
    assert not (tmp_path / "o").exists()


def test_installed_command_exits_2_without_traceback(tmp_path):
    # The console script installed beside this interpreter (make test runs .venv/bin/python).
    exe = Path(sys.executable).with_name("crashval")
    assert exe.exists(), f"crashval is not installed beside {sys.executable}"
    bad = tmp_path / "bad.toml"
    bad.write_text("[vehicle]\nmasses = 3\nlength = 2.0\nstiffness = 1e5\ndamping = 10.0\n[impact]\n"
                   "speed = 5.0\n[wall]\nstiffness = 1e6\n[time]\nduration = 0.1\nstep = 1e-4\n")
    proc = subprocess.run([str(exe), "run", str(bad)], capture_output=True, text=True, cwd=tmp_path)
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    assert proc.stderr.strip().count("\n") == 0 and "vehicle.total_mass" in proc.stderr
    assert not (tmp_path / "reports").exists()


def test_bounded_run_above_the_limit_is_unstable_not_a_result(capsys, write_scenario, tmp_path):
    # 1.05 x the limit: the one-sided wall keeps the seed bounded, yet its energy passes KE_0.
    # The stack-up contacts as soft as the springs (their default, stiff enough to hold the whole
    # kinetic energy, engages in the growing mode and the run diverges: tests/test_reference.py).
    path = write_scenario({"step = 1.0e-5": "step = 0.0083", "duration = 0.15": "duration = 0.5",
                           "[time]": "[stackup]\nstiffness = 8.0e5\n\n[time]"})
    code, stdout, _ = run(capsys, "run", str(path), "--engines", "reference", "--out", str(tmp_path / "out"),
                          "--allow-unstable")
    entry = json.loads((tmp_path / "out" / "results.json").read_text())["runs"]["reference"]
    assert code == 1 and entry["status"] == "unstable" and entry["metrics"] == {}
    assert entry["max_energy_ratio"] > 1 and "only because the wall spring acts in contact alone" in entry["error"]
    assert re.search(r"\| peak_contact_force_kN +\| kN +\| unstable", stdout)


def test_outputs_are_readable_by_others(capsys, tmp_path):
    old = os.umask(0o022)
    try:
        code, _, _ = run(capsys, "run", "--engines", "reference", "--out", str(tmp_path / "out"))
    finally:
        os.umask(old)
    assert code == 0
    for name in ("results.json", "summary.md"):
        assert (tmp_path / "out" / name).stat().st_mode & 0o777 == 0o644
    results = json.loads((tmp_path / "out" / "results.json").read_text())
    assert results["command"] == f"crashval run --engines reference --out {tmp_path / 'out'}"
