"""Writing outputs whole or not at all: a run that fails half-way leaves nothing half-written."""

from __future__ import annotations

import os
import re
import shutil
import tempfile
from collections.abc import Callable
from pathlib import Path

from crashval.reference import ModelError

REPORTS = Path("reports")  # every command's default output root


def safe_name(name: str) -> str:
    """`name` as one folder or file name that stays where it is put: path separators, NUL
    and control characters become "_", and an empty name, "." or ".." becomes "unnamed"."""
    cleaned = re.sub(r"[\x00-\x1f\x7f/\\]", "_", name)[:120]
    return "unnamed" if cleaned in ("", ".", "..") else cleaned


def output_folder(given: str | Path | None, default: Path) -> Path:
    """The folder a command writes into: --out as `given`, or `default` when not given;
    ModelError naming --out for an empty one or one that exists and is no folder."""
    if given == "":
        raise ModelError("--out", "give a folder name (leave the option out for the default)")
    out = Path(given) if given else default
    if out.exists() and not out.is_dir():
        raise ModelError("--out", f"{out} exists and is not a folder")
    existing = next(p for p in [out, *out.absolute().parents] if p.exists())  # what would hold it
    if not existing.is_dir():
        raise ModelError("--out", f"{out} would be below {existing}, which is a file")
    if not os.access(existing, os.W_OK | os.X_OK):
        raise ModelError("--out", f"{out}: {existing} is not writable")
    return out


def default_out(name: str, prefix: str = "", suffix: str = "", under: Path = REPORTS) -> Path:
    """The default output of a scenario named `name`: reports/<prefix><safe name><suffix>."""
    return under / f"{prefix}{safe_name(name)}{suffix}"


def umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def _staged(path: Path, write: Callable[[object], object], mode: str) -> str:
    """A temporary file beside `path` holding what `write(f)` wrote, readable as reports
    are (mkstemp makes 0600); removed again if writing fails."""
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.")
    try:
        with os.fdopen(fd, mode) as f:
            write(f)
        os.chmod(tmp, 0o666 & ~umask())
    except BaseException:
        os.unlink(tmp)
        raise
    return tmp


def write_atomically(folder: Path, files: dict[str, str]) -> None:
    """Write every file or none: each goes to a temporary name first, then is renamed."""
    folder.mkdir(parents=True, exist_ok=True)
    staged = []
    try:
        for name, text in files.items():
            staged.append((_staged(folder / name, lambda f, text=text: f.write(text), "w"), folder / name))
        for tmp, final in staged:
            os.replace(tmp, final)
    finally:
        for tmp, _ in staged:
            if os.path.exists(tmp):
                os.unlink(tmp)


def replace_file(path: Path, fill: Callable[[object], object]) -> None:
    """Write a binary file whole or not at all: `fill(f)` writes into a temporary file
    beside `path`, which is then renamed into place."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = _staged(path, fill, "wb")
    try:
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def replace_folder(out: Path, fill: Callable[[Path], object]) -> None:
    """Build a folder with `fill(staging)` beside `out`, then put it in out's place: `out`
    is either the old folder or the whole new one, never a mix. Only for an `out` that
    holds nothing but what an earlier `fill` wrote (see replace_files)."""
    out = out.resolve()
    out.parent.mkdir(parents=True, exist_ok=True)  # the staging folder must be on out's file system
    staging = Path(tempfile.mkdtemp(dir=out.parent, prefix=f".{out.name}."))
    try:
        fill(staging)
        os.chmod(staging, 0o777 & ~umask())  # mkdtemp makes 0700; a baseline is for sharing
        if out.exists():
            shutil.rmtree(out)
        os.replace(staging, out)
    finally:
        shutil.rmtree(staging, ignore_errors=True)


def replace_files(out: Path, old: list[Path], fill: Callable[[Path], object]) -> None:
    """Write what `fill(staging)` writes into the existing folder `out`, file by file (each
    renamed into place), after removing the files in `old` (the previous output's own) that
    the new output does not have. Nothing else in `out` is touched."""
    staging = Path(tempfile.mkdtemp(dir=out, prefix=".crashval."))
    try:
        fill(staging)
        new = [p for p in staging.rglob("*") if p.is_file()]
        keep = {out / p.relative_to(staging) for p in new}
        for path in old:
            if path not in keep and path.is_file():
                path.unlink()
        for path in new:
            final = out / path.relative_to(staging)
            final.parent.mkdir(parents=True, exist_ok=True)
            os.chmod(path, 0o666 & ~umask())
            os.replace(path, final)
    finally:
        shutil.rmtree(staging, ignore_errors=True)
