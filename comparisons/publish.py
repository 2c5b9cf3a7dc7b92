"""Writing outputs whole or not at all: a command that fails or is killed half-way leaves
the previous complete output or the new one, never a mix (publish), and single files
are renamed into place (replace_file)."""

from __future__ import annotations

import ctypes
import json
import os
import shutil
import tempfile
from collections.abc import Callable
from pathlib import Path

from . import interrupts
from .files import MANIFEST, STAGING, check_out, files_in, manifest


def umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def _staged(path: Path, write: Callable[[object], object], mode: str) -> str:
    """A temporary file beside `path` holding what `write(f)` wrote, readable as reports
    are (mkstemp makes 0600); removed again if writing fails."""
    try:
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.crashval-{os.getpid()}-")
    except OSError as exc:  # the system's refusal, named by the file the user gave
        raise OSError(exc.errno, exc.strerror, str(path)) from None
    try:
        with os.fdopen(fd, mode) as f:
            write(f)
        os.chmod(tmp, 0o666 & ~umask())
    except BaseException:
        os.unlink(tmp)
        raise
    return tmp


def replace_file(path: Path, fill: Callable[[object], object], mode: str = "wb") -> None:
    """Write one file whole or not at all: `fill(f)` writes into a temporary file beside
    `path`, which is then renamed into place."""
    path.parent.mkdir(parents=True, exist_ok=True)
    remove_stale(path.parent)
    tmp = _staged(path, fill, mode)
    try:
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def write_text(path: str | Path, text: str) -> None:
    """`text` into the file `path`, whole or not at all."""
    replace_file(Path(path), lambda f: f.write(text), "w")


def remove_stale(folder: Path) -> None:
    """Remove the temporary files and folders that a killed crashval left in `folder`."""
    for entry in folder.iterdir() if folder.is_dir() else []:
        found = STAGING.match(entry.name)
        if found and not _alive(int(found.group(1))):
            shutil.rmtree(entry, ignore_errors=True) if entry.is_dir() else entry.unlink(missing_ok=True)


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def publish(out: str | Path, parts: dict[str, Callable[[Path], object]], force: bool = False,
            whole: bool = True) -> Path:
    """Write an output folder whole: each `parts[owner](staging)` writes its files into a
    staging folder beside `out`; the files of other owners already in `out` are linked in,
    and the staging folder then takes out's place in one atomic exchange (renameat2), so
    `out` holds either the previous complete output or the new one, never a mix. Old files
    of the same owners that the new output lacks are gone. A folder holding files crashval
    did not write is refused (check_out) unless `force`; then, as for the folder the
    command stands in and when not `whole` (a folder with a database in use), the new
    files are renamed in one by one and nothing else is touched. Returns `out`."""
    out = Path(out)
    theirs = check_out(out, force)  # one walk of the folder: the check and the mode both use it
    in_place = out.is_dir() and (not whole or theirs is not None or Path.cwd().resolve().is_relative_to(out.resolve()))
    old = manifest(out)
    parent = out.absolute().parent
    parent.mkdir(parents=True, exist_ok=True)
    remove_stale(out if in_place else parent)
    try:
        staging = Path(tempfile.mkdtemp(dir=out if in_place else parent, prefix=f".{out.name}.crashval-{os.getpid()}-"))
    except OSError as exc:  # the system's refusal, named by the folder the user gave
        raise OSError(exc.errno, exc.strerror, str(out)) from None
    try:
        written: dict[str, str] = {}
        for owner, fill in parts.items():
            before = files_in(staging)
            fill(staging)
            written.update(dict.fromkeys(files_in(staging) - before, owner))
        files = {**{f: o for f, o in old.items() if o not in parts and f not in written and (out / f).is_file()},
                 **written}
        (staging / MANIFEST).write_text(json.dumps({"files": dict(sorted(files.items()))}, indent=1) + "\n")
        interrupts.check()  # a Ctrl-C a finalizer swallowed still ends the command here, before any rename
        for path in [staging, *staging.rglob("*")]:
            os.chmod(path, (0o777 if path.is_dir() else 0o666) & ~umask())  # mkdtemp's 0700 is for no one else
        if in_place:
            _move_in(staging, out, [f for f, o in old.items() if o in parts and f not in written], [*written, MANIFEST])
        else:
            for f in set(files) - set(written):
                _link(out / f, staging / f)
            _exchange(staging, out) if out.exists() else os.rename(staging, out)
    finally:
        shutil.rmtree(staging, ignore_errors=True)
    return out


def claim(out: Path, files: list[str], owner: str) -> None:
    """Enter `files` (relative to the folder `out`, written there by `owner` directly, such
    as a database) in out's manifest."""
    entries = {**manifest(out), **dict.fromkeys(files, owner)}
    write_text(Path(out) / MANIFEST, json.dumps({"files": dict(sorted(entries.items()))}, indent=1) + "\n")


def _move_in(staging: Path, out: Path, dropped: list[str], new: list[str]) -> None:
    for f in dropped:
        (out / f).unlink(missing_ok=True)
    for f in new:  # the manifest last: until it is in place, the new files are not yet crashval's
        (out / f).parent.mkdir(parents=True, exist_ok=True)
        os.replace(staging / f, out / f)


def _link(source: Path, target: Path) -> None:
    target.parent.mkdir(parents=True, exist_ok=True)
    try:
        os.link(source, target)
    except OSError:  # a file system without hard links
        shutil.copy2(source, target)


def _exchange(a: Path, b: Path) -> None:
    """Swap the folders `a` and `b` atomically (Linux renameat2 RENAME_EXCHANGE); where the
    system cannot, move `b` aside and `a` into its place, which leaves a moment without `b`."""
    libc = ctypes.CDLL(None, use_errno=True)
    renameat2 = getattr(libc, "renameat2", None)
    if renameat2 is not None and renameat2(-100, os.fsencode(a), -100, os.fsencode(b), 2) == 0:  # AT_FDCWD
        return
    aside = Path(tempfile.mkdtemp(dir=b.parent, prefix=f".{b.name}.crashval-{os.getpid()}-old-"))
    os.replace(b, aside / "old")
    os.rename(a, b)
    os.rename(aside, a)
