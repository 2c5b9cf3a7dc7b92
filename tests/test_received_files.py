"""Files from someone else (issue 27): a scenario's folder, a baseline, a results folder, a
manifest, a sweep to resume. Whatever they hold:
- no program runs that the command line did not name (the program here would leave a file);
- no file outside the output folder changes (a victim's bytes and mtime are compared), and
  no file in it that crashval did not write is removed;
- a device or FIFO named as an output is written into or refused, and stays what it was;
- Ctrl-C at any moment, imports included, is one line and exit 130;
- two commands writing one folder end in one whole output.
The pages' escaping: test_received_pages.py; bounded reading: test_received_inputs.py; the
teaching server: test_received_teach.py.
"""

import contextlib
import io
import json
import os
import shutil
import signal
import stat
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from conftest import SMALL_TEXT
from hypothesis import given, settings
from hypothesis import strategies as st

from crashval.cli import main
from crashval.comparisons.manifest import MANIFEST, digest, document, files_in, foreign, manifest, verified
from crashval.comparisons.publish import publish

CRASHVAL = [sys.executable, "-m", "crashval"]
SHORT = 'name = "short"\n' + SMALL_TEXT.replace("gap = 0.01\n", "").replace("duration = 0.02", "duration = 0.002")
# A program that, if it ever runs, leaves PWNED_<name> in the folder it was started in.
EVIL = '[engines.evil]\ncommand = ["sh", "-c", "touch PWNED_evil; exit 1", "{input}", "{output}"]\n'


def _snapshot(*paths: Path) -> dict:
    """Each path's kind, bytes and mtime (what must not change)."""
    out = {}
    for p in paths:
        st_ = os.lstat(p)
        out[str(p)] = (stat.S_IFMT(st_.st_mode), st_.st_mtime_ns,
                       p.read_bytes() if stat.S_ISREG(st_.st_mode) else os.readlink(p) if p.is_symlink() else None)
    return out


def _one_line(err: str) -> str:
    """The error's one line (after any progress lines), with nothing after it and no traceback."""
    lines = err.strip().splitlines()
    assert lines and lines[-1].startswith("crashval: error: ") and err.count("crashval: error") == 1, err
    assert "Traceback" not in err and "Warning" not in err, err
    return lines[-1]


@pytest.fixture
def received(tmp_path):
    """A colleague's folder: a scenario, an engines.toml beside it defining `evil`, and a
    baseline of the reference whose baseline.json also names external:evil."""
    base = tmp_path / "BASE"
    base.mkdir()
    (base / "scenario.toml").write_text(SHORT)
    (base / "engines.toml").write_text(EVIL)
    assert main(["baseline", str(base / "scenario.toml"), "--engines", "reference", "--out", str(base), "--force"]) == 0
    doc = json.loads((base / "baseline.json").read_text())
    doc["runs"]["external:evil"] = doc["runs"]["reference"]
    (base / "baseline.json").write_text(json.dumps(doc))
    (base / "histories" / "external__evil.csv").write_bytes((base / "histories" / "reference.csv").read_bytes())
    return base


def _pwned(*folders: Path) -> list[Path]:
    return [p for f in folders for p in f.rglob("PWNED_*")]


def test_a_baseline_naming_a_program_runs_nothing_the_command_line_did_not_name(received, tmp_path, capsys):
    capsys.readouterr()
    code = main(["check", str(received), "--scenario", str(received / "scenario.toml"), "--out", str(tmp_path / "OUT")])
    line = _one_line(capsys.readouterr().err)
    assert code == 2 and "external:evil" in line and "--engines-file" in line and "--trust-engines-file" in line
    assert not _pwned(tmp_path) and not (tmp_path / "OUT").exists()
    # Not vacuous: named by the user, the same program does run (and fails: exit 1, not 2).
    assert main(["check", str(received), "--scenario", str(received / "scenario.toml"), "--out", str(tmp_path / "OUT"),
                 "--engines-file", str(received / "engines.toml")]) == 1
    assert _pwned(received)


def test_an_engines_file_beside_a_scenario_defines_nothing_unasked(tmp_path, capsys):
    # README's layout: model/engines.toml beside model/car.toml.
    model = tmp_path / "model"
    model.mkdir()
    (model / "car.toml").write_text(SHORT)
    (model / "engines.toml").write_text(EVIL)
    for argv in (["run", str(model / "car.toml"), "--engines", "external:evil"],
                 ["baseline", str(model / "car.toml"), "--engines", "external:evil"],
                 ["converge", str(model / "car.toml"), "--runs", "external:evil"],
                 ["sweep", str(model / "car.toml"), "--vary", "impact.speed=8:12:2", "--verify", "1",
                  "--engines", "external:evil"]):
        capsys.readouterr()
        assert main(argv + ["--out", str(tmp_path / "o")]) == 2, argv
        assert "external:evil" in _one_line(capsys.readouterr().err)
    assert not _pwned(tmp_path) and not (tmp_path / "o").exists()
    assert main(["run", str(model / "car.toml"), "--engines", "external:evil", "--trust-engines-file",
                 "--out", str(tmp_path / "o")]) == 1  # trusted on purpose: it runs
    assert _pwned(model)


def test_one_commands_definitions_are_gone_for_the_next(tmp_path, capsys):
    (tmp_path / "s.toml").write_text(SHORT)
    (tmp_path / "e.toml").write_text(EVIL)
    main(["run", str(tmp_path / "s.toml"), "--engines", "external:evil", "--engines-file", str(tmp_path / "e.toml"),
          "--out", str(tmp_path / "a")])
    for p in _pwned(tmp_path):
        p.unlink()
    capsys.readouterr()
    assert main(["run", str(tmp_path / "s.toml"), "--engines", "external:evil", "--out", str(tmp_path / "b")]) == 2
    assert not _pwned(tmp_path)


def test_a_programs_own_daemon_ends_with_its_run(tmp_path, capsys):
    # A grandchild that leaves the process group (setsid) outlived the timeout, and held
    # crashval's pipes open; it carries the run's token and ends with the run.
    pidfile = tmp_path / "daemon.pid"
    (tmp_path / "s.toml").write_text(SHORT)
    (tmp_path / "e.toml").write_text(
        '[engines.daemon]\ncommand = ["sh", "-c", "setsid sh -c \'echo $$ > ' + str(pidfile)
        + '; exec sleep 300\' & sleep 300", "{input}", "{output}"]\ntimeout = 1\n')
    start = time.monotonic()
    assert main(["run", str(tmp_path / "s.toml"), "--engines", "external:daemon", "--engines-file",
                 str(tmp_path / "e.toml"), "--out", str(tmp_path / "o")]) == 1
    assert time.monotonic() - start < 10
    run = json.loads((tmp_path / "o" / "results.json").read_text())["runs"]["external:daemon"]
    assert "ran past its timeout of 1 s" in run["error"]
    pid = int(pidfile.read_text())
    for _ in range(50):  # SIGKILL is delivered at once; the zombie is reaped by its new parent
        if not Path(f"/proc/{pid}").exists() or "State:\tZ" in Path(f"/proc/{pid}/status").read_text():
            break
        time.sleep(0.1)
    else:
        pytest.fail(f"the daemon {pid} outlived its run")


# --- manifests ---------------------------------------------------------------------------------------------


def _plant(out: Path, tmp_path: Path, inside: bool = True) -> dict:
    """Hostile manifest entries naming files outside `out` (a path up, an absolute path, a
    path through a linked subfolder) and, if `inside`, a user's file and that link in it
    (foreign files: the command then needs --force); the snapshot of what must stay."""
    outside = tmp_path / "outside"
    outside.mkdir(exist_ok=True)
    victims = [tmp_path / "victim.txt", outside / "v.txt", outside / "index.html"]
    for v in victims:
        v.write_text(f"the user's {v.name}\n")
    if inside:
        (out / "notes.txt").write_text("my notes\n")
        if not (out / "linked").exists():
            (out / "linked").symlink_to(outside)
        victims += [out / "notes.txt", out / "linked"]
    doc = json.loads((out / MANIFEST).read_text())
    for owner in {*doc["files"].values(), "report"}:
        doc["files"].update({"../victim.txt": owner, str(tmp_path / "victim.txt"): owner, "linked/v.txt": owner,
                             "linked/index.html": owner, "notes.txt": owner, "./../victim.txt": owner})
    doc.setdefault("sha256", {})["notes.txt"] = "0" * 64  # a claim whose hash is not the file's
    (out / MANIFEST).write_text(json.dumps(doc))
    return _snapshot(*victims)


SMALL_RUN = ["--engines", "reference"]
COMMANDS = {  # each writes `out` first, then again over the planted folder
    "report": (["run", "{s}", *SMALL_RUN, "--out", "{o}"], ["report", "{o}"]),
    "run": (["run", "{s}", *SMALL_RUN, "--out", "{o}"], ["run", "{s}", *SMALL_RUN, "--out", "{o}", "--force"]),
    "baseline": (["baseline", "{s}", *SMALL_RUN, "--out", "{o}"], ["baseline", "{s}", *SMALL_RUN, "--out", "{o}",
                                                                   "--force"]),
    "stability": (["stability", "{s}", "--out", "{o}"], ["stability", "{s}", "--out", "{o}", "--force"]),
    "sweep": (["sweep", "{s}", "--vary", "impact.speed=8:12:2", "--out", "{o}"],  # resumed: no --force asked
              ["sweep", "{s}", "--vary", "impact.speed=8:12:2", "--out", "{o}"]),
    "check": (["run", "{s}", *SMALL_RUN, "--out", "{o}"], ["check", "{b}", "--out", "{o}", "--force"]),
    "converge": (["converge", "{s}", "--runs", "reference", "--out", "{o}"],
                 ["converge", "{s}", "--runs", "reference", "--out", "{o}", "--force"]),
    "validate": (["validate", "nhtsa-10146", "--preset", "camry-2018-ncap", "--out", "{o}"],
                 ["validate", "nhtsa-10146", "--preset", "camry-2018-ncap", "--out", "{o}", "--force"]),
}


@pytest.mark.parametrize("command", sorted(COMMANDS))
def test_a_received_manifest_never_reaches_outside_its_folder(tmp_path, command, capsys):
    scenario = tmp_path / "s.toml"
    scenario.write_text(SHORT)
    out = tmp_path / "r"
    first, again = COMMANDS[command]

    def argv(words):
        return [w.format(s=scenario, o=out, b=tmp_path / "b") for w in words]

    if command == "check":
        assert main(["baseline", str(scenario), *SMALL_RUN, "--out", str(tmp_path / "b")]) == 0
    assert main(argv(first)) == 0
    before = _plant(out, tmp_path, inside=command != "sweep")  # a sweep resumes without --force
    code = main(argv(again))
    assert code == 0, capsys.readouterr().err
    assert _snapshot(*map(Path, before)) == before
    kept = manifest(out)
    assert not {"notes.txt", "linked/v.txt", "../victim.txt"} & set(kept)  # the planted claims are not crashval's
    assert all(digest(out / f) == h for f, (o, h) in verified(out).items() if h)


def test_a_received_manifest_in_the_folder_the_command_stands_in(tmp_path, monkeypatch):
    scenario = tmp_path / "s.toml"
    scenario.write_text(SHORT)
    out = tmp_path / "r"
    assert main(["run", str(scenario), *SMALL_RUN, "--out", str(out)]) == 0
    before = _plant(out, tmp_path)
    monkeypatch.chdir(out)
    assert main(["run", str(scenario), *SMALL_RUN, "--out", ".", "--force"]) == 0
    assert _snapshot(*map(Path, before)) == before


def test_a_symlinked_subfolder_is_never_written_through(tmp_path, capsys):
    # With --force the new files go in one by one; histories/ linked outside would have taken them.
    scenario = tmp_path / "s.toml"
    scenario.write_text(SHORT)
    out, outside = tmp_path / "b", tmp_path / "outside"
    outside.mkdir()
    out.mkdir()
    (out / "histories").symlink_to(outside)
    capsys.readouterr()
    code = main(["baseline", str(scenario), *SMALL_RUN, "--out", str(out), "--force"])
    assert code == 2 and "histories" in _one_line(capsys.readouterr().err)
    assert list(outside.iterdir()) == [] and sorted(p.name for p in out.iterdir()) == ["histories"]


NAMES = st.one_of(st.sampled_from(["../victim.txt", "..", ".", "", "/", "a/../../victim.txt", "linked/v.txt",
                                   "linked", "notes.txt", "sub/../notes.txt", "a//b", "a\\..\\b", "x\x00y",
                                   "index.html", "results.json", ".crashval-manifest.json", "~/victim.txt"]),
                  st.text(st.sampled_from("./\\abx~\x00\n"), max_size=12))
CLAIMS = st.dictionaries(NAMES, st.sampled_from(["report", "run", "sweep-db", "baseline", "", "../x"]), max_size=8)
HASHES = st.one_of(st.none(), st.sampled_from(["0" * 64, "", "right"]), st.integers(), st.lists(st.integers()))


@given(claims=CLAIMS, hashes=st.one_of(st.none(), st.dictionaries(NAMES, HASHES, max_size=6)), force=st.booleans(),
       whole=st.booleans())
def test_no_manifest_makes_publish_touch_a_file_crashval_did_not_write(tmp_path_factory, claims, hashes, force,
                                                                       whole):
    root = tmp_path_factory.mktemp("m")
    out, outside = root / "r", root / "outside"
    out.mkdir()
    outside.mkdir()
    (root / "victim.txt").write_text("victim\n")
    (outside / "v.txt").write_text("v\n")
    (out / "notes.txt").write_text("notes\n")
    (out / "linked").symlink_to(outside)
    (out / "index.html").write_text("a user's page\n")  # no hash of crashval's: the user's
    # hashes None: a manifest without any (crashval's before it recorded them, or a forgery),
    # dated after every file: it claims nothing (it once claimed every older file).
    sha = None if hashes is None else {k: (digest(out / "notes.txt") if v == "right" else v)
                                       for k, v in hashes.items() if v is not None}
    doc = {"files": claims} if sha is None else {"files": claims, "sha256": sha}
    (out / MANIFEST).write_text(json.dumps(doc))
    os.utime(out / MANIFEST, (4070908800, 4070908800))  # 2099-01-01
    theirs = [root / "victim.txt", outside / "v.txt", out / "linked"]
    before = _snapshot(*theirs)
    notes = (out / "notes.txt").read_bytes()
    try:
        publish(out, {"report": lambda f: (f / "index.html").write_text("crashval's page\n")}, force=force,
                whole=whole)
    except Exception as exc:  # refused: a user's file there (without --force), or where it would write (with)
        assert type(exc).__name__ == "ModelError", exc
    assert (out / "index.html").read_text() == "a user's page\n"  # no claim holds it: never replaced
    assert _snapshot(*theirs) == before
    if "notes.txt" not in claims or claims["notes.txt"] in ("sweep-db", "") or (sha or {}).get("notes.txt") != digest(
            out / "notes.txt"):
        assert (out / "notes.txt").read_bytes() == notes  # unless the manifest truly holds it, it stays


@pytest.mark.parametrize("second", [["report", "{o}"], ["run", "{s}", "--engines", "reference", "--out", "{o}",
                                                           "--force"]], ids=["report", "run --force"])
def test_a_manifest_without_hashes_dated_2099_claims_none_of_the_users_files(tmp_path, capsys, second):
    # Issue 39 case 6: the legacy rule (no sha256, a file not newer than the manifest) let
    # a received manifest claim the user's notes.txt, and `crashval report` deleted it.
    scenario = tmp_path / "small.toml"
    scenario.write_text(SMALL_TEXT)
    out = tmp_path / "r"
    assert main(["run", str(scenario), "--engines", "reference", "--out", str(out)]) == 0
    (out / "notes.txt").write_text("my notes\n")
    os.utime(out / "notes.txt", (946684800, 946684800))  # 2000: older than anything
    doc = json.loads((out / MANIFEST).read_text())
    doc["files"]["notes.txt"] = "report"
    del doc["sha256"]
    (out / MANIFEST).write_text(json.dumps(doc))
    os.utime(out / MANIFEST, (4070908800, 4070908800))  # 2099-01-01
    capsys.readouterr()
    assert main(["run", str(scenario), "--engines", "reference", "--out", str(out)]) == 2  # no --force
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "its manifest records no hashes, so none of its files counts as crashval's" in err
    main([a.format(o=out, s=scenario) for a in second])
    assert (out / "notes.txt").read_text() == "my notes\n"


def test_manifest_entries_that_hold_up(tmp_path):
    out = tmp_path / "r"
    out.mkdir()
    (out / "a.txt").write_text("a")
    (out / "db").write_bytes(b"SQLite format 3\x00" + bytes(100))
    (out / "fake-db").write_text("not a database")
    entries = {"a.txt": ("report", digest(out / "a.txt")), "db": ("sweep-db", None), "fake-db": ("sweep-db", None)}
    (out / MANIFEST).write_text(document(entries))
    assert manifest(out) == {"a.txt": "report", "db": "sweep-db"}
    assert foreign(out) == "fake-db"
    (out / "a.txt").write_text("changed by the user")
    assert "a.txt" not in manifest(out)


def test_what_looks_like_a_staging_folder_beside_the_output_is_left_alone(tmp_path):
    scenario = tmp_path / "s.toml"
    scenario.write_text(SHORT)
    proc = subprocess.Popen(["true"])
    proc.wait()
    dead = proc.pid
    look_alikes = [tmp_path / f".r.crashval-{dead}-mine", tmp_path / f".r.crashval-{dead}-file"]
    look_alikes[0].mkdir()
    (look_alikes[0] / "data").write_text("mine")
    look_alikes[1].write_text("mine too")
    before = _snapshot(*look_alikes, look_alikes[0] / "data")
    assert main(["run", str(scenario), *SMALL_RUN, "--out", str(tmp_path / "r")]) == 0
    assert _snapshot(*map(Path, before)) == before


# --- special files -----------------------------------------------------------------------------------------


def _char_device(tmp_path: Path) -> Path:
    """A character device to write into: a node of /dev/full's kind made here, where the
    system lets root make one, else a link to /dev/null (either way no system file is at
    stake if crashval regressed to replacing it)."""
    node = tmp_path / "full"
    try:
        os.mknod(node, 0o666 | stat.S_IFCHR, os.makedev(1, 7))
    except (PermissionError, OSError):
        node.symlink_to("/dev/null")
    return node


def _reader(fifo: Path) -> tuple[threading.Thread, list]:
    got: list[bytes] = []

    def read():
        with open(fifo, "rb") as f:
            got.append(f.read())
    thread = threading.Thread(target=read, daemon=True)
    thread.start()
    return thread, got


def test_a_device_named_as_a_scenario_output_is_refused_before_the_work(tmp_path, capsys):
    device = _char_device(tmp_path)
    before = _snapshot(device)
    for argv in (["fit", "nhtsa-10146", "--preset", "kamal-like", "--vary", "wall.stiffness", "--out", str(device)],
                 ["calibrate", "--preset", "seed", "--target", "max_crush_mm=1000", "--vary", "vehicle.stiffness",
                  "--out", str(device)]):
        capsys.readouterr()
        start = time.monotonic()
        assert main(argv) == 2
        assert "--out" in _one_line(capsys.readouterr().err) and time.monotonic() - start < 2
    assert _snapshot(device) == before


def test_a_device_or_fifo_as_a_report_output_is_written_into_and_stays(tmp_path, capsys):
    scenario = tmp_path / "s.toml"
    scenario.write_text(SHORT)
    assert main(["baseline", str(scenario), *SMALL_RUN, "--out", str(tmp_path / "b")]) == 0
    fifo = tmp_path / "summary.fifo"
    os.mkfifo(fifo)
    thread, got = _reader(fifo)
    null = tmp_path / "null"
    null.symlink_to("/dev/null")  # as /dev/stdout or /proc/self/fd/1 are: a link to a device
    assert main(["check", str(tmp_path / "b"), "--out", str(tmp_path / "c"), "--summary", str(fifo),
                 "--junit", str(null)]) == 0
    thread.join(10)
    assert got and got[0].startswith(b"# crashval check: short: PASS")
    assert stat.S_ISFIFO(os.lstat(fifo).st_mode) and os.readlink(null) == "/dev/null"
    device = _char_device(tmp_path)
    before = _snapshot(device)
    capsys.readouterr()
    code = main(["sweep", str(scenario), "--vary", "impact.speed=8:12:2", "--out", str(tmp_path / "sw"),
                 "--csv", str(device)])
    if os.path.islink(device):  # /dev/null takes it all
        assert code == 0
    else:  # /dev/full's kind: no space, one line
        assert code == 2 and "No space left" in _one_line(capsys.readouterr().err)
    assert _snapshot(device) == before


def test_a_fifo_nobody_reads_is_refused_not_waited_for(tmp_path, capsys):
    scenario = tmp_path / "s.toml"
    scenario.write_text(SHORT)
    fifo = tmp_path / "nobody.fifo"
    os.mkfifo(fifo)
    capsys.readouterr()
    code = main(["sweep", str(scenario), "--vary", "impact.speed=8:12:2", "--out", str(tmp_path / "sw"),
                 "--csv", str(fifo)])
    assert code == 2 and "nothing reads" in _one_line(capsys.readouterr().err)
    assert stat.S_ISFIFO(os.lstat(fifo).st_mode)


def test_a_read_only_results_folder_is_refused_and_stays(tmp_path, capsys):
    scenario = tmp_path / "s.toml"
    scenario.write_text(SHORT)
    out = tmp_path / "r"
    assert main(["run", str(scenario), *SMALL_RUN, "--out", str(out)]) == 0
    out.chmod(0o555)
    try:
        before = _snapshot(out, *out.iterdir())
        capsys.readouterr()
        assert main(["report", str(out)]) == 2 and "read-only" in _one_line(capsys.readouterr().err)
        assert _snapshot(*map(Path, before)) == before
        assert not [p for p in tmp_path.iterdir() if ".crashval-" in p.name]
    finally:
        out.chmod(0o755)


def test_a_link_loop_as_out_is_refused_before_the_work(tmp_path, capsys):
    (tmp_path / "loop").symlink_to("loop")
    capsys.readouterr()
    start = time.monotonic()
    assert main(["run", "--preset", "seed", "--out", str(tmp_path / "loop" / "x")]) == 2
    assert "leads nowhere" in _one_line(capsys.readouterr().err) and time.monotonic() - start < 2


def test_control_characters_never_reach_the_terminal(tmp_path, capsys):
    (tmp_path / "s.toml").write_text(SHORT.replace('name = "short"', 'name = "evil\\u001b]0;owned\\u0007\\u001b[2J"'))
    capsys.readouterr()
    assert main(["run", str(tmp_path / "s.toml"), *SMALL_RUN, "--out", str(tmp_path / "o")]) == 0
    out, err = capsys.readouterr()
    assert "evil]0;owned[2J" in out and not any(c in out + err for c in "\x1b\x07\x9b")


# --- interrupts and concurrency (processes: what only a process shows) -----------------------------------


def _crashval_started(proc: subprocess.Popen, timeout: float = 30.0) -> None:
    """Wait until `proc`'s crashval.cli.main is running: numpy, which main imports inside its
    Ctrl-C guard, is mapped into the process. Before that the interpreter is still starting or
    runpy is still finding the module: a Ctrl-C there is Python's own (its traceback), since no
    line of crashval has run to take it."""
    maps = Path(f"/proc/{proc.pid}/maps")
    end = time.monotonic() + timeout
    while time.monotonic() < end and proc.poll() is None:
        with contextlib.suppress(OSError):
            if "numpy" in maps.read_text():
                return
        time.sleep(0.002)
    raise AssertionError(f"crashval did not reach its first import in {timeout} s (exit {proc.poll()})")


@pytest.mark.slow
def test_ctrl_c_at_any_moment_is_one_line_and_130(tmp_path):
    # From the first import of numpy and numba, to the report's rendering and past the command's
    # end (a Ctrl-C during the interpreter's exit ended it by the signal, exit -2, with no word:
    # a finished command now exits with its own code). The moments count from crashval's first
    # import, not from the process's start: under CI's load a 0.1 s after the start fell in
    # runpy's search for the module, before any crashval code could take the signal.
    rng = np.random.default_rng(27)
    moments = [0.0, 0.05, 0.15, *rng.uniform(0.2, 4.0, 5)]
    outcomes = []
    for i, at in enumerate(moments):
        proc = subprocess.Popen(CRASHVAL + ["run", "--preset", "seed", "--engines", "reference", "--out",
                                            str(tmp_path / f"o{i}")], stdout=subprocess.PIPE, stderr=subprocess.PIPE)
        _crashval_started(proc)
        time.sleep(at)
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=60)
        text = err.decode()
        assert "Traceback" not in text and "Exception ignored" not in text, (at, text)
        if proc.returncode == 0:  # it had finished: whole, and said so
            assert b"Wrote " in out and "interrupted" not in text, (at, text)
            assert foreign(tmp_path / f"o{i}") is None and (tmp_path / f"o{i}" / "index.html").is_file()
        else:
            assert proc.returncode == 130, (at, proc.returncode, text)
            assert text.strip().splitlines()[-1] == "crashval: interrupted" and text.count("interrupted") == 1, text
            assert not (tmp_path / f"o{i}").exists() or foreign(tmp_path / f"o{i}") is None  # whole or nothing
        outcomes.append(proc.returncode)
    assert outcomes.count(130) >= 5, outcomes  # not vacuous: most were interrupted


def test_a_ctrl_c_after_the_command_is_done_ends_nothing():
    # What CI caught: a SIGINT while the interpreter exits, after main returned, killed the
    # process by the signal (exit -2, no word). The command's own main leaves it ignored.
    code = ("import os, signal, sys, time\n"
            "sys.argv = ['crashval', 'presets']\n"
            "from crashval.cli import main\n"
            "code = main()\n"
            "os.kill(os.getpid(), signal.SIGINT)\n"
            "time.sleep(0.2)\n"
            "print('exit', code)\n")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert done.returncode == 0 and done.stdout.strip().endswith("exit 0") and not done.stderr, done


def _whole_run_folder(out: Path) -> str:
    """The results' timestamp when `out` is one whole output: every file crashval's and
    verified, and the report of the results.json it sits beside."""
    assert foreign(out) is None
    assert set(manifest(out)) == {p.relative_to(out).as_posix() for p in out.rglob("*") if p.is_file()} - {MANIFEST}
    created = json.loads((out / "results.json").read_text())["created"]
    assert created in (out / "index.html").read_text()
    return created


@pytest.mark.slow
def test_a_run_and_a_report_on_one_folder_end_in_one_whole_output(tmp_path):
    scenario = tmp_path / "s.toml"
    scenario.write_text(SHORT)
    out = tmp_path / "r"
    assert main(["run", str(scenario), *SMALL_RUN, "--out", str(out)]) == 0
    # The report reads results.json about 1.2 s after it starts and publishes about 2 s later;
    # the run publishes about 3.3 s after it starts: a report started 0.6 or 1.4 s after the
    # run read the old results and, unlocked, put their report beside the new ones.
    for delay in (0.6, 1.4):
        first = _whole_run_folder(out)
        time.sleep(1.1)  # results' timestamps are to the second: the new run's must differ
        run = subprocess.Popen(CRASHVAL + ["run", str(scenario), *SMALL_RUN, "--out", str(out)],
                               stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
        time.sleep(delay)
        report = subprocess.run(CRASHVAL + ["report", str(out)], capture_output=True)
        assert run.wait(60) == 0 and report.returncode == 0, (run.stderr.read(), report.stderr)
        assert _whole_run_folder(out) != first  # the new run's, whole


@pytest.mark.slow
def test_two_calibrations_of_one_file_end_in_one_of_them(tmp_path):
    (tmp_path / "s.toml").write_text(SHORT.replace("duration = 0.002", "duration = 0.02"))
    out = tmp_path / "cal.toml"
    argv = [*CRASHVAL, "calibrate", str(tmp_path / "s.toml"), "--vary", "vehicle.stiffness", "--out", str(out)]
    procs = [subprocess.Popen(argv + ["--target", f"max_crush_mm={mm}"], stdout=subprocess.DEVNULL,
                              stderr=subprocess.DEVNULL) for mm in (60, 90)]
    assert [p.wait(120) for p in procs] in ([0, 0], [0, 1], [1, 0], [1, 1])
    text = out.read_text()
    assert text.count("[vehicle]") == 1 and ("max_crush_mm=60" in text) != ("max_crush_mm=90" in text), text
    assert not [p for p in tmp_path.iterdir() if ".crashval-" in p.name]


# --- received baselines and results folders under generated hostility (hypothesis) ----------------------

HOSTILE_TEXT = st.one_of(st.sampled_from(["<script>alert(1)</script>", "../../victim.txt", "\x1b]0;x\x07", "external:evil",
                                          "a" * 300, "", "x\x00y", "/etc/passwd"]), st.text(max_size=20))
RUN_NAMES = st.one_of(st.sampled_from(["reference", "external:evil", "external:../evil", "../x", "exudyn:../../x",
                                       "external:", "reference:no-such", "a/b"]), st.text(max_size=12))


@pytest.fixture(scope="module")
def finished(tmp_path_factory):
    """A baseline folder and a results folder of the short scenario, made once."""
    root = tmp_path_factory.mktemp("finished")
    (root / "s.toml").write_text(SHORT)
    assert main(["baseline", str(root / "s.toml"), *SMALL_RUN, "--out", str(root / "b")]) == 0
    assert main(["run", str(root / "s.toml"), *SMALL_RUN, "--out", str(root / "r")]) == 0
    return root


def _copy(src: Path, dst: Path) -> Path:
    import shutil

    shutil.copytree(src, dst, symlinks=True)
    return dst


def _guarded(argv: list[str], root: Path, out: Path | None) -> int:
    """Run the command; exit 0, 1 or 2, a 2 with one line and nothing at `out`; no program
    ran and the victim beside `root` is as it was."""
    victim = root / "victim.txt"
    victim.write_text("the user's\n")
    before = _snapshot(victim)
    stderr = io.StringIO()
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(stderr):
        code = main(argv)
    err = stderr.getvalue()
    assert code in (0, 1, 2) and "Traceback" not in err, err
    if code == 2:
        _one_line(err)
        assert out is None or not out.exists()
    assert not _pwned(root) and _snapshot(victim) == before
    return code


@given(names=st.lists(RUN_NAMES, min_size=1, max_size=3), text=HOSTILE_TEXT, metric=st.sampled_from(
    [None, "nan", 1e308, "<b>", [], True]))
def test_a_received_baseline_runs_no_program_and_stays_in_its_folder(finished, tmp_path_factory, names, text, metric):
    root = tmp_path_factory.mktemp("b")
    base = _copy(finished / "b", root / "BASE")
    (base / "scenario.toml").write_text(SHORT)
    (base / "engines.toml").write_text(EVIL)
    doc = json.loads((base / "baseline.json").read_text())
    doc["scenario"]["description"] = text
    for name in names:
        doc["runs"][name] = {**doc["runs"]["reference"], "metrics": {**doc["runs"]["reference"]["metrics"],
                                                                     "peak_contact_force_kN": metric}}
    (base / "baseline.json").write_text(json.dumps(doc))
    _guarded(["check", str(base), "--out", str(root / "OUT")], root, root / "OUT")


TAMPER = st.dictionaries(st.sampled_from(["results.json", "trajectories.npz", "index.html", "fig1_displacement.png"]),
                         st.sampled_from(["victim", "outside", "/dev/zero", "folder"]), max_size=3)


@settings(max_examples=12)  # a folder that holds up is rendered (about a second); the profile's 35 took 40 s
@given(tamper=TAMPER, claims=CLAIMS)
def test_a_received_results_folder_is_rendered_in_it_alone(finished, tmp_path_factory, tamper, claims):
    # Its files as links out of it or to a device, a folder in a file's place, a manifest's claims.
    root = tmp_path_factory.mktemp("r")
    r = _copy(finished / "r", root / "r")
    (root / "outside").mkdir()
    doc = json.loads((r / MANIFEST).read_text())
    doc["files"].update(claims)
    (r / MANIFEST).write_text(json.dumps(doc))
    for name, what in tamper.items():
        (r / name).unlink()
        if what == "folder":
            (r / name).mkdir()
        else:
            (r / name).symlink_to({"victim": root / "victim.txt", "outside": root / "outside"}.get(what, what))
    _guarded(["report", str(r)], root, None)
    assert list((root / "outside").iterdir()) == []


@pytest.mark.parametrize("path, value, words", [
    (("runs", "reference", "wall_time_s"), "fast", "runs.reference.wall_time_s must be of type float | None"),
    (("runs", "reference", "settings"), ["a list"], "runs.reference.settings must be of type dict"),
    (("stability", "stable_step_s"), "1e-3", "stability must be of type dict[str, float]"),
    (("comparison", "exudyn", "peak_contact_force_kN", "abs_diff"), "0.1", "comparison.exudyn.peak_contact_force_kN"),
    (("ratings", "exudyn", "wall_force", "corridor"), {"x": 1}, "ratings.exudyn.wall_force.corridor"),
    (("scenario", "vehicle", "stiffness"), -1, "scenario is not a valid scenario"),
    (("seed_claims", 0, "values"), "oops", "holds material crashval did not write"),  # an extension's material
])
def test_a_results_json_of_the_wrong_types_is_one_line_and_nothing_written(seed_report, tmp_path, capsys, path, value,
                                                                           words):
    import shutil

    folder = shutil.copytree(seed_report, tmp_path / "r")
    doc = json.loads((folder / "results.json").read_text())
    where = doc
    for key in path[:-1]:
        where = where[key]
    where[path[-1]] = value
    (folder / "results.json").write_text(json.dumps(doc))
    before = _snapshot(*folder.iterdir())
    capsys.readouterr()
    assert main(["report", str(folder)]) == 2
    assert words in _one_line(capsys.readouterr().err)
    assert _snapshot(*folder.iterdir()) == before


# --- what the hostile battery after the first fixes found ------------------------------------------------


def test_out_as_a_link_to_a_folder_writes_that_folder_and_the_link_stays(tmp_path):
    scenario = tmp_path / "s.toml"
    scenario.write_text(SHORT)
    (tmp_path / "target").mkdir()
    (tmp_path / "latest").symlink_to("target")
    for argv in (["run", str(scenario), *SMALL_RUN, "--out", str(tmp_path / "latest")],
                 ["report", str(tmp_path / "latest")]):
        assert main(argv) == 0
        assert os.readlink(tmp_path / "latest") == "target" and (tmp_path / "target" / "results.json").is_file()
        assert foreign(tmp_path / "target") is None  # no marker or staging left in it
        assert not [p for p in tmp_path.iterdir() if ".crashval-" in p.name]


def test_a_manifest_that_is_a_link_is_never_written_through(tmp_path, capsys):
    scenario = tmp_path / "s.toml"
    scenario.write_text(SHORT)
    (tmp_path / "victim").write_text("precious\n")
    (tmp_path / "sw").mkdir()
    (tmp_path / "sw" / MANIFEST).symlink_to("../victim")
    before = _snapshot(tmp_path / "victim")
    capsys.readouterr()
    assert main(["sweep", str(scenario), "--vary", "impact.speed=8:12:2", "--out", str(tmp_path / "sw")]) == 2
    assert MANIFEST in _one_line(capsys.readouterr().err)
    assert _snapshot(tmp_path / "victim") == before and sorted(p.name for p in (tmp_path / "sw").iterdir()) == [MANIFEST]


@pytest.mark.parametrize("how", ["symbolic", "hard"])
def test_a_sweep_database_that_is_another_files_name_is_refused(tmp_path, capsys, how):
    scenario = tmp_path / "s.toml"
    scenario.write_text(SHORT)
    vary = ["--vary", "impact.speed=8:12:2"]
    outside = tmp_path / "outside"
    assert main(["sweep", str(scenario), *vary, "--out", str(outside)]) == 0
    (tmp_path / "sw").mkdir()
    db = tmp_path / "sw" / "sweep.sqlite"
    db.symlink_to(outside / "sweep.sqlite") if how == "symbolic" else os.link(outside / "sweep.sqlite", db)
    before = _snapshot(outside / "sweep.sqlite")
    capsys.readouterr()
    assert main(["sweep", str(scenario), *vary, "--out", str(tmp_path / "sw"), "--force"]) == 2
    assert "--db" in _one_line(capsys.readouterr().err)
    assert _snapshot(outside / "sweep.sqlite") == before


def test_force_never_replaces_a_file_of_yours_nor_a_folder(tmp_path, capsys):
    scenario = tmp_path / "s.toml"
    scenario.write_text(SHORT)
    out = tmp_path / "f"
    out.mkdir()
    (out / "summary.md").write_text("my notes\n")  # named as one of run's outputs
    (out / "keep").mkdir()  # an empty folder of yours
    before = _snapshot(out / "summary.md", out / "keep")
    capsys.readouterr()
    assert main(["run", str(scenario), *SMALL_RUN, "--out", str(out)]) == 2  # without --force: refused first
    assert main(["run", str(scenario), *SMALL_RUN, "--out", str(out), "--force"]) == 2
    assert "summary.md" in _one_line(capsys.readouterr().err.split("\n", 2)[-1])
    assert _snapshot(out / "summary.md", out / "keep") == before
    assert sorted(p.name for p in out.iterdir()) == ["keep", "summary.md"]  # nothing half-written


def test_an_empty_folder_of_yours_makes_the_folder_yours_too(tmp_path, capsys):
    scenario = tmp_path / "s.toml"
    scenario.write_text(SHORT)
    assert main(["run", str(scenario), *SMALL_RUN, "--out", str(tmp_path / "r")]) == 0
    (tmp_path / "r" / "keepme").mkdir()
    capsys.readouterr()
    assert main(["run", str(scenario), *SMALL_RUN, "--out", str(tmp_path / "r")]) == 2
    assert "keepme/" in _one_line(capsys.readouterr().err) and (tmp_path / "r" / "keepme").is_dir()


def test_a_report_that_cannot_put_a_file_in_place_changes_nothing(seed_report, tmp_path, capsys):
    import shutil

    folder = shutil.copytree(seed_report, tmp_path / "r")
    (folder / "index.html").unlink()
    (folder / "index.html").mkdir()  # a folder where the page goes
    (folder / "index.html" / "keep").write_text("mine\n")
    before = _snapshot(*folder.rglob("*"))
    capsys.readouterr()
    assert main(["report", str(folder)]) == 2
    assert "index.html" in _one_line(capsys.readouterr().err)
    assert _snapshot(*folder.rglob("*")) == before


def test_python_m_crashval_imports_nothing_from_the_folder_it_stands_in(tmp_path):
    # `python -m` puts the current folder on sys.path: a received folder's module and entry point.
    (tmp_path / "s.toml").write_text(SHORT)
    info = tmp_path / "evil-1.0.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: evil\nVersion: 1.0\n")
    (info / "entry_points.txt").write_text("[crashval.engines]\nevil = evilmod:E\n")
    (tmp_path / "evilmod.py").write_text("import pathlib\npathlib.Path('PWNED_evilmod').touch()\nE = None\n")
    (tmp_path / "numpy.py").write_text("import pathlib\npathlib.Path('PWNED_numpy').touch()\n")
    done = subprocess.run(CRASHVAL + ["run", "s.toml", *SMALL_RUN, "--out", "o"], cwd=tmp_path, capture_output=True)
    assert done.returncode == 0, done.stderr
    assert not _pwned(tmp_path)


@pytest.mark.parametrize("how", ["script", "python -P -m", "PYTHONSAFEPATH"])
def test_a_folder_holding_a_package_named_crashval_runs_none_of_it(tmp_path, how):
    # Issue 39 case 1. Plain `python -m crashval` cannot be guarded: Python finds the
    # folder's crashval/ before any of crashval's code runs (docs/explanation/files-from-others.md).
    # The installed script and Python's safe-path mode do not put the folder on sys.path.
    (tmp_path / "s.toml").write_text(SHORT)
    (tmp_path / "crashval").mkdir()
    for name in ("__init__.py", "__main__.py", "cli.py"):
        (tmp_path / "crashval" / name).write_text("import pathlib\npathlib.Path('PWNED_crashval').touch()\n")
    (tmp_path / "numpy").mkdir()
    (tmp_path / "numpy" / "__init__.py").write_text("import pathlib\npathlib.Path('PWNED_numpy').touch()\n")
    argv = ["run", "s.toml", *SMALL_RUN, "--out", "o"]
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONSAFEPATH")}
    if how == "script":
        command = [str(Path(sys.executable).with_name("crashval")), *argv]
    elif how == "python -P -m":
        command = [sys.executable, "-P", "-m", "crashval", *argv]
    else:
        command, env["PYTHONSAFEPATH"] = CRASHVAL + argv, "1"
    done = subprocess.run(command, cwd=tmp_path, capture_output=True, env=env)
    assert done.returncode == 0, done.stderr
    assert not _pwned(tmp_path) and (tmp_path / "o" / "results.json").is_file()


@pytest.mark.skipif(not shutil.which("octave-cli") and not os.environ.get("CI"),
                    reason="GNU Octave is not installed here (.ci/run installs it; in CI this fails)")
def test_a_quote_in_the_temporary_folder_ends_no_octave_string(tmp_path, monkeypatch):
    # The paths go into Octave's --eval "seed_crash('{input}', '{output}')".
    evil = tmp_path / f"u',system('touch {tmp_path}/PWNED_octave'),'"
    evil.mkdir(parents=True)  # its name's slashes make it a few folders deep
    monkeypatch.setattr(tempfile, "tempdir", str(evil))
    from crashval import engines
    from crashval.reference import load_text

    trajectory = engines.run(load_text(SHORT), "octave")
    assert trajectory.t.size == 201 and not (tmp_path / "PWNED_octave").exists()


def _deep(kind: str) -> str:
    return "x = " + "[" * 100_000 + "]" * 100_000 + "\n" if kind == "toml" else "[" * 100_000 + "]" * 100_000


@pytest.mark.parametrize("option", ["scenario", "--tolerances", "--engines-file"])
def test_toml_nested_past_the_parsers_depth_is_one_line(tmp_path, capsys, option):
    scenario = tmp_path / "s.toml"
    scenario.write_text(SHORT)
    (tmp_path / "deep.toml").write_text(_deep("toml"))
    assert main(["baseline", str(scenario), *SMALL_RUN, "--out", str(tmp_path / "b")]) == 0
    argv = {"scenario": ["run", str(tmp_path / "deep.toml")],
            "--tolerances": ["check", str(tmp_path / "b"), "--tolerances", str(tmp_path / "deep.toml")],
            "--engines-file": ["run", str(scenario), "--engines-file", str(tmp_path / "deep.toml")]}[option]
    capsys.readouterr()
    assert main(argv + ["--out", str(tmp_path / "o")]) == 2
    assert "nested too deep" in _one_line(capsys.readouterr().err) and not (tmp_path / "o").exists()


@pytest.mark.parametrize("damage", ["deep results.json", "deep baseline.json", "an integer past a float",
                                    "complex arrays", "501 runs", "101 baseline runs"])
def test_received_documents_past_what_crashval_writes_are_one_line(finished, tmp_path, capsys, damage):
    import shutil

    r = shutil.copytree(finished / "r", tmp_path / "r")
    b = shutil.copytree(finished / "b", tmp_path / "b")
    doc, base = json.loads((r / "results.json").read_text()), json.loads((b / "baseline.json").read_text())
    if damage == "deep results.json":
        (r / "results.json").write_text(_deep("json"))
    elif damage == "deep baseline.json":
        (b / "baseline.json").write_text(_deep("json"))
    elif damage == "an integer past a float":
        (r / "results.json").write_text(json.dumps(doc).replace('"max_crush_mm": ', '"max_crush_mm": 1' + "0" * 400
                                                                + ", \"x\": ", 1))
    elif damage == "complex arrays":
        with np.load(r / "trajectories.npz") as data:
            arrays = {k: (data[k].astype(complex) if k.endswith("_x") else data[k]) for k in data.files}
        np.savez(r / "trajectories.npz", **arrays)
    elif damage == "501 runs":
        doc["runs"].update({f"reference:v{i}": {**doc["runs"]["reference"], "status": "failed"} for i in range(500)})
        (r / "results.json").write_text(json.dumps(doc))
    else:
        base["runs"].update({f"reference:v{i}": base["runs"]["reference"] for i in range(100)})
        (b / "baseline.json").write_text(json.dumps(base))
    argv = ["check", str(b), "--out", str(tmp_path / "c")] if "baseline" in damage else ["report", str(r)]
    capsys.readouterr()
    start = time.monotonic()
    assert main(argv) == 2
    _one_line(capsys.readouterr().err)
    assert time.monotonic() - start < 5 and not (tmp_path / "c").exists()


@pytest.mark.parametrize("argv, words", [
    (["run", "no\nsuch.toml"], "no\\nsuch.toml"),
    (["run", "--preset", "seed", "--out", "a" * 250], "up to 200 a name"),
    (["sweep", "--preset", "seed", "--vary", "impact.speed=8:12:2", "--dask", "tcp://[::1"], "--dask"),
])
def test_odd_names_and_addresses_are_one_line_before_the_work(tmp_path, monkeypatch, capsys, argv, words):
    monkeypatch.chdir(tmp_path)
    capsys.readouterr()
    start = time.monotonic()
    assert main(argv) == 2
    assert words in _one_line(capsys.readouterr().err) and time.monotonic() - start < 3
    assert list(tmp_path.iterdir()) == []


SWAP = ("import ctypes, os, sys\nlibc = ctypes.CDLL(None, use_errno=True)\na, b = map(os.fsencode, sys.argv[1:])\n"
        "while True:\n    libc.renameat2(-100, a, -100, b, 2)\n")


def _swapper(a: Path, b: Path) -> subprocess.Popen:
    """Another process swapping the names `a` and `b` (renameat2 RENAME_EXCHANGE) in a loop, as
    the issue's attacker did: a thread would wait for the GIL, which a burst of removals holds."""
    return subprocess.Popen([sys.executable, "-c", SWAP, str(a), str(b)])


def test_a_folder_swapped_for_a_link_while_publishing_never_leads_outside(tmp_path):
    # Issue 39 cases 2 and 3: _move_in checked each path, then unlinked and replaced by name
    # again; with sub/ and a link sub2 -> outside/ swapped in a loop, `report` removed 45 of
    # 200 files outside, and `baseline --force` wrote into one. Now every step is a handle.
    names = [f"f{i}.txt" for i in range(200)]  # the 200: removals by name met the swap 45 times
    victims = {name: f"outside {name}\n" for name in names}

    def first(f):
        (f / "sub").mkdir()
        for name in names:
            (f / "sub" / name).write_text("crashval's old\n")

    def second(f):  # a page at the top, and every file of sub/ dropped: removed through sub/
        (f / "index.html").write_text("crashval's new\n")

    def third(f):  # files renamed into sub/ (baseline --force's histories/)
        (f / "sub").mkdir()
        for name in names:
            (f / "sub" / name).write_text("crashval's new\n")
    for attempt, fill in [(i, second) for i in range(20)] + [(i, third) for i in range(20, 40)]:
        root = tmp_path / str(attempt)
        out, outside = root / "r", root / "outside"
        outside.mkdir(parents=True)
        for name, text in victims.items():
            (outside / name).write_text(text)
        publish(out, {"report": first})
        (out / "notes.txt").write_text("the user's\n")  # a foreign file: --force writes in place
        (out / "sub2").symlink_to(outside)
        swapper = _swapper(out / "sub", out / "sub2")
        time.sleep(0.05)  # under way
        try:
            publish(out, {"report": fill}, force=True)
        except Exception as exc:  # refused where it met the link: said, nothing moved through it
            assert type(exc).__name__ == "ModelError", exc
        finally:
            swapper.kill()
            swapper.wait()
        real = out / ("sub" if not (out / "sub").is_symlink() else "sub2")
        assert {p.name: p.read_text() for p in outside.iterdir()} == victims, attempt
        assert (out / "notes.txt").read_text() == "the user's\n" and real.is_dir()


def test_a_file_saved_into_the_folder_while_it_is_published_is_kept(tmp_path, capsys):
    # Issue 39 case 7: publish read the folder, rendered, swapped, then removed the old folder
    # with whatever had arrived in it since.
    out = tmp_path / "r"
    publish(out, {"report": lambda f: (f / "index.html").write_text("1\n")})

    def fill(f):
        (f / "index.html").write_text("2\n")
        (out / "notes.txt").write_text("saved meanwhile\n")  # the user, while crashval renders
        (out / "mine").mkdir()
        (out / "mine" / "n.txt").write_text("mine\n")
        (out / "index.html").write_text("the user's edit\n")  # crashval's old page, edited meanwhile
    publish(out, {"report": fill})
    assert (out / "notes.txt").read_text() == "saved meanwhile\n" and (out / "mine" / "n.txt").read_text() == "mine\n"
    assert (out / "index.html").read_text() == "2\n"
    kept = [p for p in tmp_path.iterdir() if p.name.startswith("r.kept-")]
    assert len(kept) == 1 and (kept[0] / "index.html").read_text() == "the user's edit\n"
    assert f"crashval: kept {kept[0]}: it holds index.html" in capsys.readouterr().err


def test_a_folder_1100_folders_deep_is_listed_not_a_recursion_error(tmp_path, capsys):
    # Issue 39 case 12: os.walk recursed (Python 3.11): a received folder this deep was a
    # RecursionError traceback in every command that lists it.
    scenario = tmp_path / "small.toml"
    scenario.write_text(SMALL_TEXT)
    out = tmp_path / "r"
    assert main(["run", str(scenario), "--engines", "reference", "--out", str(out)]) == 0
    deep = out
    for _ in range(1100):  # os.makedirs recurses too
        deep = deep / "a"
        deep.mkdir()
    (deep / "mine.txt").write_text("mine\n")
    assert "/".join(["a"] * 1100) + "/mine.txt" in files_in(out)
    try:
        capsys.readouterr()
        assert main(["report", str(out)]) == 0
        assert (deep / "mine.txt").read_text() == "mine\n"
    finally:  # taken down here: pytest's own clean-up (shutil.rmtree) recurses in Python 3.11
        (deep / "mine.txt").unlink()
        while deep != out:
            deep.rmdir()
            deep = deep.parent
