"""Every text that comes from an input is text on every page crashval writes: a received
results.json, a baseline, a crash test's files, a scenario, a sweep's database, a study's
run names. Each page is rendered from hostile input and parsed (html.parser): no element,
attribute or comment may come from the input, and the input must be found as text data
(never in an attribute value). `assert_only_text` is the check; every page test uses it."""

from __future__ import annotations

import contextlib
import copy
import dataclasses
import io
import json
import shutil
import sqlite3
import tempfile
from collections import Counter
from html.parser import HTMLParser
from itertools import count
from pathlib import Path

import pytest
from conftest import SMALL_TEXT
from hypothesis import given
from hypothesis import strategies as st

from crashval import reference
from crashval.cli import main
from crashval.reference.trajectory import load as load_trajectories
from crashval.reference.trajectory import save as save_trajectories

PAYLOADS = ("<script>alert(1)</script>", '"><img src=x onerror=alert(1)>', "</title><b>", "'><svg onload=alert(1)>",
            "<!-- swallowed")
# A pair of $ is mathtext to matplotlib: drawn in a legend it stopped the figure's save.
MATH = "$\\frac$"


class Parsed(HTMLParser):
    """A page as html.parser reads it: each start tag with its attribute names, in order;
    every attribute value; the text data and the tag it sits in; the comments."""

    def __init__(self, page: str):
        super().__init__(convert_charrefs=True)
        self.starts: list[tuple[str, tuple[str, ...]]] = []
        self.values: list[str] = []
        self.texts: list[tuple[str, str]] = []
        self.comments: list[str] = []
        self.open: list[str] = []
        self.feed(page)
        self.close()

    def handle_starttag(self, tag, attrs):
        self.starts.append((tag, tuple(sorted(name for name, _ in attrs))))
        self.values += [value or "" for _, value in attrs]
        self.open.append(tag)

    def handle_startendtag(self, tag, attrs):
        self.handle_starttag(tag, attrs)
        self.open.pop()

    def handle_endtag(self, tag):
        if tag in self.open:
            del self.open[len(self.open) - 1 - self.open[::-1].index(tag):]

    def handle_data(self, data):
        self.texts.append((self.open[-1] if self.open else "", data))

    def handle_comment(self, data):
        self.comments.append(data)

    @property
    def text(self) -> str:
        return "".join(data for _, data in self.texts)

    def elements(self) -> set[str]:
        return {tag for tag, _ in self.starts}

    def attributes(self) -> set[tuple[str, str]]:
        return {(tag, name) for tag, names in self.starts for name in names}


def assert_only_text(page: str, clean: str, texts=(), same_structure: bool = False) -> Parsed:
    """`page` (rendered from hostile input) has no element, attribute, script or comment
    that `clean` (rendered from trusted input) lacks, no event handler, and each of `texts`
    in its text data and in no attribute value. With `same_structure`, its start tags and
    attribute values are `clean`'s, one for one (the input only changed text)."""
    got, want = Parsed(page), Parsed(clean)
    assert got.elements() <= want.elements(), got.elements() - want.elements()
    assert got.attributes() <= want.attributes(), got.attributes() - want.attributes()
    assert not [a for _, a in got.attributes() if a.startswith("on")]
    tags, clean_tags = Counter(t for t, _ in got.starts), Counter(t for t, _ in want.starts)
    assert tags["script"] == clean_tags["script"] and len(got.comments) == len(want.comments), got.comments
    text = got.text
    for t in texts:
        assert t in text, t
        assert not any(t in v for v in got.values), t
    if same_structure:
        assert got.starts == want.starts
        assert got.values == want.values
    return got


def _payloads():
    """Each payload in turn, forever."""
    while True:
        yield from PAYLOADS


def _is_structural(path: tuple) -> bool:
    """A string results.json holds that the report parses rather than shows: a run's status,
    a comparison's state (both enums) and the scenario's fields other than its name and
    description (each validated on reading)."""
    return ((path[0] == "runs" and path[-1] == "status") or (path[0] == "comparison" and path[-1] == "state")
            or (path[0] == "scenario" and path[1:] not in (("name",), ("description",))))


def poison(doc, texts, path=()):
    """`doc` with every string the report shows replaced by next(texts)."""
    if isinstance(doc, dict):
        return {k: poison(v, texts, path + (k,)) for k, v in doc.items()}
    if isinstance(doc, list):
        return [poison(v, texts, path + (i,)) for i, v in enumerate(doc)]
    if isinstance(doc, str) and path and not _is_structural(path):
        return next(texts)
    return doc


def hostile_results(doc: dict, trajectories: dict, texts) -> tuple[dict, dict]:
    """results.json and its trajectories with every shown string from `texts`, and two runs
    more under names from `texts`: a copy of exudyn's run (its histories renamed, its
    engine and variant mathtext) and a failed run with an error message."""
    doc = poison(copy.deepcopy(doc), texts)
    for run in doc["runs"].values():
        run["settings"][next(texts)] = next(texts)
        run["versions"][next(texts)] = next(texts)
    copied, failed = next(texts), next(texts)
    doc["runs"][copied] = copy.deepcopy(doc["runs"]["exudyn"])
    doc["comparison"][copied] = copy.deepcopy(doc["comparison"]["exudyn"])
    doc["ratings"][copied] = copy.deepcopy(doc["ratings"]["exudyn"])
    doc["runs"][failed] = {**copy.deepcopy(doc["runs"]["exudyn"]), "status": "failed", "metrics": {},
                           "error": next(texts), "tolerance_basis": None}
    doc["comparison"][failed] = {}
    doc["seed_parameter_claims"] = {(next(texts) if k != "stackup_mm" else k): v
                                    for k, v in doc["seed_parameter_claims"].items()}
    doc["seed_against_test"]["measures"][next(texts)] = doc["seed_against_test"]["measures"]["delta_v_kmh"]
    trajectories = dict(trajectories)
    trajectories[copied] = dataclasses.replace(trajectories["exudyn"], engine=MATH + next(texts), variant=MATH,
                                               settings={"method": MATH, "dt": 1e-5})
    return doc, trajectories


@pytest.fixture(scope="module")
def run_folder(tmp_path_factory):
    """A finished run of the seed's car (its report holds the seed's sections) on exudyn."""
    out = tmp_path_factory.mktemp("received") / "seed"
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
        assert main(["run", "--preset", "seed", "--engines", "exudyn", "--out", str(out)]) == 0
    return out


def test_a_received_results_json_is_text_on_the_report(run_folder, tmp_path, capsys):
    # The hostile battery's case: ratings.exudyn.wall_force.grade = <script>alert(1)</script>
    # was written raw into index.html (the rating rows' cells were not escaped).
    folder = tmp_path / "received"
    shutil.copytree(run_folder, folder, ignore=shutil.ignore_patterns("*.png", "index.html"))
    doc, trajectories = hostile_results(json.loads((run_folder / "results.json").read_text()),
                                        load_trajectories(run_folder / "trajectories.npz"), _payloads())
    doc["ratings"]["exudyn"]["wall_force"]["grade"] = PAYLOADS[0]
    (folder / "results.json").write_text(json.dumps(doc))
    save_trajectories(folder / "trajectories.npz", trajectories)
    assert main(["report", str(folder)]) == 0, capsys.readouterr().err
    page = (folder / "index.html").read_text()
    got = assert_only_text(page, (run_folder / "index.html").read_text(), texts=PAYLOADS)
    assert ("td", PAYLOADS[0]) in got.texts  # the grade, a cell's text
    assert ("title", f"crashval: {doc['scenario']['name']}") in got.texts
    assert (folder / "fig1_displacement.png").stat().st_size > 10_000  # the mathtext names drawn as text


def _stub_figures(monkeypatch, drawn: Path) -> None:
    """The report's figures copied from `drawn` rather than drawn: the hypothesis test
    renders the HTML only (35 ms, against 6 s with the figures)."""
    import matplotlib.figure

    from crashval.comparisons.render import figures
    from crashval.comparisons.seed import against_test, parameter_claims

    def render(model, trajs, folder, overlay=None, meanwhile=None):
        names = [name for name, _ in figures.FIGURES]
        for name in names:
            shutil.copy(drawn / name, Path(folder) / name)
        return names, (meanwhile or (lambda: None))()

    def against(model, folder):
        shutil.copy(drawn / "fig10_seed_against_test.png", Path(folder) / "fig10_seed_against_test.png")
        return Path(folder) / "fig10_seed_against_test.png"

    monkeypatch.setattr(figures, "render", render)
    monkeypatch.setattr(parameter_claims, "figure", lambda data: matplotlib.figure.Figure(figsize=(0.5, 0.5)))
    monkeypatch.setattr(against_test, "_figure", against)


def _html_of(doc: dict, trajectories: dict) -> str:
    from crashval.comparisons import extensions
    from crashval.comparisons.render import report
    from crashval.comparisons.verify.results import Results

    results = Results.from_dict(doc, trajectories)
    with tempfile.TemporaryDirectory() as folder:
        sections = [ext.section for ext in extensions.EXTENSIONS if ext.present(results.extensions)]
        with open(report.build(results, Path(folder), sections=sections), newline="") as f:  # a \r stays a \r
            return f.read()


def _numbered(texts):
    """Field i gets "i|" and the i-th of `texts` (cycled): unique, so no two notes merge."""
    return (f"{i}|{texts[i % len(texts)]}" for i in count())


@pytest.fixture(scope="module")
def received(run_folder):
    """The run's results.json and trajectories, and the report of a benign version of the
    hostile document (every text a plain one), figures stubbed as in the test."""
    doc = json.loads((run_folder / "results.json").read_text())
    trajectories = load_trajectories(run_folder / "trajectories.npz")
    with pytest.MonkeyPatch.context() as monkeypatch:
        _stub_figures(monkeypatch, run_folder)
        benign = _html_of(*hostile_results(doc, trajectories, _numbered(["x"])))
    return doc, trajectories, benign


# Any text (st.text's whole alphabet) or a markup payload. "; " is where the report splits
# a comparison's note into bullets: without it, and each text unique (_numbered), the
# hostile page must have exactly the benign page's structure.
HOSTILE = st.one_of(st.text(max_size=20), st.sampled_from(PAYLOADS)).map(lambda s: s.replace("; ", ";"))


@given(st.lists(HOSTILE, min_size=1, max_size=12))
def test_any_text_in_results_json_is_text_on_the_report(received, run_folder, drawn):
    doc, trajectories, benign = received
    hostile, _ = hostile_results(doc, trajectories, _numbered(drawn))
    with pytest.MonkeyPatch.context() as monkeypatch:
        _stub_figures(monkeypatch, run_folder)
        page = _html_of(hostile, trajectories)
    got = assert_only_text(page, benign, same_structure=True)
    assert ("td", hostile["ratings"]["exudyn"]["wall_force"]["grade"]) in got.texts


SMALL = "name = {name}\ndescription = {description}\n" + SMALL_TEXT


def _quiet(argv: list[str]) -> int:
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()) as err:
        code = main(argv)
    assert code in (0, 1), err.getvalue()
    return code


def _hostile_folder(tmp_path: Path) -> Path:
    """A folder whose name is a payload (one without a /), so the paths in a page's
    command line carry one."""
    folder = tmp_path / PAYLOADS[1]
    folder.mkdir()
    return folder


def test_a_received_baseline_is_text_on_the_check_page(run_folder, tmp_path):
    # A baseline's versions, crashval version and scenario name and description, and the
    # path it was given by, all reach the check's lead and the report under it.
    small = tmp_path / "small.toml"
    small.write_text(SMALL.format(name='"small"', description='"three masses"'))
    base = _hostile_folder(tmp_path) / "base"
    _quiet(["baseline", str(small), "--engines", "exudyn", "--out", str(base)])
    doc = json.loads((base / "baseline.json").read_text())
    texts = _payloads()
    doc["crashval_version"], doc["created"] = next(texts), next(texts)
    doc["scenario"]["name"], doc["scenario"]["description"] = next(texts), next(texts)
    for run in doc["runs"].values():
        run["versions"] = {**{k: next(texts) for k in run["versions"]}, next(texts): next(texts)}
        run["metrics"]["peak_contact_force_kN"] *= 1.5  # moved: the table of what moved is drawn
    (base / "baseline.json").write_text(json.dumps(doc))
    _quiet(["check", str(base), "--out", str(tmp_path / "check")])
    page = (tmp_path / "check" / "index.html").read_text()
    # The clean run report has every element the check's lead uses (h2, p, ul, table, code).
    got = assert_only_text(page, (run_folder / "index.html").read_text(), texts=PAYLOADS)
    assert ("title", f"crashval: {doc['scenario']['name']}") in got.texts and ("h2", "Check against the baseline") in got.texts


def test_a_received_crash_test_and_car_are_text_on_the_validation_page(tmp_path):
    import tarfile

    from crashval.comparisons.validation import testdata

    clean = tmp_path / "clean"
    _quiet(["validate", "nhtsa-10146", "--preset", "kamal-like", "--out", str(clean)])
    where = _hostile_folder(tmp_path)
    with tarfile.open(testdata.SHIPPED["nhtsa-10146"]) as archive:
        archive.extractall(where, filter="data")
    test = where / "nhtsa-10146"
    ev5 = test / "v10146.EV5"
    text = ev5.read_text(encoding="latin-1")
    assert "NCAP - 2018 TOYOTA CAMRY LE 4-DOOR SEDAN" in text and "|03/OCT/2017|MGA|" in text
    ev5.write_text(text.replace("NCAP - 2018 TOYOTA CAMRY LE 4-DOOR SEDAN", PAYLOADS[0] + MATH)
                   .replace("|03/OCT/2017|MGA|", f"|03/OCT/2017|{PAYLOADS[2]}|"), encoding="latin-1")
    car = where / "car.toml"
    preset = reference.load_preset("kamal-like")
    car.write_text(reference.preset_text("kamal-like")
                   .replace(f'name = "{preset.name}"', f"name = {json.dumps(PAYLOADS[3] + MATH)}")
                   .replace(f"description = {json.dumps(preset.description)}", f"description = {json.dumps(PAYLOADS[4])}"))
    out = tmp_path / "hostile"
    _quiet(["validate", str(test), str(car), "--out", str(out)])
    page = (out / "index.html").read_text()
    got = assert_only_text(page, (clean / "index.html").read_text(), texts=PAYLOADS[:4])
    assert ("title", f"crashval validate: {testdata.read(test).name}") in got.texts


def test_a_received_sweep_database_is_text_on_the_sweep_page(tmp_path):
    # The rows of a --db are read back into the page (a resumed sweep's variants that did
    # not finish, with their status and reason), and the command line names the scenario.
    # A status that is not crashval's is refused before use (test_received_small); the
    # reason, any text, is shown as text.
    scenario = _hostile_folder(tmp_path) / "small.toml"
    scenario.write_text(SMALL.format(name=json.dumps(PAYLOADS[0]), description=json.dumps(PAYLOADS[2])))
    argv = ["sweep", str(scenario), "--vary", "vehicle.stiffness=4e5:8e5:3", "--verify", "1", "--engines", "exudyn"]
    _quiet(argv + ["--out", str(tmp_path / "first")])
    db = tmp_path / "first" / "sweep.sqlite"
    with contextlib.closing(sqlite3.connect(db)) as con, con:
        con.execute("UPDATE variants SET status = 'failed', reason = ? WHERE idx = 1", (PAYLOADS[4],))
    _quiet(argv + ["--db", str(db), "--out", str(tmp_path / "again")])
    page = (tmp_path / "again" / "index.html").read_text()
    got = assert_only_text(page, (tmp_path / "first" / "index.html").read_text(), texts=[PAYLOADS[4]])
    assert any(tag == "code" and str(scenario) in data for tag, data in got.texts)


@pytest.fixture(scope="module")
def methods_input():
    """What methods_page.build takes, from the studies on the small model: the reference and
    RK4 swept over three steps, the stability study (without the engines' rows: MuJoCo's
    runs take seconds), the adaptive runs; and the restitution table (crashval's own laws,
    whatever the model) for one law and e."""
    from crashval import engines
    from crashval.comparisons.studies import adaptive, convergence, restitution, stability

    model = reference.load_text(SMALL.format(name='"small"', description='"three masses"'))
    finest: dict = {}
    runs = ["reference", "reference:rk4"]
    seed = convergence.sweep(model, runs, [1e-5, 2e-5, 4e-5], lambda s: None, keep=finest)
    smooth = convergence.sweep(convergence.contact_free(model), runs, [4e-5, 8e-5, 1.6e-4], lambda s: None)
    with pytest.MonkeyPatch.context() as monkeypatch:
        monkeypatch.setattr(engines, "stability_runs", lambda: [])
        stab = stability.study(model)
    return (model, seed, smooth, stab, finest, {}, adaptive.study(model, lambda s: None, ["reference"]),
            restitution.table(laws=tuple(restitution.LAWS)[:1], nominal=(0.5,)))


def _stub_methods_figures(monkeypatch) -> None:
    """Each of the methods page's figures a blank PNG (its energy figure's maxima zero):
    only their <img> is on the page (test_names_are_drawn_as_text draws them)."""
    import matplotlib.figure

    from crashval.comparisons.render import contact_laws, methods_page, work_precision

    def blank(*args, **kwargs):
        path = next(a for a in args if isinstance(a, Path))
        matplotlib.figure.Figure(figsize=(0.5, 0.5)).savefig(path)

    for module, name in ((methods_page, "convergence_figure"), (methods_page, "work_precision_figure"),
                         (work_precision, "figure"), (work_precision, "steps_figure"),
                         (contact_laws, "restitution_figure"), (contact_laws, "loops_figure")):
        monkeypatch.setattr(module, name, blank)
    monkeypatch.setattr(methods_page, "energy_figure", lambda model, trajs, path: blank(path) or dict.fromkeys(trajs, 0.0))


def _renamed(runs: dict, old: str, new: str) -> dict:
    return {new if k == old else k: v for k, v in runs.items()}


def test_run_names_and_engine_messages_are_text_on_the_methods_page(methods_input, tmp_path, monkeypatch):
    # The methods page is drawn from crashval's own studies, but their run names can be an
    # external engine's (--engines-file), and its unsupported reasons and stability notes
    # are an engine's words.
    from crashval.comparisons.render import methods_page
    from crashval.comparisons.studies import restitution

    model, seed, smooth, stab, finest, unsupported, work, rows = methods_input
    monkeypatch.setattr(restitution, "table", lambda: rows)
    _stub_methods_figures(monkeypatch)
    clean = methods_page.build(model, seed, smooth, stab, finest, tmp_path / "clean", unsupported, work).read_text()
    texts = _payloads()
    name = next(texts) + MATH
    hostile_model = dataclasses.replace(model, name=next(texts))  # its description is not on the page
    seed, smooth = _renamed(seed, "reference:rk4", name), _renamed(smooth, "reference:rk4", name)
    seed["reference"] = copy.deepcopy(seed["reference"])
    seed["reference"]["metrics"]["peak_contact_force_kN"]["gci"]["note"] = next(texts)
    stab = copy.deepcopy(stab)
    stab["cases"] = _renamed(stab["cases"], "free chain", next(texts))
    for case in stab["cases"].values():  # an engine's rows: one observed (a method's numbers), one it cannot make
        case["engines"] = {next(texts): {**case["methods"]["semi-implicit-euler"], "predicted_as": next(texts)},
                           next(texts): {"predicted_as": next(texts), "unsupported": next(texts)}}
    work = copy.deepcopy(work)
    work["steps_taken"]["run"] = next(texts) + MATH
    page = methods_page.build(hostile_model, seed, smooth, stab, _renamed(finest, "reference:rk4", name),
                              tmp_path / "hostile", {next(texts): next(texts)}, work).read_text()
    got = assert_only_text(page, clean, texts=PAYLOADS)
    assert ("title", f"crashval: what the method and step do ({hostile_model.name})") in got.texts
    assert ("code", name) in got.texts


def test_names_are_drawn_as_text_in_the_methods_figures(methods_input, tmp_path):
    # A pair of $ in a run's name was mathtext to matplotlib: the figure's save raised.
    from crashval.comparisons.render import methods_page, work_precision

    _, seed, *_, work, _ = methods_input
    methods_page.work_precision_figure(_renamed(seed, "reference:rk4", MATH), tmp_path / "w.png")
    work_precision.steps_figure({**work["steps_taken"], "run": MATH}, tmp_path / "s.png")
    assert (tmp_path / "w.png").stat().st_size > 10_000 and (tmp_path / "s.png").stat().st_size > 10_000
