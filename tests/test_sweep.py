"""crashval sweep: the batch kernel equals single runs, the store survives kill -9, bad specs are exit 2."""

import dataclasses
import io
import os
import signal
import sqlite3
import subprocess
import sys
import time

import numpy as np
import pytest

from crashval import reference
from crashval.cli import main
from crashval.comparisons.manifest import foreign, manifest
from crashval.comparisons.sweep import chunk, spec
from crashval.reference import DEFINITIONS, batch
from crashval.reference.scenario import to_dict

SEED = reference.load_preset("seed")


def _variants(count, rng):
    """Seed variants over stiffness, speed, damping, both wall laws and both readings."""
    out = []
    for _ in range(count):
        f = rng.uniform(0.5, 2.0, 3)
        out.append(dataclasses.replace(SEED, stiffness=tuple(np.array(SEED.stiffness) * f[0]), speed=12.0 * f[1],
                                       damping=tuple(np.array(SEED.damping) * f[2] * 10),
                                       wall_damping=float(rng.choice([0.0, 2e4])),
                                       moving=str(rng.choice(["all", "front"]))))
    return out


def test_batch_kernel_equals_single_runs_to_1e9():
    # The acceptance line's check on a sample: every accumulated metric against compute()
    # on a single run's full history. Measured worst: 3.7e-12 (energy_balance_error_pct, a
    # difference of 100 kJ-sized terms).
    models = _variants(16, np.random.default_rng(7))
    for model, (got, diverged) in zip(models, batch.run(models)):
        assert diverged is None
        ref = reference.compute(model, reference.solve(model))
        _equal_to_1e9(got, ref, batch.METRICS, model.name)


def _equal_to_1e9(got, ref, keys, name):
    for key in keys:
        if ref[key] is None:
            assert got[key] is None, (name, key)
        else:
            assert got[key] == pytest.approx(ref[key], rel=1e-9, abs=1e-12), (name, key)


def test_a_diverging_variant_is_a_row_with_its_limit_not_a_result():
    base = to_dict(SEED)
    varies = [spec.Vary("time.step", 1e-5, 2e-2, 2)]
    rows = chunk.run_chunk(base, varies, list(enumerate(spec.sample(varies, "grid"))))
    assert [r["status"] for r in rows] == ["ok", "diverged"]
    assert f"stable below dt = {reference.stable_step(SEED):.4g}" in rows[1]["reason"] and rows[1]["metrics"] == {}


def test_an_invalid_variant_is_a_row_with_its_reason():
    base = to_dict(SEED)
    varies = [spec.Vary("vehicle.stiffness", -1e5, 8e5, 2)]
    rows = chunk.run_chunk(base, varies, list(enumerate(spec.sample(varies, "grid"))))
    assert rows[0]["status"] == "invalid" and "vehicle.stiffness" in rows[0]["reason"]
    assert rows[1]["status"] == "ok"


def _every_kind(rng):
    """Variants of every kind of model the batch kernel runs: seed-plastic over stiffness,
    yield force and speed (the sweep a real study makes), a crushed member pulled back
    (tension curves), an occupant, kamal-like's curves, a damped and a bonded wall."""
    from crashval.comparisons.studies.calibrate import apply

    plastic = reference.load_preset("seed-plastic")
    out = [dataclasses.replace(apply(plastic, {"vehicle.stiffness": f[0], "vehicle.crush.yield_force": f[1]}),
                               speed=8.0 + 12.0 * f[2]) for f in rng.uniform(0.5, 2.0, (6, 3))]
    law = reference.crush.CrushLaw(compression=((0.01, 8000.0), (0.05, 12000.0)), tension=((0.01, 8000.0), (1.0, 8000.0)))
    out.append(dataclasses.replace(SEED, crush=(law,) * (SEED.n - 1), stiffness=(8e5,) * (SEED.n - 1)))
    out += [reference.load_preset(name) for name in ("seed-occupant", "kamal-like", "seed-claims")]
    out += [dataclasses.replace(SEED, wall_damping=2e4), dataclasses.replace(SEED, wall_bonded=True)]
    return out


def test_batch_kernel_equals_single_runs_on_every_kind_of_model():
    # Plastic, occupant, damped and bonded walls through one call (several shapes), every
    # accumulated metric against compute() on a single run, the kept histories' CFC peaks
    # and OLC too.
    models = _every_kind(np.random.default_rng(3))
    for model, (got, diverged) in zip(models, batch.run(models, histories=True)):
        assert diverged is None
        _equal_to_1e9(got, reference.compute(model, reference.solve(model)), DEFINITIONS, model.name)
    assert sum(m.has_crush for m in models) >= 8 and any(m.occupant for m in models)


def test_plastic_variants_go_through_the_batch_kernel_with_every_metric():
    base = to_dict(reference.load_preset("seed-plastic"))
    varies = [spec.Vary("impact.speed", 10.0, 12.0, 2)]
    rows = chunk.run_chunk(base, varies, list(enumerate(spec.sample(varies, "grid"))), histories=True)
    assert all(r["status"] == "ok" and r["metrics"]["peak_rear_deceleration_cfc60_g"] is not None for r in rows)
    assert rows[1]["metrics"]["permanent_crush_mm"] > rows[0]["metrics"]["permanent_crush_mm"] > 0


def test_a_builder_shares_the_model_before_crush_factors_and_gives_what_build_gives():
    plastic = reference.load_preset("seed-plastic")
    base = to_dict(plastic)
    varies = [spec.parse_vary("vehicle.stiffness*=0.5:2:2", plastic),
              spec.parse_vary("vehicle.crush.yield_force*=0.5:2:3", plastic), spec.parse_vary("impact.speed=-1:20:2", plastic)]
    make = spec.builder(base, varies)
    for params in spec.sample(varies, "grid"):
        if params["impact.speed"] < 0:  # invalid, each time it is asked for, as build says
            for _ in range(2):
                with pytest.raises(reference.ModelError, match="impact.speed"):
                    make(params)
            with pytest.raises(reference.ModelError, match="impact.speed"):
                spec.build(base, varies, params)
            continue
        assert to_dict(make(params)) == to_dict(spec.build(base, varies, params))
        assert make(params).crush != plastic.crush or params["vehicle.crush.yield_force*"] == 1.0


def test_latin_hypercube_is_reproducible_and_spans_each_range():
    varies = [spec.Vary("impact.speed", 8.0, 20.0, 0), spec.Vary("vehicle.stiffness", 0.5, 2.0, 0, scale=True)]
    a, b = spec.sample(varies, "lhs:40"), spec.sample(varies, "lhs:40")
    assert a == b and len(a) == 40
    speeds = sorted(p["impact.speed"] for p in a)
    # One point in each of the 40 strata of 0.3 m/s.
    assert [int((s - 8.0) / 0.3) for s in speeds] == list(range(40))


def test_progress_prints_plain_lines_off_a_terminal():
    out = io.StringIO()
    bar = chunk.Progress(total=10, done=0, stream=out, every=0.0)
    bar.update(5)
    bar.update(5)
    lines = out.getvalue().splitlines()
    assert lines[-1].startswith("10/10 variants") and "/s" in lines[-1] and "\r" not in out.getvalue()


@pytest.mark.parametrize("argv, field", [
    (["--vary", "vehicle.stiffness=1:2"], "--vary: 'vehicle.stiffness=1:2'"),
    (["--vary", "wheels=1:2:3"], "--vary: unknown key 'wheels'"),
    (["--vary", "impact.speed=8:20:3", "--sample", "random"], "--sample"),
    (["--vary", "impact.speed=8:20:3", "--chunk", "0"], "--chunk"),
    (["--vary", "impact.speed=8:20:3", "--csv", "/nonexistent/a.csv"], "--csv"),
    # An unreachable scheduler: a port nobody listens on is refused at once (a socket, not 10 s of Dask retries).
    (["--vary", "impact.speed=8:20:3", "--dask", "tcp://127.0.0.1:1"], "--dask: cannot reach"),
    ([], "--vary: give at least one"),
    # Sizes that grew past 8.6 GB before they were killed (issue 12): refused before any variant is made.
    (["--vary", "impact.speed=1:2:1000000000"], "--vary: 1,000,000,000 variants; at most 1,000,000"),
    (["--vary", "impact.speed=1:2:10", "--sample", "lhs:1000000000"], "--sample: 1,000,000,000 variants"),
    ([arg for k in ("vehicle.stiffness", "vehicle.damping", "impact.speed", "wall.stiffness", "wall.gap",
                    "time.step", "time.duration", "vehicle.length", "vehicle.total_mass")
      for arg in ("--vary", f"{k}*=1:2:9")], "--vary: 387,420,489 variants"),
    # Once a traceback (UnknownRun was not caught).
    (["--vary", "impact.speed=8:20:3", "--verify", "3", "--engines", "nosuch"], "--engines: unknown run 'nosuch'"),
])
def test_bad_sweep_request_is_exit_2(tmp_path, refused, argv, field):
    refused(["sweep", "--preset", "seed", *argv, "--out", str(tmp_path / "o")], field, tmp_path / "o")


def test_another_sweep_in_the_same_file_is_refused(tmp_path, capsys):
    out = tmp_path / "o"
    assert main(["sweep", "--preset", "seed", "--vary", "impact.speed=8:20:3", "--out", str(out)]) == 0
    assert main(["sweep", "--preset", "seed", "--vary", "impact.speed=8:20:4", "--out", str(out)]) == 2
    assert "holds another sweep (its vary differ)" in capsys.readouterr().err


def _contents(path):
    with sqlite3.connect(path) as db:
        return (sorted(db.execute("SELECT * FROM sweep")), sorted(db.execute("SELECT * FROM variants")))


SWEEP = ["sweep", "--preset", "seed", "--vary", "vehicle.stiffness=4e5:1.6e6:25", "--vary", "impact.speed=8:20:20",
         "--vary", "vehicle.damping=100:2000:20"]  # issue 28's: 10,000 variants, 500 a transaction


@pytest.mark.slow
def test_killed_five_times_and_resumed_in_its_own_folder_gives_the_uninterrupted_contents(tmp_path):
    # The acceptance line: SIGKILL at random moments (seeded), five times, then a run to the
    # end, each in the same folder with the database where the sweep puts it (OUT/sweep.sqlite,
    # with SQLite's -wal and -shm beside it after a kill); the file must hold exactly what one
    # uninterrupted run writes. The moments: from the process's start (before the store
    # exists, while it is made) and from its first progress line (during commits).
    cmd = [sys.executable, "-m", "crashval"]
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    out = tmp_path / "o"
    # The uninterrupted run beside the killed ones (its own folder; 2 cores).
    uninterrupted = subprocess.Popen(cmd + SWEEP + ["--out", str(tmp_path / "w")], env=env,
                                     stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    rng = np.random.default_rng(2026)
    stored, left = [], set()
    for attempt in range(5):
        proc = subprocess.Popen(cmd + SWEEP + ["--out", str(out)], env=env, stdout=subprocess.DEVNULL,
                                stderr=subprocess.PIPE, text=True)
        if attempt:  # once it is writing: after its first progress line
            line = proc.stderr.readline()
            assert "error" not in line, line  # a refusal of its own folder ends here, not in the kill
            time.sleep(rng.uniform(0.0, 1.0))
        else:
            time.sleep(rng.uniform(0.5, 3.0))
        proc.send_signal(signal.SIGKILL)
        proc.wait()
        left |= {p.name for p in out.iterdir()} if out.exists() else set()
        stored.append(len(_contents(out / "sweep.sqlite")[1]) if (out / "sweep.sqlite").exists() else 0)
    assert {"sweep.sqlite-wal", "sweep.sqlite-shm"} <= left  # the kills left SQLite's files behind
    assert 0 < stored[-1] < 10000 and stored == sorted(stored)  # killed mid-sweep, never losing rows
    done = subprocess.run(cmd + SWEEP + ["--out", str(out)], env=env, capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    assert uninterrupted.wait() == 0
    assert _contents(out / "sweep.sqlite") == _contents(tmp_path / "w" / "sweep.sqlite")
    assert len(_contents(out / "sweep.sqlite")[1]) == 10000


def test_a_killed_writers_companions_are_the_stores(tmp_path):
    # A -wal holding a commit the database file lacks, and its -shm, as a killed writer leaves
    # them: the folder holds no file crashval did not write, the sweep resumes there, and what
    # the -wal holds counts. A copy under another name, or other bytes under its name, do not.
    out = tmp_path / "o"
    argv = ["sweep", "--preset", "seed", "--vary", "impact.speed=8:20:3", "--out", str(out)]
    assert main(argv) == 0
    db = out / "sweep.sqlite"
    child = ("import sqlite3, os, sys; db = sqlite3.connect(sys.argv[1]); db.execute('PRAGMA journal_mode=WAL');"
             "db.execute('PRAGMA wal_autocheckpoint=0');"
             "db.execute('DELETE FROM variants WHERE idx = 1'); db.commit(); os._exit(0)")
    subprocess.run([sys.executable, "-c", child, str(db)], check=True)
    assert (out / "sweep.sqlite-wal").stat().st_size > 0 and (out / "sweep.sqlite-shm").exists()
    assert foreign(out) is None
    assert manifest(out)["sweep.sqlite-wal"] == "sweep-db"
    assert len(_contents(db)[1]) == 2  # the deletion is in the -wal alone
    assert main(argv) == 0 and len(_contents(db)[1]) == 3  # resumed in its folder: the deleted variant again
    subprocess.run([sys.executable, "-c", child, str(db)], check=True)
    (out / "sweep.sqlite-wal.bak").write_bytes((out / "sweep.sqlite-wal").read_bytes())  # a name alone is not enough
    assert foreign(out) == "sweep.sqlite-wal.bak"
    (out / "sweep.sqlite-wal.bak").unlink()
    (out / "sweep.sqlite-shm").unlink()
    (out / "sweep.sqlite-shm").write_text("not SQLite's")  # the companion's name, another content
    assert foreign(out) == "sweep.sqlite-shm"


@pytest.mark.slow
def test_dask_local_gives_identical_results(tmp_path):
    local, dask = tmp_path / "local.sqlite", tmp_path / "dask.sqlite"
    argv = ["sweep", "--preset", "seed", "--vary", "vehicle.stiffness*=0.5:2:10", "--vary", "impact.speed=8:20:10",
            "--chunk", "25"]
    assert main(argv + ["--out", str(tmp_path / "a"), "--db", str(local)]) == 0
    assert main(argv + ["--out", str(tmp_path / "b"), "--db", str(dask), "--dask", "local"]) == 0
    assert _contents(dask) == _contents(local)


def test_sweep_writes_its_report_and_verifies_engines_across_the_space(tmp_path, capsys):
    out = tmp_path / "o"
    argv = ["sweep", "--preset", "seed", "--vary", "vehicle.stiffness*=0.5:2:5", "--vary", "impact.speed=8:20:4",
            "--verify", "3", "--engines", "exudyn,pybullet:exact", "--out", str(out), "--csv", str(tmp_path / "s.csv")]
    assert main(argv) == 0
    printed = capsys.readouterr().out
    cells = {tuple(c.strip() for c in line.split("|")[1:3]): line.split("|")[3].strip()
             for line in printed.splitlines() if line.startswith("|")}
    assert "Verified 3 variants" in printed and ("exudyn", "peak_contact_force_kN") in cells
    page = (out / "index.html").read_text()
    assert "sweep_map.png" in page and "sweep_metrics_1.png" in page and "Engines across the space" in page
    # pybullet:exact is semi-implicit Euler itself: equal to rounding over the whole space.
    assert float(cells[("pybullet:exact", "max_crush_mm")]) < 1e-9
    assert "Every value identical or explained." in printed
    assert (tmp_path / "s.csv").read_text().count("\n") == 21


def test_the_seed_parameter_claims_are_answered_with_numbers():
    from crashval.comparisons.seed import parameter_claims

    data = parameter_claims.evaluate(SEED)
    grad, damp, speed = (data[k] for k in data if k != "stackup_mm")
    # A piecewise-linear chain from rest lengths is homogeneous in the speed: every length and
    # force scales with it, to rounding, while no segment reaches its stack-up length (a
    # contact at a fixed length, which does not scale); past that speed the crush grows less.
    stackup = data["stackup_mm"]
    free = [i for i, x in enumerate(speed["metrics"]["min_segment_length_mm"]) if x > stackup]
    last = free[-1]
    assert 0 < last < len(speed["values"]) - 1  # the sweep crosses it (at 16 m/s)
    for key in ("peak_deceleration_g", "max_crush_mm"):
        ratio = speed["metrics"][key][last] / speed["metrics"][key][0]
        assert ratio == pytest.approx(speed["values"][last] / 12, rel=1e-9)
    crush = speed["metrics"]["max_crush_mm"]
    assert crush[-1] / crush[0] < 20 / 12 * (1 - 1e-3)  # the stack-up holds it back
    assert min(speed["metrics"]["min_segment_length_mm"]) > 0  # and no pair of masses passes
    assert np.all(np.diff(damp["metrics"]["energy_dissipated_pct"]) > 0)
    # Front-soft (g = +0.8): more crush, a lower peak, the front segments on their stack-up contact.
    assert grad["metrics"]["max_crush_mm"][-1] > grad["metrics"]["max_crush_mm"][4]
    assert grad["metrics"]["peak_deceleration_g"][-1] < grad["metrics"]["peak_deceleration_g"][4]
    assert grad["metrics"]["min_segment_length_mm"][-1] < stackup
    text = " ".join(parameter_claims.findings(data))
    assert "trades a lower peak for more crush" in text and "it rises, not falls" in text
    assert "In proportion to the speed up to 16 m/s" in text
    from crashval.comparisons.extensions import EXTENSIONS

    seed_material = EXTENSIONS[0]
    assert seed_material.applies(SEED) and not seed_material.applies(reference.load_preset("kamal-like"))


def test_all_metrics_adds_the_filtered_peaks_and_the_olc_equal_to_single_runs():
    models = _variants(4, np.random.default_rng(11))
    for model, (got, _) in zip(models, batch.run(models, histories=True)):
        ref = reference.compute(model, reference.solve(model))
        for key in [k for k in ref if "cfc" in k or k == "olc_rear_g"]:
            if ref[key] is None:
                assert got[key] is None, key
            else:
                assert got[key] == pytest.approx(ref[key], rel=1e-9), key


def test_crush_laws_are_swept_as_factors(expected):
    plastic = reference.load_preset("seed-plastic")
    vary = spec.parse_vary("vehicle.crush.yield_force*=1:2:2", plastic)
    rows = chunk.run_chunk(to_dict(plastic), [vary], list(enumerate(spec.sample([vary], "grid"))))
    crush = [r["metrics"]["permanent_crush_mm"] for r in rows]
    expected("seed-plastic.reference.permanent_crush_mm", crush[0])
    assert crush[1] < crush[0]  # a stronger car crushes less
    with pytest.raises(reference.ModelError, match="vary it as a factor"):
        spec.parse_vary("vehicle.crush.yield_force=1e5:2e5:2", plastic)
    with pytest.raises(reference.ModelError, match="unknown key"):
        spec.parse_vary("vehicle.crush.yield_force*=1:2:2", SEED)


def test_an_engine_outside_tolerance_over_the_space_is_exit_1(tmp_path, capsys):
    # Exudyn's forward Euler gains energy: outside the discretisation tolerance (as in run).
    argv = ["sweep", "--preset", "seed", "--vary", "impact.speed=10:12:2", "--verify", "1",
            "--engines", "exudyn:expliciteuler", "--out", str(tmp_path / "o")]
    assert main(argv) == 1
    assert "metric values unexplained" in capsys.readouterr().out


def test_a_sweep_where_nothing_finishes_still_writes_its_page(tmp_path, capsys):
    out = tmp_path / "o"
    argv = ["sweep", "--preset", "seed", "--vary", "time.step=0.02:0.03:2", "--vary", "impact.speed=5:6:2",
            "--out", str(out)]
    assert main(argv) == 0
    assert "diverged: 4" in capsys.readouterr().out
    page = (out / "index.html").read_text()
    assert "nothing to plot" in page and "stable below dt" in page


def test_verify_never_compares_the_reference_with_itself(tmp_path):
    import crashval

    result = crashval.sweep("seed", ["impact.speed=10:12:2"], out=tmp_path / "o", count=1,
                            runs=["reference", "pybullet:exact"])
    assert result.verification.runs == ("pybullet:exact",) and result.ok
    assert {run for run, _ in result.verification.spreads} == {"pybullet:exact"}
