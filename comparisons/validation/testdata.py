"""A physical crash test as a typed object: its channels with units, sampling, sign
convention and provenance, read from NHTSA's EV5 + ASCII files (nhtsa) or from a plain
CSV pulse.

Sign convention: NHTSA's vehicle axes, X positive forward. In a frontal barrier test the
car decelerates, so its X accelerations are negative, and the barrier's load cells give
the force on the car, rearward, negative in X.

Sources `read` takes: a folder holding one EV5 file and its channels, a .tar.xz / .tar.gz
archive of such a folder, the name of a test crashval ships (SHIPPED: the data/ folder
beside this module, with its provenance in data/README.md), or a CSV pulse (`t_s,accel_g`
or `t_s,accel_mps2`) with the mass and speed given.
"""

from __future__ import annotations

import io
import os
import re
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path

import numpy as np

from crashval.reference import ModelError, reading

from . import nhtsa

DATA = Path(__file__).resolve().parent / "data"
SHIPPED = {"nhtsa-10146": DATA / "nhtsa-10146.tar.xz"}
STANDARD_GRAVITY = 9.80665  # m/s^2 per g
PULSE_UNITS = {"accel_g": 1.0, "accel_mps2": 1.0 / STANDARD_GRAVITY}  # CSV column -> factor to g
# A crash pulse's bounds, far beyond any test's (a compartment's peaks are tens of g, a bare
# accelerometer's spikes hundreds; NHTSA's records span seconds): refused past them before
# the filter and the integrals overflow.
MAX_PULSE_G = 1e4
MAX_PULSE_S = 1e3
# The files of a test folder or archive that _from_files can use: the EV5 and the channels
# <stem>.NNN. Nothing else is read (a folder may hold the test's report, its photographs).
_TEST_FILE = re.compile(r"(?i)\.ev5$|\.\d{3,}$")


@dataclass(frozen=True)
class Channel:
    """One recorded channel. `unit` is crashval's name of the Guide's unit (g, N, N m);
    `t` in s from first contact, `values` in `unit`, on NHTSA's axes. `status` is the
    Guide's CHSTAT (P primary, R redundant), `data_status` its DASTAT (AM as measured;
    anything else says the data are not whole, and `comment` why)."""

    number: int
    vehicle: int  # 0 the barrier, 1 the test vehicle
    sensor: str
    location: str
    attachment: str
    axis: str
    unit: str
    prefilter_hz: float
    status: str
    data_status: str
    comment: str
    t: np.ndarray = field(repr=False)
    values: np.ndarray = field(repr=False)

    @property
    def rate_hz(self) -> float:
        return 1.0 / float(np.median(np.diff(self.t)))


@dataclass(frozen=True)
class CrashTest:
    """A crash test: the vehicle's test mass (kg) and closing speed (m/s), its static crush
    profile (mm, DPD1..6 over the contact width `crush_width_mm`; empty for a pulse), its
    channels by number, and where it came from."""

    name: str
    title: str
    mass_kg: float
    speed_mps: float
    channels: dict[int, Channel]
    provenance: str
    crush_profile_mm: tuple[float, ...] = ()
    crush_width_mm: float | None = None
    max_static_crush_mm: float | None = None
    records: dict[str, list] = field(default_factory=dict, repr=False, compare=False)
    axes: str = "NHTSA vehicle axes: X positive forward, Y right, Z down; time from first contact"
    unread: dict[int, tuple[int, str, str, str, str, str]] = field(default_factory=dict, repr=False)
    # unread: the channels the EV5 lists whose files are not there, number ->
    # (vehicle, attachment, axis, status, comment, file): processing names one it needs

    def require(self, what: str, vehicle: int | None = None, attachment: tuple[str, ...] | None = None,
                axis: str = "", status: str | None = None, unit: str | None = None) -> None:
        """ModelError if a channel of this kind is listed in the EV5 but its file is missing."""
        for number, (v, att, ax, st, comment, file) in sorted(self.unread.items()):
            if ((vehicle is None or v == vehicle) and (attachment is None or att in attachment)
                    and ax.startswith(axis) and (status is None or st == status)
                    and (unit is None or self._unit(number) == unit)):
                raise ModelError(self.name, f"{what}: channel {number} ({comment}) is listed in the EV5 but its "
                                            f"file {file} is missing")

    def _unit(self, number: int) -> str:
        record = next(r for r in self.records["INSTRUMENTATION"] if r.integer("CURNO") == number)
        return nhtsa.UNITS.get(record.field("YUNITS"), record.field("YUNITS"))

    def find(self, attachment: str | tuple[str, ...] | None = None, axis: str | None = None, status: str | None = None,
             vehicle: int | None = None, unit: str | None = None, location: str | None = None) -> list[Channel]:
        """The channels matching every criterion given, by number."""
        wanted = (attachment,) if isinstance(attachment, str) else attachment
        return [c for _, c in sorted(self.channels.items())
                if (wanted is None or c.attachment in wanted) and (axis is None or c.axis == axis)
                and (status is None or c.status == status) and (vehicle is None or c.vehicle == vehicle)
                and (unit is None or c.unit == unit) and (location is None or c.location == location)]


def read(source: str | Path, mass_kg: float | None = None, speed_kmh: float | None = None) -> CrashTest:
    """The test at `source` (see the module's docstring); ModelError, naming the file and
    what is wrong, for anything that does not read as one."""
    if str(source) in SHIPPED:
        return _shipped(str(source))
    path = Path(source)
    if not path.exists():
        raise ModelError("TEST", f"{source}: no such file or folder; shipped tests: {', '.join(SHIPPED)}")
    if path.suffix.lower() == ".csv":
        if mass_kg is None or speed_kmh is None:
            raise ModelError("--mass-kg", f"{path.name} is a pulse alone: give the test's --mass-kg and --speed-kmh")
        return read_pulse(path, mass_kg, speed_kmh)
    if path.is_dir():
        return read_folder(path)
    if path.name.endswith((".tar.xz", ".tar.gz", ".tgz", ".tar")):
        return _read_archive(path, path.name.split(".")[0])
    raise ModelError("TEST", f"{path.name}: expected an NHTSA test folder (EV5 + channels), an archive of one, "
                             "or a CSV pulse")


@lru_cache(maxsize=len(SHIPPED))
def _shipped(name: str) -> CrashTest:
    """A shipped test, read once a process (its arrays are not to be written to)."""
    test = _read_archive(SHIPPED[name], name)
    for channel in test.channels.values():
        channel.t.flags.writeable = channel.values.flags.writeable = False
    return test


def _read_archive(path: Path, name: str) -> CrashTest:
    """A tar archive of a test folder, read from memory (nothing extracted), as a stream:
    listing the members first and then reading each seeks back in the compressed stream,
    which decompressed the shipped test's xz twice (0.46 s against 0.21 s). Each member is
    held to the test's limits by its header, before it is inflated (reading.read_tar)."""
    members = reading.read_tar(path, "TEST", lambda member: bool(_TEST_FILE.search(member)))
    files = {Path(member).name: data.decode("latin-1") for member, data in members.items()}
    return _from_files(files, path.name, name)


def read_folder(folder: Path, name: str | None = None) -> CrashTest:
    """An NHTSA test folder: one EV5 file and the channel files `<stem>.NNN` present,
    each a regular file within the test's limits (a FIFO or a device is refused by name)."""
    files, total = {}, 0
    try:
        with os.scandir(folder) as entries:
            for count, entry in enumerate(entries, 1):
                if count > reading.MAX_TEST_FILES:
                    raise ModelError("TEST", f"{folder}: more than {reading.MAX_TEST_FILES} files")
                if not _TEST_FILE.search(entry.name):
                    continue
                text = reading.read_text(entry.path, "TEST", reading.MAX_TEST_FILE_BYTES, "a test's file", "latin-1")
                files[entry.name], total = text, total + len(text)
                if total > reading.MAX_TEST_BYTES:
                    raise ModelError("TEST", f"{folder}: its files hold more than {reading.MAX_TEST_BYTES} bytes")
    except OSError as exc:
        raise ModelError(str(folder), exc.strerror or str(exc)) from None
    return _from_files(files, str(folder), name)


def _from_files(files: dict[str, str], where: str, name: str | None) -> CrashTest:
    """The test in `files` (file name -> text): one EV5 file and its channels `<stem>.NNN`."""
    ev5 = sorted(f for f in files if f.lower().endswith(".ev5"))
    if len(ev5) != 1:
        raise ModelError(where, f"expected one EV5 file, found {len(ev5)}")
    stem = ev5[0][:-4]
    records = nhtsa.parse_ev5(files[ev5[0]], ev5[0])
    test_record, vehicle = records["TEST"][0], records["VEHICLE"][0]
    channels, unread = {}, {}
    for record in records["INSTRUMENTATION"]:
        number = record.integer("CURNO")
        file = f"{stem}.{number:03d}"
        if file not in files:  # not shipped: processing says so if it needs it (CrashTest.require)
            unread[number] = (record.integer("VEHNO"), record.field("SENATT"), record.field("AXIS"),
                              record.field("CHSTAT"), record.field("INSCOM"), file)
            continue
        first, last = record.integer("NFP", -10**9), record.integer("NLP", -10**9)
        t, y = nhtsa.parse_channel(files[file], file, first, last, record.number("DELT"))
        unit = record.field("YUNITS")
        channels[number] = Channel(
            number=number, vehicle=record.integer("VEHNO"), sensor=record.field("SENTYP"),
            location=record.field("SENLOC"), attachment=record.field("SENATT"), axis=record.field("AXIS"),
            unit=nhtsa.UNITS.get(unit, unit), prefilter_hz=record.number("PREFIL"), status=record.field("CHSTAT"),
            data_status=record.field("DASTAT"), comment=record.field("INSCOM"), t=t, values=y)
    listed = {r.integer("CURNO") for r in records["INSTRUMENTATION"]}
    return CrashTest(
        name=name or stem, title=test_record.field("TITLE"), mass_kg=vehicle.number("VEHTWT"),
        speed_mps=test_record.number("CLSSPD") / 3.6, channels=channels,
        provenance=(f"NHTSA Vehicle Crash Test Database, {ev5[0]} ({test_record.field('TSTPRF')}, "
                    f"{test_record.field('TSTDAT')}); {len(channels)} of its {len(listed)} channels"),
        crush_profile_mm=tuple(vehicle.number(f) for f in nhtsa.DPD), crush_width_mm=vehicle.number("LENCNT"),
        max_static_crush_mm=vehicle.number("CRHDST"), records=records, unread=unread)


def read_pulse(path: Path, mass_kg: float, speed_kmh: float) -> CrashTest:
    """A CSV pulse: a header `t_s,accel_g` or `t_s,accel_mps2`, then time (s, from first
    contact) and the compartment's X acceleration (NHTSA: negative when it decelerates)."""
    for name, value, low in (("--mass-kg", mass_kg, 0.0), ("--speed-kmh", speed_kmh, 0.0)):
        if not (np.isfinite(value) and value > low):
            raise ModelError(name, f"{value:g}: must be a positive number")
    text = reading.read_text(path, "TEST", reading.MAX_PULSE_BYTES, "a CSV pulse")
    lines = [line for line in text.splitlines() if line.strip()]
    header = [h.strip() for h in lines[0].split(",")] if lines else []
    if len(header) != 2 or header[0] != "t_s" or header[1] not in PULSE_UNITS:
        raise ModelError(path.name, f"header {','.join(header)!r}: expected t_s,accel_g or t_s,accel_mps2")
    if len(lines) < 11:  # before numpy, which warns on stderr of an empty input beside the error
        raise ModelError(path.name, f"{len(lines) - 1} rows: expected 10 or more of 2 columns")
    try:
        data = np.loadtxt(io.StringIO("\n".join(lines[1:])), delimiter=",", ndmin=2)
    except ValueError as exc:
        raise ModelError(path.name, f"a row that is not two numbers ({exc})") from None
    if data.shape[0] < 10 or data.shape[1] != 2:
        raise ModelError(path.name, f"{data.shape[0]} rows of {data.shape[1]} columns: expected 10 or more of 2")
    t, a = data[:, 0], data[:, 1] * PULSE_UNITS[header[1]]
    if not np.all(np.isfinite(data)):
        raise ModelError(path.name, "a time or value that is not finite")
    if np.any(np.abs(a) > MAX_PULSE_G):  # +-1e308 g overflowed the filter and the integrals: a traceback
        row = int(np.argmax(np.abs(a) > MAX_PULSE_G)) + 2
        raise ModelError(path.name, f"row {row}: {a[row - 2]:g} g: allowed -{MAX_PULSE_G:g} to {MAX_PULSE_G:g} g")
    if np.any(np.abs(t) > MAX_PULSE_S):
        row = int(np.argmax(np.abs(t) > MAX_PULSE_S)) + 2
        raise ModelError(path.name, f"row {row}: t = {t[row - 2]:g} s: allowed -{MAX_PULSE_S:g} to {MAX_PULSE_S:g} s")
    if np.any(np.diff(t) <= 0):
        raise ModelError(path.name, f"time does not increase (row {int(np.argmax(np.diff(t) <= 0)) + 2})")
    dt = np.diff(t)
    if np.ptp(dt) > 1e-3 * np.median(dt):
        raise ModelError(path.name, "samples not evenly spaced: the CFC filter needs a uniform rate")
    pulse = Channel(number=1, vehicle=1, sensor="AC", location="NA", attachment="PULSE", axis="XG", unit="g",
                    prefilter_hz=float("nan"), status="P", data_status="AM", comment="compartment pulse (CSV)",
                    t=t, values=a)
    return CrashTest(name=path.stem, title=f"pulse {path.name}", mass_kg=float(mass_kg), speed_mps=speed_kmh / 3.6,
                     channels={1: pulse}, provenance=f"{path.name}: a compartment pulse; mass and speed as given")
