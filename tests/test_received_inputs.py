"""Files from others (README): every file crashval reads is held to its kind and size before
it is read. A FIFO, a device or a folder where a file is expected is one line and exit 2,
never a hang; a file over its limit, and an archive whose headers declare more than its
limit (an .npz, a .tar.xz), is refused in under a second without allocating what it declares."""

import contextlib
import io
import lzma
import os
import shutil
import struct
import tarfile
import threading
import time
import tracemalloc
import warnings
import zipfile

import numpy as np
import pytest
from conftest import ONE_MASS, ROOT
from numpy.lib import format as npy

import crashval.cli_commands  # noqa: F401  (imported here, not inside the first timed command)
from crashval.cli import main
from crashval.comparisons.validation import testdata
from crashval.comparisons.verify.results import Results
from crashval.reference import ModelError, reading
from crashval.reference.scenario import MAX_SCENARIO_BYTES

SEED_BASELINE = ROOT / "reports" / "baselines" / "seed"
KINDS = {"fifo": "a FIFO; give a regular file", "zero": "a character device; give a regular file",
         "folder": "a folder; give a regular file"}
PEAK = 4e6  # bytes traced during a refusal: its messages and paths, nothing of what a bomb declares
# lzma.compress's default preset (6, as the xz tool's) has an 8 MiB window, which liblzma
# allocates to decode any stream made with it, whatever the stream holds.
XZ_WINDOW = 8 << 20


@pytest.fixture(scope="module")
def run_folder(tmp_path_factory):
    """A finished one-mass `crashval run` on the reference alone (about 5 s)."""
    where = tmp_path_factory.mktemp("run")
    (where / "one.toml").write_text(ONE_MASS)
    assert main(["run", str(where / "one.toml"), "--engines", "reference", "--out", str(where / "out")]) == 0
    return where / "out"


def _make(kind: str, path) -> None:
    """At `path`: a FIFO, /dev/zero (a link to it) or a folder."""
    if kind == "fifo":
        os.mkfifo(path)
    elif kind == "zero":
        os.symlink("/dev/zero", path)
    else:
        os.mkdir(path)


def _one_line(capsys, argv: list[str], words: str, unblock=None) -> str:
    """`crashval argv` in a thread, given 5 s: exit 2, one line on stderr holding `words`,
    nothing on stdout. `unblock`, a FIFO, is opened for writing if the command hangs on it,
    so a failing test ends rather than hanging the suite."""
    capsys.readouterr()
    result = {}
    thread = threading.Thread(target=lambda: result.setdefault("code", main(argv)), daemon=True)
    thread.start()
    thread.join(5)
    if thread.is_alive() and unblock is not None:
        with contextlib.suppress(OSError):
            os.close(os.open(unblock, os.O_WRONLY | os.O_NONBLOCK))
        thread.join(5)
    assert not thread.is_alive(), f"crashval {' '.join(argv)} hangs"
    out, err = capsys.readouterr()
    assert result["code"] == 2 and err.startswith("crashval: error: ") and err.count("\n") == 1, (result, err)
    assert words in err and out == "", err
    return err


def _bounded(capsys, argv: list[str], words: str, peak: float = PEAK) -> str:
    """`crashval argv` is refused (exit 2, one line holding `words`) in under 1 s, tracing
    less than `peak` bytes. Run once untimed first: the first call of a command imports
    its modules, which is not the refusal's cost."""
    main(argv)
    capsys.readouterr()
    tracemalloc.start()
    start = time.perf_counter()
    try:
        code = main(argv)
        seconds, (_, traced) = time.perf_counter() - start, tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    out, err = capsys.readouterr()
    assert code == 2 and err.startswith("crashval: error: ") and err.count("\n") == 1, (code, err)
    assert words in err and out == "", err
    assert seconds < 1.0 and traced < peak, (seconds, traced)
    return err


# --- a FIFO, /dev/zero and a folder as each file crashval reads ------------------------------

def _argv(what: str, tmp_path, run_folder) -> tuple[list[str], object]:
    """The command reading `what` from a path to be made special, and that path."""
    out = str(tmp_path / "o")
    if what == "scenario":
        return ["run", str(tmp_path / "s.toml"), "--engines", "reference", "--out", out], tmp_path / "s.toml"
    if what == "--tolerances":
        return ["check", str(SEED_BASELINE), "--tolerances", str(tmp_path / "t.toml"), "--out", out], tmp_path / "t.toml"
    if what == "--engines-file":
        return ["run", "--preset", "seed", "--engines-file", str(tmp_path / "e.toml"), "--out", out], tmp_path / "e.toml"
    if what == "test CSV":
        return (["validate", str(tmp_path / "p.csv"), "--preset", "kamal-like", "--mass-kg", "1719", "--speed-kmh", "57",
                 "--out", out], tmp_path / "p.csv")
    if what == "test archive":
        return ["validate", str(tmp_path / "t.tar.xz"), "--preset", "kamal-like", "--out", out], tmp_path / "t.tar.xz"
    if what == "test folder's channel":
        (tmp_path / "test").mkdir()
        return ["validate", str(tmp_path / "test"), "--preset", "kamal-like", "--out", out], tmp_path / "test" / "v1.001"
    if what in ("baseline.json", "history CSV"):
        shutil.copytree(SEED_BASELINE, tmp_path / "b")
        path = tmp_path / "b" / ("baseline.json" if what == "baseline.json" else "histories/reference.csv")
        path.unlink()
        return ["check", str(tmp_path / "b"), "--out", out], path
    shutil.copytree(run_folder, tmp_path / "r", ignore=shutil.ignore_patterns("*.png", "index.html"))
    (tmp_path / "r" / what).unlink()
    return ["report", str(tmp_path / "r")], tmp_path / "r" / what


READERS = ["scenario", "--tolerances", "--engines-file", "test CSV", "test archive", "test folder's channel",
           "baseline.json", "history CSV", "results.json", "trajectories.npz"]


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("what", READERS)
def test_a_special_file_is_one_line_before_any_read(capsys, tmp_path, run_folder, what, kind):
    argv, path = _argv(what, tmp_path, run_folder)
    _make(kind, path)
    # a folder is what a test is too, whatever its name: read as one, it holds no EV5
    words = "expected one EV5 file, found 0" if (what, kind) == ("test archive", "folder") else KINDS[kind]
    _one_line(capsys, argv, words, unblock=path if kind == "fifo" else None)
    assert not (tmp_path / "o").exists()


def test_dev_zero_itself_is_one_line(capsys, tmp_path):
    out = ["--out", str(tmp_path / "o")]
    _one_line(capsys, ["run", "/dev/zero", *out], "/dev/zero: a character device; give a regular file")
    _one_line(capsys, ["check", str(SEED_BASELINE), "--tolerances", "/dev/zero", *out], "--tolerances: cannot read")
    _one_line(capsys, ["run", "--preset", "seed", "--engines-file", "/dev/zero", *out], "--engines-file: /dev/zero is")
    _one_line(capsys, ["validate", "/dev/zero", "--preset", "kamal-like", *out], "TEST")


# --- over a limit: refused by size, before a byte is read -----------------------------------

@pytest.mark.parametrize("what, limit, words", [
    ("scenario", MAX_SCENARIO_BYTES, "a scenario file may have up to"),
    ("--tolerances", reading.MAX_TOLERANCES_BYTES, "a tolerances file may have up to"),
    ("--engines-file", reading.MAX_ENGINES_BYTES, "an engines file may have up to"),
    ("test CSV", reading.MAX_PULSE_BYTES, "a CSV pulse may have up to"),
    ("test folder's channel", reading.MAX_TEST_FILE_BYTES, "a test's file may have up to"),
    ("baseline.json", reading.MAX_BASELINE_BYTES, "baseline.json may have up to"),
    ("history CSV", reading.MAX_HISTORY_BYTES, "a history file may have up to"),
    ("results.json", reading.MAX_RESULTS_BYTES, "results.json may have up to"),
])
def test_a_file_over_its_limit_is_refused_unread(capsys, tmp_path, run_folder, what, limit, words):
    """Sparse files one byte over each limit: nothing on disk, and nothing read."""
    argv, path = _argv(what, tmp_path, run_folder)
    with open(path, "wb") as f:
        f.truncate(limit + 1)
    # check reads the shipped baseline's histories (1 MB of CSV) before its --tolerances
    err = _bounded(capsys, argv, words, peak=PEAK if what != "--tolerances" else 40e6)
    assert f"{limit + 1} bytes" in err and str(limit) in err


def test_read_bytes_reads_to_the_limit_and_no_further(tmp_path):
    path = tmp_path / "f"
    path.write_bytes(b"x" * 100)
    assert reading.read_bytes(path, "F", 100) == b"x" * 100
    with pytest.raises(reading.Unreadable, match="100 bytes; this file may have up to 99 bytes"):
        reading.read_bytes(path, "F", 99)
    with pytest.raises(reading.Unreadable, match="No such file or directory") as missing:
        reading.read_text(tmp_path / "nope", "F", 100)
    assert missing.value.errno == 2 and isinstance(missing.value, ModelError)
    path.write_bytes(b"\xff\xfe")
    with pytest.raises(reading.Unreadable, match="is not utf-8 text"):
        reading.read_text(path, "F", 100)
    with pytest.raises(reading.Unreadable, match="is not a file name"):
        reading.read_text("a\0b", "F", 100)


@pytest.mark.parametrize("limit, value, words", [("MAX_TEST_FILES", 4, "more than 4 files"),
                                                 ("MAX_TEST_BYTES", 2000, "its files hold more than 2000 bytes")])
def test_a_test_folder_is_held_to_its_count_and_total(capsys, tmp_path, monkeypatch, limit, value, words):
    """Limits lowered: five 600-byte channels against four files, or 2000 bytes in all."""
    (tmp_path / "test").mkdir()
    for i in range(5):
        (tmp_path / "test" / f"v1.{i:03d}").write_bytes(b"x" * 600)
    monkeypatch.setattr(reading, limit, value)
    _bounded(capsys, _validate(tmp_path / "test"), words)


# --- .npz bombs -------------------------------------------------------------------------------

def _npy_header(shape, descr="<f8") -> bytes:
    buffer = io.BytesIO()
    npy.write_array_header_1_0(buffer, {"descr": descr, "fortran_order": False, "shape": shape})
    return buffer.getvalue()


def _report_folder(tmp_path, run_folder):
    folder = tmp_path / "r"
    folder.mkdir()
    shutil.copy(run_folder / "results.json", folder)
    return folder


def test_an_npz_member_declaring_1e11_float64_is_refused_unallocated(capsys, tmp_path, run_folder):
    """800 GB declared by a 128-byte .npy header, the whole member."""
    folder = _report_folder(tmp_path, run_folder)
    with zipfile.ZipFile(folder / "trajectories.npz", "w") as z:
        z.writestr("meta.npy", _npy_header(()) + b"\0" * 8)
        z.writestr("run0_x.npy", _npy_header((10**11,)))
    _bounded(capsys, ["report", str(folder)], "member run0_x.npy declares shape (100000000000,) of float64, "
                                              "800000000000 bytes; up to 2000000000")


def test_an_npz_inflating_to_3_gb_is_refused_unread(capsys, tmp_path, run_folder):
    """The member is crafted, not built (deflating 3 GB of zeros takes seconds): its .npy
    header declares 3 GB less the header, and its zip sizes, local and central, are
    patched to 3e9. Nothing of it is inflated: its declared size is over the limit."""
    folder = _report_folder(tmp_path, run_folder)
    header = _npy_header(((3 * 10**9 - 128) // 8,))
    assert len(header) == 128
    path = folder / "trajectories.npz"
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as z:
        z.writestr("run0_x.npy", header + b"\0" * 4096)
    data = bytearray(path.read_bytes())
    local, central = data.index(b"PK\x03\x04"), data.index(b"PK\x01\x02")
    data[local + 22:local + 26] = data[central + 24:central + 28] = struct.pack("<L", 3 * 10**9)
    path.write_bytes(bytes(data))
    assert zipfile.ZipFile(path).infolist()[0].file_size == 3 * 10**9
    _bounded(capsys, ["report", str(folder)], "its members declare 3000000000 bytes (1 of them); it may hold up to 2000000000")


def test_an_npz_that_truly_inflates_past_a_lowered_limit_is_refused_unread(capsys, tmp_path, run_folder,
                                                                           monkeypatch):
    """A real deflated member, 8 MB of zeros in 8 KB, against the limit lowered to 1 MB:
    the same check as for 3 GB, on a member that inflates for real."""
    folder = _report_folder(tmp_path, run_folder)
    np.savez_compressed(folder / "trajectories.npz", meta=np.array("[]"), run0_x=np.zeros(10**6))
    assert (folder / "trajectories.npz").stat().st_size < 100_000
    monkeypatch.setattr(reading, "MAX_TRAJECTORIES_BYTES", 1 << 20)
    _bounded(capsys, ["report", str(folder)], "it may hold up to 1048576 bytes")


def test_an_npz_directory_declaring_a_million_members_is_refused_unparsed(capsys, tmp_path, run_folder):
    """An end record alone, declaring 10^6 entries in 100 MB of directory (zip64)."""
    folder = _report_folder(tmp_path, run_folder)
    record = struct.pack("<4sQ2H2L4Q", b"PK\x06\x06", 44, 45, 45, 0, 0, 10**6, 10**6, 10**8, 0)
    locator = struct.pack("<4sLQL", b"PK\x06\x07", 0, 0, 1)
    end = struct.pack("<4s4H2LH", b"PK\x05\x06", 0, 0, 0xFFFF, 0xFFFF, 0xFFFFFFFF, 0xFFFFFFFF, 0)
    (folder / "trajectories.npz").write_bytes(record + locator + end)
    _bounded(capsys, ["report", str(folder)], "declares 1000000 members in a 100000000-byte directory")


@pytest.mark.parametrize("member, words", [
    (lambda: _npy_header((3,), "|O") + b"\0" * 24, "holds Python objects"),
    (lambda: _npy_header((10,)) + b"\0" * 40, "declares 80 bytes of float64 after a 128-byte header, but the member "
                                              "is 168 bytes"),
    (lambda: b"\x93NUMPY\x02\x00" + struct.pack("<I", 4 * 10**9), "a 4000000000-byte .npy header"),
    (lambda: b"\x93NUMPY\x03\x00" + struct.pack("<I", 100), ".npy format 3.0"),
], ids=["object dtype", "size disagrees", "4 GB header", "format 3"])
def test_an_npz_member_crashval_would_not_write_is_refused(capsys, tmp_path, run_folder, member, words):
    folder = _report_folder(tmp_path, run_folder)
    with zipfile.ZipFile(folder / "trajectories.npz", "w") as z:
        z.writestr("run0_x.npy", member())
    _bounded(capsys, ["report", str(folder)], words)


def test_the_npz_crashval_writes_passes_its_check(run_folder):
    with reading.open_file(run_folder / "trajectories.npz", "F", reading.MAX_TRAJECTORIES_BYTES) as f:
        reading.check_npz(f, "F", reading.MAX_TRAJECTORIES_BYTES)
    results = Results.read(run_folder)
    assert results.runs["reference"].trajectory.x.shape == (2001, 1)


# --- .tar.xz bombs ----------------------------------------------------------------------------

def _tar_xz(path, *headers: bytes) -> None:
    path.write_bytes(lzma.compress(b"".join(headers)))


def _member(name: str, data: bytes = b"", size: int | None = None, kind=tarfile.REGTYPE) -> bytes:
    info = tarfile.TarInfo(name)
    info.size, info.type = len(data) if size is None else size, kind
    block = info.tobuf(tarfile.USTAR_FORMAT)
    return block + data + b"\0" * (-len(data) % tarfile.BLOCKSIZE)


def _validate(path) -> list[str]:
    return ["validate", str(path), "--preset", "kamal-like", "--out", str(path.parent / "o")]


def test_a_tar_xz_member_declaring_3_gb_is_refused_at_its_header(capsys, tmp_path):
    """A first small member, then a header declaring 3 GB of zeros and nothing after it: the
    check stops at that header (read further, the cut stream would be another error)."""
    _tar_xz(tmp_path / "t.tar.xz", _member("t/v1.EV5", b"----- TEST -----\n"), _member("t/v1.001", size=3 * 10**9))
    _bounded(capsys, _validate(tmp_path / "t.tar.xz"), "member 't/v1.001' declares 3000000000 bytes; a member may "
                                                       f"have up to {reading.MAX_TEST_FILE_BYTES}", PEAK + XZ_WINDOW)


def test_a_tar_xz_pax_header_declaring_3_gb_is_refused_unread(capsys, tmp_path):
    _tar_xz(tmp_path / "t.tar.xz", _member("././@PaxHeader", size=3 * 10**9, kind=tarfile.XHDTYPE))
    _bounded(capsys, _validate(tmp_path / "t.tar.xz"), "a header record of 3000000000 bytes", PEAK + XZ_WINDOW)


def test_an_xz_stream_needing_more_memory_than_allowed_is_refused(capsys, tmp_path, monkeypatch):
    """The limit lowered to 1 MiB below the 8 MiB window of lzma's default preset: refused
    before liblzma allocates that window."""
    _tar_xz(tmp_path / "t.tar.xz", _member("t/v1.EV5", b"----- TEST -----\n"))
    monkeypatch.setattr(reading, "MAX_XZ_MEMORY", 1 << 20)
    _bounded(capsys, _validate(tmp_path / "t.tar.xz"), "Memory usage limit exceeded")


@pytest.mark.parametrize("member, words", [
    (lambda: _member("t/v1.001", kind=tarfile.SYMTYPE), "is a symbolic link"),
    (lambda: _member("t/v1.001", kind=tarfile.LNKTYPE), "is a hard link"),
    (lambda: _member("t/v1.001", kind=tarfile.FIFOTYPE), "is a FIFO"),
    (lambda: _member("/etc/v1.001", b"1"), "a name outside the archive's folder"),
    (lambda: _member("t/../../v1.001", b"1"), "a name outside the archive's folder"),
], ids=["symlink", "hard link", "fifo", "absolute", "dot-dot"])
def test_a_tar_member_that_is_not_a_plain_file_is_refused(capsys, tmp_path, member, words):
    _tar_xz(tmp_path / "t.tar.xz", member())
    _bounded(capsys, _validate(tmp_path / "t.tar.xz"), words, PEAK + XZ_WINDOW)


def test_read_tar_holds_count_and_total(tmp_path):
    _tar_xz(tmp_path / "t.tar.xz", *(_member(f"t/v1.{i:03d}", b"x" * 600) for i in range(5)))
    assert len(reading.read_tar(tmp_path / "t.tar.xz", "F", lambda n: True)) == 5
    with pytest.raises(ModelError, match="more than 4 members"):
        reading.read_tar(tmp_path / "t.tar.xz", "F", lambda n: True, count_limit=4)
    with pytest.raises(ModelError, match="its members declare more than 2000 bytes in all"):
        reading.read_tar(tmp_path / "t.tar.xz", "F", lambda n: True, total_limit=2000)


def test_read_tar_reads_the_shipped_test_as_tarfile_does():
    with tarfile.open(testdata.SHIPPED["nhtsa-10146"]) as archive:
        expected = {m.name: archive.extractfile(m).read() for m in archive if m.isfile()}
    assert reading.read_tar(testdata.SHIPPED["nhtsa-10146"], "F", lambda n: True) == expected


# --- a CSV pulse with its header alone ---------------------------------------------------------

def test_a_header_only_pulse_is_its_error_alone(capsys, tmp_path):
    (tmp_path / "p.csv").write_text("t_s,accel_g\n")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        _one_line(capsys, ["validate", str(tmp_path / "p.csv"), "--preset", "kamal-like", "--mass-kg", "1719",
                           "--speed-kmh", "57", "--out", str(tmp_path / "o")], "p.csv: 0 rows: expected 10 or more")


@pytest.mark.parametrize("field, column, value", [("VEHNO", 0, "nan"), ("CURNO", 1, "inf"), ("NFP", 14, "nan"),
                                                  ("NLP", 15, "2999.5")])
def test_an_ev5_count_that_is_nan_inf_or_a_fraction_is_its_error_alone(capsys, tmp_path, field, column, value):
    # Issue 39 case 12: int(nan) was a traceback (testdata._from_files).
    with tarfile.open(testdata.SHIPPED["nhtsa-10146"]) as archive:
        archive.extractall(tmp_path, filter="data")
    ev5 = tmp_path / "nhtsa-10146" / "v10146.EV5"
    lines = ev5.read_text(encoding="latin-1").split("\n")
    shipped = min(int(p.suffix[1:]) for p in ev5.parent.iterdir() if p.suffix[1:].isdigit())  # its file is read
    i = next(i for i, line in enumerate(lines) if line.startswith(f"1|{shipped}|"))
    cells = lines[i].split("|")
    cells[column] = value
    lines[i] = "|".join(cells)
    ev5.write_text("\n".join(lines), encoding="latin-1")
    _one_line(capsys, ["validate", str(tmp_path / "nhtsa-10146"), "--preset", "kamal-like", "--out", str(tmp_path / "o")],
              f"INSTRUMENTATION.{field} is {value!r}: allowed a whole number")


@pytest.mark.parametrize("value, words", [("1e308", "row 7: 1e+308 g: allowed -10000 to 10000 g"),
                                          ("-1e308", "row 7: -1e+308 g: allowed -10000 to 10000 g")])
def test_a_pulse_of_1e308_g_is_its_error_alone(capsys, tmp_path, value, words):
    # Issue 39 case 12: finite, so it passed, and overflowed the filter and integrals: a traceback.
    rows = [f"{i * 1e-4!r},{value if i == 5 else '-20.0'}" for i in range(20)]
    (tmp_path / "p.csv").write_text("t_s,accel_g\n" + "\n".join(rows) + "\n")
    _one_line(capsys, ["validate", str(tmp_path / "p.csv"), "--preset", "kamal-like", "--mass-kg", "1719",
                       "--speed-kmh", "57", "--out", str(tmp_path / "o")], f"p.csv: {words}")
