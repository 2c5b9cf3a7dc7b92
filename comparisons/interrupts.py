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
import sys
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
    hook = sys.unraisablehook
    sys.unraisablehook = _quiet(hook)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, signal.SIG_IGN if last else previous)
        sys.unraisablehook = hook
        interrupted = _INTERRUPTED.is_set()
        _INTERRUPTED.clear()
    if interrupted:
        raise KeyboardInterrupt


def _quiet(hook):
    """The unraisable hook while guarded: a KeyboardInterrupt a finalizer swallowed is the
    recorded Ctrl-C (the command ends with its one line), not a traceback to print ("Exception
    ignored in: <weakref callback>" and eight lines, measured: a SIGINT 3.75 s into a seed
    run). A hook other than CPython's own still gets it; anything else goes on as before."""
    def quiet(unraisable):
        if issubclass(unraisable.exc_type, KeyboardInterrupt) and hook is sys.__unraisablehook__:
            return
        hook(unraisable)
    return quiet


def check() -> None:
    """Raise KeyboardInterrupt if a Ctrl-C came during the guarded command, swallowed or not."""
    if _INTERRUPTED.is_set():
        raise KeyboardInterrupt
