"""Which files in an output folder are crashval's: its manifest, read as a claim and checked.

An output folder may come from anyone (a colleague's results, a baseline in a repository,
a sweep to resume), and crashval replaces or removes the files its manifest names, so an
entry counts only when it holds up:

- its name is a plain relative path inside the folder: no "..", no absolute path, no empty
  or "." part, no control character or backslash, reached through real folders only (a
  symbolic link on the way could lead out of the folder);
- the file there is a regular file (not a link, device or FIFO);
- its content is the one crashval wrote: the SHA-256 the manifest records (`sha256`) for
  the file; for an owner whose file changes after it is written (the sweep's SQLite
  database, KINDS), the magic bytes of that kind of file (or no byte yet) and no other name
  (hard link) for it, since crashval writes into it. A manifest without hashes claims
  nothing: a file's mtime is the sender's to set (a tar or zip restores any), and a user's
  older file moved in would be claimed with it (`unhashed` says so, for the message);
- the files SQLite keeps beside such a database (its -wal, -shm and -journal, COMPANIONS)
  are the database's when it holds up, checked the same way by their own magic bytes.

Anything else in the folder is a foreign file, kept unless the user passes --force (and
even then never removed). Staging folders a command is writing are crashval's by their
name and the MARKER file inside them, never by a name alone.
"""

from __future__ import annotations

import hashlib
import json
import os
import re
import stat
from pathlib import Path

MANIFEST = ".crashval-manifest.json"
MARKER = ".crashval-staging"  # inside a staging folder: crashval made it (a name alone is not proof)
STAGING = re.compile(r"^\..*\.crashval-(\d+)-")  # publish's temporary names: .NAME.crashval-PID-...
KINDS = {"sweep-db": b"SQLite format 3\x00"}  # owners of a file that changes after it is written
# SQLite's own files beside a database (sqlite.org/fileformat.html, walformat.html): the
# write-ahead log (magic 0x377f0682 or 0x377f0683), its shared-memory index (iVersion
# 3007000 in the machine's byte order, or zeros before it is set up) and the rollback
# journal. A writer killed at any moment leaves them, and the -wal holds commits the
# database file does not have yet: they are the database's, kept and moved with it.
COMPANIONS = {"sweep-db": {"-wal": (b"\x37\x7f\x06\x82", b"\x37\x7f\x06\x83"),
                           "-shm": ((3007000).to_bytes(4, "little"), (3007000).to_bytes(4, "big"), bytes(4)),
                           "-journal": (b"\xd9\xd5\x05\xf9", bytes(4))}}
MAX_MANIFEST_BYTES = 4 << 20  # tens of thousands of entries; a larger one is not crashval's
_UNSAFE = re.compile(r"[\x00-\x1f\x7f\\]")


def entry_path(out: Path, name: object) -> Path | None:
    """out/name when `name` is a plain relative path to a regular file below `out` reached
    through real folders only; None otherwise (also when there is no such file)."""
    if not isinstance(name, str) or not name or name.startswith("/") or _UNSAFE.search(name):
        return None
    parts = name.split("/")
    if any(p in ("", ".", "..") for p in parts):
        return None
    here = Path(out)
    try:
        for part in parts[:-1]:
            here = here / part
            if not stat.S_ISDIR(os.lstat(here).st_mode):
                return None
        here = here / parts[-1]
        return here if stat.S_ISREG(os.lstat(here).st_mode) else None
    except OSError:
        return None


def digest(path: Path) -> str:
    """The SHA-256 of a file's content, hex."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _regular(path: Path) -> os.stat_result | None:
    try:
        found = os.lstat(path)
    except OSError:
        return None
    return found if stat.S_ISREG(found.st_mode) else None


def _raw(out: Path) -> tuple[dict, dict | None]:
    """(files, sha256 or None when the manifest records none)."""
    path = Path(out) / MANIFEST
    found = _regular(path)
    try:
        if found is None or found.st_size > MAX_MANIFEST_BYTES:
            return {}, {}
        doc = json.loads(path.read_bytes())
        files, hashes = doc["files"], doc.get("sha256")
        if isinstance(files, dict) and (hashes is None or isinstance(hashes, dict)):
            return files, hashes
    except (OSError, ValueError, KeyError, TypeError, AttributeError, RecursionError):
        pass
    return {}, {}


def _holds(path: Path, owner: str, recorded: object, hashes: dict | None) -> bool:
    try:
        if owner in KINDS:
            return _starts(path, (KINDS[owner],))
        return hashes is not None and isinstance(recorded, str) and digest(path) == recorded
    except OSError:
        return False


def _starts(path: Path, magics: tuple[bytes, ...]) -> bool:
    """Whether the regular file `path`, of one name only, is empty (a writer killed before
    its first write) or begins with one of `magics`."""
    with open(path, "rb") as f:
        head = f.read(max(map(len, magics)))
        return os.fstat(f.fileno()).st_nlink == 1 and (not head or any(head.startswith(m) for m in magics))


def _companions(out: Path, entries: dict[str, tuple[str, str | None]]) -> dict[str, tuple[str, None]]:
    """The COMPANIONS beside `entries`' databases that hold up, as entries of their owner."""
    found = {}
    for name, (owner, _) in entries.items():
        for end, magics in COMPANIONS.get(owner, {}).items():
            path = entry_path(Path(out), name + end)
            try:
                if path is not None and _starts(path, magics):
                    found[name + end] = (owner, None)
            except OSError:
                pass
    return found


def verified(out: Path) -> dict[str, tuple[str, str | None]]:
    """The manifest's entries that hold up (the module's rules), and the COMPANIONS of its
    databases: {name: (owner, sha256, or None for a KINDS owner and its companions)}. A
    missing or unreadable manifest, or one without hashes, holds none."""
    files, hashes = _raw(out)
    entries: dict[str, tuple[str, str | None]] = {}
    for name, owner in files.items():
        path = entry_path(Path(out), name)
        if path is not None and isinstance(owner, str) and _holds(path, owner, (hashes or {}).get(name), hashes):
            recorded = None if owner in KINDS else hashes[name]
            entries[name] = (owner, recorded)
    return {**entries, **_companions(Path(out), entries)}


def unhashed(out: Path) -> bool:
    """Whether `out`'s manifest names files but records no hashes (crashval before it did,
    or anyone): none of them counts as crashval's."""
    files, hashes = _raw(out)
    return bool(files) and hashes is None


def manifest(out: Path) -> dict[str, str]:
    """{name: owner} of the entries that hold up."""
    return {name: owner for name, (owner, _) in verified(out).items()}


def document(entries: dict[str, tuple[str, str | None]]) -> str:
    """The manifest's text for {name: (owner, sha256 or None)}; a database's COMPANIONS are
    left out, found beside it at each reading (SQLite makes and removes them)."""
    names = sorted(n for n, (owner, _) in entries.items() if not any(
        n.endswith(end) and entries.get(n[:-len(end)], ("",))[0] == owner for end in COMPANIONS.get(owner, {})))
    doc = {"files": {n: entries[n][0] for n in names},
           "sha256": {n: entries[n][1] for n in names if entries[n][1] is not None}}
    return json.dumps(doc, indent=1) + "\n"


def is_staging(path: Path) -> bool:
    """Whether `path` is a staging folder a crashval command made: its name and its MARKER."""
    try:
        return (STAGING.match(path.name) is not None and stat.S_ISDIR(os.lstat(path).st_mode)
                and stat.S_ISREG(os.lstat(path / MARKER).st_mode))
    except OSError:
        return False


def files_in(folder: Path) -> set[str]:
    """Every file below `folder` (links included, not followed) and every empty folder
    ("NAME/"), as paths relative to it, less crashval's staging folders."""
    found: set[str] = set()
    stack = [Path(folder)]
    while stack:  # os.walk recursed in Python 3.11: 1100 nested folders were a RecursionError
        root = stack.pop()
        dirs, names = [], []
        try:
            with os.scandir(root) as entries:
                for entry in entries:
                    (dirs if entry.is_dir(follow_symlinks=False) else names).append(entry.name)
        except OSError:  # unreadable, or gone meanwhile: as os.walk, nothing to list there
            continue
        dirs = [d for d in dirs if not is_staging(root / d)]
        base = root.relative_to(folder)
        found.update((base / n).as_posix() for n in names)
        if not dirs and not names and base != Path("."):
            found.add(base.as_posix() + "/")  # a user's empty folder is theirs too
        stack.extend(root / d for d in dirs)
    return found


def foreign(out: Path, entries: dict[str, tuple[str, str | None]] | None = None) -> str | None:
    """A file in the folder `out` that is not crashval's (None if there is none); `entries`,
    out's verified() if the caller has it already (each check reads every file)."""
    if not Path(out).is_dir():
        return None
    ours = set(verified(out) if entries is None else entries)
    ours |= {name for name in (MANIFEST, MARKER) if _regular(Path(out) / name)}
    return next((f for f in sorted(files_in(Path(out))) if f not in ours), None)
