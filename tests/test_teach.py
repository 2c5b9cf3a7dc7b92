"""`crashval teach`: the page in headless Chromium, its JSON endpoint, bad input, Ctrl-C."""

import base64
import dataclasses
import json
import signal
import subprocess
import sys
import time
import urllib.error
import urllib.parse
import urllib.request

import numpy as np
import pytest
from conftest import model
from test_browser import ARTIFACTS, _browser, watched_page

from crashval import reference


@pytest.fixture(scope="module")
def server(served):
    return served


def _run(server, query: str) -> tuple[int, dict]:
    """The page's request for the controls `query` (a query string): a POST of them as JSON."""
    body = json.dumps(dict(urllib.parse.parse_qsl(query))).encode()
    request = urllib.request.Request(server.url + "api/run", body, {"Content-Type": "application/json"})
    try:
        with urllib.request.urlopen(request, timeout=60) as r:
            return r.status, json.loads(r.read())
    except urllib.error.HTTPError as exc:
        return exc.code, json.loads(exc.read())


def test_the_endpoint_answers_a_change_with_numbers_or_the_divergence(server):
    seed = model("seed")
    limit = reference.stable_step(seed)
    code, ok = _run(server, "step=1e-5")
    assert code == 200 and ok["status"] == "ok"
    assert ok["metrics"]["peak_contact_force_kN"] == pytest.approx(
        reference.compute(seed, reference.solve(seed))["peak_contact_force_kN"], rel=1e-12)
    assert set(ok["columns"]) == {"displacement", "velocity", "energy", "force", "position", "phase", "truth", "error"}
    assert ok["error"]["kind"] == "exact" and ok["divergence"] is None and ok["error"]["engine"] is False
    code, engine = _run(server, "step=1e-4&engine=mujoco")
    assert engine["status"] == "ok" and engine["error"]["engine"] is True  # not the step's error alone, said
    code, bad = _run(server, f"step={2 * limit}")
    assert code == 200 and bad["status"] == "diverged" and bad["limit"] == pytest.approx(limit)
    assert bad["message"].startswith("diverged at t = ") and f"(limit {limit:.4g} s" in bad["message"]
    assert "the step " in bad["message"] and " is 2 x the limit" in bad["message"], bad["message"]
    assert "metrics" not in bad and "balance" not in bad  # never numbers of a run that is not a result
    diverging = dataclasses.replace(seed, step=2 * limit)
    when, _ = reference.divergence(diverging, reference.solve(diverging))
    assert bad["divergence"] == pytest.approx(when, rel=1e-12)
    drawn = np.frombuffer(base64.b64decode(bad["columns"]["displacement"]["t"]), dtype="<f4")
    assert 0 < drawn.max() <= when * (1 + 1e-6)  # the histories up to the divergence, none past it
    code, held = _run(server, f"step={2 * limit}&method=newmark")
    assert held["status"] == "ok" and held["limit"] is None


@pytest.mark.parametrize("query, field", [("step=-1", "step"), ("step=abc", "step"), ("method=leapfrog", "method"),
                                          ("engine=nope", "engine"), ("stiffness=1000", "stiffness"),
                                          ("law=glue", "law"), ("speed=0", "speed"),
                                          ("step=1e-7&engine=pybullet", "step")])
def test_bad_controls_are_one_line_naming_the_field(server, query, field):
    code, answer = _run(server, query)
    assert code == 400 and answer["status"] == "bad" and answer["message"].startswith(f"{field}: ")
    assert "allowed" in answer["message"] and "\n" not in answer["message"]


def test_a_request_is_capped_by_its_work_not_held_for_it():
    # Issue 39 case 9: the page's smallest step on a 2.4 s scenario took 28.6 s and 5.5 GB
    # holding the page's lock. The cap is the run's sampled values: refused at once, with the
    # steps this scenario allows; the seed keeps the slider's whole range.
    from crashval.comparisons.teach import lesson
    from crashval.reference import ModelError

    seed = model("seed")
    assert lesson.parse({"step": "1e-7"}, seed).step == 1e-7  # 1.5e6 steps x 47 values: 7.05e7
    long = dataclasses.replace(seed, duration=2.4)
    started = time.perf_counter()
    with pytest.raises(ModelError) as refused:
        lesson.parse({"step": "1e-7"}, long)
    assert time.perf_counter() - started < 1.0
    text = str(refused.value)
    assert refused.value.field == "step" and "allowed 1.41e-06 to 0.1 s on this scenario" in text, text
    assert lesson.parse({"step": "1.41e-6"}, long).step == 1.41e-6


def test_only_the_page_its_api_and_bokehjs_are_served(server):
    with urllib.request.urlopen(server.url + "static/js/bokeh.min.js") as r:
        assert r.status == 200 and len(r.read()) > 100_000
    for path in ("static/js/../../../../etc/passwd", "nothing", "static/js/nothing.js"):
        with pytest.raises(urllib.error.HTTPError):
            urllib.request.urlopen(server.url + path)
    assert server.url.startswith("http://127.0.0.1:")


@pytest.mark.slow
def test_the_page_in_a_browser(server):
    # The acceptance's walk: load; 2 x the stability limit with semi-implicit Euler shows
    # "diverged" and the limit; Newmark shows numbers; back at 1e-5 s with the seed's method
    # the peak force shown is the reference's (264.383 kN). Screenshots kept as artifacts.
    sync_api = _browser()
    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    seed = model("seed")
    peak = reference.compute(seed, reference.solve(seed))["peak_contact_force_kN"]
    with sync_api.sync_playwright() as p:
        browser, page, problems, outside = watched_page(p, (server.url,))

        def after(change) -> tuple[str, float]:
            before = page.evaluate("sequence")
            start = time.perf_counter()
            change()
            page.wait_for_function(f"sequence > {before} && !document.getElementById('status').classList"
                                   ".contains('running')", timeout=60_000)
            return page.inner_text("#status"), time.perf_counter() - start

        def peak_shown() -> str:
            return page.inner_text("#metrics tbody tr:first-child td.num")

        page.goto(server.url, wait_until="load")
        page.wait_for_selector("#metrics tbody tr", timeout=60_000)
        assert page.inner_text("#status").startswith("reference:semi-implicit-euler at dt = 1e-05 s")
        assert peak_shown() == f"{peak:.6g}"
        page.wait_for_selector(".bk-Canvas, canvas", timeout=30_000)
        page.screenshot(path=str(ARTIFACTS / "teach-loaded.png"), full_page=True)

        limit = float(page.get_attribute("#limit", "data-seconds"))
        assert limit == pytest.approx(reference.stable_step(seed), rel=1e-9)
        status, _ = after(lambda: (page.fill("#step", f"{2 * limit:.6g}"), page.press("#step", "Enter")))
        assert "diverged at t = " in status and f"limit {limit:.4g} s" in status, status
        assert page.locator("#metrics tbody tr").count() == 0  # no numbers
        page.screenshot(path=str(ARTIFACTS / "teach-diverged.png"), full_page=True)

        status, _ = after(lambda: page.select_option("#method", "newmark"))
        assert status.startswith("reference:newmark"), status
        assert float(peak_shown()) > 0 and page.locator("#metrics tbody tr").count() > 5
        page.screenshot(path=str(ARTIFACTS / "teach-newmark.png"), full_page=True)

        after(lambda: (page.fill("#step", "1e-5"), page.press("#step", "Enter")))
        newmark = reference.compute(seed, reference.solve(seed, "newmark"))["peak_contact_force_kN"]
        assert peak_shown() == f"{newmark:.6g}"
        status, seconds = after(lambda: page.select_option("#method", "semi-implicit-euler"))
        assert peak_shown() == f"{peak:.6g}" and peak_shown().startswith("264.38"), peak_shown()
        assert seconds < 1.0, seconds  # the page updates well under a second after a change (seed, reference)
        page.screenshot(path=str(ARTIFACTS / "teach-seed.png"), full_page=True)
        browser.close()
    assert problems == [] and outside == []


# Run in the page: every figure, every visible line's finite points outside its figure's x
# range or its own y range (the default, or an extra one such as the crush axis); on a log
# axis only the values above its floor (plots.LOG_DECADES below its top, as the page says)
# are drawn. Each miss as "figure/renderer: how many".
OUTSIDE = """() => figures().flatMap(f => f.renderers.filter(r => r.visible && r.glyph && r.glyph.x && r.glyph.y)
  .flatMap(r => {
    const d = r.data_source.data, x = d[r.glyph.x.field] || [], y = d[r.glyph.y.field] || [];
    const yr = r.y_range_name === "default" ? f.y_range : f.extra_y_ranges[r.y_range_name];
    const log = r.y_range_name === "default" && f.y_scale.type === "LogScale";
    let misses = 0;
    for (let i = 0; i < x.length; i++) {
      if (!Number.isFinite(x[i]) || !Number.isFinite(y[i]) || (log && y[i] < yr.start)) continue;
      if (x[i] < f.x_range.start || x[i] > f.x_range.end || y[i] < yr.start || y[i] > yr.end) misses++;
    }
    return misses ? [`${f.name}/${r.data_source.name}.${r.glyph.y.field}: ${misses}`] : [];
  }))"""


def _truth_error_mm(m) -> float:
    # The largest |run - exact| of any displacement, computed here from reference.solve and
    # reference.exact.solve_exact, as the acceptance asks: not through the page's code.
    from crashval.reference.exact import solve_exact

    run = reference.solve(m)
    return float(np.max(np.abs(run.x - solve_exact(m, run.t).x))) * 1e3


@pytest.mark.slow
def test_the_page_draws_the_divergence_the_ghost_and_the_error(server):
    # Issue 32's walk: the seed against its exact solution, the error's maximum as computed
    # here; 5e-3 s (below the limit) with the seed as its ghost; 2 x the limit drawn up to the
    # divergence, its mark at the divergence reference.divergence finds, the energy on a log
    # axis; a pinned run kept as the ghost across changes; no line outside its axes in any state.
    sync_api = _browser()
    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    seed = model("seed")
    limit = reference.stable_step(seed)
    coarse = dataclasses.replace(seed, step=5e-3)
    with sync_api.sync_playwright() as p:
        browser, page, problems, outside = watched_page(p, (server.url,))

        def after(change) -> str:
            before = page.evaluate("sequence")
            change()
            page.wait_for_function(f"sequence > {before} && !document.getElementById('status').classList"
                                   ".contains('running')", timeout=60_000)
            return page.inner_text("#status")

        def step(value: str):
            return lambda: (page.fill("#step", value), page.press("#step", "Enter"))

        def data(name: str, column: str = "m0") -> list[float]:
            return page.evaluate(f"Array.from(source({name!r}).data[{column!r}])"
                                 if not name.startswith("ghost-") else f"Array.from(model({name!r}).data[{column!r}])")

        page.goto(server.url, wait_until="load")
        page.wait_for_selector("#metrics tbody tr", timeout=60_000)
        page.wait_for_function("figures().length === 8", timeout=30_000)
        assert float(page.get_attribute("#error", "data-mm")) == pytest.approx(_truth_error_mm(seed), rel=1e-9)
        assert "exact" in page.inner_text("#error")
        assert page.evaluate(OUTSIDE) == []
        first = data("displacement")
        assert len(first) > 100 and data("truth", "front") and data("error")

        after(step("5e-3"))
        assert page.get_attribute("#error", "data-mm") and float(page.get_attribute("#error", "data-mm")) == \
            pytest.approx(_truth_error_mm(coarse), rel=1e-9)
        assert data("ghost-displacement") == first  # the seed, faint under the coarse run
        assert "dt 1e-05 s" in page.inner_text("#ghost-label") or "dt 0.00001 s" in page.inner_text("#ghost-label")
        assert page.evaluate(OUTSIDE) == []
        page.screenshot(path=str(ARTIFACTS / "teach-ghost.png"), full_page=True)
        coarse_drawn = data("displacement")

        wide = float(f"{2 * limit:.6g}")
        status = after(step(f"{wide:.6g}"))
        assert "diverged at t = " in status and "is 2 x the limit" in status, status
        diverging = dataclasses.replace(seed, step=wide)
        when, _ = reference.divergence(diverging, reference.solve(diverging))
        marks = page.evaluate("[...Bokeh.documents[0].all_models].filter(m => m.name === 'divergence')"
                              ".map(m => [m.visible, m.location])")
        assert len(marks) >= 5 and all(v and loc == pytest.approx(when, rel=1e-6) for v, loc in marks), marks
        t = data("displacement", "t")
        assert len(t) >= 2 and max(t) <= when * (1 + 1e-6)  # drawn, up to the divergence
        assert data("ghost-displacement") == coarse_drawn
        energy = [k for k in data("energy", "kinetic") if k > 0]
        assert energy and page.evaluate("model('figure-energy-log').y_scale.type") == "LogScale"
        assert page.locator("#metrics tbody tr").count() == 0  # no numbers of a run that is not a result
        assert page.evaluate(OUTSIDE) == []
        page.screenshot(path=str(ARTIFACTS / "teach-diverged-drawn.png"), full_page=True)
        diverged_drawn = data("displacement")

        page.check("#pin")
        assert "(pinned)" in page.inner_text("#ghost-label")
        after(lambda: page.select_option("#method", "newmark"))
        after(step("1e-5"))
        assert data("ghost-displacement") == diverged_drawn  # pinned: two changes later, still the ghost
        assert page.evaluate(OUTSIDE) == []
        page.uncheck("#pin")
        newmark_drawn = data("displacement")
        after(lambda: page.select_option("#method", "semi-implicit-euler"))
        assert data("ghost-displacement") == newmark_drawn  # unpinned: the run before again
        assert page.evaluate(OUTSIDE) == []
        page.screenshot(path=str(ARTIFACTS / "teach-error.png"), full_page=True)
        browser.close()
    assert problems == [] and outside == []


@pytest.mark.slow
def test_the_command_serves_until_ctrl_c(tmp_path):
    proc = subprocess.Popen([sys.executable, "-m", "crashval", "teach", "--port", "0", "--no-browser"],
                            stderr=subprocess.PIPE, stdout=subprocess.PIPE, text=True, cwd=tmp_path)
    try:
        url = None
        deadline = time.time() + 120
        while url is None and time.time() < deadline:
            line = proc.stderr.readline()
            if "http://" in line:
                url = line.split()[2]
        assert url and url.startswith("http://127.0.0.1:")
        with urllib.request.urlopen(url) as r:
            assert b"crashval teach" in r.read()
        proc.send_signal(signal.SIGINT)
        code = proc.wait(timeout=20)
        err = proc.stderr.read()
    finally:
        if proc.poll() is None:
            proc.kill()
    assert code == 130 and "Traceback" not in err and err.strip().endswith("crashval: interrupted"), err
    with pytest.raises(OSError):
        urllib.request.urlopen(url, timeout=5)
    assert list(tmp_path.iterdir()) == []  # it wrote nothing


def test_a_port_in_use_is_one_line_exit_2(refused, server, tmp_path):
    port = server.url.rsplit(":", 1)[1].strip("/")
    refused(["teach", "--port", port, "--no-browser"], "--port", tmp_path / "nothing")


@pytest.mark.parametrize("preset", reference.preset_names())
def test_every_preset_opens_on_the_page(preset):
    # The page's first run (the scenario as it is) and its figures, for each shipped scenario.
    from crashval.comparisons.teach import lesson, plots

    m = reference.load_preset(preset)
    first = lesson.lesson(m, lesson.parse({}, m))
    assert first["status"] == "ok", first["message"]
    assert first["metrics"]["peak_contact_force_kN"] > 0
    item = plots.layout(m, first["columns"])
    assert item["root_id"] and "source-displacement" in json.dumps(item)
    # The stiffness slider at its ends, at the scenario's step and at one past every limit, on
    # scenarios with crush curves too: each curve moves with its spring (a crush law's elastic
    # slope must be its spring's), and the stack-up's limit is said of a diverged one; each
    # was once refused as "vehicle.crush: ... elastic slope".
    for factor in lesson.FACTOR_RANGE:
        for step in (m.step, 0.02):
            moved = lesson.lesson(m, lesson.parse({"stiffness": str(factor), "step": str(step)}, m))
            assert moved["status"] in ("ok", "diverged"), moved["message"]
    if m.has_crush:
        law, stiffer = m.crush[0], lesson.variant(m, lesson.parse({"stiffness": "2"}, m)).crush[0]
        assert [d for d, _ in stiffer.compression] == pytest.approx([d for d, _ in law.compression], rel=1e-12)
        assert [f for _, f in stiffer.compression] == pytest.approx([2 * f for _, f in law.compression], rel=1e-12)


def test_every_combination_of_method_engine_and_law_is_answered(server):
    # Issue 28, item 4: 90 of these 324 once got "wall.law: a bonded wall is kelvin-voigt's
    # linear spring" (every method with a step limit but semi-implicit Euler, on every law
    # but Kelvin-Voigt's). The whole grid of the page's choices, at a step every engine takes
    # quickly (1e-4 s, in range): each a result or a divergence with its limit, never refused.
    from crashval.comparisons.teach import lesson
    from crashval.reference.contact import LAWS

    answers = {}
    for engine in lesson.runs():  # the method innermost: an engine's run (no method) is made once a law
        for law in LAWS:
            for method in lesson.methods():
                code, answer = _run(server, urllib.parse.urlencode(
                    {"method": method, "engine": engine, "law": law, "step": "1e-4"}))
                answers[method, engine, law] = (code, answer["status"], answer.get("message", ""))
    wrong = {k: v for k, v in answers.items() if v[0] != 200 or v[1] not in ("ok", "diverged")}
    assert not wrong, list(wrong.items())[:3]
    assert len(answers) == len(lesson.methods()) * len(lesson.runs()) * len(LAWS) >= 300


def test_the_benchmarks_change_is_one_the_page_makes(server):
    # benchmarks/bench_teach.py times a change as the page sends it; when the endpoint came
    # to take a POST of JSON only, its GET failed (405) unnoticed until `make bench`.
    import importlib.util

    from conftest import ROOT

    spec = importlib.util.spec_from_file_location("bench_teach", ROOT / "benchmarks" / "bench_teach.py")
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)
    answer = json.loads(bench._change(server, {"step": "1e-05", "engine": "reference", "method": "rk4"}))
    assert answer["status"] == "ok"
