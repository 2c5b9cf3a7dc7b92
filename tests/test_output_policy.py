"""Issue 12's cases: where files go (under the folder the user names, or reports/; a
scenario's name never chooses a place outside it), what is never touched (a user's files,
another application's database), and input that once crashed a command."""

import json
import os
import subprocess

import pytest
from conftest import ONE_MASS

from crashval.cli import main
from crashval.comparisons.files import MANIFEST, safe_name
from crashval.comparisons.manifest import MARKER


@pytest.mark.parametrize("name, folder", [("../../escaped", ".._.._escaped"), ("/abs/x", "_abs_x"), ("", "unnamed"),
                                          (".", "unnamed"), ("..", "unnamed"), ("a\x00b", "a_b"), ("seed", "seed"),
                                          ("a\\b", "a_b")])
def test_a_name_is_one_safe_folder_name(name, folder):
    assert safe_name(name) == folder


@pytest.mark.parametrize("name", ["../../escaped", "{tmp}/abs", "", "a\\u0000b"])
def test_a_scenario_name_writes_nothing_outside_reports(tmp_path, monkeypatch, name, write_scenario):
    work = tmp_path / "work"
    work.mkdir()
    scenario = write_scenario({'name = "seed"': f'name = "{name.format(tmp=tmp_path)}"', "duration = 0.15": "duration = 0.01"})
    before = {p for p in tmp_path.rglob("*")}
    monkeypatch.chdir(work)
    assert main(["run", str(scenario), "--engines", "reference"]) == 0
    new = {p for p in tmp_path.rglob("*")} - before
    reports = work / "reports"
    assert new and all(p == reports or reports in p.parents for p in new), sorted(map(str, new))
    assert not (tmp_path / "abs").exists() and not os.path.exists(tmp_path.parent / "escaped")


def _user_files(folder):
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "notes.txt").write_text("mine")
    (folder / "histories").mkdir(exist_ok=True)
    (folder / "histories" / "keep.csv").write_text("mine too")
    return {p: p.read_text() for p in folder.rglob("*") if p.is_file()}


BASELINE = ["baseline", "--preset", "seed-front", "--engines", "reference"]


def test_baseline_into_a_folder_with_user_files_is_refused_and_touches_nothing(tmp_path, refused):
    # It once deleted them: the folder was replaced whole.
    folder = tmp_path / "mine"
    files = _user_files(folder)
    refused(BASELINE + ["--out", str(folder)], "--out:", folder / "baseline.json")
    assert {p: p.read_text() for p in folder.rglob("*") if p.is_file()} == files


def test_baseline_with_force_keeps_the_user_files_and_replaces_only_its_own(tmp_path, capsys):
    from crashval.cli import main

    folder = tmp_path / "mine"
    files = _user_files(folder)
    for _ in range(2):  # the second time over its own earlier baseline
        assert main(BASELINE + ["--out", str(folder), "--force"]) == 0
        assert all(p.read_text() == text for p, text in files.items())
        assert (folder / "baseline.json").is_file() and (folder / "histories" / "reference.csv").is_file()
    assert not [p for p in folder.iterdir() if p.name.startswith(".crashval.")]  # no staging left behind


def test_baseline_into_the_current_folder(tmp_path, monkeypatch, refused):
    # `--out .` deleted three files of the current folder, then failed (OSError: Invalid argument).
    from crashval.cli import main

    files = _user_files(tmp_path / "here")
    monkeypatch.chdir(tmp_path / "here")
    refused(BASELINE + ["--out", "."], "--out:", tmp_path / "here" / "baseline.json")
    assert main(BASELINE + ["--out", ".", "--force"]) == 0
    assert all(p.read_text() == text for p, text in files.items()) and (tmp_path / "here" / "baseline.json").is_file()


def test_a_baseline_folder_of_its_own_is_replaced_whole_without_force(tmp_path):
    from crashval.cli import main

    folder = tmp_path / "b"
    assert main(BASELINE + ["--out", str(folder)]) == 0
    assert main(["baseline", "--preset", "seed-front", "--engines", "exudyn", "--out", str(folder)]) == 0
    assert sorted(p.name for p in (folder / "histories").iterdir()) == ["exudyn.csv", "reference.csv"]


@pytest.mark.parametrize("kind", ["another application's", "not sqlite", "another schema"])
def test_sweep_refuses_a_database_it_did_not_write_and_leaves_it_unchanged(tmp_path, refused, kind):
    # It once wrote its tables into another application's database and exited 0.
    import sqlite3

    db = tmp_path / "other.sqlite"
    if kind == "not sqlite":
        db.write_bytes(b"not a database, but somebody's file\n" * 100)
    else:
        with sqlite3.connect(db) as con:
            con.execute("CREATE TABLE users (id INTEGER, name TEXT)" if kind == "another application's"
                        else "CREATE TABLE sweep (id INTEGER)")
        con.close()
    before = db.read_bytes()
    refused(["sweep", "--preset", "seed", "--vary", "impact.speed=8:20:3", "--db", str(db), "--out", str(tmp_path / "o")],
            "--db:", tmp_path / "o")
    assert db.read_bytes() == before


@pytest.mark.parametrize("change, method, runs", [({"gap = 0.0": "gap = 10.0"}, "semi-implicit-euler", []),
                                                  ({"gap = 0.0": "gap = 10.0"}, "exact", []),
                                                  ({"duration = 0.15": "duration = 1.0e-5"}, "semi-implicit-euler", []),
                                                  ({"duration = 0.15": "duration = 2.0e-5"}, "semi-implicit-euler", [])])
def test_valid_but_degenerate_runs_are_results(tmp_path, write_scenario, capsys, change, method, runs):
    # A car that never reaches the wall (a peak force of 0: no relative difference to state)
    # and a run of two steps (too short for any ISO 18571 rating) once raised TypeError and
    # ValueError after writing files. Each is a result now, its undefined cells "not defined",
    # on every default engine (Bullet's native contact too, since its solve is reproduced).
    from crashval.cli import main

    code = main(["run", str(write_scenario(change)), "--method", method, "--out", str(tmp_path / "o"), *runs])
    err = capsys.readouterr().err
    assert code == 0 and "Traceback" not in err
    assert "not defined" in (tmp_path / "o" / "index.html").read_text()


TWO_MASSES = """name = "two"
[vehicle]
masses = [700.0, 700.0]
length = 4.0
stiffness = 8.0e5
damping = 400.0
[impact]
speed = 12.0
[wall]
stiffness = 5.0e6
[time]
duration = 0.15
step = 1.0e-5
"""


# Two, one mass and seed-occupant (ZeroDivisionError in the GCI and omega_max 0, a TypeError
# in stability) are in the matrix at the end; these two cases are not.
@pytest.mark.parametrize("command, scenario, extra", [
    ("converge", "seed-front", []),  # ZeroDivisionError in the GCI
    ("converge", "seed-free", ["--runs", "exudyn"]),  # StopIteration: no reference run, no contact-free study
])
def test_degenerate_models_in_every_study(tmp_path, write_scenario, command, scenario, extra):
    from crashval.cli import main

    if scenario == "seed-free":
        source = [str(write_scenario({"gap = 0.0": "gap = 10.0"}))]
    elif "\n" in scenario:
        source = [str(write_scenario(text=scenario))]
    else:
        source = ["--preset", scenario]
    assert main([command, *source, *extra, "--out", str(tmp_path / "o")]) == 0
    assert (tmp_path / "o" / "stability.json").is_file()


@pytest.mark.parametrize("argv, field", [
    (["run", "--out", ""], "--out: give a folder name"),  # these meant the default, silently
    (["run", "--engines", "", "--out", "{o}"], "--engines: give at least one run name"),
    (["converge", "--runs", ",", "--out", "{o}"], "--runs: give at least one run name"),
    (["check", "reports/baselines/seed", "--junit", "{o}/missing/j.xml", "--out", "{o}"], "--junit:"),  # a traceback
    (["check", "reports/baselines/seed", "--summary", "{o}/missing/s.md", "--out", "{o}"], "--summary:"),  # after writing
    (["sweep", "--preset", "seed-front", "--vary", "impact.speed=10:12:2", "--db", "/proc/x.sqlite", "--out", "{o}"],
     "--db: /proc"),  # sqlite3.OperationalError, found by hand after the issue
])
def test_empty_options_and_unwritable_files_are_refused(tmp_path, refused, argv, field):
    from conftest import ROOT

    argv = [a.replace("{o}", str(tmp_path / "o")).replace("reports/baselines", str(ROOT / "reports" / "baselines"))
            for a in argv]
    refused(argv, field, tmp_path / "o")


@pytest.mark.slow
def test_ctrl_c_ends_quietly_with_exit_130_and_nothing_half_written(tmp_path):
    # It printed a KeyboardInterrupt traceback (issue 12).
    import signal
    import subprocess
    import sys

    out = tmp_path / "o"
    # As from a terminal: a test runner started as a shell's background job (`make test &`)
    # ignores SIGINT, and so would the command it starts (a shell's rule for background jobs).
    proc = subprocess.Popen([sys.executable, "-m", "crashval", "run", "--preset", "seed", "--out", str(out)],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    for line in proc.stderr:  # interrupt it while an engine runs
        if line.startswith("running pybullet"):
            proc.send_signal(signal.SIGINT)
            break
    err = proc.stderr.read()
    code = proc.wait()
    assert code == 130 and "Traceback" not in err and err.strip().endswith("crashval: interrupted"), (code, err[-2000:])
    assert not out.exists() or not any(out.iterdir())  # interrupted before anything was written


def test_a_ctrl_c_a_finalizer_swallows_still_ends_the_command(tmp_path, monkeypatch, capsys):
    # A KeyboardInterrupt raised inside a __del__ is printed as "Exception ignored" and
    # lost: the command went on and wrote its results. The interrupt is recorded, and
    # publish refuses to write after it. A SIGINT the command started ignoring stays so.
    import signal

    from crashval.comparisons import interrupts
    from crashval.comparisons.verify import runs

    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        with interrupts.guard():  # a background job's ignored Ctrl-C is left ignored
            assert signal.getsignal(signal.SIGINT) is signal.SIG_IGN
        signal.signal(signal.SIGINT, signal.default_int_handler)  # as from a terminal
        _swallowed_interrupt(tmp_path, monkeypatch, capsys, runs, interrupts)
    finally:
        signal.signal(signal.SIGINT, previous)


def _swallowed_interrupt(tmp_path, monkeypatch, capsys, runs, interrupts):
    import signal
    import sys

    class Finalizer:
        def __del__(self):
            signal.raise_signal(signal.SIGINT)  # the handler runs here, inside __del__

    real = runs.run_one

    def run_one(*args, **kwargs):
        Finalizer()
        return real(*args, **kwargs)

    swallowed = []
    monkeypatch.setattr(runs, "run_one", run_one)
    monkeypatch.setattr(sys, "unraisablehook", lambda u: swallowed.append(u.exc_type))
    out = tmp_path / "o"
    assert main(["run", "--preset", "seed-front", "--engines", "reference", "--out", str(out)]) == 130
    assert swallowed == [KeyboardInterrupt]  # CPython lost it in the finalizer
    assert capsys.readouterr().err.strip().endswith("crashval: interrupted")
    assert not out.exists() or not any(out.iterdir())
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler  # the handler is restored
    interrupts.check()  # and the record cleared: what runs after the command does not see it


@pytest.mark.parametrize("command", [["run", "--engines", "reference"], ["stability"], ["baseline", "--engines", "reference"],
                                     ["converge", "--runs", "reference", "--steps", "1e-5,2e-5,4e-5"],
                                     ["check", "reports/baselines/seed-front"]])
def test_an_out_below_a_file_is_refused_before_any_work(tmp_path, refused, command):
    # FileNotFoundError / NotADirectoryError tracebacks once, after the run (issue 12).
    from conftest import ROOT

    (tmp_path / "a-file").write_text("mine")
    argv = [a.replace("reports/baselines", str(ROOT / "reports" / "baselines")) for a in command]
    if argv[0] != "check":
        argv += ["--preset", "seed-front"]
    refused(argv + ["--out", str(tmp_path / "a-file" / "out")], "which is a file", tmp_path / "a-file" / "out")
    assert (tmp_path / "a-file").read_text() == "mine"


def test_an_out_the_system_will_not_create_is_one_line(refused):
    # Under /proc: a traceback once; now the writing's own error, in one line.
    refused(["stability", "--preset", "seed-front", "--out", "/proc/crashval-test"], "/proc/crashval-test",
            "/proc/crashval-test")


RUN_ARGS = ["run", "--preset", "seed-front", "--engines", "reference"]
FOLDER_COMMANDS = {"run": RUN_ARGS, "converge": ["converge", "--preset", "seed-front", "--runs", "reference"],
                   "stability": ["stability", "--preset", "seed-front"],
                   "sweep": ["sweep", "--preset", "seed-front", "--vary", "impact.speed=10:12:2"]}


@pytest.mark.parametrize("command", sorted(FOLDER_COMMANDS))
def test_every_command_refuses_a_folder_with_user_files_and_with_force_keeps_them(tmp_path, refused, command):
    from crashval.cli import main

    folder = tmp_path / "mine"
    files = _user_files(folder)
    argv = FOLDER_COMMANDS[command] + ["--out", str(folder)]
    refused(argv, "--out:", folder / MANIFEST)
    assert {p: p.read_text() for p in folder.rglob("*") if p.is_file()} == files
    for _ in range(2):  # the second time over its own earlier output
        assert main(argv + ["--force"]) in (0, 1)
        assert all(p.read_text() == text for p, text in files.items())
        written = set(json.loads((folder / MANIFEST).read_text())["files"])
        assert written and not written & {str(p.relative_to(folder)) for p in files}
        assert all((folder / f).is_file() for f in written)
    assert not [p for p in folder.rglob("*") if ".crashval-" in p.name and p.name != MANIFEST]  # no staging left


def test_commands_share_a_folder_of_their_own_and_replace_only_their_part(tmp_path):
    # run, converge and stability all default to reports/<name>: each keeps the others' files.
    from crashval.cli import main

    out = ["--out", str(tmp_path / "o")]
    assert main(RUN_ARGS + out) == 0
    assert main(FOLDER_COMMANDS["converge"] + out) == 0
    owners = json.loads((tmp_path / "o" / MANIFEST).read_text())["files"]
    assert owners["results.json"] == "run" and owners["index.html"] == "report" and owners["methods.html"] == "converge"
    before = (tmp_path / "o" / "methods.html").stat().st_ino
    assert main(RUN_ARGS + out) == 0  # no --force needed: every file there is crashval's
    assert (tmp_path / "o" / "methods.html").stat().st_ino == before  # converge's page, linked in untouched
    assert set(json.loads((tmp_path / "o" / MANIFEST).read_text())["files"]) == set(owners)


def test_what_a_killed_command_left_is_removed_by_the_next_one(tmp_path):
    from crashval.cli import main

    dead = _dead_pid()
    stale = tmp_path / f".o.crashval-{dead}-x"
    (stale / "half").mkdir(parents=True)
    (stale / MARKER).touch()  # what crashval puts in each staging folder it makes
    alive = tmp_path / f".o.crashval-{os.getpid()}-y"  # a command still writing: left alone
    alive.mkdir()
    (alive / MARKER).touch()
    mine = tmp_path / f".o.crashval-{dead}-mine"  # a user's folder and file named like one: a name is no proof
    (mine / "notes").mkdir(parents=True)
    (tmp_path / f".o.crashval-{dead}-file").write_text("mine")
    assert main(RUN_ARGS + ["--out", str(tmp_path / "o")]) == 0
    assert not stale.exists() and alive.exists()
    assert (mine / "notes").is_dir() and (tmp_path / f".o.crashval-{dead}-file").read_text() == "mine"


def _dead_pid() -> int:
    proc = subprocess.Popen(["true"])
    proc.wait()
    return proc.pid


@pytest.mark.parametrize("command", ["stability", "converge"])
@pytest.mark.parametrize("masses", [101, 1000])
def test_a_chain_too_long_for_the_stability_study_is_refused_at_once(tmp_path, write_scenario, refused, command,
                                                                      masses):
    # 1000 masses ran past 600 s with no progress; the study's limit is stated and checked first.
    import time

    path = write_scenario({"masses = 15": f"masses = {masses}"})
    start = time.perf_counter()
    err = refused([command, str(path), "--out", str(tmp_path / "o")], "vehicle.masses", tmp_path / "o")
    assert time.perf_counter() - start < 1.0 and "1 to 100 masses" in err


def test_a_50_mb_scenario_is_refused_before_it_is_read(tmp_path, refused):
    import time

    path = tmp_path / "huge.toml"
    path.write_text('name = "huge"\n' + "# padding\n" * 5_000_000)  # 50 MB
    start = time.perf_counter()
    err = refused(["run", str(path), "--out", str(tmp_path / "o")], str(path), tmp_path / "o")
    assert time.perf_counter() - start < 1.0 and "up to 8000000 bytes" in err


@pytest.fixture(scope="module")
def seed_front_baseline(tmp_path_factory):
    folder = tmp_path_factory.mktemp("baseline") / "b"
    assert main(BASELINE + ["--out", str(folder)]) == 0
    return folder


@pytest.mark.parametrize("change, field", [
    (lambda d: d["runs"]["reference"]["metrics"].update(peak_contact_force_kN="big"),
     "runs.reference.metrics.peak_contact_force_kN"),
    (lambda d: d["scenario"]["time"].update(step=0.01), "time.step"),  # above the stability limit
])
def test_check_refuses_a_baseline_it_cannot_compare_with(tmp_path, seed_front_baseline, refused, change, field):
    # A string metric was a TypeError traceback; a step above the limit ran, exit 1, files written.
    import shutil

    folder = tmp_path / "b"
    shutil.copytree(seed_front_baseline, folder)
    doc = json.loads((folder / "baseline.json").read_text())
    change(doc)
    (folder / "baseline.json").write_text(json.dumps(doc))
    refused(["check", str(folder), "--out", str(tmp_path / "c")], field, tmp_path / "c")


@pytest.mark.parametrize("argv, field", [
    (["--target", "peak_contact_force_kN=-5"], "opposite sign"),  # exit 1 with a file written, once
    (["--target", "peak_contact_force_kN=100", "--out", "/proc/x.toml"], "/proc"),  # a traceback, once
])
def test_calibrate_refuses_before_it_searches(tmp_path, refused, argv, field):
    out = [] if "--out" in argv else ["--out", str(tmp_path / "cal.toml")]
    refused(["calibrate", "--preset", "seed-front", "--vary", "wall.stiffness", *argv, *out], field,
            tmp_path / "cal.toml")


DEGENERATE = {"contact-free": ("seed", {"gap = 0.0": "gap = 10.0"}), "one mass": (ONE_MASS, {}),
              "two masses": (TWO_MASSES, {}), "one step": ("seed", {"duration = 0.15": "duration = 1.0e-5"}),
              "seed-occupant": ("seed-occupant", {})}


@pytest.mark.parametrize("command", ["run", "converge", "stability"])
@pytest.mark.parametrize("case", sorted(DEGENERATE))
def test_degenerate_but_valid_models_in_run_converge_and_stability(tmp_path, write_scenario, capsys, command, case):
    # The acceptance line, the whole matrix: exit 0, no traceback, and what is not defined
    # said so. converge on seed-occupant was refused (no exact solution): it is a
    # self-convergence study now.
    from conftest import ROOT

    text, changes = DEGENERATE[case]
    body = (ROOT / "reference" / "presets" / f"{text}.toml").read_text() if "\n" not in text else text
    path = write_scenario(changes, text=body)
    runs = {"run": ["--engines", "reference,exudyn"], "converge": ["--runs", "reference,reference:rk4,exudyn"],
            "stability": []}[command]
    code = main([command, str(path), *runs, "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert code == 0 and "Traceback" not in err, err
    page = tmp_path / "o" / ("index.html" if command == "run" else "methods.html" if command == "converge"
                             else "stability.json")
    assert page.is_file()


def test_report_rebuilds_a_run_folder_an_older_crashval_wrote(tmp_path):
    # No manifest there: report must not refuse the folder it was pointed at, nor touch its data.
    folder = tmp_path / "old"
    assert main(RUN_ARGS + ["--out", str(folder)]) == 0
    (folder / MANIFEST).unlink()
    (folder / "index.html").unlink()
    data = {name: (folder / name).read_bytes() for name in ("results.json", "trajectories.npz", "summary.md")}
    assert main(["report", str(folder)]) == 0
    assert (folder / "index.html").is_file() and all((folder / n).read_bytes() == b for n, b in data.items())


@pytest.mark.parametrize("argv, field", [
    (["sweep", "--preset", "seed", "--vary", "impact.speed=1:2:1000000000"], "--vary: 1,000,000,000 variants"),
    (["sweep", "--preset", "seed", "--vary", "impact.speed=1:2:2", "--sample", "lhs:1000000000"], "--sample:"),
    (["run", "{masses}"], "vehicle.masses: must be a count from 1 to 1000"),
    (["run", "{steps}"], "time.step: must be >="),
])
def test_sizes_past_their_limits_are_refused_in_under_a_second_without_their_memory(tmp_path, write_scenario,
                                                                                   refused, argv, field):
    # The acceptance line, timed and traced: 1e9 variants once grew past 8.6 GB.
    import time
    import tracemalloc

    files = {"{masses}": str(write_scenario({"masses = 15": "masses = 1001"}, name="m.toml")),
             "{steps}": str(write_scenario({"step = 1.0e-5": "step = 1.0e-9"}, name="s.toml"))}
    argv = [files.get(a, a) for a in argv]
    tracemalloc.start()
    start = time.perf_counter()
    try:
        refused([*argv, "--out", str(tmp_path / "o")], field, tmp_path / "o")
        seconds, (_, peak) = time.perf_counter() - start, tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert seconds < 1.0 and peak < 50e6, (seconds, peak)  # 50 MB: far below one variant list of 1e9


def test_a_ctrl_c_a_weakref_callback_swallows_prints_no_traceback(monkeypatch, capsys):
    # CI caught it: a SIGINT 3.75 s into a seed run landed in a weakref callback, and CPython
    # printed "Exception ignored in: <function ...remove>" and its traceback before the
    # command's one line. The guard's unraisable hook keeps that Ctrl-C to the record.
    import signal
    import sys
    import weakref

    from crashval.comparisons import interrupts

    class Thing:
        pass

    monkeypatch.setattr(sys, "unraisablehook", sys.__unraisablehook__)  # CPython's, as in a terminal
    with pytest.raises(KeyboardInterrupt):
        with interrupts.guard():
            thing = Thing()
            ref = weakref.ref(thing, lambda _: signal.raise_signal(signal.SIGINT))
            del thing  # the callback runs here and its KeyboardInterrupt is unraisable
    assert ref() is None and capsys.readouterr().err == ""
    assert sys.unraisablehook is sys.__unraisablehook__  # restored
