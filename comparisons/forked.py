"""One job in a forked child while this process does other work: for work that holds the
GIL (PyBullet's steps, matplotlib's drawing), on a machine with two cores or more.

The child ignores Ctrl-C (this process handles it, and kills the child), dies with this
process (PR_SET_PDEATHSIG: a kill -9 leaves no orphan writing), sends what the job returned
back pickled over a pipe, and leaves without running this process's exit handlers. If it
fails in any way, or no child can be had, `result()` runs the job here, so nothing depends
on the fork.
"""

from __future__ import annotations

import os
import pickle
import signal
from collections.abc import Callable
from typing import Any


def worthwhile() -> bool:
    """A second core to run a child on, and fork to make one."""
    return (os.cpu_count() or 1) >= 2 and hasattr(os, "fork")


class Child:
    """job() started in a forked child (or, without a second core or with `fork` false, run
    by result()); as a context manager, the child is killed if the block is left before
    result()."""

    def __init__(self, job: Callable[[], Any], fork: bool = True):
        self.job, self.pid, self.read = job, None, None
        if not (fork and worthwhile()):
            return
        try:
            read, write = os.pipe()
        except OSError:  # no descriptors left: the job is done here
            return
        try:
            pid = os.fork()
        except OSError:  # no process to be had: the job is done here
            os.close(read)
            os.close(write)
            return
        if pid == 0:  # the child
            code = 1
            try:
                os.close(read)
                signal.signal(signal.SIGINT, signal.SIG_IGN)
                _die_with_parent()
                data = pickle.dumps(job(), protocol=pickle.HIGHEST_PROTOCOL)
                with os.fdopen(write, "wb") as pipe:
                    pipe.write(data)
                code = 0
            finally:
                os._exit(code)
        os.close(write)
        self.pid, self.read = pid, read

    def __enter__(self) -> Child:
        return self

    def __exit__(self, *exc) -> None:
        self.kill()

    def result(self) -> Any:
        """What job() returned: the child's, or if it failed (or there was none) the job run here."""
        if self.pid is None:
            return self.job()
        read, self.read = self.read, None  # the file object below owns it now, and closes it
        try:
            with os.fdopen(read, "rb") as pipe:
                data = pipe.read()  # to the end before waiting: a full pipe would block the child
            _, status = os.waitpid(self.pid, 0)
        except BaseException:
            self.kill()
            raise
        self.pid = None
        if os.WIFEXITED(status) and os.WEXITSTATUS(status) == 0:
            try:
                return pickle.loads(data)
            except Exception:  # noqa: BLE001 - a child's garbled answer: the job again, here
                pass
        return self.job()

    def kill(self) -> None:
        """Stop the child, if it still runs (this process is interrupted or failed)."""
        if self.pid is not None:
            try:
                os.kill(self.pid, signal.SIGKILL)
                os.waitpid(self.pid, 0)
            except (ProcessLookupError, ChildProcessError):
                pass
            self.pid = None
        if self.read is not None:  # not yet handed to result()'s reader
            os.close(self.read)
            self.read = None


def telling(work: Callable[[Callable[[str], None]], Any]) -> Callable[[], tuple[Any, list[str]]]:
    """A job for Child from work(tell): it returns (what work returned, the lines work told),
    for this process to tell in their order once the child is done (a child's lines printed as
    they come would interleave with this process's)."""
    def job() -> tuple[Any, list[str]]:
        lines: list[str] = []
        return work(lines.append), lines
    return job


def _die_with_parent() -> None:
    """Ask Linux to SIGKILL this process when its parent dies (a no-op elsewhere)."""
    try:
        import ctypes

        ctypes.CDLL(None, use_errno=True).prctl(1, 9)  # PR_SET_PDEATHSIG, SIGKILL
    except (OSError, AttributeError):
        pass
