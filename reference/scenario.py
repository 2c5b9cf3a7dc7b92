"""Scenario files (TOML) and presets -> a validated `Model`.

The schema (an interface: extend it, don't rename it):

    name = "seed"                 # optional, default the file's stem
    description = "..."           # optional, free text
    [vehicle]
    masses = 15                   # int count of equal masses, or a list of kg front to rear
    total_mass = 1400.0           # kg, only (and then required) with an int `masses`
    length = 4.0                  # m, front mass to rear mass (may be left out with one mass)
    stiffness = 8.0e5             # N/m: one value or a list of masses - 1, front to rear
    damping = 400.0               # N s/m: one value or a list of masses - 1
    [[vehicle.crush]]             # optional, repeatable: elastic-plastic springs (reference.crush)
    segments = [0, 1, 2]          #   which segments, 0 = front (default: all)
    yield_force = 6.0e4           #   one-number form: N, elastic slope = vehicle.stiffness,
    hardening = 0.0               #   then hardening N/m (< stiffness; default 0)
    # compression = [[0.02, 6.0e4], [0.5, 8.0e4]]   # or the curve: (m, N) points after (0, 0);
    # tension = [[0.02, 6.0e4]]                     # its first slope is the elastic one (and
    #                                               # replaces vehicle.stiffness there)
    [impact]
    speed = 12.0                  # m/s toward the wall, > 0
    moving = "all"                # "all" or "front"; optional, default "all"
    [wall]
    stiffness = 5.0e6             # N/m penalty on the front mass
    damping = 0.0                 # N s/m >= 0, contact damping: F = max(0, k p - c v_front)
                                  #   while in contact; optional, default 0
    gap = 0.0                     # m, >= 0; optional, default 0
    law = "kelvin-voigt"          # optional: kelvin-voigt (the line above), hertz, hunt-crossley,
                                  #   lankarani-nikravesh, gonthier, flores (reference.contact)
    restitution = 0.5             # e: the hunt-crossley family's (and only theirs); [0, 1], (0, 1]
                                  #   for gonthier and flores
    exponent = 1.0                # n > 0 (stiffness then N/m^n); default 1, hertz's 1.5;
                                  #   kelvin-voigt's must be 1
    [stackup]                     # optional: the contact between neighbouring masses
    min_length = 0.1              # fraction of each segment's rest length it cannot shorten past, in [0, 1)
    law = "kelvin-voigt"          # and stiffness, damping, restitution, exponent as in [wall]; left
                                  #   out: kelvin-voigt, undamped, stiff enough to hold the whole kinetic
                                  #   energy within the stack-up length (Model.stackup_contact)
    [time]
    duration = 0.15               # s
    step = 1.0e-5                 # s

Unknown keys and wrong types are errors (`ModelError`, whose message names the field).
"""

from __future__ import annotations

import errno
import sys
from importlib import resources
from pathlib import Path
from typing import Any

from .contact import HERTZ, KELVIN_VOIGT, ContactLaw
from .crush import CrushLaw
from .model import FIT_CHANNELS, MAX_CELLS, FitRecord, Model, ModelError, Occupant
from .reading import Unreadable, read_text

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

MAX_MASSES = 1000
# A scenario of MAX_MASSES masses, each segment with a crush curve of 100 points, is about
# 4 MB of TOML; a larger file is refused before it is read (a 50 MB one took 23 s to parse).
MAX_SCENARIO_BYTES = 8_000_000

_SCHEMA: dict[str, Any] = {
    "name": str,
    "description": str,
    "vehicle": {"masses": "masses", "total_mass": float, "length": float,
                "stiffness": "segments", "damping": "segments", "crush": "crush"},
    "impact": {"speed": float, "moving": str},
    "occupant": {"mass": float, "anchor": "index", "slack": float, "stiffness": float, "damping": float},
    "wall": {"stiffness": float, "damping": float, "gap": float, "law": str, "restitution": float, "exponent": float},
    "stackup": {"min_length": float, "law": str, "stiffness": float, "damping": float, "restitution": float,
                "exponent": float},
    "time": {"duration": float, "step": float},
    "fitted": {"test": str, "channels": "channels", "window_s": "window"},
}
_EXPECTED = {
    "vehicle.masses": "an integer count or a list of kg, front to rear",
    "vehicle.stiffness": "N/m > 0: one value or a list of masses - 1",
    "vehicle.damping": "N s/m >= 0: one value or a list of masses - 1",
    "impact.speed": "m/s > 0 toward the wall",
    "wall.stiffness": "N/m > 0",
    "time.duration": "s > 0",
    "time.step": "s > 0",
}
_CONTACT_KEYS = ("law", "stiffness", "damping", "restitution", "exponent")
_OPTIONAL = {"name", "description", "impact.moving", "wall.gap", "wall.damping", "vehicle.total_mass", "vehicle.length",
             "wall.law", "wall.restitution", "wall.exponent", "stackup.min_length",
             *(f"stackup.{key}" for key in _CONTACT_KEYS),
             "vehicle.crush", "occupant.mass", "occupant.anchor", "occupant.slack", "occupant.stiffness",
             "occupant.damping", "fitted.test", "fitted.channels", "fitted.window_s"}
_CRUSH_KEYS = {"segments", "yield_force", "hardening", "compression", "tension"}


def preset_names() -> list[str]:
    """Names of the shipped presets, sorted."""
    return sorted(p.name[:-5] for p in resources.files(__package__).joinpath("presets").iterdir()
                  if p.name.endswith(".toml"))


def load_preset(name: str) -> Model:
    """The shipped preset `name` as a Model; ModelError if there is none."""
    return load_text(preset_text(name), default_name=name)


def preset_text(name: str) -> str:
    """The TOML text of preset `name`; ModelError if there is none."""
    if name not in preset_names():
        raise ModelError("--preset", f"unknown preset {name!r}; allowed: {', '.join(preset_names())}")
    return resources.files(__package__).joinpath("presets", f"{name}.toml").read_text()


def load_file(path: str | Path) -> Model:
    """A scenario file as a Model; ModelError for a missing, unreadable or invalid file."""
    path = Path(path)
    try:
        text = read_text(path, str(path), MAX_SCENARIO_BYTES, "a scenario file")
    except Unreadable as exc:  # the field is the path already: the reason alone
        raise ModelError(str(path), "no such scenario file" if exc.errno == errno.ENOENT else exc.reason) from None
    # A file name's byte that is not UTF-8 is a lone surrogate here (os.fsdecode), which no
    # UTF-8 output can hold: the default name shows it escaped (s\xff.toml -> "s\udcff").
    stem = path.stem.encode("utf-8", "backslashreplace").decode("utf-8")
    return load_text(text, default_name=stem, source=str(path))


def load_text(text: str, default_name: str = "scenario", source: str = "scenario") -> Model:
    """TOML text as a Model (see the module docstring for the schema)."""
    if len(text) > MAX_SCENARIO_BYTES:
        raise ModelError(source, f"{len(text)} characters; a scenario may have up to {MAX_SCENARIO_BYTES}")
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ModelError(source, f"malformed TOML: {exc}") from None
    except RecursionError:  # arrays nested some thousand deep: tomllib recurses
        raise ModelError(source, "malformed TOML: nested too deep") from None
    return from_dict(data, default_name)


def from_dict(data: dict[str, Any], default_name: str = "scenario") -> Model:
    """A parsed scenario table as a Model."""
    flat = _flatten(data, _SCHEMA, "")
    for key in _required(_SCHEMA, ""):
        if key not in flat and key not in _OPTIONAL:
            raise ModelError(key, f"missing ({_EXPECTED[key]})")

    masses_spec = flat["vehicle.masses"]
    if isinstance(masses_spec, int):
        if not 1 <= masses_spec <= MAX_MASSES:
            raise ModelError("vehicle.masses", f"must be a count from 1 to {MAX_MASSES}, got {masses_spec}")
        if "vehicle.total_mass" not in flat:
            raise ModelError("vehicle.total_mass", "missing (required with an integer vehicle.masses)")
        masses = (flat["vehicle.total_mass"] / masses_spec,) * masses_spec
        if flat["vehicle.total_mass"] <= 0:
            raise ModelError("vehicle.total_mass", f"must be > 0 kg, got {flat['vehicle.total_mass']!r}")
    else:
        if "vehicle.total_mass" in flat:
            raise ModelError("vehicle.total_mass", "only allowed with an integer vehicle.masses "
                             "(a list of masses fixes the total)")
        if not 1 <= len(masses_spec) <= MAX_MASSES:
            raise ModelError("vehicle.masses", f"list must have 1 to {MAX_MASSES} values, got {len(masses_spec)}")
        masses = tuple(masses_spec)
    n = len(masses)
    if n > 1 and "vehicle.length" not in flat:
        raise ModelError("vehicle.length", "missing (m, front mass to rear mass)")

    stiffness = list(_per_segment(flat["vehicle.stiffness"], n, "vehicle.stiffness"))
    crush = _crush_laws(flat.get("vehicle.crush", []), stiffness, n)
    return Model(
        masses=masses,
        length=flat.get("vehicle.length", 0.0),
        stiffness=tuple(stiffness),
        crush=crush,
        occupant=_occupant(flat, n),
        damping=_per_segment(flat["vehicle.damping"], n, "vehicle.damping"),
        speed=flat["impact.speed"],
        moving=flat.get("impact.moving", "all"),
        wall_stiffness=flat["wall.stiffness"],
        wall_damping=flat.get("wall.damping", 0.0),
        gap=flat.get("wall.gap", 0.0),
        wall_law=flat.get("wall.law", KELVIN_VOIGT),
        wall_restitution=flat.get("wall.restitution"),
        wall_exponent=flat.get("wall.exponent", _default_exponent(flat.get("wall.law", KELVIN_VOIGT))),
        min_length=flat.get("stackup.min_length", Model.min_length),
        stackup=_stackup(flat),
        duration=flat["time.duration"],
        step=flat["time.step"],
        name=flat.get("name", default_name),
        description=flat.get("description", ""),
        fitted=_fitted(flat, "fitted" in data),
    )


def _fitted(flat: dict[str, Any], table: bool) -> FitRecord | None:
    """[fitted] (`table`: the file has one): what `crashval fit` fitted the car to, all three
    keys together; the test a name of 1 to 200 printable characters, the pulse or its sides."""
    keys = ("fitted.test", "fitted.channels", "fitted.window_s")
    given = [k for k in keys if k in flat]
    if not given and not table:
        return None
    if len(given) < 3:
        missing = next(k for k in keys if k not in flat)
        raise ModelError(missing, "missing ([fitted] takes test, channels and window_s together)")
    name = flat["fitted.test"]
    if not 1 <= len(name) <= 200 or not name.isprintable():
        raise ModelError("fitted.test", "must be the test's name, 1 to 200 printable characters")
    channels = tuple(flat["fitted.channels"])
    if "pulse" in channels and {"left", "right"} & set(channels):
        raise ModelError("fitted.channels", "pulse is the mean of left and right: the pulse or a side, not both")
    return FitRecord(name, channels, tuple(flat["fitted.window_s"]))


def _crush_laws(entries: list[dict[str, Any]], stiffness: list[float], n: int) -> tuple:
    """[[vehicle.crush]] tables -> one CrushLaw or None per segment; a curve's elastic
    slope replaces vehicle.stiffness on its segments."""
    if not entries:
        return ()
    laws: list = [None] * (n - 1)
    for e, entry in enumerate(entries):
        where = f"vehicle.crush[{e}]"
        unknown = set(entry) - _CRUSH_KEYS
        if unknown:
            raise ModelError(f"{where}.{sorted(unknown)[0]}", f"unknown key; allowed: {', '.join(sorted(_CRUSH_KEYS))}")
        segments = entry.get("segments", list(range(n - 1)))
        if not (isinstance(segments, list) and segments and all(isinstance(i, int) and not isinstance(i, bool)
                                                                 and 0 <= i < n - 1 for i in segments)):
            raise ModelError(f"{where}.segments", f"must be a list of segment indices 0 to {n - 2}, got {segments!r}")
        if ("yield_force" in entry) == ("compression" in entry):
            raise ModelError(where, "give yield_force (with hardening) or a compression curve, one of the two")
        for i in segments:
            if laws[i] is not None:
                raise ModelError(f"{where}.segments", f"segment {i} already has a crush law")
            if "yield_force" in entry:
                f_y, k_h = _typed(f"{where}.yield_force", entry["yield_force"], float), \
                    _typed(f"{where}.hardening", entry.get("hardening", 0.0), float)
                if not f_y > 0:
                    raise ModelError(f"{where}.yield_force", f"must be > 0 N, got {f_y!r}")
                if not 0 <= k_h < stiffness[i]:
                    raise ModelError(f"{where}.hardening", f"must be >= 0 and < the elastic slope "
                                     f"{stiffness[i]:g} N/m of segment {i}, got {k_h!r}")
                laws[i] = CrushLaw.bilinear(stiffness[i], f_y, k_h)
            else:
                laws[i] = CrushLaw(_points(f"{where}.compression", entry["compression"]),
                                   _points(f"{where}.tension", entry.get("tension", [])))
                problem = laws[i].check(where)
                if problem:
                    raise ModelError(where, problem.split(": ", 1)[-1])
                stiffness[i] = laws[i].elastic
    return tuple(laws)


def _default_exponent(law: str) -> float:
    return 1.5 if law == HERTZ else 1.0


def _stackup(flat: dict[str, Any]) -> ContactLaw | None:
    """[stackup]'s law, or None (Model.stackup_contact's default). Keys left out: the law
    kelvin-voigt, no damping, the law's own exponent, the stiffness Model.stackup_contact's."""
    given = {key: flat[f"stackup.{key}"] for key in _CONTACT_KEYS if f"stackup.{key}" in flat}
    if not given:
        return None
    law = given.get("law", KELVIN_VOIGT)
    return ContactLaw(law=law, stiffness=given.get("stiffness"), damping=given.get("damping", 0.0),
                      restitution=given.get("restitution"), exponent=given.get("exponent", _default_exponent(law)))


def _occupant(flat: dict[str, Any], n: int) -> Occupant | None:
    """[occupant]: mass, slack, stiffness required; anchor (default the rear mass) and damping optional."""
    keys = [k for k in flat if k.startswith("occupant.")]
    if not keys:
        return None
    for key in ("mass", "slack", "stiffness"):
        if f"occupant.{key}" not in flat:
            raise ModelError(f"occupant.{key}", "missing (mass kg, slack m, stiffness N/m are required)")
    return Occupant(mass=flat["occupant.mass"], anchor=flat.get("occupant.anchor", n - 1),
                    slack=flat["occupant.slack"], stiffness=flat["occupant.stiffness"],
                    damping=flat.get("occupant.damping", 0.0))


def _points(where: str, value: Any) -> tuple[tuple[float, float], ...]:
    if not (isinstance(value, list) and all(isinstance(p, list) and len(p) == 2 and all(_is_number(x) for x in p)
                                            for p in value)):
        raise ModelError(where, f"must be a list of [deflection m, force N] pairs, got {value!r}")
    return tuple((float(d), float(f)) for d, f in value)


def to_dict(model: Model) -> dict[str, Any]:
    """The scenario table of a Model (lists written out), the inverse of `from_dict`."""
    vehicle: dict[str, Any] = {"masses": list(model.masses), "length": model.length,
                               "stiffness": list(model.stiffness), "damping": list(model.damping)}
    if model.has_crush:  # one table per distinct law, with the segments that share it
        laws: dict = {}
        for i, law in enumerate(model.crush):
            if law is not None:
                laws.setdefault(law, []).append(i)
        vehicle["crush"] = [{"segments": segments,
                             "compression": [[float(d), float(f)] for d, f in law.compression],
                             **({"tension": [[float(d), float(f)] for d, f in law.tension]} if law.tension else {})}
                            for law, segments in laws.items()]
    extra = {}
    if model.occupant is not None:
        o = model.occupant
        extra["occupant"] = {"mass": o.mass, "anchor": o.anchor, "slack": o.slack, "stiffness": o.stiffness,
                             "damping": o.damping}
    return {
        "name": model.name,
        "vehicle": vehicle,
        **extra,
        "impact": {"speed": model.speed, "moving": model.moving},
        "wall": {"stiffness": model.wall_stiffness, "gap": model.gap,
                 **({"damping": model.wall_damping} if model.wall_damping else {}),
                 **({"law": model.wall_law, "exponent": model.wall_exponent} if model.wall_law != KELVIN_VOIGT else {}),
                 **({"restitution": model.wall_restitution} if model.wall_restitution is not None else {})},
        **_stackup_table(model),
        "time": {"duration": model.duration, "step": model.step},
        **({"fitted": {"test": model.fitted.test, "channels": list(model.fitted.channels),
                       "window_s": list(model.fitted.window_s)}} if model.fitted else {}),
    }


def _stackup_table(model: Model) -> dict[str, Any]:
    table: dict[str, Any] = {} if model.min_length in (Model.min_length, None) else {"min_length": model.min_length}
    law = model.stackup
    if law is not None:
        table.update({"law": law.law, "exponent": law.exponent,
                      **({"stiffness": law.stiffness} if law.stiffness is not None else {}),
                      **({"damping": law.damping} if law.damping else {}),
                      **({"restitution": law.restitution} if law.restitution is not None else {})})
    return {"stackup": table} if table else {}


# TOML's basic string (toml.io/en/v1.0.0#string): a quotation mark, a backslash and every
# control character but tab must be escaped (DEL too); the rest is written as it is, in UTF-8.
# json.dumps was not that: it wrote an emoji as a surrogate pair (\ud83d\ude97), which TOML
# refuses, so calibrate and fit wrote files they could not read back.
_TOML_ESCAPES = {'"': '\\"', "\\": "\\\\", "\b": "\\b", "\t": "\\t", "\n": "\\n", "\f": "\\f", "\r": "\\r"}


def toml_string(text: str) -> str:
    """`text` as a TOML basic string, quotes included; a lone surrogate (not a character,
    so not in any file) becomes U+FFFD."""
    out = []
    for ch in text:
        code = ord(ch)
        if ch in _TOML_ESCAPES:
            out.append(_TOML_ESCAPES[ch])
        elif code < 0x20 or code == 0x7F:
            out.append(f"\\u{code:04X}")
        elif 0xD800 <= code <= 0xDFFF:
            out.append("\ufffd")
        else:
            out.append(ch)
    return '"' + "".join(out) + '"'


def to_toml(model: Model) -> str:
    """The scenario file of a Model: `load_text(to_toml(m))` gives m back (floats by repr)."""
    table = to_dict(model)
    n, first = model.n, model.masses[0]
    if len(set(model.masses)) == 1 and (first * n) / n == first:  # equal masses: count and total, lossless
        table["vehicle"] = {"masses": n, "total_mass": first * n, **{k: v for k, v in table["vehicle"].items()
                                                                    if k != "masses"}}
    for key in ("stiffness", "damping"):  # one value for a uniform chain: lossless, and reads better
        values = table["vehicle"][key]
        if values and len(set(values)) == 1:
            table["vehicle"][key] = values[0]
    if model.description:
        table["description"] = model.description
    value = lambda v: toml_string(v) if isinstance(v, str) else (  # noqa: E731
        "[" + ", ".join(map(toml_string, v)) + "]") if isinstance(v, list) and v and isinstance(v[0], str) \
        else str(v) if isinstance(v, int) else (
        "[" + ", ".join(repr(float(x)) for x in v) + "]" if isinstance(v, list) else repr(float(v)))
    pairs = lambda pts: "[" + ", ".join(f"[{d!r}, {f!r}]" for d, f in pts) + "]"  # noqa: E731
    lines = [f"{k} = {value(v)}" for k, v in table.items() if not isinstance(v, dict)]
    for section, items in table.items():
        if isinstance(items, dict):
            lines += ["", f"[{section}]"] + [f"{k} = {value(v)}" for k, v in items.items() if k != "crush"]
            for entry in items.get("crush", []):
                lines += ["", f"[[{section}.crush]]", f"segments = {entry['segments']}",
                          f"compression = {pairs(entry['compression'])}"]
                if entry.get("tension"):
                    lines.append(f"tension = {pairs(entry['tension'])}")
    return "\n".join(lines) + "\n"


def _flatten(data: dict[str, Any], schema: dict[str, Any], prefix: str) -> dict[str, Any]:
    flat: dict[str, Any] = {}
    for key, value in data.items():
        where = f"{prefix}{key}"
        if key not in schema:
            allowed = ", ".join(f"{prefix}{k}" for k in schema)
            raise ModelError(where, f"unknown key; allowed: {allowed}")
        kind = schema[key]
        if isinstance(kind, dict):
            if not isinstance(value, dict):
                raise ModelError(where, "must be a table [" + where + "]")
            flat.update(_flatten(value, kind, where + "."))
        else:
            flat[where] = _typed(where, value, kind)
    return flat


def _required(schema: dict[str, Any], prefix: str) -> list[str]:
    keys = []
    for key, kind in schema.items():
        keys += _required(kind, f"{prefix}{key}.") if isinstance(kind, dict) else [f"{prefix}{key}"]
    return keys


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def _float(where: str, value: int | float) -> float:
    try:
        return float(value)
    except OverflowError:  # a TOML integer beyond any float
        raise ModelError(where, f"must be a finite number, got an integer of {len(str(abs(value)))} digits") from None


def _typed(where: str, value: Any, kind: Any) -> Any:
    if kind is str:
        if not isinstance(value, str):
            raise ModelError(where, f"must be a string, got {value!r}")
        return value
    if kind is float:
        if not _is_number(value):
            raise ModelError(where, f"must be a number, got {value!r}")
        return _float(where, value)
    if kind == "masses":
        if isinstance(value, int) and not isinstance(value, bool):
            return value
        if isinstance(value, list) and all(_is_number(v) for v in value):
            return [_float(where, v) for v in value]
        raise ModelError(where, f"must be an integer count or a list of kg, got {value!r}")
    if kind == "index":
        if isinstance(value, int) and not isinstance(value, bool):
            return value
        raise ModelError(where, f"must be an integer mass index, got {value!r}")
    if kind == "crush":
        if isinstance(value, list) and all(isinstance(v, dict) for v in value):
            return value
        raise ModelError(where, "must be an array of tables [[vehicle.crush]]")
    if kind == "channels":
        if isinstance(value, list) and value and all(v in FIT_CHANNELS for v in value) and len(set(value)) == len(value):
            return [str(v) for v in value]
        raise ModelError(where, f"must be a list of distinct channels of {', '.join(FIT_CHANNELS)}, got {value!r}")
    if kind == "window":
        if (isinstance(value, list) and len(value) == 2 and all(_is_number(v) for v in value)
                and 0 <= value[0] < value[1] <= 10):
            return [float(v) for v in value]
        raise ModelError(where, f"must be [start, end] in s from first contact, 0 <= start < end <= 10, got {value!r}")
    if kind == "segments":
        if _is_number(value):
            return _float(where, value)
        if isinstance(value, list) and all(_is_number(v) for v in value):
            return [_float(where, v) for v in value]
        raise ModelError(where, f"must be a number or a list of numbers, got {value!r}")
    raise AssertionError(kind)


def _per_segment(value: float | list[float], n: int, where: str) -> tuple[float, ...]:
    if isinstance(value, list):
        if len(value) != n - 1:
            raise ModelError(where, f"list has {len(value)} values, expected {n - 1} (masses - 1, front to rear)")
        return tuple(value)
    return (value,) * (n - 1)


__all__ = ["MAX_CELLS", "MAX_MASSES", "ModelError", "from_dict", "load_file", "load_preset",
           "load_text", "preset_names", "preset_text", "to_dict", "to_toml"]
