"""Where outputs go and whose they are: safe names, the checks on --out and other output
paths, and the manifest by which crashval knows its own files (publish.py writes them)."""

from __future__ import annotations

import json
import os
import re
import tempfile
from pathlib import Path

from crashval.reference import ModelError

REPORTS = Path("reports")  # every command's default output root


def safe_name(name: str) -> str:
    """`name` as one folder or file name that stays where it is put: path separators, NUL
    and control characters become "_", and an empty name, "." or ".." becomes "unnamed"."""
    cleaned = re.sub(r"[\x00-\x1f\x7f/\\]", "_", name)[:120]
    return "unnamed" if cleaned in ("", ".", "..") else cleaned


def output_folder(given: str | Path | None, default: Path, option: str = "--out") -> Path:
    """The folder a command writes into: --out (or `option`) as `given`, or `default` when
    not given; ModelError naming the option for an empty one, one that exists and is no
    folder, or one that cannot be made or written."""
    if given == "":
        raise ModelError(option, "give a folder name (leave the option out for the default)")
    out = Path(given) if given else default
    if out.exists() and not out.is_dir():
        raise ModelError(option, f"{out} exists and is not a folder")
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


def output_file(given: str | Path | None, option: str) -> Path | None:
    """The file an option such as --junit names (None when not given); ModelError naming
    `option` for an empty name, a folder, or a missing or unwritable folder to hold it."""
    if given is None:
        return None
    path = Path(given)
    where = path.absolute().parent
    if given == "" or path.is_dir():
        raise ModelError(option, f"{given!r} is a folder; give a file name")
    if not where.is_dir() or not os.access(where, os.W_OK | os.X_OK):
        raise ModelError(option, f"{path}: the folder {where} does not exist or is not writable")
    return path


def default_out(name: str, prefix: str = "", suffix: str = "", under: Path = REPORTS) -> Path:
    """The default output of a scenario named `name`: reports/<prefix><safe name><suffix>."""
    return under / f"{prefix}{safe_name(name)}{suffix}"


# An output folder's manifest: {path relative to the folder: the part of crashval that wrote
# it}. A folder whose every file is in its manifest is crashval's to replace.
MANIFEST = ".crashval-manifest.json"
STAGING = re.compile(r"^\..*\.crashval-(\d+)-")  # publish's temporary names


def manifest(out: Path) -> dict[str, str]:
    try:
        doc = json.loads((Path(out) / MANIFEST).read_text())
        return {str(k): str(v) for k, v in doc["files"].items()}
    except (OSError, ValueError, KeyError, TypeError, AttributeError):
        return {}


def files_in(folder: Path) -> set[str]:
    """Every file below `folder`, as paths relative to it."""
    return {p.relative_to(folder).as_posix() for p in folder.rglob("*") if p.is_file() or p.is_symlink()}


def foreign(out: Path) -> str | None:
    """A file in the folder `out` that crashval did not write (None if there is none)."""
    if not Path(out).is_dir():
        return None
    ours = set(manifest(out)) | {MANIFEST}
    return next((f for f in sorted(files_in(Path(out))) if f not in ours
                 and not any(STAGING.match(part) for part in f.split("/"))), None)


def check_out(out: Path, force: bool = False, option: str = "--out") -> str | None:
    """ModelError naming `option` if `out` holds a file crashval did not write, unless
    `force`; else that file (None if there is none)."""
    theirs = foreign(out)
    if theirs and not force:
        raise ModelError(option, f"{out} holds files crashval did not write ({theirs}, ...); give a new or empty "
                         "folder, or --force to replace only crashval's own files there")
    return theirs


