"""Reading files that someone else made: checked before they are read.

A scenario, a tolerances or engines file, a crash test, a run folder or a baseline may come
from anyone. Each is opened without blocking (a FIFO), refused unless it is a regular file,
refused over its size limit before a byte is read, and read to at most that limit. An
archive (.npz, .tar.xz) is refused by what its directory and member headers declare,
before anything is inflated. Every refusal is a ModelError naming the field, so a command
exits 2 with one line.
"""

from __future__ import annotations

import bz2
import gzip
import io
import lzma
import math
import os
import stat
import struct
import tarfile
import zipfile
import zlib
from collections.abc import Callable
from pathlib import Path
from typing import BinaryIO

from numpy.lib import format as npy

from .model import ModelError

MB = 1 << 20

# Limits, one a kind of file; each far above what crashval itself writes or ships and far
# below what would exhaust a machine's memory once parsed (TOML, JSON and CSV parse to
# several times their size). The scenario file's is scenario.MAX_SCENARIO_BYTES.

# results.json: the seed's, every engine and every claim, is 47 KB; 300 times that.
MAX_RESULTS_BYTES = 16 * MB
# trajectories.npz, all its arrays: the seed's six runs are 17 MB, and one run at the model's
# cap (model.MAX_CELLS samples x masses: x, v and a) 1.2 GB. What `crashval report` holds in
# memory at once: a file declaring more (several runs at the cap) is refused, not tried.
MAX_TRAJECTORIES_BYTES = 2_000_000_000
# Members of an .npz: a run is up to eight arrays, so 1250 runs; a run folder has a dozen.
MAX_NPZ_MEMBERS = 10_000
# An .npy header is a short dict literal; numpy refuses one over 10000 characters itself
# (max_header_size), after reading it: here before.
MAX_NPY_HEADER_BYTES = 10_000
# baseline.json: the seed's six runs' settings and metrics are 8 KB; 500 times that.
MAX_BASELINE_BYTES = 4 * MB
# A baseline's histories/<run>.csv, 10 kHz: the seed's 0.15 s are 95 KB; 8 MB is 12 s, 80 crashes'
# worth (64 MB took 20 s and 1.9 GB to parse).
MAX_HISTORY_BYTES = 8 * MB
# --tolerances and --engines-file: a line per metric or program, a few KB.
MAX_TOLERANCES_BYTES = 1 * MB
MAX_ENGINES_BYTES = 1 * MB
# A CSV pulse: 16 MB is 800,000 rows, 80 s at 10 kHz (a crash pulse is 0.15 s).
MAX_PULSE_BYTES = 16 * MB
# An NHTSA test, a folder or a .tar.xz of one: test 10146 is an EV5 and 185 channels, 12.9 MB,
# the largest file 86 KB. Per file 200 times that; in all 20 times the test; files 22 times.
MAX_TEST_FILE_BYTES = 16 * MB
MAX_TEST_BYTES = 256 * MB
MAX_TEST_FILES = 4096
# A tar header of its own (a pax record set, a GNU long name) is some hundred bytes.
MAX_TAR_HEADER_BYTES = 64 << 10
# The xz decoder's memory, its window above all, which liblzma allocates as the stream's
# header says: the shipped test (xz -9) needs 65 MiB, the most any xz preset does; twice that.
MAX_XZ_MEMORY = 128 * MB

_KINDS = ((stat.S_ISDIR, "a folder"), (stat.S_ISFIFO, "a FIFO"), (stat.S_ISCHR, "a character device"),
          (stat.S_ISBLK, "a block device"), (stat.S_ISSOCK, "a socket"))
_CHUNK = 1 * MB


class Unreadable(ModelError):
    """A file refused before or while it was read: "PATH is REASON" (its kind, its size)
    or "PATH: REASON" (the system's strerror, with `errno`). `reason` is the message less
    the path, for a caller that names the path itself; errno.ENOENT says it is missing."""

    def __init__(self, field: str, path: str | Path, reason: str, errno: int | None = None):
        self.path, self.reason, self.errno = str(path), reason, errno
        super().__init__(field, f"{path}: {reason}" if errno is not None else f"{path} is {reason}")


def kind(mode: int) -> str | None:
    """What a file that is not a regular one is ("a FIFO", "a character device", ...), by
    its st_mode; None for a regular file."""
    if stat.S_ISREG(mode):
        return None
    return next((name for test, name in _KINDS if test(mode)), "a special file")


def _refuse_kind(path, field: str, mode: int) -> None:
    found = kind(mode)
    if found is not None:
        raise Unreadable(field, path, f"{found}; give a regular file")


def _refuse_size(path, field: str, size: int, limit: int, what: str) -> None:
    if size > limit:
        raise Unreadable(field, path, f"{size} bytes; {what} may have up to {limit} bytes")


def open_file(path: str | Path, field: str, limit: int, what: str = "this file") -> BinaryIO:
    """The regular file at `path`, open for reading in binary, at most `limit` bytes long
    (`what` names it in the refusal). Its kind is checked before it is opened (opening a
    device can act: a tape rewinds) and again on the descriptor, which is opened
    non-blocking (a FIFO cannot hold the command) and never as a controlling terminal."""
    try:
        mode = os.stat(path).st_mode
    except OSError as exc:
        raise Unreadable(field, path, exc.strerror or str(exc), exc.errno) from None
    except ValueError:  # a NUL in the name, which no system call takes
        raise Unreadable(field, repr(str(path)), "not a file name (it holds a NUL)") from None
    _refuse_kind(path, field, mode)
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | os.O_NOCTTY)
    except OSError as exc:
        raise Unreadable(field, path, exc.strerror or str(exc), exc.errno) from None
    try:
        info = os.fstat(fd)
        _refuse_kind(path, field, info.st_mode)  # what was opened, if the name changed in between
        _refuse_size(path, field, info.st_size, limit, what)
        return os.fdopen(fd, "rb")
    except BaseException:
        os.close(fd)
        raise


def read_bytes(path: str | Path, field: str, limit: int, what: str = "this file") -> bytes:
    """The bytes of the regular file at `path`, refused (Unreadable, a ModelError) for any
    other kind, over `limit` bytes, or unreadable. One byte more than its size is asked
    for, so a file still growing past the limit is refused too."""
    with open_file(path, field, limit, what) as f:
        size = os.fstat(f.fileno()).st_size
        parts, got, ask = [], 0, size + 1
        try:
            while got <= limit:
                part = f.read(min(ask, limit + 1 - got))
                if not part:
                    break
                parts.append(part)
                got, ask = got + len(part), _CHUNK
        except OSError as exc:
            raise Unreadable(field, path, exc.strerror or str(exc), exc.errno) from None
    _refuse_size(path, field, got, limit, what)
    return b"".join(parts)


def read_text(path: str | Path, field: str, limit: int, what: str = "this file", encoding: str = "utf-8") -> str:
    """read_bytes, decoded; text that is not `encoding` is refused too."""
    data = read_bytes(path, field, limit, what)
    try:
        return data.decode(encoding)
    except UnicodeDecodeError as exc:
        raise Unreadable(field, path, f"not {encoding} text ({exc.reason} at byte {exc.start})") from None


def check_npz(file: BinaryIO, field: str, limit: int, name: str = "the .npz") -> None:
    """Refuse (ModelError) an .npz whose arrays would not fit `limit` bytes, from what it
    declares alone: its directory's size and member count, each member's uncompressed
    size, each .npy header's shape x itemsize (which must be the member's size, less the
    header), and an object dtype (np.load would unpickle). `file` is open and seekable;
    only the directory and the headers are read. A malformed zip is refused naming
    zipfile.BadZipFile, as np.load would raise it."""
    try:
        entries, directory = _zip_directory(file)
        # zipfile parses the whole directory into objects before any member can be looked
        # at; an entry is 46 bytes, its name and its zip64 extra: numpy's fit 1 KB many times
        if entries > MAX_NPZ_MEMBERS or directory > MAX_NPZ_MEMBERS * 1024:
            raise ModelError(field, f"{name} declares {entries} members in a {directory}-byte directory; "
                                    f"an .npz crashval reads has up to {MAX_NPZ_MEMBERS}")
        file.seek(0)
        with zipfile.ZipFile(file) as archive:
            members = archive.infolist()
            total = sum(m.file_size for m in members)
            if len(members) > MAX_NPZ_MEMBERS or total > limit:
                raise ModelError(field, f"{name}: its members declare {total} bytes ({len(members)} of them); it may "
                                        f"hold up to {limit} bytes, in up to {MAX_NPZ_MEMBERS} members")
            for member in members:
                with archive.open(member) as stream:
                    _check_npy(stream, member, field, limit, name)
    except ModelError:
        raise
    except (zipfile.BadZipFile, zipfile.LargeZipFile, NotImplementedError, RuntimeError, zlib.error, EOFError,
            OSError, ValueError, struct.error) as exc:  # RuntimeError: an encrypted member
        raise ModelError(field, f"{name} is not a readable .npz ({type(exc).__name__}: {exc})") from None


def _zip_directory(file: BinaryIO) -> tuple[int, int]:
    """(entries, directory bytes) as a zip's end record declares them (zip64's if it has
    one): read from the last 64 KB, before zipfile reads that many bytes of directory."""
    size = file.seek(0, os.SEEK_END)
    tail_size = min(size, 22 + 0xFFFF)  # the end record and the longest comment it may carry
    file.seek(size - tail_size)
    tail = file.read(tail_size)
    at = tail.rfind(b"PK\x05\x06")
    if at < 0 or len(tail) - at < 22:
        raise zipfile.BadZipFile("File is not a zip file")
    _, _, _, _, entries, directory, offset, _ = struct.unpack("<4s4H2LH", tail[at:at + 22])
    if entries == 0xFFFF or 0xFFFFFFFF in (directory, offset):  # the zip64 record holds them
        end = size - tail_size + at
        if end < 76:
            raise zipfile.BadZipFile("a zip64 end record without its locator")
        file.seek(end - 76)
        record, locator = file.read(56), file.read(20)
        if locator[:4] != b"PK\x06\x07" or record[:4] != b"PK\x06\x06":
            raise zipfile.BadZipFile("a zip64 end record without its locator")
        entries, directory = struct.unpack("<2Q", record[32:48])
    return entries, directory


def _check_npy(stream, member: zipfile.ZipInfo, field: str, limit: int, where: str) -> None:
    """One member's .npy header, read with its length checked first: numpy's own readers
    would read a declared 4 GB "header" before looking at it."""
    what = f"{where}: member {member.filename}"
    version = npy.read_magic(stream)
    if version not in ((1, 0), (2, 0)):
        raise ModelError(field, f"{what}: .npy format {version[0]}.{version[1]}; crashval writes 1.0 (or 2.0)")
    length_format = "<H" if version == (1, 0) else "<I"
    length_bytes = stream.read(struct.calcsize(length_format))
    if len(length_bytes) != struct.calcsize(length_format):
        raise ModelError(field, f"{what}: truncated .npy header")
    (length,) = struct.unpack(length_format, length_bytes)
    if length > MAX_NPY_HEADER_BYTES:
        raise ModelError(field, f"{what}: a {length}-byte .npy header; up to {MAX_NPY_HEADER_BYTES}")
    header = io.BytesIO(length_bytes + stream.read(length))
    read_header = npy.read_array_header_1_0 if version == (1, 0) else npy.read_array_header_2_0
    shape, _, dtype = read_header(header, max_header_size=MAX_NPY_HEADER_BYTES)
    if dtype.hasobject:
        raise ModelError(field, f"{what}: dtype {dtype} holds Python objects (unpickled on reading); "
                                "crashval writes numbers")
    if dtype.kind not in "fiubU":  # what crashval writes: real numbers, flags, the runs' text (meta)
        raise ModelError(field, f"{what}: dtype {dtype}; crashval writes real numbers")
    if any(n < 0 for n in shape):
        raise ModelError(field, f"{what}: shape {shape}")
    declared = math.prod(shape) * dtype.itemsize
    if declared > limit:
        raise ModelError(field, f"{what} declares shape {shape} of {dtype}, {declared} bytes; up to {limit}")
    header_size = npy.MAGIC_LEN + len(length_bytes) + length
    if header_size + declared != member.file_size:
        raise ModelError(field, f"{what} declares {declared} bytes of {dtype} after a {header_size}-byte header, "
                                f"but the member is {member.file_size} bytes")


def read_tar(path: str | Path, field: str, wanted: Callable[[str], bool], member_limit: int = MAX_TEST_FILE_BYTES,
             total_limit: int = MAX_TEST_BYTES, count_limit: int = MAX_TEST_FILES) -> dict[str, bytes]:
    """The members of the tar archive at `path` (plain, .gz or .xz) whose names `wanted`
    takes, name -> bytes, read as one stream into memory (nothing is written to disk).
    Every member is checked by its header before its data is read or skipped: a regular
    file (a folder entry is passed over; a link, device or FIFO is refused), a relative
    name without "..", at most `member_limit` bytes, at most `total_limit` in all, at
    most `count_limit` members. The first one over stops the reading there; the
    decompressed stream is cut at what the limits allow, its headers included."""
    name = str(path)
    # Besides the data: each member's header, its pax records or long name and its padding
    # (a few blocks), the end blocks, and the record tarfile reads ahead.
    headers = (count_limit + 2) * 8 * tarfile.BLOCKSIZE + tarfile.RECORDSIZE
    with open_file(path, field, total_limit + headers, "an archive") as raw:
        try:
            magic = raw.read(6)
            raw.seek(0)
            if magic.startswith(b"\xfd7zXZ\x00"):
                stream = _Xz(raw)
            elif magic.startswith(b"\x1f\x8b"):
                stream = gzip.GzipFile(fileobj=raw)
            elif magic.startswith(b"BZh"):
                stream = bz2.BZ2File(raw)
            else:
                stream = raw
            bounded = _Bounded(stream, total_limit + headers, field, name)
            files, count, total = {}, 0, 0
            with tarfile.open(fileobj=bounded, mode="r|", tarinfo=_Member) as archive:
                for member in archive:
                    count += 1
                    total += member.size
                    _check_member(member, field, name, count, total, member_limit, total_limit, count_limit)
                    if member.isreg() and wanted(member.name):
                        files[member.name] = archive.extractfile(member).read()
            return files
        except _TooLarge as exc:
            raise ModelError(field, f"{name}: {exc}") from None
        except RecursionError:  # tarfile reads a run of pax headers by recursion
            raise ModelError(field, f"{name}: extended headers nested too deep") from None
        except (tarfile.TarError, EOFError, OSError, lzma.LZMAError, zlib.error) as exc:
            raise ModelError(field, f"{name} is not a readable archive ({exc})") from None


def _check_member(member: tarfile.TarInfo, field: str, name: str, count: int, total: int, member_limit: int,
                  total_limit: int, count_limit: int) -> None:
    what = f"{name}: member {member.name!r}"
    if count > count_limit:
        raise ModelError(field, f"{name}: more than {count_limit} members")
    if member.isdir():
        return
    if not member.isreg() or member.issparse():
        kind = {tarfile.SYMTYPE: "a symbolic link", tarfile.LNKTYPE: "a hard link", tarfile.CHRTYPE: "a device",
                tarfile.BLKTYPE: "a device", tarfile.FIFOTYPE: "a FIFO", tarfile.GNUTYPE_SPARSE: "a sparse file"}
        raise ModelError(field, f"{what} is {kind.get(member.type, f'of type {member.type!r}')}; "
                                "an archive crashval reads holds regular files")
    if member.name.startswith("/") or ".." in Path(member.name).parts:
        raise ModelError(field, f"{what}: a name outside the archive's folder")
    if member.size > member_limit:
        raise ModelError(field, f"{what} declares {member.size} bytes; a member may have up to {member_limit}")
    if total > total_limit:
        raise ModelError(field, f"{name}: its members declare more than {total_limit} bytes in all")


class _TooLarge(Exception):
    """Not a tarfile.HeaderError: tarfile would turn that into "invalid header"."""


class _Member(tarfile.TarInfo):
    """A tar header whose own records (pax, GNU long names) are refused over
    MAX_TAR_HEADER_BYTES before tarfile reads them whole into memory."""

    _OWN = (tarfile.XHDTYPE, tarfile.XGLTYPE, tarfile.SOLARIS_XHDTYPE, tarfile.GNUTYPE_LONGNAME,
            tarfile.GNUTYPE_LONGLINK)

    def _proc_member(self, tarfile_):
        # tarfile's one dispatch on a header's type, before it reads what the header declares
        if self.type in self._OWN and self.size > MAX_TAR_HEADER_BYTES:
            raise _TooLarge(f"a header record of {self.size} bytes at member {self.name!r}; "
                            f"up to {MAX_TAR_HEADER_BYTES}")
        return super()._proc_member(tarfile_)


class _Xz(io.RawIOBase):
    """An xz stream decompressed as it is read, never more out than asked for, within
    MAX_XZ_MEMORY (lzma.LZMAFile takes no memory limit). Whatever follows the first
    stream's end is not read: a tar archive has ended before it."""

    def __init__(self, raw: BinaryIO):
        self._raw, self._xz = raw, lzma.LZMADecompressor(lzma.FORMAT_XZ, memlimit=MAX_XZ_MEMORY)

    def readable(self) -> bool:
        return True

    def readinto(self, buffer) -> int:
        while not self._xz.eof:
            data = b""
            if self._xz.needs_input:
                data = self._raw.read(_CHUNK)
                if not data:
                    raise EOFError("the xz stream ends before its end marker")
            out = self._xz.decompress(data, len(buffer))
            if out:
                buffer[:len(out)] = out
                return len(out)
        return 0


class _Bounded:
    """A stream cut at `budget` bytes: what tarfile asks of it is never more than is left."""

    def __init__(self, stream, budget: int, field: str, name: str):
        self._stream, self._left, self._field, self._name = stream, budget, field, name

    def read(self, size: int = -1) -> bytes:
        if size < 0 or size > self._left + 1:
            size = self._left + 1
        data = self._stream.read(size)
        self._left -= len(data)
        if self._left < 0:
            raise ModelError(self._field, f"{self._name}: decompresses past what its members may hold")
        return data

    def close(self) -> None:
        self._stream.close()


__all__ = ["MAX_BASELINE_BYTES", "MAX_ENGINES_BYTES", "MAX_HISTORY_BYTES", "MAX_NPY_HEADER_BYTES", "MAX_NPZ_MEMBERS",
           "MAX_PULSE_BYTES", "MAX_RESULTS_BYTES", "MAX_TAR_HEADER_BYTES", "MAX_TEST_BYTES", "MAX_TEST_FILES",
           "MAX_TEST_FILE_BYTES", "MAX_TOLERANCES_BYTES", "MAX_TRAJECTORIES_BYTES", "MAX_XZ_MEMORY", "Unreadable",
           "check_npz", "kind", "open_file", "read_bytes", "read_tar", "read_text"]
