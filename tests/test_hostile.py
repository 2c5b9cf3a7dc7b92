"""The command contract under generated input (hypothesis, issue 12): scenarios with hostile
values in any field, and hostile options on every subcommand. Whatever the input:
- the exit code is 0, 1 or 2, and nothing raises out of main (no traceback);
- exit 2 prints exactly one line on stderr, "crashval: error: ...", and writes nothing;
- nothing is written outside the output root: the folder given with --out (or reports/
  by default) and the files named by --junit, --summary, --csv and --db.

Examples per test: the "crashval" profile's (tests/conftest.py: 35, about a minute for both
tests); `pytest tests/test_hostile.py --hypothesis-profile=thorough` runs 10 x as many, and
`--hypothesis-show-statistics` prints how many ran and how they ended.
"""

import contextlib
import io
import json
import math
import tempfile
from pathlib import Path

import pytest
import tomllib
from hypothesis import given
from hypothesis import strategies as st

from crashval import reference
from crashval.cli import main

SEED = tomllib.loads(reference.preset_text("seed"))
# Short and small, so that a valid example runs in well under a second before its report.
SMALL = {**SEED, "vehicle": {**SEED["vehicle"], "masses": 3}, "time": {**SEED["time"], "duration": 0.002}}
FIELDS = [(table, key) for table, entries in SMALL.items() if isinstance(entries, dict) for key in entries]
FIELDS += [("", "name"), ("", "description"), ("vehicle", "crush"), ("occupant", "mass"), ("wall", "damping"),
           ("nonsense", "key"), ("vehicle", "unknown")]

NASTY_NUMBERS = [0, -1, 1, 2, 1000, 1001, 10**18, 1e-300, 1e308, -1e308, 1e15, 1e16, math.nan, math.inf, -math.inf]
NASTY_TEXT = ["", ".", "..", "../../x", "/abs/x", "a\x00b", "a/b", "front", "all", "x" * 300, "é\n"]
values = st.one_of(
    st.sampled_from(NASTY_NUMBERS + NASTY_TEXT + [True, [], [1.0], [1.0, -2.0], [[0.02, 6e4]], {"a": 1}]),
    st.floats(allow_nan=True, allow_infinity=True),
    st.integers(min_value=-(2**63), max_value=2**63 - 1),
    st.text(max_size=12),
    st.lists(st.floats(min_value=-1e7, max_value=1e7), max_size=4),
)


def toml_value(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return "nan" if math.isnan(value) else ("inf" if value > 0 else "-inf") if math.isinf(value) else repr(value)
    if isinstance(value, int):
        return str(value)
    if isinstance(value, str):
        return json.dumps(value)  # JSON's escapes are TOML's
    if isinstance(value, list):
        return "[" + ", ".join(toml_value(v) for v in value) + "]"
    return "{" + ", ".join(f"{k} = {toml_value(v)}" for k, v in value.items()) + "}"


def toml_text(doc: dict) -> str:
    lines = [f"{k} = {toml_value(v)}" for k, v in doc.items() if not isinstance(v, dict)]
    for table, entries in doc.items():
        if isinstance(entries, dict):
            lines += [f"[{table}]"] + [f"{k} = {toml_value(v)}" for k, v in entries.items()]
    return "\n".join(lines) + "\n"


@st.composite
def scenarios(draw) -> str:
    doc = json.loads(json.dumps(SMALL))
    for table, key in draw(st.lists(st.sampled_from(FIELDS), max_size=3, unique=True)):
        where = doc if table == "" else doc.setdefault(table, {})
        if draw(st.booleans()) and key in where:
            del where[key]
        else:
            where[key] = draw(values)
    return toml_text(doc)


def _snapshot(folder: Path) -> dict[str, tuple[int, int]]:
    return {str(p): (p.stat().st_mtime_ns, p.stat().st_size) for p in folder.rglob("*") if p.is_file()}


def contract(argv: list[str], sandbox: Path, roots: list[Path]) -> int:
    """Run `crashval argv` in `sandbox` and hold it to the contract; return the exit code."""
    before = _snapshot(sandbox.parent)
    out, err = io.StringIO(), io.StringIO()
    with contextlib.chdir(sandbox), contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main(argv)  # an exception here is a traceback a user would see
    assert code in (0, 1, 2), (argv, code)
    changed = {p for p, stamp in _snapshot(sandbox.parent).items() if before.get(p) != stamp}
    if code == 2:
        lines = err.getvalue().splitlines()
        assert len(lines) == 1 and lines[0].startswith("crashval: error: "), (argv, err.getvalue())
        assert not changed - set(before), (argv, sorted(changed))  # nothing new on exit 2
    allowed = [r.resolve() for r in roots]
    outside = [p for p in changed if not any(Path(p).resolve().is_relative_to(r) for r in allowed)]
    assert not outside, (argv, outside)
    return code


@contextlib.contextmanager
def sandbox():
    """A fresh folder to stand in, inside a fresh parent whose every file is watched."""
    with tempfile.TemporaryDirectory() as parent:
        here = Path(parent) / "here"
        here.mkdir()
        yield here


@given(text=scenarios(), run=st.sampled_from(["reference", "reference", "exudyn", "pybullet:exact"]),
       out=st.sampled_from([None, "o", "o/deeper"]))
def test_generated_scenarios_keep_the_contract(text, run, out):
    with sandbox() as here:
        (here / "s.toml").write_text(text)
        argv = ["run", "s.toml", "--engines", run] + (["--out", out] if out else [])
        contract(argv, here, [here / (out or "reports")])


OUTS = [None, "", "o", "../beside", "/proc/crashval-hostile", "s.toml", "s.toml/below", "."]
NUMBERS = ["", "0", "-1", "3", "1e308", "nan", "x", "10" * 40]


@st.composite
def command_lines(draw) -> tuple[list[str], str | None]:
    command = draw(st.sampled_from(["run", "stability", "converge", "baseline", "check", "report", "calibrate",
                                    "sweep", "presets"]))
    pick = lambda options: draw(st.sampled_from(options))  # noqa: E731
    argv = {"run": lambda: ["run", "s.toml", "--engines", pick(["reference", "", ",", "nosuch", "reference,exudyn"]),
                            "--method", pick(["semi-implicit-euler", "rk4", "exact", "nosuch", ""])],
            "stability": lambda: ["stability", "s.toml"],
            "converge": lambda: ["converge", "s.toml", "--runs", pick(["reference", "exudyn", "", "nosuch"]),
                                 "--steps", pick(["1e-5,2e-5,4e-5", "1e-5", "", "0,1,2", "-1e-5,1e-5,2e-5",
                                                  "1e308,1e309,1e310", "a,b,c"])],
            "baseline": lambda: ["baseline", "s.toml", "--engines", pick(["reference", "", "nosuch"])],
            "check": lambda: ["check", pick(["base", "missing", "s.toml", "."]),
                              "--tolerances", pick(["tol.toml", "missing.toml", "."]),
                              "--junit", pick(["j.xml", "nodir/j.xml", "."])],
            "report": lambda: ["report", pick(["run", "base", "missing", ".", "s.toml"])],
            "calibrate": lambda: ["calibrate", "s.toml", "--target", pick(["peak_contact_force_kN=150", "=", "x=1",
                                                                           "peak_contact_force_kN=-5",
                                                                           "olc_rear_g=3", "peak_contact_force_kN=nan"]),
                                  "--vary", pick(["wall.stiffness", "nosuch", "vehicle.stiffness@0:99"])],
            "sweep": lambda: ["sweep", "s.toml", "--vary", pick(["impact.speed=10:12:2", "impact.speed=1:2:1000000000",
                                                                 "nosuch=1:2:2", "impact.speed=1:2", "wall.gap=0:1:3"]),
                              "--chunk", pick(NUMBERS[1:]), "--verify", pick(["0", "1", "-1"])],
            "presets": lambda: ["presets"]}[command]()
    out = pick(OUTS)
    if out is not None and command != "presets" and command != "report":
        argv += ["--out", out]
    if command in ("run", "stability", "converge", "baseline", "check", "sweep") and draw(st.booleans()):
        argv.append("--force")
    return argv, out


@given(line=command_lines())
def test_generated_options_keep_the_contract(line, seed_small_outputs):
    argv, out = line
    with sandbox() as here:
        for name, source in seed_small_outputs.items():  # a finished run and baseline to read back
            if source.is_dir():
                _copy(source, here / name)
            else:
                (here / name).write_bytes(source.read_bytes())
        roots = [here / "reports"] + ([here / out] if out else []) + [here / "j.xml"]
        if argv[0] == "report":
            roots.append(here / argv[1])
        contract(argv, here, roots)


def _copy(source: Path, target: Path) -> None:
    import shutil

    shutil.copytree(source, target)


@pytest.fixture(scope="module")
def seed_small_outputs(tmp_path_factory):
    """A small scenario, a finished run and a baseline of it, a tolerance file: made once."""
    folder = tmp_path_factory.mktemp("small")
    (folder / "s.toml").write_text(toml_text(SMALL))
    (folder / "tol.toml").write_text("[metrics]\nrel = 1e-6\n")
    with contextlib.chdir(folder), contextlib.redirect_stderr(io.StringIO()), contextlib.redirect_stdout(io.StringIO()):
        assert main(["run", "s.toml", "--engines", "reference", "--out", "run"]) == 0
        assert main(["baseline", "s.toml", "--engines", "reference", "--out", "base"]) == 0
    return {name: folder / name for name in ("s.toml", "tol.toml", "run", "base")}

