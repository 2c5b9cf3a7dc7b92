"""An engine's own printing kept off the command's output.

Some engines print from C straight to the process's file descriptors 1 and 2, where
sys.stdout and contextlib.redirect_stdout never see it: PyBullet's "pybullet build time"
on import, Warp's CUDA warning at its init. Only pointing the descriptors themselves
elsewhere keeps such lines out of what crashval prints. Others print through Python's
sys.stdout and sys.stderr (Exudyn's solver warnings, Drake's logger), which may be a stream
with no descriptor (a notebook's, a test's capture): those are held too.
"""

from __future__ import annotations

import contextlib
import ctypes
import io
import os
import sys
import tempfile
import threading
import types

_LOCK = threading.Lock()
# The blocks open: from the first one's start to the last one's end, fds 1 and 2 point at
# _held.sink and sys.stdout, sys.stderr are _held.text.
_held = types.SimpleNamespace(open=0, sink=None, text=(), fds=[], streams=())


class _Held(io.StringIO):
    """sys.stdout or sys.stderr within the blocks: Python's text kept here, and its fileno the
    process's descriptor, for a library that writes to it or asks it (held too, by the sink)."""

    def __init__(self, fd: int):
        super().__init__()
        self._fd = fd

    def fileno(self) -> int:
        return self._fd


def _libc_fflush():
    try:
        return ctypes.CDLL(None).fflush
    except (OSError, AttributeError):  # no C library to ask (not a POSIX process)
        return None


_FFLUSH = _libc_fflush()


def _flush() -> None:
    # Python's and C's buffers both, before each switch: text buffered before the block is the
    # command's and must reach the real streams; text buffered within must reach the sink.
    for stream in (sys.stdout, sys.stderr):
        with contextlib.suppress(Exception):  # None, or a closed stream: nothing to keep
            stream.flush()
    if _FFLUSH is not None:
        _FFLUSH(None)


def _dup(fd: int) -> int | None:
    try:
        return os.dup(fd)
    except OSError:  # the process was started without it
        return None


def _hold() -> None:
    _held.sink, _held.text = tempfile.TemporaryFile(), (_Held(1), _Held(2))
    _held.fds = [_dup(1), _dup(2)]
    for fd in (1, 2):
        os.dup2(_held.sink.fileno(), fd)
    _held.streams = sys.stdout, sys.stderr
    sys.stdout, sys.stderr = _held.text


def _release() -> None:
    sys.stdout, sys.stderr = _held.streams
    for fd, saved in zip((1, 2), _held.fds):
        if saved is None:
            os.close(fd)
        else:
            os.dup2(saved, fd)
            os.close(saved)
    _held.sink.close()
    _held.sink, _held.text, _held.fds, _held.streams = None, (), [], ()


def _mark() -> tuple[int, ...]:
    return (os.lseek(_held.sink.fileno(), 0, os.SEEK_CUR), *(len(t.getvalue()) for t in _held.text))


def _since(mark: tuple[int, ...]) -> str:
    """What the blocks printed since `mark`: the descriptors' text, then Python's."""
    fd = _held.sink.fileno()
    end = os.lseek(fd, 0, os.SEEK_CUR)
    return os.pread(fd, end - mark[0], mark[0]).decode(errors="replace") + "".join(
        t.getvalue()[start:] for t, start in zip(_held.text, mark[1:]))


@contextlib.contextmanager
def quiet():
    """Within: what is written to fds 1 and 2 (by C code, or by Python through them) and to
    sys.stdout and sys.stderr is held, and dropped at the end. If the block raises, what it
    printed is written to stderr after it: an engine's own words on why it failed stay.

    The descriptors and streams are the process's, shared by its threads: blocks may overlap
    (nest, or run in several threads); they are restored when the last one ends."""
    with _LOCK:
        _flush()
        if _held.open == 0:
            _hold()
        _held.open += 1
        mark = _mark()
    printed = ""
    try:
        yield
    except Exception:
        with _LOCK:
            _flush()
            printed = _since(mark)
        raise
    finally:
        with _LOCK:
            _flush()
            _held.open -= 1
            if _held.open == 0:
                _release()
        if printed.strip():
            with contextlib.suppress(Exception):
                sys.stderr.write(printed)
                sys.stderr.flush()
