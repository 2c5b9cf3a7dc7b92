"""Where outputs go: safe names and the checks on --out and other output paths, made before
any work (whose files a folder holds: manifest.py; writing them: publish.py)."""

from __future__ import annotations

import os
import re
import stat
import tempfile
from pathlib import Path

from crashval.reference import ModelError, reading

from .manifest import MANIFEST, foreign, unhashed

__all__ = ["MANIFEST", "REPORTS", "check_out", "default_out", "output_file", "output_folder", "safe_name"]

REPORTS = Path("reports")  # every command's default output root
# An output's name, in bytes: a file system's 255 less what a staging name adds to it
# (.NAME.crashval-PID-XXXXXXXX-old-), so a name that fits is never refused after the work.
MAX_NAME_BYTES = 200


def safe_name(name: str) -> str:
    """`name` as one folder or file name that stays where it is put: path separators, NUL
    and control characters become "_", and an empty name, "." or ".." becomes "unnamed"."""
    cleaned = re.sub(r"[\x00-\x1f\x7f/\\]", "_", name)[:120]
    return "unnamed" if cleaned in ("", ".", "..") else cleaned


def _nowhere(path: Path) -> Path | None:
    """The first of `path` and its parents that is a symbolic link leading nowhere (a loop
    or a missing target), if any: a command would fail on it only after its work."""
    return next((p for p in [path, *path.absolute().parents] if os.path.islink(p) and not os.path.exists(p)), None)


def output_folder(given: str | Path | None, default: Path, option: str = "--out") -> Path:
    """The folder a command writes into: --out (or `option`) as `given`, or `default` when
    not given; ModelError naming the option for an empty one, one that exists and is no
    folder, is read-only, or cannot be made or written."""
    if given == "":
        raise ModelError(option, "give a folder name (leave the option out for the default)")
    out = Path(given) if given else default
    _check_path(out, option)
    if out.exists() and not out.is_dir():
        raise ModelError(option, f"{out} exists and is not a folder")
    if out.is_dir() and (not os.access(out, os.W_OK | os.X_OK) or not out.stat().st_mode & stat.S_IWUSR):
        # root may write anyway, but a folder made read-only is the owner's word that it stays as it is
        raise ModelError(option, f"{out} is read-only (mode {stat.S_IMODE(out.stat().st_mode):o}); give a writable folder")
    existing = next(p for p in [out, *out.absolute().parents] if p.exists())  # what would hold it
    if not existing.is_dir():
        raise ModelError(option, f"{out} would be below {existing}, which is a file")
    if not os.access(existing, os.W_OK | os.X_OK):
        raise ModelError(option, f"{out}: {existing} is not writable")
    try:  # what os.access cannot tell (/proc, a read-only mount): an unnamed file, gone on close
        tempfile.TemporaryFile(dir=existing).close()
    except OSError as exc:
        raise ModelError(option, f"{out}: cannot create files in {existing} ({exc.strerror})") from None
    return out


def output_file(given: str | Path | None, option: str, special: bool = True) -> Path | None:
    """The file an option such as --junit names (None when not given); ModelError naming
    `option` for an empty name, a folder, a link leading nowhere, or a missing or
    unwritable folder to hold it. A character device or a FIFO already there (/dev/null,
    /dev/stdout, a pipe) is written into, never replaced (publish.replace_file), when
    `special`; else (a scenario file, to be read back) it is refused, before any work."""
    if given is None:
        return None
    path = Path(given)
    where = path.absolute().parent
    if given == "" or path.is_dir():
        raise ModelError(option, f"{given!r} is a folder; give a file name")
    _check_path(path, option)
    kind = kind_of(path)
    if kind is not None and not (special and kind in WRITTEN_INTO):
        raise ModelError(option, f"{path} is {kind}; give a regular file's name"
                         + (" (or a character device or FIFO, written into)" if special else ""))
    if not where.is_dir() or not os.access(where, os.W_OK | os.X_OK):
        raise ModelError(option, f"{path}: the folder {where} does not exist or is not writable")
    return path


def inside(path: str | Path, folder: str | Path) -> str | None:
    """`path` relative to `folder` (posix) when it lies below it, links resolved; else None.
    A file crashval writes there by an option (--db, --junit) is then entered in the
    folder's manifest, or the next command would find a file crashval did not write."""
    here, top = Path(os.path.realpath(path)), Path(os.path.realpath(folder))
    return here.relative_to(top).as_posix() if here != top and here.is_relative_to(top) else None


def _check_path(path: Path, option: str) -> None:
    """ModelError naming `option` for what would fail only after the work: a name too long
    for a staging name beside it, a link on the way that leads nowhere."""
    for part in path.parts:
        if len(os.fsencode(part)) > MAX_NAME_BYTES:
            raise ModelError(option, f"a name of {len(os.fsencode(part))} bytes ({part[:20]}...); up to "
                             f"{MAX_NAME_BYTES} a name")
    if (link := _nowhere(path)) is not None:
        raise ModelError(option, f"{path}: {link} is a symbolic link that leads nowhere (a loop or a missing target)")


WRITTEN_INTO = ("a character device", "a FIFO")  # an output of these kinds is written into, never replaced


def kind_of(path: Path) -> str | None:
    """What `path` (links followed) is when it exists and is neither a regular file nor a
    folder, in reading.kind's words ("a FIFO", ...); None otherwise (or nothing there)."""
    try:
        mode = os.stat(path).st_mode
    except OSError:
        return None
    return None if stat.S_ISDIR(mode) else reading.kind(mode)


def default_out(name: str, prefix: str = "", suffix: str = "", under: Path = REPORTS) -> Path:
    """The default output of a scenario named `name`: reports/<prefix><safe name><suffix>."""
    return under / f"{prefix}{safe_name(name)}{suffix}"


def check_out(out: Path, force: bool = False, option: str = "--out", entries: dict | None = None) -> str | None:
    """ModelError naming `option` if `out` holds a file crashval did not write, unless
    `force`; else that file (None if there is none). `entries`: as manifest.foreign."""
    theirs = foreign(out, entries)
    if theirs and not force:
        why = (" (its manifest records no hashes, so none of its files counts as crashval's)" if unhashed(out)
               else "")
        raise ModelError(option, f"{out} holds files crashval did not write ({theirs}, ...){why}; give a new or "
                         "empty folder, or --force to replace only crashval's own files there")
    return theirs


