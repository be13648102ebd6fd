"""Scene files: TOML in the units people use, validated once and converted to SI.

A scene file names each quantity with its unit (``thickness_um``, ``intensity_mW_cm2``); the
dataclasses returned here hold SI values under the same names without the suffix
(``strip.thickness`` in m, ``stage.intensity`` in W/m²). Everything the loader accepts is
described by the declarative schema ``SCHEMA`` / ``STAGE_KEYS`` below; the few rules that tie
two keys together live in the ``_check_*`` functions. Every problem is a ``SceneError`` whose
message names the file, the dotted key, the value and what is allowed.

Pure Python: no Taichi here, so scene errors are reported without starting a backend.
"""

from __future__ import annotations

import copy
import difflib
import math
import re
import sys
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable, Mapping, NoReturn

from lcetaichi.errors import LceError

__all__ = [
    "SceneError",
    "Scene",
    "Strip",
    "Material",
    "Dynamics",
    "Mesh",
    "Light",
    "Output",
    "Stage",
    "SCHEMA",
    "STAGE_KEYS",
    "PRESETS",
    "load_scene",
    "scene_from_dict",
    "apply_preset",
]


class SceneError(LceError, ValueError):
    """An invalid scene file, scene dict or ``--set`` override.

    The message is always one printable line: any control or unprintable character that reaches
    it (from a key name, a ``--set`` argument or the file name) is shown escaped.
    """

    def __init__(self, message: str):
        super().__init__(_printable(str(message)))


# --------------------------------------------------------------------------------------------
# Dataclasses (SI units)


@dataclass(frozen=True)
class Strip:
    length: float  # relaxed length L0, m
    thickness: float  # relaxed thickness h0, m
    director_deg: float  # director angle from the strip axis, degrees (0 along, 90 across)
    boundary: str  # "clamped" | "pinned" | "free"
    prestrain: float  # end compression eps, clamp distance L0 (1 - eps)
    initial: str  # "down" | "up" | "flat"
    imperfection: float | None  # initial shape perturbation amplitude, m; None = engine default


@dataclass(frozen=True)
class Material:
    shear_modulus: float  # mu, Pa
    bulk_modulus: float  # K, Pa
    gent_jm: float  # Gent locking parameter Jm, dimensionless
    density: float  # rho, kg/m^3
    coupling: float  # a in alpha dS = -a mu n_c (SPEC section 2), dimensionless
    viscosity: float  # Kelvin-Voigt eta, Pa s


@dataclass(frozen=True)
class Dynamics:
    mass_damping_ratio: float  # mass-proportional damping, fraction of critical for mode 1
    mass_scaling: float  # factor on the lumped masses
    bulk_scaling: float  # factor on the bulk modulus (a speed knob: the bulk wave sets the step)
    steady_tolerance: float  # relative criterion that ends a "steady" stage
    max_steady: float | None  # cap on a "steady" stage, s; None = no cap


@dataclass(frozen=True)
class Mesh:
    rows: int  # element rows through the thickness
    dt_factor: float  # safety factor C on the stable time step
    float_bits: int  # 32 | 64
    aspect: float  # element length along the strip over element thickness


@dataclass(frozen=True)
class Light:
    saturation_intensity: float  # I_s, W/m^2
    penetration_depth: float  # d of an all-trans material, m
    time_scale: float  # R = tau * omega_1, dimensionless
    cis_lifetime: float  # physical cis lifetime tau, s
    column_width: float | None  # attenuation column width, m; None = engine default
    mask_offset: float  # default lab-mask centre sits this far right of mid-span, m
    pass_interval_rad: float  # light pass (and trajectory sample) every this many rad of mode 1


@dataclass(frozen=True)
class Output:
    snapshots: int  # snapshots written over the run
    frames: int  # GIF frames (0 = no GIF)
    render: bool  # draw frames and snapshots at all
    checkpoint_steps: int  # write a checkpoint every this many steps (0 = never)


@dataclass(frozen=True)
class Stage:
    duration: float | None  # s; None = run until steady
    light: str  # "on" | "off"
    intensity: float  # W/m^2 (read only when the light is on)
    mask: str  # "uniform" | "aperture" | "screen" | "intervals" | "material"
    width: float | None  # aperture/screen/material width, m
    center: float | None  # mask centre, m; None = mid-span (the engine resolves it)
    intervals: tuple[tuple[float, float], ...] | None  # lit (or isomerizable) intervals, m
    ramp: float  # s, linear ramp of intensity (or of width, with start_width) from the stage start
    start_width: float | None  # width at the start of the ramp, m
    # Prescribed cis fraction (no light model): uniform value, or (bottom, top) linear through
    # the reference thickness with bottom = lit face y = 0.
    cis_fraction: float | tuple[float, float] | None

    @property
    def steady(self) -> bool:
        """True when the stage runs until steady rather than for a fixed time."""
        return self.duration is None

    @property
    def lit(self) -> bool:
        return self.light == "on"


@dataclass(frozen=True)
class Scene:
    name: str
    path: Path | None  # scene file, None for a scene built from a dict
    strip: Strip
    material: Material
    dynamics: Dynamics
    mesh: Mesh
    light: Light
    output: Output
    stages: tuple[Stage, ...]
    # The fully defaulted scene in the file's units, JSON-serialisable (None = absent); feeding
    # it back to scene_from_dict gives the same scene.
    raw: dict


# --------------------------------------------------------------------------------------------
# Value formatting and error locations

_ABSENT = object()

_ESCAPES = {"\b": "\\b", "\t": "\\t", "\n": "\\n", "\f": "\\f", "\r": "\\r"}
_MAX_SHOWN = 100  # longest value, key or --set argument quoted in a message, in characters
_BARE_KEY = re.compile(r"[A-Za-z0-9_-]+")


def _escape(c: str) -> str:
    if c.isprintable():
        return c
    if c in _ESCAPES:
        return _ESCAPES[c]
    return f"\\u{ord(c):04x}" if ord(c) <= 0xFFFF else f"\\U{ord(c):08x}"


def _printable(text: str) -> str:
    """``text`` with control and other unprintable characters escaped (TOML style): one line."""
    return text if text.isprintable() else "".join(map(_escape, text))


def _clip(text: str, limit: int = _MAX_SHOWN, *, count: bool = True) -> str:
    """``text`` shortened to about ``limit`` characters (saying how long it was, with ``count``)."""
    if len(text) <= limit:
        return text
    return f"{text[:limit - 30]}... ({len(text)} characters)" if count else text[:limit - 3] + "..."


def _plain(text: str) -> str:
    """User text (a --set argument, a key) as shown in a message: printable, one line, short."""
    return _clip(_printable(text))


def _key(name: Any) -> str:
    """One part of a dotted key as shown in messages: bare when TOML allows it, else quoted."""
    name = str(name)
    return name if _BARE_KEY.fullmatch(name) and len(name) <= _MAX_SHOWN else _fmt(name)


def _fmt(value: Any) -> str:
    """A value as it would be written in TOML, for messages (long or deep values abridged)."""
    return _clip(_fmt_full(value, 0), count=False)


def _fmt_full(value: Any, depth: int) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        out, size = [], 0
        for c in value:
            shown = {"\\": "\\\\", '"': '\\"'}.get(c) or _escape(c)
            size += len(shown)
            if size > _MAX_SHOWN - 30:
                return '"' + "".join(out) + f'..." ({len(value)} characters)'
            out.append(shown)
        return '"' + "".join(out) + '"'
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, int) and value.bit_length() > 200:  # ~60 digits; str() refuses > 4300 digits
        if value.bit_length() <= 14000:
            digits = str(abs(value))
            return f"{'-' if value < 0 else ''}{digits[:20]}... ({len(digits)} digits)"
        return f"{'-' if value < 0 else ''}(an integer of about {int(value.bit_length() * math.log10(2))} digits)"
    if isinstance(value, (list, tuple)):
        if depth >= 4:
            return "[...]"
        return "[" + ", ".join(_fmt_full(v, depth + 1) for v in list(value)[:20]) + (", ...]" if len(value) > 20 else "]")
    if isinstance(value, dict):
        if depth >= 4:
            return "{...}"
        items = [f"{_key(k)} = {_fmt_full(v, depth + 1)}" for k, v in list(value.items())[:20]]
        return "{" + ", ".join(items) + (", ...}" if len(value) > 20 else "}")
    return _printable(str(value))


def _to_si(value: float, scale: float) -> float:
    # Dividing by 1e6 rather than multiplying by 1e-6 keeps 30 um == 3e-05 m exactly.
    return value * scale if scale >= 1 else value / (1 / scale)


def _num(x: float) -> str:
    return format(x, "g")


def _type_name(value: Any) -> str:
    names = {bool: "boolean", int: "integer", float: "float", str: "string", list: "array", dict: "table"}
    return names.get(type(value), type(value).__name__)


def _alternatives(items: Iterable[str]) -> str:
    items = list(items)
    return items[0] if len(items) == 1 else ", ".join(items[:-1]) + " or " + items[-1]


def _suggest(word: str, options: Iterable[str]) -> str | None:
    close = difflib.get_close_matches(word, list(options), n=1, cutoff=0.6)
    return close[0] if close else None


@dataclass(frozen=True)
class _Context:
    source: str  # file name (or "<dict>") that starts every message
    overridden: frozenset[str]  # dotted keys set by --set, to say so in messages

    def override_of(self, key: str) -> str | None:
        for o in sorted(self.overridden):
            if key == o or key.startswith(o + ".") or o.startswith(key + "."):
                return o
        return None


@dataclass(frozen=True)
class _Where:
    ctx: _Context
    key: str  # dotted key, e.g. "stages.1.width_um"
    allowed: str | None = None  # replaces what a failure at exactly this key says is allowed

    def child(self, sub: str | int) -> _Where:
        return _Where(self.ctx, f"{self.key}.{_key(sub)}" if self.key else _key(sub))

    def allowing(self, allowed: str) -> _Where:
        return _Where(self.ctx, self.key, allowed)

    def fail(self, value: Any, problem: str, allowed: str | None = None) -> NoReturn:
        text = f"{self.ctx.source}: {self.key}"
        if value is not _ABSENT:
            text += f" = {_fmt(value)}"
        origin = self.ctx.override_of(self.key)
        if origin is not None:
            text += f" (from --set {origin})"
        text += f" {problem}"
        allowed = self.allowed or allowed
        if allowed:
            text += f": must be {allowed}"
        raise SceneError(text)

    def unknown(self, name: str, valid: Iterable[str]) -> NoReturn:
        """An unknown key in the table at self.key, with the closest valid key suggested."""
        valid = list(valid)
        key = self.child(name).key
        text = f"{self.ctx.source}: unknown key {key}"
        origin = self.ctx.override_of(key)
        if origin is not None:
            text += f" (from --set {origin})"
        hint = _suggest(name, valid) if len(name) <= _MAX_SHOWN else None
        if hint is not None:
            text += f" (did you mean {self.child(hint).key}?)"
        text += f"; valid keys in [{self.key}]: {', '.join(valid)}"
        raise SceneError(text)


# --------------------------------------------------------------------------------------------
# Value types of the schema. Each says which Python types it accepts, describes what it allows
# (the text after "must be" in messages) and converts a raw value to (raw, SI).


class _Number:
    def __init__(self, *, gt=None, ge=None, lt=None, le=None, unit="", scale=1.0, integer=False):
        self.gt, self.ge, self.lt, self.le = gt, ge, lt, le
        self.unit, self.scale, self.integer = unit, scale, integer

    def accepts(self, value: Any) -> bool:
        if isinstance(value, bool):  # bool is an int subclass in Python; never a number here
            return False
        return isinstance(value, int) if self.integer else isinstance(value, (int, float))

    def _text(self, *lead: str) -> str:
        bounds = ((">", self.gt), (">=", self.ge), ("<", self.lt), ("<=", self.le))
        parts = [*lead, " and ".join(f"{op} {_num(b)}" for op, b in bounds if b is not None)]
        if self.unit:
            parts.append(f"({self.unit})")
        return " ".join(p for p in parts if p)

    def range_text(self) -> str:
        """The bounds alone, e.g. '> 0 and <= 100000 (micrometres)'."""
        return self._text() if any(b is not None for b in (self.gt, self.ge, self.lt, self.le)) else (
            self._text("any number"))

    def describe(self) -> str:
        return self._text("an integer" if self.integer else "a number")

    def convert(self, value: Any, where: _Where) -> tuple[Any, Any]:
        if not self.integer:
            try:
                value = float(value)
            except OverflowError:  # an integer beyond the largest float
                where.fail(value, "is out of range (too large for a float)", self.range_text())
            if not math.isfinite(value):
                where.fail(value, "is not a finite number", self.range_text())
        if ((self.gt is not None and not value > self.gt) or (self.ge is not None and not value >= self.ge)
                or (self.lt is not None and not value < self.lt) or (self.le is not None and not value <= self.le)):
            where.fail(value, "is out of range", self.range_text())
        if self.integer:
            return value, value
        si = _to_si(value, self.scale)
        # A value in range in the file's units can still overflow to inf or underflow to 0 in SI.
        if not math.isfinite(si):
            where.fail(value, "is out of range (too large: it overflows once converted to SI units)",
                       self.range_text())
        # Subnormal counts as underflow too: with flush-to-zero (set by some numeric libraries) it is 0.
        if value != 0 and abs(si) < sys.float_info.min:
            where.fail(value, "is out of range (too small: it underflows once converted to SI units)",
                       self.range_text())
        return value, si


class _Choice:
    def __init__(self, options: Mapping[Any, Any] | Iterable[Any]):
        self.options = dict(options) if isinstance(options, Mapping) else {o: o for o in options}

    def accepts(self, value: Any) -> bool:
        return any(type(value) is type(o) for o in self.options)

    def describe(self) -> str:
        names = [_fmt(o) for o in self.options]
        return names[0] if len(names) == 1 else "one of " + _alternatives(names)

    def convert(self, value: Any, where: _Where) -> tuple[Any, Any]:
        for option, si in self.options.items():
            if type(value) is type(option) and value == option:
                return value, si
        problem = "is not a valid choice"
        if isinstance(value, str):
            hint = _suggest(value, [o for o in self.options if isinstance(o, str)])
            if hint is not None:
                problem += f" (did you mean {_fmt(hint)}?)"
        where.fail(value, problem, self.describe())


class _Flag:
    def accepts(self, value: Any) -> bool:
        return isinstance(value, bool)

    def describe(self) -> str:
        return "true or false"

    def convert(self, value: Any, where: _Where) -> tuple[Any, Any]:
        return value, value


class _Name:
    PATTERN = re.compile(r"[A-Za-z0-9._-]+")
    MAX_LENGTH = 128  # a folder name: well under the 255 bytes file systems allow

    def accepts(self, value: Any) -> bool:
        return isinstance(value, str)

    def describe(self) -> str:
        return (f'a plain name of letters, digits, ".", "_" and "-" (no "/", no ".."), '
                f"at most {self.MAX_LENGTH} characters")

    def convert(self, value: Any, where: _Where) -> tuple[Any, Any]:
        # The name becomes the default output folder runs/<name>: it must stay inside runs/.
        if not self.PATTERN.fullmatch(value) or ".." in value or value == ".":
            where.fail(value, "is not a valid name", self.describe())
        if len(value) > self.MAX_LENGTH:
            where.fail(value, "is too long", self.describe())
        return value, value


class _AnyOf:
    def __init__(self, *alternatives):
        self.alternatives = alternatives

    def accepts(self, value: Any) -> bool:
        return any(a.accepts(value) for a in self.alternatives)

    def describe(self) -> str:
        items = []
        for a in self.alternatives:
            items += [_fmt(o) for o in a.options] if isinstance(a, _Choice) else [a.describe()]
        return _alternatives(items)

    def convert(self, value: Any, where: _Where) -> tuple[Any, Any]:
        chosen = next(a for a in self.alternatives if a.accepts(value))
        return chosen.convert(value, where.allowing(self.describe()))


class _Intervals:
    def __init__(self, unit: str, scale: float):
        self.unit, self.scale = unit, scale

    def accepts(self, value: Any) -> bool:
        return isinstance(value, list)

    def pair_text(self) -> str:
        return f"a pair [a, b] of finite numbers with a < b ({self.unit})"

    def describe(self) -> str:
        return f"a non-empty list of [a, b] pairs of numbers with a < b ({self.unit})"

    def convert(self, value: Any, where: _Where) -> tuple[Any, Any]:
        if not value:
            where.fail(value, "is empty", self.describe())
        raw, si = [], []
        for i, pair in enumerate(value):
            at = where.child(i)
            ok = (isinstance(pair, list) and len(pair) == 2
                  and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in pair))
            if not ok:
                at.fail(pair, "is not a valid interval", self.pair_text())
            try:
                a, b = float(pair[0]), float(pair[1])
            except OverflowError:  # an integer beyond the largest float
                a = b = math.inf
            if not (math.isfinite(a) and math.isfinite(b)):
                at.fail(pair, "is not a valid interval (not finite)", self.pair_text())
            if not a < b:
                at.fail(pair, "is not a valid interval (a >= b)", self.pair_text())
            sa, sb = _to_si(a, self.scale), _to_si(b, self.scale)
            if not (math.isfinite(sa) and math.isfinite(sb) and sa < sb):
                at.fail(pair, "is not a valid interval (a >= b once converted to SI units: the values are "
                              "too small or too large)", self.pair_text())
            raw.append([a, b])
            si.append((sa, sb))
        return raw, tuple(si)


class _Pair:
    """A table of two named numbers, e.g. {bottom = 0.8, top = 0.1}; SI value is the tuple."""

    def __init__(self, names: tuple[str, str], item: _Number):
        self.names, self.item = names, item

    def accepts(self, value: Any) -> bool:
        return isinstance(value, dict)

    def describe(self) -> str:
        return ("a table {" + ", ".join(f"{n} = {v}" for n, v in zip(self.names, "xy")) + "} with each "
                + self.item.range_text())

    def convert(self, value: Any, where: _Where) -> tuple[Any, Any]:
        for name in value:
            if name not in self.names:
                where.unknown(name, self.names)
        raw = {}
        for name in self.names:
            at = where.child(name)
            if value.get(name) is None:
                at.fail(_ABSENT, "is missing", self.item.describe())
            if not self.item.accepts(value[name]):
                at.fail(value[name], f"has the wrong type ({_type_name(value[name])})", self.item.describe())
            raw[name] = self.item.convert(value[name], at)[0]
        return raw, tuple(raw[n] for n in self.names)


# --------------------------------------------------------------------------------------------
# The schema


@dataclass(frozen=True)
class Key:
    """One scene key: TOML name, dataclass field, value type and default (file units; None = absent)."""

    name: str
    attr: str
    type: Any
    default: Any = None


UM = dict(unit="micrometres", scale=1e-6)
SECONDS = dict(unit="seconds", scale=1.0)
MW_CM2 = dict(unit="mW/cm^2", scale=10.0)  # 1 mW/cm^2 = 10 W/m^2

SCHEMA: dict[str, tuple[Key, ...]] = {
    "strip": (
        Key("length_um", "length", _Number(gt=0, le=1e5, **UM), 1000.0),
        Key("thickness_um", "thickness", _Number(gt=0, le=1e4, **UM), 30.0),
        Key("director", "director_deg",
            _AnyOf(_Choice({"along": 0.0, "across": 90.0}), _Number(ge=-180, le=180, unit="degrees")), "along"),
        Key("boundary", "boundary", _Choice(["clamped", "pinned", "free"]), "clamped"),
        Key("prestrain", "prestrain", _Number(ge=0, lt=1), 0.3),
        Key("initial", "initial", _Choice(["down", "up", "flat"]), "down"),
        Key("imperfection_um", "imperfection", _Number(ge=0, **UM)),
    ),
    "material": (
        Key("shear_modulus_kPa", "shear_modulus", _Number(gt=0, unit="kPa", scale=1e3), 570.0),
        Key("bulk_modulus_MPa", "bulk_modulus", _Number(gt=0, unit="MPa", scale=1e6), 28.0),
        Key("gent_Jm", "gent_jm", _Number(gt=0, le=1e6), 30.0),
        Key("density_kg_m3", "density", _Number(gt=0, unit="kg/m^3"), 1100.0),
        Key("coupling", "coupling", _Number(ge=0, le=10), 1.27),
        Key("viscosity_Pa_s", "viscosity", _Number(ge=0, unit="Pa s"), 0.0),
    ),
    "dynamics": (
        Key("mass_damping_ratio", "mass_damping_ratio", _Number(ge=0, le=100), 1.0),
        Key("mass_scaling", "mass_scaling", _Number(gt=0, le=1e6), 1.0),
        # K x bulk_scaling is what the engine uses: 0.2 (K ~ 10 mu) doubles the stable step
        # (SPEC section 2); the draft and standard presets use it, measured in docs/performance.md.
        Key("bulk_scaling", "bulk_scaling", _Number(gt=0, le=1), 1.0),
        Key("steady_tolerance", "steady_tolerance", _Number(gt=0, lt=1), 1e-6),
        Key("max_steady_s", "max_steady", _Number(gt=0, **SECONDS)),
    ),
    "mesh": (
        Key("rows", "rows", _Number(ge=1, le=64, integer=True), 4),
        # Above the stable limit is allowed on purpose (stability studies); the engine warns.
        Key("dt_factor", "dt_factor", _Number(gt=0, le=10), 0.5),
        Key("float_bits", "float_bits", _Choice([32, 64]), 64),
        Key("aspect", "aspect", _Number(ge=0.25, le=8), 2.0),
    ),
    "light": (
        Key("saturation_intensity_mW_cm2", "saturation_intensity", _Number(gt=0, **MW_CM2), 16.4),
        Key("penetration_depth_um", "penetration_depth", _Number(gt=0, **UM), 4.56),
        Key("time_scale", "time_scale", _Number(gt=0), 300.0),
        Key("cis_lifetime_s", "cis_lifetime", _Number(gt=0, **SECONDS), 1.0),
        Key("column_width_um", "column_width", _Number(gt=0, **UM)),
        # The imperfection (SPEC section 4): no optical setup is centred to the micrometre, and a
        # perfectly symmetric strip under a perfectly centred mask stalls at the symmetric
        # saddle.  Applies to aperture/screen stages without center_um.
        Key("mask_offset_um", "mask_offset", _Number(ge=-1e4, le=1e4, **UM), 2.0),
        # How often the light pass (attenuation through the deformed strip, isomerization) runs,
        # in radians of the first bending mode; trajectory samples and steady checks share it.
        Key("pass_interval_rad", "pass_interval_rad", _Number(ge=0.001, le=10), 0.05),
    ),
    "output": (
        Key("snapshots", "snapshots", _Number(ge=2, le=10000, integer=True), 40),
        Key("frames", "frames", _Number(ge=0, le=10000, integer=True), 40),
        Key("render", "render", _Flag(), True),
        Key("checkpoint_steps", "checkpoint_steps", _Number(ge=0, le=1e12, integer=True), 50000),
    ),
}

MASKS = ("uniform", "aperture", "screen", "intervals", "material")

STAGE_KEYS: tuple[Key, ...] = (
    Key("duration", "duration", _AnyOf(_Choice({"steady": None}), _Number(gt=0, **SECONDS)), "steady"),
    Key("light", "light", _Choice(["on", "off"])),  # default depends on intensity: see _check_stage
    Key("intensity_mW_cm2", "intensity", _Number(ge=0, le=1e7, **MW_CM2), 0.0),
    Key("mask", "mask", _Choice(MASKS), "uniform"),
    Key("width_um", "width", _Number(gt=0, **UM)),
    Key("center_um", "center", _Number(**UM)),
    Key("intervals_um", "intervals", _Intervals(**UM)),
    Key("ramp_s", "ramp", _Number(ge=0, **SECONDS), 0.0),
    Key("start_width_um", "start_width", _Number(gt=0, **UM)),
    Key("cis_fraction", "cis_fraction",
        _AnyOf(_Number(ge=0, le=1), _Pair(("bottom", "top"), _Number(ge=0, le=1)))),
)

_STAGE_KEY = {k.name: k for k in STAGE_KEYS}

TOP_KEYS: tuple[Key, ...] = (Key("name", "name", _Name()),)

_SECTION_TYPES = {"strip": Strip, "material": Material, "dynamics": Dynamics, "mesh": Mesh,
                  "light": Light, "output": Output}

# Chosen from the speed-accuracy table (docs/performance.md, benchmarks/speed_accuracy.py): the
# headline scene keeps its outcome at each, draft in ~30 s and standard in under 2 min on 2 cores;
# fine is the table's reference (every knob at its accurate default, rows 4).
_FAST = ["light.pass_interval_rad=0.2", "mesh.dt_factor=0.8", "dynamics.bulk_scaling=0.2",
         "light.time_scale=150"]
PRESETS: dict[str, list[str]] = {
    "draft": ["mesh.rows=2"] + _FAST,
    "standard": ["mesh.rows=3"] + _FAST,
    "fine": ["mesh.rows=4", "light.pass_interval_rad=0.05", "mesh.dt_factor=0.5",
             "dynamics.bulk_scaling=1", "light.time_scale=300"],
}


def apply_preset(name: str) -> list[str]:
    """The overrides of a named preset (apply them before the user's own --set)."""
    if name not in PRESETS:
        hint = _suggest(name, PRESETS)
        extra = f" (did you mean {_fmt(hint)}?)" if hint else ""
        raise SceneError(f"--preset {_fmt(name)} is not a preset{extra}: must be one of "
                         + _alternatives(_fmt(p) for p in PRESETS))
    return list(PRESETS[name])


# --------------------------------------------------------------------------------------------
# Validation


def _table(where: _Where, value: Any, hint: str) -> dict:
    if not isinstance(value, dict):
        where.fail(value, f"has the wrong type ({_type_name(value)})", hint)
    return value


def _read_keys(table: dict, keys: tuple[Key, ...], where: _Where) -> tuple[dict, dict]:
    """Validate one table against its keys: (raw values in file units, SI values by attr)."""
    by_name = {k.name: k for k in keys}
    for name in table:
        if name not in by_name:
            where.unknown(name, by_name)
    raw, si = {}, {}
    for key in keys:
        value = table.get(key.name)
        if value is None:
            value = key.default
        at = where.child(key.name)
        if value is None:
            raw[key.name], si[key.attr] = None, None
            continue
        if not key.type.accepts(value):
            at.fail(value, f"has the wrong type ({_type_name(value)})", key.type.describe())
        raw[key.name], si[key.attr] = key.type.convert(value, at)
    return raw, si


def _check_strip(raw: dict, si: dict, where: _Where) -> None:
    if not si["thickness"] < si["length"]:
        where.child("thickness_um").fail(
            raw["thickness_um"], "is out of range", f"< strip.length_um = {_num(raw['length_um'])} (micrometres)")


def _check_material(raw: dict, si: dict, where: _Where) -> None:
    if not si["bulk_modulus"] > si["shear_modulus"]:
        where.child("bulk_modulus_MPa").fail(
            raw["bulk_modulus_MPa"], "is out of range",
            f"> material.shear_modulus_kPa = {_num(raw['shear_modulus_kPa'])} "
            f"(i.e. > {_num(si['shear_modulus'] / 1e6)} MPa)")


def _check_stage(table: dict, raw: dict, si: dict, where: _Where) -> None:
    if raw["light"] is None:
        raw["light"] = si["light"] = "on" if table.get("intensity_mW_cm2") is not None else "off"
    mask = raw["mask"]
    needs_width = mask in ("aperture", "screen") or (mask == "material" and raw["intervals_um"] is None)
    if needs_width and raw["width_um"] is None:
        need = "intervals_um or width_um" if mask == "material" else "width_um"
        where.child("width_um").fail(
            _ABSENT, f"is missing: mask = {_fmt(mask)} needs {need}", _STAGE_KEY["width_um"].type.describe())
    if mask == "intervals" and raw["intervals_um"] is None:
        where.child("intervals_um").fail(
            _ABSENT, 'is missing: mask = "intervals" needs it', _STAGE_KEY["intervals_um"].type.describe())
    if table.get("mask") is None:
        # A width without a mask would silently light the whole strip: almost surely a forgotten mask.
        for name in ("width_um", "intervals_um", "center_um"):
            if raw[name] is not None:
                where.child(name).fail(
                    raw[name], 'is given but mask is not (it defaults to "uniform", which ignores it)',
                    "absent, or mask set to one of " + _alternatives(_fmt(m) for m in MASKS[1:]))
    if raw["start_width_um"] is not None and raw["width_um"] is None:
        where.child("width_um").fail(
            _ABSENT, "is missing: start_width_um ramps the width towards it", _STAGE_KEY["width_um"].type.describe())
    if si["duration"] is not None and si["ramp"] > si["duration"]:
        where.child("ramp_s").fail(
            raw["ramp_s"], "is out of range", f"<= {where.key}.duration = {_num(raw['duration'])} (seconds)")


def _read_stages(value: Any, where: _Where) -> tuple[list, list]:
    if value is None or value == []:
        value = [{}]  # no stages: one dark stage, run until steady
    if not isinstance(value, list):
        hint = "an array of tables, written [[stages]]"
        if isinstance(value, dict):
            hint += " (not [stages])"
        where.fail(value, f"has the wrong type ({_type_name(value)})", hint)
    raws, stages = [], []
    for i, table in enumerate(value):
        at = where.child(i)
        _table(at, table, "a table, written [[stages]]")
        raw, si = _read_keys(table, STAGE_KEYS, at)
        _check_stage(table, raw, si, at)
        raws.append(raw)
        stages.append(Stage(**si))
    return raws, stages


def _default_name(stem: str | None) -> str:
    name = re.sub(r"[^A-Za-z0-9._-]", "_", stem or "").replace("..", "_").lstrip(".")
    return name[:_Name.MAX_LENGTH] or "scene"


_SECTION_CHECKS = {"strip": _check_strip, "material": _check_material}
_SECTIONS = [*SCHEMA, "stages"]
_TOP_LEVEL = [*_SECTIONS, *(k.name for k in TOP_KEYS)]


def _unknown_top(ctx: _Context, name: str, value: Any) -> NoReturn:
    """An unknown top-level key or section (tables and arrays are taken for sections)."""
    text = f"{ctx.source}: unknown "
    text += f"section [{_key(name)}]" if isinstance(value, (dict, list)) else f"key {_key(name)}"
    origin = ctx.override_of(name)
    if origin is not None:
        text += f" (from --set {origin})"
    hint = _suggest(name, _TOP_LEVEL) if len(name) <= _MAX_SHOWN else None
    if hint is not None:
        text += f" (did you mean {f'[{hint}]' if hint in _SECTIONS else hint}?)"
    text += "; valid sections: " + ", ".join(f"[{s}]" for s in _SECTIONS[:-1]) + ", [[stages]]; "
    text += "top-level keys: " + ", ".join(k.name for k in TOP_KEYS)
    raise SceneError(text)


def _build(data: dict, ctx: _Context, path: Path | None, default_stem: str | None) -> Scene:
    top = _Where(ctx, "")
    for name in data:
        if name not in _TOP_LEVEL:
            _unknown_top(ctx, name, data[name])
    raw: dict[str, Any] = {}
    name = data.get("name")
    if name is None:
        name = _default_name(default_stem)
    else:
        at = top.child("name")
        if not TOP_KEYS[0].type.accepts(name):
            at.fail(name, f"has the wrong type ({_type_name(name)})", TOP_KEYS[0].type.describe())
        TOP_KEYS[0].type.convert(name, at)
    raw["name"] = name
    sections = {}
    for section, keys in SCHEMA.items():
        at = top.child(section)
        table = data.get(section)
        table = {} if table is None else _table(at, table, f"a table, written [{section}]")
        raw[section], si = _read_keys(table, keys, at)
        check = _SECTION_CHECKS.get(section)
        if check is not None:
            check(raw[section], si, at)
        sections[section] = _SECTION_TYPES[section](**si)
    raw["stages"], stages = _read_stages(data.get("stages"), top.child("stages"))
    return Scene(name=name, path=path, stages=tuple(stages), raw=raw, **sections)


# --------------------------------------------------------------------------------------------
# Overrides


def _value_error_text(error: ValueError) -> str:
    if "digits" in str(error):
        return f"an integer has more than {sys.get_int_max_str_digits()} digits"
    return _plain(" ".join(str(error).split())) or "unreadable value"


def _parse_value(text: str) -> Any:
    """A --set value as TOML; text that is not a TOML value is taken as a string.

    Raises ValueError for TOML that cannot be read at all (nested too deeply, huge integers).
    """
    try:
        parsed = tomllib.loads("v = " + text)
    except tomllib.TOMLDecodeError:
        return text
    except RecursionError:
        raise ValueError("the value is nested too deeply") from None
    except ValueError as e:  # tomllib lets int() refuse integers of more than 4300 digits
        raise ValueError(_value_error_text(e)) from None
    return parsed["v"] if list(parsed) == ["v"] else text


def _apply_overrides(data: dict, overrides: Iterable[str], source: str) -> frozenset[str]:
    """Apply KEY=VALUE overrides to ``data`` in place; return the dotted keys they set."""
    if isinstance(overrides, str):
        overrides = [overrides]
    keys = set()
    for item in overrides:
        def fail(problem: str) -> NoReturn:
            raise SceneError(f"{source}: --set {_plain(str(item))}: {problem}")

        if not isinstance(item, str) or "=" not in item:
            fail("expected KEY=VALUE, e.g. strip.prestrain=0.1")
        key, text = item.split("=", 1)
        key = key.strip()
        parts = key.split(".")
        if not all(parts):
            fail(f"{_fmt(key)} is not a dotted key, e.g. strip.prestrain or stages.0.duration")
        try:
            value = _parse_value(text.strip())
        except ValueError as e:
            fail(f"the value is not valid TOML: {e}")
        node: Any = data
        path: list[str] = []
        for depth, part in enumerate(parts):
            last = depth == len(parts) - 1
            if isinstance(node, list):
                # isascii: str.isdigit accepts "²" and other digits int() refuses; len: int() refuses huge ones.
                if not (part.isascii() and part.isdigit()) or len(part) > 9 or int(part) > len(node):
                    fail(f"{'.'.join(path)} index {_plain(part)} is not valid: must be an integer from 0 to "
                         f"{len(node)} ({len(node)} appends one)")
                part = str(int(part))
                index = int(part)
                if index == len(node):
                    node.append(value if last else {})
                elif last:
                    node[index] = value
            elif isinstance(node, dict):
                if last:
                    node[part] = value
                elif node.get(part) is None:
                    node[part] = [] if node is data and part == "stages" else {}
            else:
                fail(f"{'.'.join(path)} is not a table, so it has no key {_key(part)}")
            path.append(_key(part))
            if not last:
                node = node[int(part)] if isinstance(node, list) else node[part]
        keys.add(".".join(path))  # as messages show it (see _Where.child)
    return frozenset(keys)


# --------------------------------------------------------------------------------------------
# Entry points


def scene_from_dict(data: Mapping[str, Any], source: str = "<dict>", overrides: Iterable[str] = ()) -> Scene:
    """Validate a scene given as a (TOML-shaped) dict; ``source`` starts every error message.

    ``None`` values count as absent, so ``scene_from_dict(scene.raw)`` rebuilds ``scene``.
    """
    if not isinstance(data, Mapping):
        raise SceneError(f"{source}: a scene must be a table, not {_type_name(data)}")
    try:
        data = copy.deepcopy(dict(data))
    except RecursionError:
        raise SceneError(f"{source}: the scene is nested too deeply") from None
    overridden = _apply_overrides(data, overrides, source)
    return _build(data, _Context(source, overridden), None, None)


def load_scene(path: str | Path, overrides: Iterable[str] = ()) -> Scene:
    """Read, override (``KEY=VALUE`` strings, TOML values) and validate a scene file."""
    source = str(path)
    path = Path(path)
    try:
        text = path.read_bytes().decode("utf-8")
    except FileNotFoundError:
        raise SceneError(f"{source}: scene file not found") from None
    except UnicodeDecodeError as e:
        raise SceneError(f"{source}: not a UTF-8 text file (bad byte at offset {e.start})") from None
    except OSError as e:
        raise SceneError(f"{source}: cannot read scene file: {e.strerror or e}") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise SceneError(f"{source}: malformed TOML: {e}") from None
    except RecursionError:  # tomllib reads arrays and inline tables recursively
        raise SceneError(f"{source}: malformed TOML: arrays or inline tables nested too deeply") from None
    except ValueError as e:  # tomllib lets int() refuse integers of more than 4300 digits
        raise SceneError(f"{source}: malformed TOML: {_value_error_text(e)}") from None
    overridden = _apply_overrides(data, overrides, source)
    return _build(data, _Context(source, overridden), path, path.stem)
