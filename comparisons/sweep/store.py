"""The sweep's results: one SQLite file (stdlib sqlite3), one row per variant.

Tables:
    sweep(name TEXT PRIMARY KEY, value TEXT)      what was swept: the scenario, the spec
    variants(key TEXT PRIMARY KEY, idx INTEGER, "<param>" REAL ..., "<metric>" REAL ...,
             status TEXT, reason TEXT)
    sensitivity(metric TEXT, factor TEXT, name TEXT, value REAL)   a saltelli or morris
             design's indices (sweep.sensitivity: name S1, S1_conf, ST, ST_conf or mu,
             mu_star, mu_star_conf, sigma), rewritten whole once every variant is stored

A variant's key is its parameters as canonical JSON, so rerunning a sweep skips what is
stored. Rows are written a chunk per transaction: a sweep killed at any moment (even
kill -9) loses at most the chunk in flight, never a committed row, and never leaves half a
row. Nothing time-dependent is stored, so an interrupted and resumed sweep holds exactly
what an uninterrupted one does.
"""

from __future__ import annotations

import csv
import io
import json
import sqlite3
from collections.abc import Iterable
from pathlib import Path
from typing import Any

from crashval.reference import DEFINITIONS

from ..publish import write_text
from ..status import Status


def variant_key(params: dict[str, float]) -> str:
    """The canonical key of a variant: its parameters, sorted, floats by repr."""
    return json.dumps({k: float(v) for k, v in sorted(params.items())}, separators=(",", ":"))


def _cell(value: Any) -> Any:
    """A CSV cell a spreadsheet will not run: text that starts with = + - @, a tab or a
    carriage return is a formula to Excel and LibreOffice, so it is prefixed with ' (OWASP's
    CSV injection advice). Numbers stay numbers (a negative one is not text)."""
    if isinstance(value, str) and value[:1] in ("=", "+", "-", "@", "\t", "\r"):
        return "'" + value
    return value


def _quote(name: str) -> str:
    return '"' + name.replace('"', '""') + '"'


TABLES = {"sweep": ["name", "value"], "variants": ["key", "idx"],  # ours, by their first columns
          "sensitivity": ["metric", "factor", "name", "value"]}


def _read_only(path: Path) -> sqlite3.Connection:
    """`path` opened for reading without a byte written beside it or in it: immutable, as
    a cleanly closed file is (mode=ro on a WAL file creates its -shm and -wal and leaves
    them); with a -wal or -journal beside it (a writer was killed, or is writing) only
    mode=ro sees the last commits, and those files are there already."""
    beside = any(path.with_name(path.name + end).exists() for end in ("-wal", "-journal"))
    return sqlite3.connect(f"{path.resolve().as_uri()}?{'mode=ro' if beside else 'immutable=1'}", uri=True)


def check_file(path: str | Path, params: list[str] | None = None, meta: dict[str, str] | None = None) -> None:
    """ValueError unless `path` is missing, an empty file, or a file only crashval's sweeps
    wrote, with every column it writes (the `params` and every metric) and numbers in its
    number columns, holding `meta`'s sweep if any. Read only, and before anything opens it
    to write: a file that is refused is left as it was, byte for byte."""
    path = Path(path)
    if path.is_symlink():  # sqlite would write the file it names, wherever that is
        raise ValueError(f"{path} is a symbolic link; give the database's own path")
    if not path.exists():
        return
    if not path.is_file():  # sqlite would write a -journal beside a device (/dev/null-journal)
        raise ValueError(f"{path} is not a regular file; give a file name")
    if path.stat().st_nlink > 1:  # another name for it may be outside the folder: written there too
        raise ValueError(f"{path} has {path.stat().st_nlink} names (hard links); give a database of its own")
    if path.stat().st_size == 0:
        return
    try:
        db = _read_only(path)
    except sqlite3.Error as exc:
        raise ValueError(f"{path} cannot be opened as SQLite ({exc})") from None
    try:
        names = [row[0] for row in db.execute("SELECT name FROM sqlite_master WHERE type = 'table'")]
        tables = {n: [c[1] for c in db.execute(f"PRAGMA table_info({_quote(n)})")] for n in names}
        if any(n not in TABLES or tables[n][:len(TABLES[n])] != TABLES[n] for n in tables):
            raise ValueError(f"{path} is a database crashval did not write (tables: {', '.join(sorted(tables))}); "
                             "give another --db")
        numbers = (params or []) + list(DEFINITIONS)
        wanted = {"sweep": TABLES["sweep"], "variants": TABLES["variants"] + numbers + ["status", "reason"],
                  "sensitivity": TABLES["sensitivity"]}
        for name, columns in tables.items():
            missing = [c for c in wanted[name] if c not in columns]
            if missing:
                raise ValueError(f"{path}: its table {name} lacks the columns {', '.join(missing)} (a schema cut "
                                 "short, or written by another crashval); give another --db")
        # A trigger would run on crashval's inserts (rewriting rows, or raising mid-sweep), a
        # view or an index of its own is schema crashval did not write: only its tables and
        # their primary keys' automatic indexes (no sql) are accepted.
        foreign = [f"{kind} {name}" for kind, name, sql in
                   db.execute("SELECT type, name, sql FROM sqlite_master WHERE type != 'table'")
                   if not (kind == "index" and sql is None)]
        if foreign:
            raise ValueError(f"{path} holds schema crashval does not write ({', '.join(sorted(foreign))}); "
                             "give another --db")
        if "variants" in tables:
            typed = " OR ".join(f"typeof({_quote(c)}) NOT IN ('real', 'integer', 'null')" for c in numbers)
            (wrong,) = db.execute(f"SELECT COUNT(*) FROM variants WHERE {typed}").fetchone()
            if wrong:
                raise ValueError(f"{path}: {wrong} of its variants hold text where a number belongs; give another --db")
            statuses = ", ".join(f"'{s.value}'" for s in Status)
            required = " OR ".join([f"{_quote(c)} IS NULL" for c in ["key", "idx"] + (params or [])]
                                   + ["typeof(idx) != 'integer'", f"status IS NULL OR status NOT IN ({statuses})",
                                      "reason IS NOT NULL AND typeof(reason) != 'text'"])
            (wrong,) = db.execute(f"SELECT COUNT(*) FROM variants WHERE {required}").fetchone()
            if wrong:
                raise ValueError(f"{path}: {wrong} of its variants lack a key, an index, a parameter or a known "
                                 f"status ({', '.join(s.value for s in Status)}); give another --db")
        held = dict(db.execute("SELECT name, value FROM sweep")) if "sweep" in tables else {}
    except sqlite3.DatabaseError as exc:
        raise ValueError(f"{path} is not an SQLite database ({exc}); give another --db") from None
    finally:
        db.close()
    if meta is not None and held and held != meta:
        raise ValueError(_another_sweep(path, held, meta))


def _another_sweep(path: Path, held: dict[str, str], meta: dict[str, str]) -> str:
    differs = sorted(k for k in set(held) | set(meta) if held.get(k) != meta.get(k))
    return f"{path} holds another sweep (its {', '.join(differs)} differ); give another --db or delete it"


class Store:
    """An open sweep file; `meta` (str -> str) must match what the file already holds."""

    def __init__(self, path: str | Path, params: list[str], meta: dict[str, str]):
        check_file(path, params, meta)
        self.path, self.params = Path(path), list(params)
        self.metrics = list(DEFINITIONS)
        self.db = sqlite3.connect(self.path)
        self.db.execute("PRAGMA journal_mode=WAL")  # a killed writer leaves the last commit intact
        self.db.execute("CREATE TABLE IF NOT EXISTS sweep (name TEXT PRIMARY KEY, value TEXT)")
        columns = ", ".join(f"{_quote(c)} REAL" for c in self.params + self.metrics)
        self.db.execute(f"CREATE TABLE IF NOT EXISTS variants (key TEXT PRIMARY KEY, idx INTEGER, {columns}, "
                        "status TEXT, reason TEXT)")
        held = dict(self.db.execute("SELECT name, value FROM sweep"))
        if held and held != meta:  # written since check_file read it
            self.db.close()
            raise ValueError(_another_sweep(self.path, held, meta))
        with self.db:
            self.db.executemany("INSERT OR IGNORE INTO sweep VALUES (?, ?)", sorted(meta.items()))

    def done(self) -> set[str]:
        """Keys of the variants already stored."""
        return {row[0] for row in self.db.execute("SELECT key FROM variants")}

    def write(self, rows: Iterable[dict[str, Any]]) -> None:
        """Store rows (key, idx, params, metrics, status, reason) in one transaction."""
        names = ["key", "idx"] + self.params + self.metrics + ["status", "reason"]
        sql = f"INSERT OR IGNORE INTO variants ({', '.join(map(_quote, names))}) VALUES ({', '.join('?' * len(names))})"
        values = [[row["key"], row["idx"], *(row["params"][p] for p in self.params),
                   *(row["metrics"].get(m) for m in self.metrics), row["status"], row["reason"]] for row in rows]
        with self.db:
            self.db.executemany(sql, values)

    def write_sensitivity(self, indices: dict[str, dict[str, dict[str, float]]]) -> None:
        """The design's indices (metric -> factor -> name -> value), replacing any held."""
        self.db.execute("CREATE TABLE IF NOT EXISTS sensitivity (metric TEXT, factor TEXT, name TEXT, value REAL, "
                        "PRIMARY KEY (metric, factor, name))")
        with self.db:
            self.db.execute("DELETE FROM sensitivity")
            self.db.executemany("INSERT INTO sensitivity VALUES (?, ?, ?, ?)",
                                [(m, f, k, v) for m, by in indices.items() for f, values in by.items()
                                 for k, v in values.items()])

    def counts(self) -> dict[str, int]:
        """How many stored variants have each status, in the order the statuses first occur."""
        return dict(self.db.execute("SELECT status, COUNT(*) FROM variants GROUP BY status ORDER BY MIN(idx)"))

    def rows(self) -> list[dict[str, Any]]:
        """Every stored row, in variant order."""
        cursor = self.db.execute("SELECT * FROM variants ORDER BY idx")
        names = [d[0] for d in cursor.description]
        return [dict(zip(names, row)) for row in cursor]

    def export_csv(self, path: str | Path) -> None:
        """Every row into the CSV file `path`, whole or not at all."""
        buffer = io.StringIO()
        writer = csv.writer(buffer)
        names = ["idx"] + self.params + self.metrics + ["status", "reason"]
        writer.writerow(names)
        writer.writerows([[_cell(row[n]) for n in names] for row in self.rows()])
        write_text(path, buffer.getvalue())

    def close(self) -> None:
        self.db.close()
