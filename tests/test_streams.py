"""The command's output streams: a command started with stdout or stderr closed runs as any
other (what it cannot print is dropped), and what it prints is crashval's own lines, never an
engine's (PyBullet's build time, Exudyn's, Warp's and Drake's warnings, printed from C or
through Python)."""

import ctypes
import json
import os
import re
import subprocess
import sys
from importlib.util import find_spec
from pathlib import Path

import pytest
from conftest import SMALL_TEXT

from crashval.engines.quiet import quiet

EXE = Path(sys.executable).with_name("crashval")
NOISE = ("build time", "still under development", "BuildBackendWarning", "CUDA", "half spaces", "Traceback")
# Each line `crashval run` writes on stderr (cli_commands._progress, comparisons.verify.runs,
# the notice before Newton's first compilation).
PROGRESS = re.compile(r"running \S+ \.\.\.|  \S+: .+|rating \S+ histories \(ISO/TS 18571\) \.\.\.|writing the report \.\.\."
                      r"|newton: Warp compiles its CPU kernels into .+")


def _command(tmp_path: Path, argv: list[str], shell_tail: str = "") -> subprocess.CompletedProcess:
    """The installed command in a shell, `shell_tail` (a redirection such as >&-) applied to
    it: subprocess's own DEVNULL is an open file, not a closed descriptor."""
    assert EXE.exists(), f"crashval is not installed beside {sys.executable}"
    return subprocess.run(["sh", "-c", f'exec "$0" "$@" {shell_tail}', str(EXE), *argv], capture_output=True,
                          text=True, cwd=tmp_path, timeout=600)


def _runs(folder: Path) -> dict:
    return json.loads((folder / "results.json").read_text())["runs"]


@pytest.mark.slow
@pytest.mark.parametrize("closed", [">&-", "2>&-", ">&- 2>&-"])
def test_a_run_with_a_stream_closed_is_a_normal_run(tmp_path, closed):
    scenario = tmp_path / "small.toml"
    scenario.write_text(SMALL_TEXT)
    proc = _command(tmp_path, ["run", str(scenario), "--out", "o"], closed)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "Traceback" not in proc.stdout + proc.stderr
    runs = _runs(tmp_path / "o")
    assert {name: run["status"] for name, run in runs.items()} == {name: "ok" for name in runs}
    assert {"reference", "exudyn", "pybullet", "mujoco"} <= set(runs)


@pytest.mark.parametrize("closed", [">&-", "2>&-"])
def test_a_listing_with_a_stream_closed_exits_0(tmp_path, closed):
    proc = _command(tmp_path, ["presets"], closed)
    assert proc.returncode == 0 and "Traceback" not in proc.stdout + proc.stderr
    assert ("seed" in proc.stdout) == (closed == "2>&-")


def _own_lines_only(proc: subprocess.CompletedProcess) -> None:
    printed = proc.stdout + proc.stderr
    assert not [word for word in NOISE if word in printed], printed
    assert [line for line in proc.stderr.splitlines() if not PROGRESS.fullmatch(line)] == []


@pytest.mark.slow
def test_the_seed_run_prints_crashvals_lines_only(tmp_path):
    proc = _command(tmp_path, ["run", "--preset", "seed", "--out", "seed"])
    assert proc.returncode == 0, proc.stderr
    _own_lines_only(proc)
    assert "running pybullet ..." in proc.stderr and "running exudyn ..." in proc.stderr


@pytest.mark.slow
def test_the_optional_engines_print_nothing_of_their_own(tmp_path):
    names = ["reference"] + [run for module, run in (("pydrake", "drake"), ("newton", "newton")) if find_spec(module)]
    if names == ["reference"]:
        pytest.skip("neither crashval[drake] nor crashval[newton] is installed")
    scenario = tmp_path / "small.toml"
    scenario.write_text(SMALL_TEXT)
    proc = _command(tmp_path, ["run", str(scenario), "--engines", ",".join(names), "--out", "o"])
    assert proc.returncode == 0, proc.stderr
    _own_lines_only(proc)
    assert all(run["status"] == "ok" for run in _runs(tmp_path / "o").values())


def test_quiet_holds_what_c_and_python_print_and_says_it_when_the_block_fails(capfd):
    libc = ctypes.CDLL(None)
    with quiet():
        libc.printf(b"from C, buffered\n")
        os.write(2, b"from C, on fd 2\n")
        print("from Python")
    with pytest.raises(RuntimeError), quiet():
        os.write(2, b"the engine's reason\n")
        raise RuntimeError("failed")
    assert capfd.readouterr() == ("", "the engine's reason\n")


@pytest.mark.slow
def test_text_a_terminal_cannot_encode_is_escaped_not_a_traceback(tmp_path):
    # Issue 39 case 12: PYTHONIOENCODING=ascii with a scenario named "café 🚗", and a scenario
    # file whose name holds a byte that is not UTF-8, were UnicodeEncodeError tracebacks.
    text = SMALL_TEXT.replace('name = "small"', 'name = "café 🚗"') if 'name = "small"' in SMALL_TEXT \
        else 'name = "café 🚗"\n' + SMALL_TEXT
    (tmp_path / "cafe.toml").write_text(text, encoding="utf-8")
    odd = os.fsencode(tmp_path) + b"/s\xff.toml"
    with open(odd, "w", encoding="utf-8") as f:
        f.write(SMALL_TEXT)
    for argv, env in ((["run", "cafe.toml", "--engines", "reference", "--out", "a"], {"PYTHONIOENCODING": "ascii"}),
                      ([os.fsdecode(odd), "--engines", "reference", "--out", "b"], {})):
        if argv[0] != "run":
            argv = ["run", *argv]
        proc = subprocess.run([str(EXE), *argv], capture_output=True, cwd=tmp_path, timeout=600,
                              env={**os.environ, **env})
        assert proc.returncode == 0 and b"Traceback" not in proc.stderr, proc.stderr[-2000:]
        if env:  # the name as ASCII can show it
            assert b"# crashval: caf\\xe9 \\U0001f697" in proc.stdout
