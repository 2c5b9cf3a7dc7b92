"""The three notebooks (marimo apps, plain .py files) run as scripts, so they cannot rot: a
cell that raises, or an assertion on a number it shows that fails, fails its test."""

import os
import subprocess
import sys

import pytest
from conftest import ROOT

NOTEBOOKS = sorted((ROOT / "notebooks").glob("*.py"))


def test_there_are_the_three():
    assert [p.stem for p in NOTEBOOKS] == ["a_parameter_study", "step_and_method", "the_seed_three_ways"]


@pytest.mark.parametrize("notebook", NOTEBOOKS, ids=[p.stem for p in NOTEBOOKS])
def test_the_notebook_runs(notebook, tmp_path):
    here, scratch = tmp_path / "cwd", tmp_path / "tmp"
    here.mkdir(), scratch.mkdir()
    done = subprocess.run([sys.executable, str(notebook)], cwd=here, capture_output=True, text=True, timeout=600,
                          env={**os.environ, "TMPDIR": str(scratch)})
    assert done.returncode == 0, done.stderr[-3000:]
    assert list(here.iterdir()) == []  # nothing written where it was run (a study writes into a temporary folder)
