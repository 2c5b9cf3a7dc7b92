"""Writing outputs whole or not at all: a command that fails or is killed half-way leaves
the previous complete output or the new one, never a mix (publish), and single files
are renamed into place (replace_file). Two commands writing the same place take turns
(held): a folder is never a mix of two outputs either."""

from __future__ import annotations

import contextlib
import ctypes
import errno
import fcntl
import os
import shutil
import stat
import sys
import tempfile
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path

from crashval.reference import ModelError

from . import interrupts
from .files import WRITTEN_INTO, check_out, kind_of
from .manifest import KINDS, MANIFEST, MARKER, STAGING, digest, document, entry_path, files_in, is_staging, verified


def umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


_LOCKS: dict[str, tuple[threading.RLock, list]] = {}
_LOCKS_GUARD = threading.Lock()


@contextlib.contextmanager
def held(target: str | Path) -> Iterator[None]:
    """Within: no other crashval command (process or thread) writes into the folder that
    holds `target` (an exclusive flock on that folder, waited for; re-entrant within a
    thread). It is the holding folder that is locked, since a published folder is swapped
    whole and a lock inside it would be swapped with it."""
    where = Path(target).absolute().parent
    where.mkdir(parents=True, exist_ok=True)
    key = os.path.realpath(where)
    with _LOCKS_GUARD:
        lock, state = _LOCKS.setdefault(key, (threading.RLock(), [None, 0]))
    with lock:
        if state[1] == 0:
            state[0] = _flock(key)
        state[1] += 1
        try:
            yield
        finally:
            state[1] -= 1
            if state[1] == 0 and state[0] is not None:
                os.close(state[0])  # releases the flock
                state[0] = None


def _flock(folder: str) -> int | None:
    try:
        fd = os.open(folder, os.O_RDONLY | os.O_DIRECTORY | os.O_CLOEXEC)
    except OSError:  # a folder that cannot be opened cannot be locked either: the writes still check it
        return None
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)
    except OSError:  # a file system without flock
        os.close(fd)
        return None
    except BaseException:
        os.close(fd)
        raise
    return fd


def _staging(parent: Path, name: str) -> Path:
    """A new staging folder in `parent` for the output `name`, marked as crashval's."""
    try:
        folder = Path(tempfile.mkdtemp(dir=parent, prefix=f".{name}.crashval-{os.getpid()}-"))
    except OSError as exc:  # the system's refusal, named by the output the user gave
        raise OSError(exc.errno, exc.strerror, str(parent / name)) from None
    (folder / MARKER).touch()
    return folder


def replace_file(path: Path, fill: Callable[[object], object], mode: str = "wb", follow: bool = True) -> None:
    """Write one file whole or not at all: `fill(f)` writes into a staging folder beside
    `path`, and the file is then renamed into place. A character device or FIFO at `path`
    (/dev/null, /dev/stdout, a pipe) is written into instead, never replaced; a link to a
    regular file replaces the file it names, and the link stays. Not `follow` (a file of
    crashval's own, such as a manifest, in a folder that may come from anyone): a link
    there is replaced itself, nothing is written through it."""
    path = Path(path)
    kind = kind_of(path) if follow or not path.is_symlink() else None
    if kind in WRITTEN_INTO:
        return _write_into(path, fill, mode)
    if kind is not None:
        raise OSError(errno.EINVAL, f"is {kind}, not a file crashval can write", str(path))
    if path.is_symlink() and follow:
        path = Path(os.path.realpath(path))
    with held(path):
        remove_stale(path.parent)
        staging = _staging(path.parent, path.name)
        try:
            with open(staging / path.name, mode) as f:
                fill(f)
            os.chmod(staging / path.name, 0o666 & ~umask())  # mkstemp's and mkdtemp's 0600 are for no one else
            interrupts.check()
            os.replace(staging / path.name, path)
        finally:
            shutil.rmtree(staging, ignore_errors=True)


def _write_into(path: Path, fill: Callable[[object], object], mode: str) -> None:
    try:  # a FIFO without a reader would block for ever: ENXIO instead
        fd = os.open(path, os.O_WRONLY | os.O_NOCTTY | os.O_NONBLOCK | os.O_CLOEXEC)
    except OSError as exc:
        if exc.errno == errno.ENXIO:
            raise OSError(exc.errno, "a FIFO that nothing reads", str(path)) from None
        raise OSError(exc.errno, exc.strerror, str(path)) from None
    os.set_blocking(fd, True)
    try:
        with open(fd, mode) as f:
            fill(f)
    except OSError as exc:  # /dev/full: named by the file the user gave, not "output"
        raise OSError(exc.errno, exc.strerror, str(path)) from None


def write_text(path: str | Path, text: str) -> None:
    """`text` into the file `path`, whole or not at all."""
    replace_file(Path(path), lambda f: f.write(text), "w")


def remove_stale(folder: Path) -> None:
    """Remove the staging folders that a killed crashval left in `folder`: those whose name
    and marker say crashval made them, and whose process is gone. A user's file or folder
    that only looks like one is left alone."""
    for entry in folder.iterdir() if folder.is_dir() else []:
        found = STAGING.match(entry.name)
        if found is not None and is_staging(entry) and not _alive(int(found.group(1))):
            shutil.rmtree(entry, ignore_errors=True)


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def publish(out: str | Path, parts: dict[str, Callable[[Path], object]], force: bool = False,
            whole: bool = True, rebuild: bool = False) -> Path:
    """Write an output folder whole: each `parts[owner](staging)` writes its files into a
    staging folder beside `out`; the files of other owners already in `out` are linked in,
    and the staging folder then takes out's place in one atomic exchange (renameat2), so
    `out` holds either the previous complete output or the new one, never a mix. Old files
    of the same owners that the new output lacks are gone. A folder holding files crashval
    did not write is refused (check_out) unless `force`; then, as for the folder the
    command stands in and when not `whole` (a folder with a database in use), the new
    files are renamed in one by one and nothing else is touched. Whose files are whose is
    the manifest's claim as checked (manifest.py): a file outside `out`, or one whose
    content is not what crashval wrote, is never replaced or removed: renaming in over one is
    refused before anything moves (ModelError naming `option`), unless `rebuild` (`crashval
    report`, whose purpose is to replace index.html and its figures by their names). `out`
    a link to a folder: the folder it names is written. Returns `out`."""
    out = Path(out)
    if out.is_symlink():  # the link stays a link; what is swapped is the folder it names
        out = Path(os.path.realpath(out))
    with held(out):
        old = verified(out)  # one reading of every file: the check, the mode and the kept entries use it
        theirs = check_out(out, force, entries=old)
        in_place = out.is_dir() and (not whole or theirs is not None
                                     or Path.cwd().resolve().is_relative_to(out.resolve()))
        # What is there now, for a folder swapped whole: a file saved into it from here on is
        # the user's (_rescue). Written in place, nothing of it is removed but crashval's own.
        seen = {} if in_place else _seen(out)
        parent = out.absolute().parent
        remove_stale(out if in_place else parent)
        staging = _staging(out if in_place else parent, out.name)
        aside: Path | None = None
        try:
            written: dict[str, str] = {}
            for owner, fill in parts.items():
                before = files_in(staging)
                fill(staging)
                written.update(dict.fromkeys(files_in(staging) - before - {MARKER}, owner))
            entries = {**{f: e for f, e in old.items() if e[0] not in parts and f not in written},
                       **{f: (o, None if o in KINDS else digest(staging / f)) for f, o in written.items()}}
            (staging / MANIFEST).write_text(document(entries))
            interrupts.check()  # a Ctrl-C a finalizer swallowed still ends the command here, before any rename
            for path in [staging, *staging.rglob("*")]:
                os.chmod(path, (0o777 if path.is_dir() else 0o666) & ~umask())  # mkdtemp's 0700 is for no one else
            if in_place:
                _move_in(staging, out, [f for f, e in old.items() if e[0] in parts and f not in written],
                         [*written, MANIFEST], set(old) | ({*written} if rebuild else set()))
            else:
                for f in set(entries) - set(written):
                    _link(out / f, staging / f)
                if out.exists():
                    (out / MARKER).touch()  # the old folder, swapped into the staging name, is still known as ours
                    aside = _exchange(staging, out)
                    swapped = staging if aside is None else aside / "old"
                    if left := _rescue(swapped, out, seen):
                        kept = out.with_name(f"{out.name}.kept-{os.getpid()}-{time.time_ns()}")
                        os.rename(swapped, kept)
                        print(f"crashval: kept {kept}: it holds {', '.join(left)}, saved into {out} while crashval "
                              "wrote it, where crashval's new file has the same name", file=sys.stderr)
                else:
                    os.rename(staging, out)
                (out / MARKER).unlink(missing_ok=True)
        finally:
            shutil.rmtree(staging, ignore_errors=True)
            if aside is not None:
                shutil.rmtree(aside, ignore_errors=True)
    return out


def _seen(out: Path) -> dict[str, tuple[int, int]]:
    """Each file below `out` now: name -> (inode, mtime ns)."""
    found = {}
    for f in files_in(out) if out.is_dir() else ():
        with contextlib.suppress(OSError):
            st = os.lstat(out / f)
            found[f] = (st.st_ino, st.st_mtime_ns)
    return found


def claim(out: Path, files: list[str], owner: str) -> None:
    """Enter `files` (relative to the folder `out`, written there by `owner` directly, such
    as a database: an owner of manifest.KINDS) in out's manifest."""
    with held(out):
        entries = {**verified(out), **{f: (owner, None if owner in KINDS else digest(Path(out) / f)) for f in files}}
        replace_file(Path(out) / MANIFEST, lambda f: f.write(document(entries)), "w", follow=False)


_DIR = os.O_RDONLY | os.O_DIRECTORY | os.O_NOFOLLOW | getattr(os, "O_CLOEXEC", 0)


@contextlib.contextmanager
def _folder(root: int, parts: list[str], shown: Path, create: bool = False) -> Iterator[int]:
    """A handle on the folder root/parts..., each step opened by name relative to the last
    one's handle and never through a link (O_NOFOLLOW), made where `create`: a link someone
    swaps in on the way, at any moment, is refused (ModelError), never followed out."""
    fd = os.dup(root)
    try:
        for part in parts:
            if create:
                with contextlib.suppress(FileExistsError):
                    os.mkdir(part, mode=0o777 & ~umask(), dir_fd=fd)
            try:
                step = os.open(part, _DIR, dir_fd=fd)
            except OSError as exc:
                raise ModelError("--out", f"{shown / part} is not a real folder (a link or a file: "
                                 f"{os.strerror(exc.errno)}); crashval writes only into real folders") from None
            os.close(fd)
            fd = step
            shown = shown / part
        yield fd
    finally:
        os.close(fd)


def _move_in(staging: Path, out: Path, dropped: list[str], new: list[str], replaceable: set[str]) -> None:
    """Rename the `new` files from `staging` into `out` and remove the `dropped` ones; each
    place checked before anything moves: real folders on the way, and nothing there but a
    file of `replaceable` (crashval's own), the manifest, or nothing. Every removal and
    rename acts through handles on the folders (_folder, dir_fd=), so a folder swapped for a
    link while it works cannot lead it outside `out` (issue 39: 45 of 200 files outside were
    removed by name through such a swap)."""
    for f in new:
        here = out
        for part in f.split("/")[:-1]:
            here = here / part
            if os.path.lexists(here) and not stat.S_ISDIR(os.lstat(here).st_mode):
                raise ModelError("--out", f"{here} is not a real folder (a link or a file); crashval writes only into "
                                 "real folders")
        target = out / f
        if os.path.lexists(target) and (stat.S_ISDIR(os.lstat(target).st_mode) or
                                        (f not in replaceable and f != MANIFEST)):
            raise ModelError("--out", f"{target} is not crashval's, where it would write {f}; move it aside or give "
                             "another folder (--force keeps your files, it never replaces them)")
    root = os.open(out, _DIR)
    source = os.open(staging, _DIR)
    try:
        for f in dropped:
            *parts, name = f.split("/")
            if entry_path(out, f) is None:
                continue
            with _folder(root, parts, out) as fd, contextlib.suppress(FileNotFoundError):
                if stat.S_ISREG(os.lstat(name, dir_fd=fd).st_mode):  # the final name is never followed either
                    os.unlink(name, dir_fd=fd)
        for f in new:  # the manifest last: until it is in place, the new files are not yet crashval's
            *parts, name = f.split("/")
            with _folder(source, parts, staging) as src, _folder(root, parts, out, create=True) as dst:
                os.replace(name, name, src_dir_fd=src, dst_dir_fd=dst)
    finally:
        os.close(source)
        os.close(root)


def _rescue(aside: Path, out: Path, seen: dict[str, tuple[int, int]]) -> list[str]:
    """Files in the old folder `aside` (just swapped out of `out`) that were not there when
    crashval read it, or changed since (`seen`: name -> (inode, mtime ns)): a file the user
    saved while crashval was writing. Each is renamed back into `out` where its name is free;
    returns those that could not be (the old folder is then kept)."""
    left = []
    old_fd, out_fd = os.open(aside, _DIR), os.open(out, _DIR)
    try:
        for f in sorted(files_in(aside)):
            try:
                st = os.lstat(aside / f)
            except OSError:
                continue
            if f.endswith("/") or seen.get(f) == (st.st_ino, st.st_mtime_ns) or f in (MANIFEST, MARKER):
                continue
            *parts, name = f.split("/")
            try:
                with _folder(old_fd, parts, aside) as src, _folder(out_fd, parts, out, create=True) as dst:
                    try:
                        os.lstat(name, dir_fd=dst)
                        left.append(f)  # crashval's new file has that name: both kept, the old folder too
                    except FileNotFoundError:
                        os.rename(name, name, src_dir_fd=src, dst_dir_fd=dst)
            except (OSError, ModelError):
                left.append(f)
    finally:
        os.close(old_fd)
        os.close(out_fd)
    return left


def _link(source: Path, target: Path) -> None:
    target.parent.mkdir(parents=True, exist_ok=True)
    try:
        os.link(source, target)
    except OSError:  # a file system without hard links
        shutil.copy2(source, target)


def _exchange(a: Path, b: Path) -> Path | None:
    """Swap the folders `a` and `b` atomically (Linux renameat2 RENAME_EXCHANGE); where the
    system cannot, move `b` aside and `a` into its place, which leaves a moment without `b`;
    returns that aside folder, to be removed."""
    libc = ctypes.CDLL(None, use_errno=True)
    renameat2 = getattr(libc, "renameat2", None)
    if renameat2 is not None and renameat2(-100, os.fsencode(a), -100, os.fsencode(b), 2) == 0:  # AT_FDCWD
        return None
    aside = _staging(b.parent, f"{b.name}-old")
    os.replace(b, aside / "old")
    os.rename(a, b)
    return aside
