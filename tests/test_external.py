"""Any program as an engine (engines.external): a tiny Python script through the file
protocol, each way it can fail a one-line reason and exit 1, and the seed's Octave code."""

import dataclasses
import json
import os
import shutil
import sys
import textwrap

import pytest
from conftest import SMALL

from crashval import engines, reference
from crashval.cli import main
from crashval.engines import external

# The seed's loop in plain Python, as a user's own program would be; `mode` breaks it on purpose.
PROGRAM = textwrap.dedent('''
    import json, math, sys, time
    mode, source, target = sys.argv[1:4]
    s = json.load(open(source))
    if mode == "exit3":
        print("something went wrong", file=sys.stderr)
        sys.exit(3)
    if mode == "hang":
        time.sleep(60)
    if mode == "unsupported":
        print("no crush curves here", file=sys.stderr)
        sys.exit(69)
    n, dt, N = s["n_masses"], s["step_s"], s["n_steps"]
    m, k, c, rest = s["masses_kg"], s["stiffness_N_per_m"], s["damping_N_s_per_m"], s["rest_lengths_m"]
    kw, cw = s["wall_stiffness_N_per_m"], s["wall_damping_N_s_per_m"]
    x, v = list(s["initial_positions_m"]), list(s["initial_velocities_m_per_s"])
    rows = []
    for j in range(N + 1):
        F = [0.0] * n
        for i in range(n - 1):
            f = k[i] * (x[i + 1] - x[i] - rest[i]) + c[i] * (v[i + 1] - v[i])
            F[i] += f
            F[i + 1] -= f
        wall = max(0.0, -kw * x[0] - cw * v[0]) if x[0] < 0.0 else 0.0
        F[0] += wall
        a = [F[i] / m[i] for i in range(n)]
        rows.append([j * dt] + x + v + [wall])
        for i in range(n):
            v[i] += a[i] * dt
            x[i] += v[i] * dt
    header = s["csv_columns"]
    if mode == "malformed":
        header = ["time"] + header[1:]
    if mode == "short":
        rows = rows[:-1]
    if mode == "nan":
        rows[5][3] = float("nan")
    if mode == "ragged":
        rows[1] = rows[1][:-1]
    with open(target, "w") as out:
        out.write(",".join(header) + "\\n")
        for row in rows:
            out.write(",".join(repr(float(value)) for value in row) + "\\n")
''')
SHORT = dataclasses.replace(SMALL, wall_damping=500.0, name="short")  # a damped wall too


@pytest.fixture
def definitions(tmp_path):
    """An engines.toml defining the program in each mode, and a scenario file beside it."""
    (tmp_path / "solver.py").write_text(PROGRAM)
    modes = ["good", "exit3", "hang", "unsupported", "malformed", "short", "nan", "ragged"]
    text = "".join(f'[engines.{mode}]\ncommand = ["{sys.executable}", "solver.py", "{mode}", "{{input}}", "{{output}}"]\n'
                   f'timeout = {1 if mode == "hang" else 60}\nmethod = "seed"\n\n' for mode in modes)
    text += ('[engines.missing]\ncommand = ["no-such-program-crashval", "{input}", "{output}"]\n'
             'method = "another"\norder = 2\n')
    (tmp_path / "engines.toml").write_text(text)
    (tmp_path / "short.toml").write_text(reference.scenario.to_toml(SHORT))
    yield tmp_path
    for name in modes + ["missing"]:
        engines.unregister(f"external:{name}")


def test_a_program_claiming_the_seeds_method_agrees_to_rounding(definitions):
    names = engines.define_external(external.load(definitions / "engines.toml"))
    assert "external:good" in names and engines.variant_of("external:good").basis.kind == engines.IDENTICAL
    assert engines.variant_of("external:missing").order == 2  # another method, with the order it claims
    traj = engines.run(SHORT, "external:good")
    got, ref = reference.compute(SHORT, traj), reference.compute(SHORT, reference.solve(SHORT))
    for key in ("peak_contact_force_kN", "max_front_penetration_mm", "final_kinetic_energy_kJ"):
        assert got[key] == pytest.approx(ref[key], rel=1e-12), key
    assert traj.name == "external:good" and traj.settings["method"] == "seed"


def _run(folder, capsys, run_name):
    code = main(["run", str(folder / "short.toml"), "--engines", run_name, "--trust-engines-file",
                 "--out", str(folder / f"out-{run_name[9:]}")])
    out, err = capsys.readouterr()
    return code, json.loads((folder / f"out-{run_name[9:]}" / "results.json").read_text()), err


@pytest.mark.parametrize("mode, reason", [
    ("missing", "command not found: no-such-program-crashval"),
    ("exit3", "exited with 3: something went wrong"),
    ("hang", "ran past its timeout of 1 s (killed)"),
    ("malformed", "header column 1 is 'time', expected 't_s'"),
    ("short", "has 2000 rows, expected 2001"),
    ("nan", "x_2_m is nan at row 7"),
    ("ragged", "row 3 has 7 values, expected 8"),
])
def test_each_way_a_program_fails_is_a_failed_run_with_a_one_line_reason_and_exit_1(definitions, capsys, mode, reason):
    # The scenario's folder holds engines.toml, defining its programs with --trust-engines-file.
    code, results, err = _run(definitions, capsys, f"external:{mode}")
    run = results["runs"][f"external:{mode}"]
    assert code == 1 and run["status"] == "failed" and reason in run["error"], run["error"]
    assert "\n" not in run["error"] and "Traceback" not in err


def test_a_program_that_cannot_express_the_model_is_unsupported(definitions, capsys):
    code, results, err = _run(definitions, capsys, "external:unsupported")
    run = results["runs"]["external:unsupported"]
    assert run["status"] == "unsupported" and "no crush curves here" in run["error"]


def test_a_good_program_passes_run_check_and_sweep_verify(definitions, capsys, tmp_path):
    code, results, _ = _run(definitions, capsys, "external:good")
    assert code == 0 and results["runs"]["external:good"]["status"] == "ok"
    base = tmp_path / "baseline"
    named = ["--engines-file", str(definitions / "engines.toml")]
    assert main(["baseline", str(definitions / "short.toml"), "--engines", "external:good", "--out", str(base)]
                + named) == 0
    assert main(["check", str(base), "--out", str(tmp_path / "check")] + named) == 0
    assert main(["sweep", str(definitions / "short.toml"), "--vary", "impact.speed=8:12:3", "--verify", "2",
                 "--engines", "external:good", "--out", str(tmp_path / "sweep")] + named) == 0
    capsys.readouterr()


@pytest.mark.parametrize("text, field", [
    ('[engines.x]\ncommand = "solver {input} {output}"\n', "engines.x.command"),
    ('[engines.x]\ncommand = ["solver", "{input}"]\n', "engines.x.command"),
    ('[engines.x]\ncommand = ["s", "{input}", "{output}"]\ntimeout = -1\n', "engines.x.timeout"),
    ('[engines.x]\ncommand = ["s", "{input}", "{output}"]\nmethod = "mine"\n', "engines.x.method"),
    ('[engines.x]\ncommand = ["s", "{input}", "{output}"]\nmethod = "another"\n', "engines.x.order"),
    ('[engines.x]\ncommand = ["s", "{input}", "{output}"]\nshell = true\n', "engines.x.shell"),
    ('[other]\n', "engines"),
])
def test_a_bad_definition_is_exit_2_naming_the_field(tmp_path, refused, text, field):
    (tmp_path / "e.toml").write_text(text)
    refused(["run", "--preset", "seed", "--engines-file", str(tmp_path / "e.toml"), "--out", str(tmp_path / "o")],
            field, tmp_path / "o")


def test_an_undefined_program_is_exit_2(tmp_path, refused):
    refused(["run", "--preset", "seed", "--engines", "external:nothing", "--out", str(tmp_path / "o")],
            "external:nothing", tmp_path / "o")


def test_the_scenario_json_expands_every_list_with_units_in_its_keys():
    s = external.scenario_json(reference.load_preset("seed-plastic"))
    assert len(s["masses_kg"]) == 15 and len(s["stiffness_N_per_m"]) == len(s["crush"]) == 14
    assert s["csv_columns"][:2] == ["t_s", "x_0_m"] and s["csv_columns"][-1] == "wall_force_N"
    assert all(key == "crush" or any(u in key for u in ("_kg", "_m", "_s", "_N", "n_", "name", "protocol", "wall_bonded",
                                                        "occupant", "forces", "method", "csv_columns",
                                                        "wall_law", "stackup", "impacts"))
               for key in s)
    # the contact laws' tables: every dimensional key with its unit
    assert set(s["stackup"]) == {"law", "code", "stiffness_N_per_m_to_the_n", "exponent", "damping_N_s_per_m",
                                 "chi_s_per_m", "restitution", "impact_speed_m_per_s", "factor",
                                 "resting_speed_m_per_s", "touch_s", "min_lengths_m"}


OCTAVE = shutil.which("octave-cli")
needs_octave = pytest.mark.skipif(not OCTAVE and not os.environ.get("CI"),
                                  reason="GNU Octave is not installed here (.ci/run installs it; in CI this fails)")


@needs_octave
def test_the_seeds_code_in_octave_is_the_reference_to_1e12(capsys, tmp_path):
    # The seed tutorial's loop as its readers type it (engines/octave/seed_crash.m).
    code = main(["run", "--preset", "seed", "--engines", "octave", "--out", str(tmp_path / "o")])
    capsys.readouterr()
    results = json.loads((tmp_path / "o" / "results.json").read_text())
    run, ref = results["runs"]["octave"], results["runs"]["reference"]
    assert code == 0 and run["status"] == "ok", run.get("error")
    for key in ("peak_contact_force_kN", "max_front_penetration_mm"):
        assert run["metrics"][key] == pytest.approx(ref["metrics"][key], rel=1e-12, abs=0), key
    assert run["versions"]["octave"].startswith("GNU Octave")


@needs_octave
def test_octave_refuses_what_the_seeds_loop_cannot_express():
    with pytest.raises(NotImplementedError, match="no crush curves"):
        engines.run(reference.load_preset("seed-plastic"), "octave")
