"""Smaller defects in what crashval receives: an external engine failing in a sweep's
verification, a --db it refuses (left as it was, byte for byte) or that is not a file, and
fit keys that do not apply to the car (refused before any run)."""

from __future__ import annotations

import contextlib
import csv
import io
import os
import sqlite3
from pathlib import Path

import pytest
from conftest import SMALL_TEXT

from crashval import engines, reference
from crashval.cli import main
from crashval.comparisons.validation import fit

SMALL = 'name = "small"\n' + SMALL_TEXT.replace("gap = 0.01\n", "")
ONE_MASS = """
name = "one"
[vehicle]
masses = [1500.0]
stiffness = 1.0
damping = 0.0
[impact]
speed = 15.0
[wall]
stiffness = 5.0e6
[time]
duration = 0.02
step = 1.0e-5
"""


@pytest.fixture
def small(tmp_path) -> Path:
    path = tmp_path / "small.toml"
    path.write_text(SMALL)
    return path


def _sweep(scenario: Path, out: Path, *more: str, vary: str = "impact.speed=8:12:2") -> list[str]:
    return ["sweep", str(scenario), "--vary", vary, "--out", str(out), *more]


def test_a_failing_external_engine_is_a_failed_run_of_the_sweeps_verification(small, tmp_path, capsys):
    # Was a traceback: the verification ran each engine bare, and ProgramFailed escaped.
    (tmp_path / "engines.toml").write_text('[engines.x]\ncommand = ["false", "{input}", "{output}"]\n')
    try:
        code = main(_sweep(small, tmp_path / "o", "--verify", "1", "--engines", "external:x",
                           "--engines-file", str(tmp_path / "engines.toml")))
    finally:
        engines.unregister("external:x")
    out, err = capsys.readouterr()
    assert code == 1 and "Traceback" not in err, err
    line = next(line for line in out.splitlines() if line.startswith("- external:x"))
    assert line.startswith("- external:x: failed on 1 of 1 variants, first at impact.speed = ") and "exited with 1" in line
    assert "exited with 1" in (tmp_path / "o" / "index.html").read_text()


def _state(path: Path) -> tuple:
    """A file's bytes and mtime, and what its folder holds (no -wal, -shm or -journal left)."""
    return path.read_bytes(), path.stat().st_mtime_ns, sorted(os.listdir(path.parent))


def _crashval_db(small: Path, tmp_path: Path) -> Path:
    """The database of a two-variant sweep, as crashval wrote it."""
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
        assert main(_sweep(small, tmp_path / "first")) == 0
    db = tmp_path / "db" / "sweep.sqlite"
    db.parent.mkdir()
    db.write_bytes((tmp_path / "first" / "sweep.sqlite").read_bytes())
    return db


def _foreign(path: Path, statements: list[str]) -> Path:
    """A database in SQLite's default (rollback journal) mode, made by `statements`."""
    path.parent.mkdir(exist_ok=True)
    with contextlib.closing(sqlite3.connect(path)) as db, db:
        for sql in statements:
            db.execute(sql)
    return path


def _damaged(how: str, small: Path, tmp_path: Path) -> Path:
    if how == "another sweep":
        return _crashval_db(small, tmp_path)  # refused for the other --vary of the test's command line
    if how == "another sweep, rollback journal":  # WAL was switched on, a table added, then it was refused
        return _foreign(tmp_path / "db" / "f.sqlite", ["CREATE TABLE sweep (name TEXT PRIMARY KEY, value TEXT)",
                                                       "INSERT INTO sweep VALUES ('scenario', 'another')"])
    if how == "truncated schema":  # was a traceback at the first write
        return _foreign(tmp_path / "db" / "f.sqlite", ["CREATE TABLE sweep (name TEXT PRIMARY KEY, value TEXT)",
                                                       "CREATE TABLE variants (key TEXT PRIMARY KEY, idx INTEGER)"])
    db = _crashval_db(small, tmp_path)
    with contextlib.closing(sqlite3.connect(db)) as con, con:
        con.execute(TAMPERED.get(how, "UPDATE variants SET \"impact.speed\" = 'fast' WHERE idx = 0"))
    return db


# A received database's own schema or rows, each once a silent rewrite or a traceback: the
# trigger rewrote every new row (exit 0), the raising one was an IntegrityError traceback,
# a NULL status or parameter a traceback in the sweep's page.
TAMPERED = {
    "a trigger": "CREATE TRIGGER t AFTER INSERT ON variants BEGIN UPDATE variants SET max_crush_mm = 12345; END",
    "a raising trigger": "CREATE TRIGGER t BEFORE INSERT ON variants BEGIN SELECT RAISE(ABORT, 'no'); END",
    "a view": "CREATE VIEW v AS SELECT * FROM variants",
    "an index of its own": "CREATE INDEX i ON variants (status)",
    "a NULL status": "UPDATE variants SET status = NULL WHERE idx = 0",
    "an unknown status": "UPDATE variants SET status = 'PASS' WHERE idx = 0",
    "a NULL parameter": "UPDATE variants SET \"impact.speed\" = NULL WHERE idx = 0",
}


OTHER_SWEEP = "impact.speed=8:12:3"  # another sweep than the file holds: each damage is found before that
SAME_SWEEP = "impact.speed=8:12:2"  # the same sweep, resumed with one more variant: only the tampering refuses it


@pytest.mark.parametrize("how, words, vary", [
    ("another sweep", "holds another sweep (its vary differ)", OTHER_SWEEP),
    ("another sweep, rollback journal", "holds another sweep", OTHER_SWEEP),
    ("truncated schema", "its table variants lacks the columns impact.speed, ", OTHER_SWEEP),
    ("text in a number column", "1 of its variants hold text where a number belongs", OTHER_SWEEP),
    ("a trigger", "holds schema crashval does not write (trigger t)", SAME_SWEEP),
    ("a raising trigger", "holds schema crashval does not write (trigger t)", SAME_SWEEP),
    ("a view", "holds schema crashval does not write (view v)", SAME_SWEEP),
    ("an index of its own", "holds schema crashval does not write (index i)", SAME_SWEEP),
    ("a NULL status", "1 of its variants lack a key, an index, a parameter or a known status", SAME_SWEEP),
    ("an unknown status", "1 of its variants lack a key, an index, a parameter or a known status", SAME_SWEEP),
    ("a NULL parameter", "1 of its variants lack a key, an index, a parameter or a known status", SAME_SWEEP),
])
def test_a_refused_db_is_left_as_it_was(small, tmp_path, refused, how, words, vary):
    db = _damaged(how, small, tmp_path)
    before = _state(db)
    err = refused(_sweep(small, tmp_path / "o", "--db", str(db), vary=vary), "--db", tmp_path / "o")
    assert words in err and str(db) in err, err
    assert _state(db) == before


def test_a_received_reason_that_is_a_formula_is_exported_as_text(small, tmp_path, capsys):
    db = _crashval_db(small, tmp_path)
    with contextlib.closing(sqlite3.connect(db)) as con, con:
        con.execute("UPDATE variants SET reason = '=HYPERLINK(\"http://x\",\"y\")' WHERE idx = 0")
        con.execute("UPDATE variants SET reason = '@SUM(A1)' WHERE idx = 1")
    csv_file = tmp_path / "s.csv"
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
        assert main(_sweep(small, tmp_path / "o", "--db", str(db), "--csv", str(csv_file))) == 0
    rows = list(csv.DictReader(csv_file.open()))
    assert [r["reason"] for r in rows] == ["'=HYPERLINK(\"http://x\",\"y\")", "'@SUM(A1)"]
    assert not any(v.startswith(("=", "+", "@")) for r in rows for v in r.values())
    assert float(rows[0]["impact.speed"]) == 8.0  # numbers stay numbers


def test_a_db_that_is_not_a_regular_file_is_refused_before_it_is_opened(small, tmp_path, refused):
    # sqlite wrote /dev/null-journal beside /dev/null, and would block on a FIFO.
    fifo = tmp_path / "fifo"
    os.mkfifo(fifo)
    journal = Path("/dev/null-journal")
    there = journal.exists()
    for db in (Path("/dev/null"), fifo):
        err = refused(_sweep(small, tmp_path / "o", "--db", str(db)), "--db", tmp_path / "o")
        assert f"{db} is not a regular file" in err
    assert journal.exists() == there and sorted(os.listdir(tmp_path)) == ["fifo", "small.toml"]


@pytest.mark.parametrize("car, key, words", [
    (["--preset", "seed"], "vehicle.crush.yield_force", "this car has no [[vehicle.crush]] law to vary"),
    (["--preset", "seed"], "vehicle.crush.deflection@each", "no [[vehicle.crush]] law"),
    (["{one}"], "vehicle.stiffness", "a one-mass car has no segment to vary"),
    (["{one}"], "vehicle.masses@each", "a one-mass car is rescaled to the test's mass"),
    (["--preset", "kamal-like"], "impact.speed@each", "a fit runs at the test's closing speed"),
    (["--preset", "kamal-like"], "impact.speed", "fit varies vehicle.stiffness, "),
    (["--preset", "kamal-like"], "wall.damping@each", "groups (KEY@A:B, KEY@each) are for vehicle.stiffness"),
    (["--preset", "seed"], "vehicle.stiffness@0:99", "segments are 0 to 13"),
    (["--preset", "kamal-like"], "vehicle.masses@3:9", "masses are 0 to 4"),
    (["--preset", "kamal-like"], "vehicle.masses", "vary a group of masses (KEY@A:B) or each (KEY@each)"),
    (["--preset", "kamal-like"], "wall.restitution", "wall has no restitution above 0"),
    (["--preset", "kamal-like"], "wall.exponent", "a kelvin-voigt wall is linear"),
    (["{one}"], "vehicle.damping@each", "a one-mass car has no segment to vary"),
])
def test_a_fit_key_that_does_not_apply_to_the_car_is_refused_before_any_run(tmp_path, refused, monkeypatch, car,
                                                                           key, words):
    # Each ran a search (minutes on the seed's 15 masses) that could change nothing.
    def searched(*args, **kwargs):
        raise AssertionError("fit searched")

    monkeypatch.setattr(fit, "fit", searched)
    monkeypatch.setattr(fit, "solve", searched)
    (tmp_path / "one.toml").write_text(ONE_MASS)
    car = [a.replace("{one}", str(tmp_path / "one.toml")) for a in car]
    err = refused(["fit", "nhtsa-10146", *car, "--vary", key, "--out", str(tmp_path / "f.toml")], "--vary",
                  tmp_path / "f.toml")
    assert f"{key!r}: " in err and words in err, err


def test_the_documented_fit_keys_still_apply():
    # The command in camry-2018-ncap's header: 22 factors on kamal-like, none refused.
    header = [line[1:].strip() for line in reference.preset_text("camry-2018-ncap").splitlines() if line.startswith("#")]
    start = next(i for i, line in enumerate(header) if line.startswith("crashval fit"))
    argv = " ".join(header[start:start + 3]).split()
    keys = [argv[i + 1] for i, a in enumerate(argv) if a == "--vary"]
    assert len(fit.expand(reference.load_preset("kamal-like"), keys)) == 22
    assert fit.expand(reference.load_preset("seed-plastic"), ["vehicle.crush.hardening@2:5", "vehicle.masses@0:7"]) \
        == ["vehicle.crush.hardening@2:5", "vehicle.masses@0:7"]


def test_crashvals_own_outputs_below_out_are_its_own_on_the_next_run(small, tmp_path):
    # Issue 39 case 11: --db OUT/db/x.sqlite ran the whole sweep, then exited 2 (a file
    # crashval did not write), and every rerun was refused; check --junit o/j.xml passed
    # once, then was refused.
    out = tmp_path / "o"
    quiet = contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO())
    with quiet[0], quiet[1]:
        for _ in range(2):
            assert main(_sweep(small, out, "--db", str(out / "db" / "x.sqlite"))) == 0
        baseline = tmp_path / "b"
        assert main(["baseline", str(small), "--engines", "reference", "--out", str(baseline)]) == 0
        (tmp_path / "c").mkdir()  # --junit's folder must be there (refused before the work otherwise)
        for _ in range(2):
            assert main(["check", str(baseline), "--out", str(tmp_path / "c"), "--junit", str(tmp_path / "c" / "j.xml"),
                         "--summary", str(tmp_path / "c" / "s.md")]) == 0
    assert (tmp_path / "c" / "j.xml").read_text().startswith("<?xml") and (out / "db" / "x.sqlite").stat().st_size
