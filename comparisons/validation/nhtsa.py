"""NHTSA Vehicle Crash Test Database files: the EV5 metadata and the ASCII X-Y channels.

An EV5 file is `|`-separated records under section lines (`----- TEST -----`, ...). Each
record's fields are taken by the names NHTSA's Test Reference Guide, Volume I (Vehicle
Tests), version 5, gives them, in the Guide's order: FIELDS lists them per section, and
`field()` is the only place a position is turned into a name. Fields crashval does not
use and whose Guide name was not checked here are listed as None (kept, not named).

A channel NNN is the file `<test>.NNN`: a time (s) TAB value line per sample, from
NFP x DELT to NLP x DELT (DELT in microseconds), time zero at first contact (the Guide's
definition). Axes are NHTSA's: X positive forward, Y right, Z down.

Every malformed file is a ModelError naming the file (and line), so the command exits 2
with one line.
"""

from __future__ import annotations

import math
import re
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from crashval.reference import ModelError, reading

BX = tuple(f"BX{i}" for i in range(1, 22))  # pre-test vehicle measurements, mm
AX = tuple(f"AX{i}" for i in range(1, 22))  # post-test measurements, mm
DPD = tuple(f"DPD{i}" for i in range(1, 7))  # the damage (crush) profile, mm
FIELDS: dict[str, tuple[str | None, ...]] = {
    "TEST": ("VERNO", "TITLE", "TSTOBJ", "TSTDAT", "TSTPRF", "CONNO", "TSTREF", "TSTTYP", "TSTCFN", "TKSURF",
             "TKCOND", "TEMP", "RECTYP", "LINK", "CLSSPD", "IMPANG", "OFFSET", "IMPPNT", "TOTCRV", "TSTCMNT"),
    "VEHICLE": ("VEHNO", "MAKE", "MODEL", "YEAR", "NHTSANO", "BODY", "VIN", "ENGINE", "ENGDSP", "TRANSM",
                "VEHTWT", "CURBWT", "WHLBAS", "VEHLEN", "VEHWID", "VEHCG", "STRSEP", "COLMEC", "MODIND", "MODDSC",
                *BX, "VEHSPD", "CRBANG", "PDOF", "BMPENG", "SILENG", "APLENG", *DPD, "VDI", "LENCNT", "DAMDST",
                "CRHDST", *AX),
    "BARRIER": ("BARRIG", "BARSHP", "BARANG", "BARDIA", "BARCOM"),
    "OCCUPANT": ("VEHNO", "OCCLOC", "OCCTYP", "OCCAGE", "OCCSEX", "OCCHT", "OCCWT", "MTHCAL", "DUMSIZ", "DUMMAN"),
    "RESTRAINT": ("VEHNO", "OCCLOC", "RSTNO", "RSTTYP", "RSTMNT", "RSTDPL", "RSTCOM"),
    "INSTRUMENTATION": ("VEHNO", "CURNO", "SENTYP", "SENLOC", "SENATT", "AXIS", "XUNITS", "YUNITS", "PREFIL",
                        "INSMAN", "CALDAT", "INSRAT", None, "INIVEL", "NFP", "NLP", "DELT", "DASTAT", "CHSTAT",
                        "INSCOM"),
}
# The Guide's unit codes, as crashval names them.
UNITS = {"G'S": "g", "NWT": "N", "NWM": "N m", "SEC": "s", "MPS": "m/s", "MMS": "mm", "DEG": "deg"}
SECTION = re.compile(r"^-{3,}\s*([A-Z0-9 ]+?)\s*-{3,}$")


@dataclass(frozen=True)
class Record:
    """One EV5 record: its section, its line in the file (1-based) and its raw fields."""

    section: str
    line: int
    values: tuple[str, ...]
    source: str

    def field(self, name: str) -> str:
        """The field the Guide calls `name`, as text ('' when the record stops short)."""
        names = FIELDS[self.section]
        if name not in names:
            raise KeyError(f"{self.section} has no field {name}")
        i = names.index(name)
        return self.values[i].strip() if i < len(self.values) else ""

    def number(self, name: str) -> float:
        """The field `name` as a number; ModelError naming the file, line and field."""
        text = self.field(name)
        try:
            return float(text)
        except ValueError:
            raise ModelError(self.source, f"line {self.line}: {self.section}.{name} is {text!r}, not a number") from None

    def integer(self, name: str, low: int = 0, top: int = 10**9) -> int:
        """The field `name` as a whole number in [low, top] (a channel's number; a sample's
        index, negative before time zero); ModelError naming the file, line and field for
        nan, inf or a fraction (was a traceback: int(nan))."""
        x = self.number(name)
        if not (math.isfinite(x) and x == int(x) and low <= x <= top):
            raise ModelError(self.source, f"line {self.line}: {self.section}.{name} is {self.field(name)!r}: "
                             f"allowed a whole number {low} to {top}")
        return int(x)


def read_ev5(path: Path) -> dict[str, list[Record]]:
    """The EV5 file's records by section; ModelError for a file that is not one."""
    try:
        text = reading.read_text(path, str(path), reading.MAX_TEST_FILE_BYTES, "an EV5 file", "latin-1")
    except reading.Unreadable as exc:  # the field is the path already: the reason alone
        raise ModelError(str(path), exc.reason) from None
    return parse_ev5(text, path.name)


def parse_ev5(text: str, name: str) -> dict[str, list[Record]]:
    """The records by section (TEST, VEHICLE, BARRIER, OCCUPANT, RESTRAINT,
    INSTRUMENTATION) of an EV5 file's text; ModelError naming `name` for one that is not."""
    sections: dict[str, list[Record]] = {}
    current = None
    for number, line in enumerate(text.splitlines(), 1):
        if not line.strip() or line.startswith("#"):
            continue
        match = SECTION.match(line.strip())
        if match:
            current = match.group(1)
            continue
        if current is None:
            raise ModelError(name, f"line {number}: a record before any section line (----- TEST -----)")
        if current in FIELDS:
            sections.setdefault(current, []).append(Record(current, number, tuple(line.split("|")), name))
    for needed in ("TEST", "VEHICLE", "INSTRUMENTATION"):
        if needed not in sections:
            raise ModelError(name, f"no {needed} section: not an NHTSA EV5 file")
    return sections


def parse_channel(text: str, name: str, first: int, last: int, delt_us: float) -> tuple[np.ndarray, np.ndarray]:
    """(t s, values) of one ASCII X-Y channel's text, held to its instrumentation record:
    samples from NFP to NLP, DELT apart, time increasing; ModelError naming `name` otherwise."""
    lines = text.count("\n") + (0 if text.endswith("\n") else 1)
    try:
        with warnings.catch_warnings():  # a token that is no number ends the parse early: the check below
            warnings.simplefilter("ignore", DeprecationWarning)
            data = np.fromstring(text, sep=" ")  # C-speed parse of whitespace-separated numbers
    except ValueError:  # numpy 2.x raises where 1.x warned
        data = np.empty(0)
    if data.size != 2 * lines:
        rows = [line for line in text.splitlines() if line.strip()]
        bad = next((i for i, line in enumerate(rows, 1) if len(line.split()) != 2), None)
        if bad is not None:
            raise ModelError(name, f"line {bad}: expected 'time<TAB>value'")
        try:
            data = np.array(" ".join(rows).split(), dtype=float)
        except ValueError:
            raise ModelError(name, "a time or value that is not a number") from None
    data = data.reshape(-1, 2)
    expected = last - first + 1
    if data.shape[0] != expected:
        raise ModelError(name, f"{data.shape[0]} samples; its record (NFP {first}, NLP {last}) gives {expected}: "
                               "a truncated or foreign file")
    t, y = data[:, 0], data[:, 1]
    if not np.all(np.isfinite(data)):
        raise ModelError(name, "a time or value that is not finite")
    if np.any(np.diff(t) <= 0):
        raise ModelError(name, f"time does not increase (line {int(np.argmax(np.diff(t) <= 0)) + 2})")
    dt = delt_us * 1e-6
    if abs(t[0] - first * dt) > 0.5 * dt or abs(t[-1] - last * dt) > 0.5 * dt:
        raise ModelError(name, f"time runs {t[0]:g} to {t[-1]:g} s; its record gives {first * dt:g} to {last * dt:g} s")
    return t, y
