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


def test_without_a_fork_the_job_runs_here():
    assert forked.Child(os.getpid, fork=False).result() == os.getpid()
