"""Where files go: under the folder the user names, or reports/; a scenario's name never
chooses a place outside it (issue 12's output policy, its first part)."""

import os

import pytest

from crashval.cli import main
from crashval.comparisons.files import safe_name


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
