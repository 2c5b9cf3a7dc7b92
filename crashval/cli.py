"""The `crashval` command: parses, calls crashval's API, prints what it returned.

    crashval run [SCENARIO.toml | --preset NAME] [--engines NAME,...] [--method NAME [--rtol R]] [--out DIR] [--allow-unstable]
    crashval converge [SCENARIO.toml | --preset NAME] [--runs NAME,...] [--steps DT,...] [--out DIR]
    crashval stability [SCENARIO.toml | --preset NAME] [--out DIR]    crashval report RESULTS_DIR    crashval presets
    crashval teach [SCENARIO.toml | --preset NAME] [--port PORT] [--host HOST] [--no-browser]
    crashval detect [SCENARIO.toml | --preset NAME | --presets NAME,...|all] [--engines NAME,...] [--out DIR]
    crashval baseline [SCENARIO.toml | --preset NAME] [--engines NAME,...] [--out DIR]
    crashval check BASELINE [--scenario FILE] [--tolerances FILE] [--junit FILE] [--summary FILE] [--out DIR]
    crashval calibrate [SCENARIO.toml | --preset NAME] --target METRIC=VALUE [...] --vary KEY [...] [--out FILE]
    crashval sweep [SCENARIO.toml | --preset NAME] --vary KEY=START:STOP:COUNT [...] [--out DIR]
                   [--sample grid|lhs:N|saltelli:N|morris:N] [--all-metrics] [--verify N] [--engines NAME,...]
                   [--db FILE] [--csv FILE] [--dask ADDRESS|local] [--chunk N]
Each command that writes a folder takes --force (docs/reference/commands.md), each --engines-file FILE (README:
External programs). Exit codes: 0 every run identical or explained, 1 a difference unexplained (or a run that
diverged or failed), 2 bad input (one line on stderr naming the field, nothing written), 130 Ctrl-C.
A program runs only when this command line names it: --engines-file FILE, or --trust-engines-file for the
engines.toml beside the scenario (docs/explanation/files-from-others.md).
"""

from __future__ import annotations

import io
import os
import re
import sys

# C0 controls but tab and newline, DEL, the C1 controls (CSI \x9b among them): what a
# terminal would act on. A scenario's name or a received file's text reaches the terminal
# only as text.
_CONTROLS = re.compile(r"[\x00-\x08\x0b-\x1f\x7f-\x9f]")


class _Printable(io.TextIOBase):
    """A text stream that passes on what is written less its control characters."""

    def __init__(self, stream):
        self._stream = stream

    def write(self, text: str) -> int:
        shown = _CONTROLS.sub("", text)
        try:
            self._stream.write(shown)
        except UnicodeEncodeError:  # PYTHONIOENCODING=ascii, a C locale: what it cannot encode, escaped
            encoding = getattr(self._stream, "encoding", None) or "ascii"
            self._stream.write(shown.encode(encoding, "backslashreplace").decode(encoding))
        return len(text)

    def flush(self) -> None:
        self._stream.flush()

    def fileno(self) -> int:
        return self._stream.fileno()

    def isatty(self) -> bool:
        try:
            return self._stream.isatty()
        except ValueError:  # closed: a library that kept this stream (colorama, at exit) asks after the command
            return False

    @property
    def closed(self) -> bool:
        return self._stream.closed

    @property
    def encoding(self):
        return getattr(self._stream, "encoding", "utf-8")


def _standard_fds() -> None:
    """Open os.devnull on each of fds 0, 1 and 2 that the process was started without
    (`crashval run >&-`). Left closed, the next file opened takes the number: a fork's pipe
    or a results file would receive what an engine's C code prints to "stdout"."""
    for fd in (0, 1, 2):
        try:
            os.fstat(fd)
        except OSError:
            null = os.open(os.devnull, os.O_RDWR)
            if null != fd:
                os.dup2(null, fd)
                os.close(null)


def _text(stream, fd: int):
    # Python sets sys.stdout (sys.stderr) to None when its fd was closed at start: what the
    # command prints there is dropped, as a closed stream would.
    return stream if stream is not None else open(fd, "w", closefd=False)


def main(argv: list[str] | None = None) -> int:
    """The command: its exit code. Everything heavy is imported inside the Ctrl-C guard, so
    a Ctrl-C from the first import on is "crashval: interrupted" and 130."""
    last = argv is None  # the process's own command (not a call from Python): nothing follows it
    argv = sys.argv[1:] if argv is None else list(argv)
    _standard_fds()
    streams = sys.stdout, sys.stderr
    sys.stdout, sys.stderr = _Printable(_text(sys.stdout, 1)), _Printable(_text(sys.stderr, 2))
    try:
        from crashval.comparisons import interrupts  # the standard library alone

        with interrupts.guard(last):  # a Ctrl-C ends the command even if a finalizer swallowed it
            from crashval import cli_commands  # numpy, numba, the engines

            return cli_commands.dispatch(argv)
    except KeyboardInterrupt:  # Ctrl-C: what was written is whole (files are renamed into place)
        print("crashval: interrupted", file=sys.stderr)
        if last:  # nothing of the command is left to finish: the interpreter's exit is skipped, where a
            sys.stdout.flush()  # pending interrupt could still end the process by the signal (exit -2)
            sys.stderr.flush()
            os._exit(130)
        return 130
    except BrokenPipeError:  # the reader left (`crashval presets | head`): no traceback
        os.dup2(os.open(os.devnull, os.O_WRONLY), streams[0].fileno())
        return 1
    finally:
        sys.stdout, sys.stderr = streams


if __name__ == "__main__":
    sys.exit(main())
