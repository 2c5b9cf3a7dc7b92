"""Ctrl-C for a command: it must end the command, whatever Python was doing when it came.

CPython raises KeyboardInterrupt wherever the main thread next runs bytecode. When that is
inside a finalizer (a __del__, a weakref callback, run by the garbage collector at any
allocation), the exception is printed as "Exception ignored" and the command goes on: a
Ctrl-C seen only by a finalizer would let the command finish and write its results. So
the command's handler also records the interrupt, and `check` raises it again at the
points where the command would write (publish, before anything is renamed into place).
"""

from __future__ import annotations

import contextlib
import signal
import threading

_INTERRUPTED = threading.Event()


def _handler(signum, frame):
    _INTERRUPTED.set()
    raise KeyboardInterrupt


@contextlib.contextmanager
def guard(last: bool = False):
    """Within: SIGINT is recorded as well as raised (main thread only; restored after, or,
    when `last`, the process's own command, ignored after: what remains is the interpreter's
    exit, and a Ctrl-C there would end the process by the signal, exit -2, with no word);
    leaving normally after a swallowed Ctrl-C raises it. A SIGINT the command was started
    ignoring (a shell's background job: `crashval run &`) stays ignored. The record is
    cleared on the way out, so nothing after the command sees it."""
    if threading.current_thread() is not threading.main_thread() or signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
        yield
        return
    _INTERRUPTED.clear()
    previous = signal.signal(signal.SIGINT, _handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, signal.SIG_IGN if last else previous)
        interrupted = _INTERRUPTED.is_set()
        _INTERRUPTED.clear()
    if interrupted:
        raise KeyboardInterrupt


def check() -> None:
    """Raise KeyboardInterrupt if a Ctrl-C came during the guarded command, swallowed or not."""
    if _INTERRUPTED.is_set():
        raise KeyboardInterrupt
