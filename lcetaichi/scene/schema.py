"""The scene schema and the loader: TOML in the units people use, validated once, converted to SI.

Everything the loader accepts is described by the declarative schema ``SCHEMA`` / ``STAGE_KEYS``
below; the few rules that tie two keys together live in the ``_check_*`` functions. Every problem
is a ``SceneError`` whose message names the file, the dotted key, the value and what is allowed.
"""

from __future__ import annotations

import copy
import math
import re
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable, Mapping, NoReturn

from lcetaichi.scene.model import Dynamics, Light, Material, Mesh, Output, Scene, SceneError, Stage, Strip
from lcetaichi.scene.overrides import apply_overrides, value_error_text
from lcetaichi.scene.text import MAX_SHOWN, fmt, join_or, key_part, num, suggest, type_name
from lcetaichi.scene.validate import (ABSENT, AnyOf, Choice, Context, Flag, Intervals, Name, Number, Pair,
                                      Where)


@dataclass(frozen=True)
class Key:
    """One scene key: TOML name, dataclass field, value type and default (file units; None = absent)."""

    name: str
    attr: str
    type: Any
    default: Any = None


UM = dict(unit="micrometres", scale=1e-6)
SECONDS = dict(unit="seconds", scale=1.0)
DEGREES = dict(unit="degrees", scale=math.pi / 180.0)
MW_CM2 = dict(unit="mW/cm^2", scale=10.0)  # 1 mW/cm^2 = 10 W/m^2

SCHEMA: dict[str, tuple[Key, ...]] = {
    "strip": (
        Key("length_um", "length", Number(gt=0, le=1e5, **UM), 1000.0),
        Key("thickness_um", "thickness", Number(gt=0, le=1e4, **UM), 30.0),
        Key("director", "director_deg",
            AnyOf(Choice({"along": 0.0, "across": 90.0}), Number(ge=-180, le=180, unit="degrees")), "along"),
        Key("boundary", "boundary", Choice(["clamped", "pinned", "free"]), "clamped"),
        Key("prestrain", "prestrain", Number(ge=0, lt=1), 0.3),
        Key("initial", "initial", Choice(["down", "up", "flat"]), "down"),
        Key("imperfection_um", "imperfection", Number(ge=0, **UM)),
    ),
    "material": (
        Key("shear_modulus_kPa", "shear_modulus", Number(gt=0, unit="kPa", scale=1e3), 570.0),
        Key("bulk_modulus_MPa", "bulk_modulus", Number(gt=0, unit="MPa", scale=1e6), 28.0),
        Key("gent_Jm", "gent_jm", Number(gt=0, le=1e6), 30.0),
        Key("density_kg_m3", "density", Number(gt=0, unit="kg/m^3"), 1100.0),
        Key("coupling", "coupling", Number(ge=0, le=10), 1.27),
        Key("viscosity_Pa_s", "viscosity", Number(ge=0, unit="Pa s"), 0.0),
    ),
    "dynamics": (
        Key("mass_damping_ratio", "mass_damping_ratio", Number(ge=0, le=100), 1.0),
        Key("mass_scaling", "mass_scaling", Number(gt=0, le=1e6), 1.0),
        # K x bulk_scaling is what the engine uses: 0.2 (K ~ 10 mu) doubles the stable step
        # (SPEC section 2); the draft and standard presets use it, measured in docs/performance.md.
        Key("bulk_scaling", "bulk_scaling", Number(gt=0, le=1), 1.0),
        Key("steady_tolerance", "steady_tolerance", Number(gt=0, lt=1), 1e-6),
        Key("max_steady_s", "max_steady", Number(gt=0, **SECONDS)),
        # "explicit": leapfrog dynamics all along, the light clock compressed to light.time_scale;
        # "quasistatic": equilibrium between snaps at the physical clock, dynamics only at a fold
        # (SPEC section 7; sim/quasistatic.py).
        Key("solver", "solver", Choice(["explicit", "quasistatic"]), "explicit"),
        # the quasi-static solver's snaps: generalized-alpha on the tangent, or the explicit
        # engine; the implicit step in radians of the first mode (docs/performance.md)
        Key("snap_integrator", "snap_integrator", Choice(["implicit", "explicit"]), "implicit"),
        Key("snap_step_rad", "snap_step_rad", Number(gt=0, le=5), 1.0),
        # the quasi-static step: the largest change of any node's cis fraction in one step
        Key("cis_step", "cis_step", Number(gt=0, le=0.5), 0.02),
    ),
    "mesh": (
        Key("rows", "rows", Number(ge=1, le=64, integer=True), 4),
        # Above the stable limit is allowed on purpose (stability studies); the engine warns.
        Key("dt_factor", "dt_factor", Number(gt=0, le=10), 0.5),
        Key("float_bits", "float_bits", Choice([32, 64]), 64),
        Key("aspect", "aspect", Number(ge=0.25, le=8), 2.0),
    ),
    "light": (
        Key("saturation_intensity_mW_cm2", "saturation_intensity", Number(gt=0, **MW_CM2), 16.4),
        Key("penetration_depth_um", "penetration_depth", Number(gt=0, **UM), 4.56),
        Key("time_scale", "time_scale", Number(gt=0), 300.0),
        Key("cis_lifetime_s", "cis_lifetime", Number(gt=0, **SECONDS), 1.0),
        Key("column_width_um", "column_width", Number(gt=0, **UM)),
        # The imperfection (SPEC section 4): no optical setup is centred to the micrometre, and a
        # perfectly symmetric strip under a perfectly centred mask stalls at the symmetric
        # saddle.  Applies to aperture/screen stages without center_um.
        Key("mask_offset_um", "mask_offset", Number(ge=-1e4, le=1e4, **UM), 2.0),
        # How often the light pass (attenuation through the deformed strip, isomerization) runs,
        # in radians of the first bending mode; trajectory samples and steady checks share it.
        Key("pass_interval_rad", "pass_interval_rad", Number(ge=0.001, le=10), 0.05),
        # How a node meets a lab-mask edge: "sharp" lights it fully or not at all (the lit
        # length jumps by a node spacing as an edge passes a node); "node" lights the lit
        # fraction of the node's own spacing along the strip (the lit length exact); "smooth" gives
        # each edge a C1 ramp edge_width_um wide (a penumbra: the drift converges with the mesh).
        Key("mask_edge", "mask_edge", Choice(["node", "sharp", "smooth"]), "node"),
        Key("edge_width_um", "edge_width", Number(gt=0, le=1e4, **UM), 30.0),
        # The beam's direction: 0 = straight up (+y); positive tilts it towards +x.  Masks lie
        # in a plane normal to the beam, below the strip; intensities are per area normal to it.
        Key("angle_deg", "angle", Number(ge=-89, le=89, **DEGREES), 0.0),
    ),
    "output": (
        Key("snapshots", "snapshots", Number(ge=2, le=10000, integer=True), 40),
        Key("frames", "frames", Number(ge=0, le=10000, integer=True), 40),
        Key("render", "render", Flag(), True),
        # a checkpoint every checkpoint_steps solver steps (an explicit time step, or a
        # quasi-static equilibrium or snap step) or checkpoint_wall_s seconds of wall time,
        # whichever comes first, and at an interrupt; checkpoint_steps = 0: no checkpoints
        Key("checkpoint_steps", "checkpoint_steps", Number(ge=0, le=1e12, integer=True), 50000),
        Key("checkpoint_wall_s", "checkpoint_wall_s", Number(ge=0, le=1e9), 30.0),
    ),
}

MASKS = ("uniform", "aperture", "screen", "intervals", "material")

STAGE_KEYS: tuple[Key, ...] = (
    Key("duration", "duration", AnyOf(Choice({"steady": None}), Number(gt=0, **SECONDS)), "steady"),
    Key("light", "light", Choice(["on", "off"])),  # default depends on intensity: see _check_stage
    Key("intensity_mW_cm2", "intensity", Number(ge=0, le=1e7, **MW_CM2), 0.0),
    Key("mask", "mask", Choice(MASKS), "uniform"),
    Key("width_um", "width", Number(gt=0, **UM)),
    Key("center_um", "center", Number(**UM)),
    Key("intervals_um", "intervals", Intervals(**UM)),
    Key("ramp_s", "ramp", Number(ge=0, **SECONDS), 0.0),
    Key("start_width_um", "start_width", Number(gt=0, **UM)),
    Key("cis_fraction", "cis_fraction",
        AnyOf(Number(ge=0, le=1), Pair(("bottom", "top"), Number(ge=0, le=1)))),
    Key("angle_deg", "angle", Number(ge=-89, le=89, **DEGREES)),  # this stage's beam (light.angle_deg)
)

_STAGE_KEY = {k.name: k for k in STAGE_KEYS}

TOP_KEYS: tuple[Key, ...] = (Key("name", "name", Name()),)

_SECTION_TYPES = {"strip": Strip, "material": Material, "dynamics": Dynamics, "mesh": Mesh,
                  "light": Light, "output": Output}


# --------------------------------------------------------------------------------------------
# Validation


def _table(where: Where, value: Any, hint: str) -> dict:
    if not isinstance(value, dict):
        where.fail(value, f"has the wrong type ({type_name(value)})", hint)
    return value


class _Errors:
    """Every error of one scene, so that a file with several reports them all at once: each
    check runs through `attempt`, which keeps a SceneError's message and goes on."""

    def __init__(self, source: str):
        self.source, self.messages = source, []

    def attempt(self, check, *args) -> bool:
        try:
            check(*args)
            return True
        except SceneError as e:
            self.messages.append(str(e))
            return False

    def raise_any(self) -> None:
        if len(self.messages) == 1:
            raise SceneError(self.messages[0])
        if self.messages:  # one line (SceneError's rule): the file once, then each error
            lead = f"{self.source}: "
            parts = [m[len(lead):] if m.startswith(lead) else m for m in self.messages]
            error = SceneError(f"{self.source}: {len(parts)} errors: " + "; ".join(parts))
            error.errors = list(self.messages)
            raise error


def _read_keys(table: dict, keys: tuple[Key, ...], where: Where, errors: _Errors) -> tuple[dict, dict, bool]:
    """Validate one table against its keys: (raw values in file units, SI values by attr,
    whether every key passed; a key that failed reads None)."""
    by_name = {k.name: k for k in keys}
    ok = all([errors.attempt(where.unknown, name, by_name) for name in table if name not in by_name])
    raw, si = {}, {}

    def read(key: Key) -> None:
        value = table.get(key.name)
        if value is None:
            value = key.default
        at = where.child(key.name)
        if value is None:
            return
        if not key.type.accepts(value):
            at.fail(value, f"has the wrong type ({type_name(value)})", key.type.describe())
        raw[key.name], si[key.attr] = key.type.convert(value, at)

    for key in keys:
        raw[key.name], si[key.attr] = None, None
        ok = errors.attempt(read, key) and ok
    return raw, si, ok


def _check_strip(raw: dict, si: dict, where: Where) -> None:
    if not si["thickness"] < si["length"]:
        where.child("thickness_um").fail(
            raw["thickness_um"], "is out of range", f"< strip.length_um = {num(raw['length_um'])} (micrometres)")


def _check_material(raw: dict, si: dict, where: Where) -> None:
    if not si["bulk_modulus"] > si["shear_modulus"]:
        where.child("bulk_modulus_MPa").fail(
            raw["bulk_modulus_MPa"], "is out of range",
            f"> material.shear_modulus_kPa = {num(raw['shear_modulus_kPa'])} "
            f"(i.e. > {num(si['shear_modulus'] / 1e6)} MPa)")


def _check_stage(table: dict, raw: dict, si: dict, where: Where) -> None:
    if raw["light"] is None:
        raw["light"] = si["light"] = "on" if table.get("intensity_mW_cm2") is not None else "off"
    mask = raw["mask"]
    needs_width = mask in ("aperture", "screen") or (mask == "material" and raw["intervals_um"] is None)
    if needs_width and raw["width_um"] is None:
        need = "intervals_um or width_um" if mask == "material" else "width_um"
        where.child("width_um").fail(
            ABSENT, f"is missing: mask = {fmt(mask)} needs {need}", _STAGE_KEY["width_um"].type.describe())
    if mask == "intervals" and raw["intervals_um"] is None:
        where.child("intervals_um").fail(
            ABSENT, 'is missing: mask = "intervals" needs it', _STAGE_KEY["intervals_um"].type.describe())
    if table.get("mask") is None:
        # A width without a mask would silently light the whole strip: almost surely a forgotten mask.
        for name in ("width_um", "intervals_um", "center_um"):
            if raw[name] is not None:
                where.child(name).fail(
                    raw[name], 'is given but mask is not (it defaults to "uniform", which ignores it)',
                    "absent, or mask set to one of " + join_or(fmt(m) for m in MASKS[1:]))
    if raw["start_width_um"] is not None and raw["width_um"] is None:
        where.child("width_um").fail(
            ABSENT, "is missing: start_width_um ramps the width towards it", _STAGE_KEY["width_um"].type.describe())
    if si["duration"] is not None and si["ramp"] > si["duration"]:
        where.child("ramp_s").fail(
            raw["ramp_s"], "is out of range", f"<= {where.key}.duration = {num(raw['duration'])} (seconds)")


def _read_stages(value: Any, where: Where, errors: _Errors) -> tuple[list, list]:
    if value is None or value == []:
        value = [{}]  # no stages: one dark stage, run until steady
    if not isinstance(value, list):
        hint = "an array of tables, written [[stages]]"
        if isinstance(value, dict):
            hint += " (not [stages])"
        where.fail(value, f"has the wrong type ({type_name(value)})", hint)
    raws, stages = [], []
    for i, table in enumerate(value):
        at = where.child(i)
        if not errors.attempt(_table, at, table, "a table, written [[stages]]"):
            continue
        if "repeat" in table or "block" in table:  # a block of stages, repeated
            count, block = _read_block(table, at, errors)
            for _ in range(count):
                raws += [copy.deepcopy(raw) for raw, _ in block]
                stages += [stage for _, stage in block]
            continue
        stage = _read_stage(table, at, errors)
        if stage is not None:
            raws.append(stage[0])
            stages.append(stage[1])
    return raws, stages


def _read_stage(table: dict, at: Where, errors: _Errors):
    """(raw, Stage) of one stage table, or None (its errors kept)."""
    raw, si, ok = _read_keys(table, STAGE_KEYS, at, errors)
    if ok and errors.attempt(_check_stage, table, raw, si, at):
        return raw, Stage(**si)
    return None


REPEAT = Number(ge=1, le=1000, integer=True)


def _read_block(table: dict, at: Where, errors: _Errors) -> tuple[int, list]:
    """A [[stages]] table `repeat = N` with its [[stages.block]] tables: (N, [(raw, Stage)]) -
    the block's stages run N times in order (set/reset cycles); the scene's stages are the
    expansion, numbered from 0 as they run."""
    ok = all([errors.attempt(at.unknown, name, ["repeat", "block"])
              for name in table if name not in ("repeat", "block")])
    count = 0
    if table.get("repeat") is None:
        errors.attempt(at.child("repeat").fail, ABSENT, "is missing: a [[stages.block]] needs it",
                       REPEAT.describe())
    elif not REPEAT.accepts(table["repeat"]):
        errors.attempt(at.child("repeat").fail, table["repeat"],
                       f"has the wrong type ({type_name(table['repeat'])})", REPEAT.describe())
    elif errors.attempt(REPEAT.convert, table["repeat"], at.child("repeat")):
        count = int(table["repeat"])
    block = table.get("block")
    hint = "a non-empty array of stage tables, written [[stages.block]]"
    if not isinstance(block, list) or not block:
        errors.attempt(at.child("block").fail, ABSENT if block is None else block,
                       "is missing" if block is None else f"has the wrong type ({type_name(block)})", hint)
        return 0, []
    items = []
    for j, entry in enumerate(block):
        where = at.child("block").child(j)
        if not errors.attempt(_table, where, entry, hint):
            ok = False
            continue
        if "repeat" in entry or "block" in entry:
            errors.attempt(where.fail, ABSENT, "is a block inside a block", "a stage (blocks do not nest)")
            ok = False
            continue
        stage = _read_stage(entry, where, errors)
        ok = ok and stage is not None
        items.append(stage)
    return (count, items) if ok and count else (0, [])


def _default_name(stem: str | None) -> str:
    name = re.sub(r"[^A-Za-z0-9._-]", "_", stem or "").replace("..", "_").lstrip(".")
    return name[:Name.MAX_LENGTH] or "scene"


_SECTION_CHECKS = {"strip": _check_strip, "material": _check_material}
_SECTIONS = [*SCHEMA, "stages"]
_TOP_LEVEL = [*_SECTIONS, *(k.name for k in TOP_KEYS)]


def _unknown_top(ctx: Context, name: str, value: Any) -> NoReturn:
    """An unknown top-level key or section (tables and arrays are taken for sections)."""
    text = f"{ctx.source}: unknown "
    text += f"section [{key_part(name)}]" if isinstance(value, (dict, list)) else f"key {key_part(name)}"
    origin = ctx.override_of(name)
    if origin is not None:
        text += f" (from --set {origin})"
    hint = suggest(name, _TOP_LEVEL) if len(name) <= MAX_SHOWN else None
    if hint is not None:
        text += f" (did you mean {f'[{hint}]' if hint in _SECTIONS else hint}?)"
    text += "; valid sections: " + ", ".join(f"[{s}]" for s in _SECTIONS[:-1]) + ", [[stages]]; "
    text += "top-level keys: " + ", ".join(k.name for k in TOP_KEYS)
    raise SceneError(text)


def _build(data: dict, ctx: Context, path: Path | None, default_stem: str | None) -> Scene:
    top = Where(ctx, "")
    errors = _Errors(ctx.source)
    for name in data:
        if name not in _TOP_LEVEL:
            errors.attempt(_unknown_top, ctx, name, data[name])
    raw: dict[str, Any] = {}
    name = data.get("name")
    if name is None:
        name = _default_name(default_stem)
    else:
        at = top.child("name")

        def check_name():
            if not TOP_KEYS[0].type.accepts(name):
                at.fail(name, f"has the wrong type ({type_name(name)})", TOP_KEYS[0].type.describe())
            TOP_KEYS[0].type.convert(name, at)

        errors.attempt(check_name)
    raw["name"] = name
    sections = {}
    for section, keys in SCHEMA.items():
        at = top.child(section)
        table = data.get(section)
        if table is None:
            table = {}
        elif not errors.attempt(_table, at, table, f"a table, written [{section}]"):
            continue
        raw[section], si, ok = _read_keys(table, keys, at, errors)
        check = _SECTION_CHECKS.get(section)
        if ok and (check is None or errors.attempt(check, raw[section], si, at)):
            sections[section] = _SECTION_TYPES[section](**si)
    stages: list = []

    def read_stages():
        raw["stages"], found = _read_stages(data.get("stages"), top.child("stages"), errors)
        stages.extend(found)

    errors.attempt(read_stages)
    errors.raise_any()
    return Scene(name=name, path=path, stages=tuple(stages), raw=raw, **sections)


# --------------------------------------------------------------------------------------------
# Entry points


def scene_from_dict(data: Mapping[str, Any], source: str = "<dict>", overrides: Iterable[str] = ()) -> Scene:
    """Validate a scene given as a (TOML-shaped) dict; ``source`` starts every error message.

    ``None`` values count as absent, so ``scene_from_dict(scene.raw)`` rebuilds ``scene``.
    """
    if not isinstance(data, Mapping):
        raise SceneError(f"{source}: a scene must be a table, not {type_name(data)}")
    try:
        data = copy.deepcopy(dict(data))
    except RecursionError:
        raise SceneError(f"{source}: the scene is nested too deeply") from None
    overridden = apply_overrides(data, overrides, source)
    return _build(data, Context(source, overridden), None, None)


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
        raise SceneError(f"{source}: malformed TOML: {value_error_text(e)}") from None
    overridden = apply_overrides(data, overrides, source)
    return _build(data, Context(source, overridden), path, path.stem)
