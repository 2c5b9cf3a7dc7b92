"""comparisons.forked: a job in a forked child gives what it returned, and nothing depends on
the fork: a child that fails has its job done here, a block left early kills the child."""

import os
import time

import numpy as np
import pytest

from crashval.comparisons import forked

needs_fork = pytest.mark.skipif(not forked.worthwhile(), reason="one core or no fork: Child runs the job here")


@needs_fork
def test_the_child_runs_the_job_and_sends_back_what_it_returned():
    here = os.getpid()
    values = np.arange(2_000_000, dtype=float)  # 16 MB: more than a pipe holds before it is read
    with forked.Child(lambda: (os.getpid(), values * 2)) as child:
        pid, doubled = child.result()
    assert pid != here and np.array_equal(doubled, values * 2)


@needs_fork
def test_a_child_that_dies_has_its_job_done_here():
    here = os.getpid()

    def job():
        if os.getpid() != here:
            os._exit(3)  # the child dies without an answer
        return "here"

    assert forked.Child(job).result() == "here"


@needs_fork
def test_leaving_the_block_early_kills_the_child():
    started = time.perf_counter()
    with pytest.raises(RuntimeError), forked.Child(lambda: time.sleep(30)) as child:
        pid = child.pid
        raise RuntimeError("the parent's own work failed")
    assert time.perf_counter() - started < 5
    with pytest.raises(ChildProcessError):
        os.waitpid(pid, os.WNOHANG)  # reaped: no child left behind


def test_when_the_system_gives_no_child_the_job_runs_here(monkeypatch):
    def refused():
        raise BlockingIOError(11, "Resource temporarily unavailable")

    monkeypatch.setattr(forked.os, "fork", refused)
    monkeypatch.setattr(forked, "worthwhile", lambda: True)
    with forked.Child(os.getpid) as child:
        assert child.pid is None and child.result() == os.getpid()


def test_telling_returns_the_lines_beside_the_result():
    assert forked.telling(lambda tell: (tell("one"), tell("two"), 3)[-1])() == (3, ["one", "two"])


def test_without_a_fork_the_job_runs_here():
    assert forked.Child(os.getpid, fork=False).result() == os.getpid()


@needs_fork
def test_split_draw_shares_the_jobs_and_draws_here_what_a_dead_child_left(tmp_path):
    from crashval.comparisons.render.figures import split_draw

    here = os.getpid()

    def draw(some):
        for job in some:
            if job == 3 and os.getpid() != here:
                os._exit(1)  # the child dies in the middle of a job
            (tmp_path / f"{job}.{'here' if os.getpid() == here else 'child'}").write_text("")
            time.sleep(0.05)

    def meanwhile():  # long enough for the child to take the first four jobs and die in the fourth
        time.sleep(1.0)
        return "meanwhile"

    assert split_draw(list(range(8)), draw, meanwhile) == "meanwhile"
    drawn = sorted(p.name for p in tmp_path.iterdir())
    assert sorted(int(name.split(".")[0]) for name in drawn) == list(range(8))  # each job once
    assert {"0.child", "1.child", "2.child", "3.here"} <= set(drawn), drawn
