"""What a sweep runs: the scene, preset, fixed overrides and grid axes, and its points.

``load_definition`` reads a sweep definition file (or takes a scene file and ``--grid`` axes)
and checks the grid before any point runs (`check_grid`); ``write_definition`` records it, with every point, in the sweep folder's sweep.json, and
``definition_from_dict`` reads that record back.
"""

from __future__ import annotations

import math
import re
import time
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable, Mapping, Sequence

from lcetaichi.version import __version__
from lcetaichi.args import one_line
from lcetaichi.scene.overrides import toml_value
from lcetaichi.sim.sweep.grid import Axis, SweepError, check_key, parse_axis, parse_values
from lcetaichi.sim.sweep.table import COLUMNS_AFTER, COLUMNS_BEFORE, FORMAT, POINTS_DIR, SWEEP_FILE

__all__ = ["Point", "SweepDefinition", "RESUME_FIELDS", "load_definition", "definition_from_dict",
           "write_definition", "base_overrides", "value_text", "check_grid", "CHECK_ALL_VALUES"]


@dataclass(frozen=True)
class Point:
    index: int
    values: dict  # dotted key -> value
    folder: str  # relative to the sweep folder: points/NNNN_key=value_...


def value_text(v: Any) -> str:
    """A value as it reads in a folder name or a tick label (floats to 6 digits)."""
    return f"{v:.6g}" if isinstance(v, float) else toml_value(v).strip('"')


def _folder_name(index: int, width: int, values: Mapping[str, Any]) -> str:
    body = "_".join(f"{k}={value_text(v)}" for k, v in values.items())
    body = re.sub(r"[^A-Za-z0-9._=+-]+", "_", body).strip("._") or "point"
    return f"{index:0{width}d}_{body[:120]}"


_DEF_KEYS = ("name", "description", "scene", "preset", "set", "render", "grid")


@dataclass(frozen=True)
class SweepDefinition:
    """What a sweep runs: a scene, a preset, fixed overrides and the grid axes (first axis
    slowest).  ``base_scene`` is the scene with the preset and fixed overrides (its ``raw``),
    None when it is only valid with the grid's values (then ``base_error`` says why)."""

    name: str
    scene: Path
    preset: str | None
    sets: tuple[str, ...]
    axes: tuple[Axis, ...]
    render: bool = False
    arch: str = "cpu"
    source: Path | None = None  # the sweep definition file, None for a scene given directly
    base_scene: dict | None = field(default=None, compare=False)
    base_error: str | None = field(default=None, compare=False)

    @property
    def keys(self) -> list[str]:
        return [a.key for a in self.axes]

    @property
    def size(self) -> int:
        return math.prod(len(a.values) for a in self.axes)

    def points(self) -> list[Point]:
        width = max(4, len(str(self.size - 1)))
        combos: list[tuple] = [()]
        for axis in self.axes:
            combos = [c + (v,) for c in combos for v in axis.values]
        out = []
        for i, combo in enumerate(combos):
            values = dict(zip(self.keys, combo))
            out.append(Point(i, values, f"{POINTS_DIR}/{_folder_name(i, width, values)}"))
        return out

    def columns(self) -> list[str]:
        return [*COLUMNS_BEFORE, *self.keys, *COLUMNS_AFTER]

    def to_dict(self) -> dict:
        return {"name": self.name, "scene": str(self.scene), "preset": self.preset,
                "sets": list(self.sets), "grid": [{"key": a.key, "values": list(a.values)} for a in self.axes],
                "render": self.render, "arch": self.arch,
                "source": str(self.source) if self.source else None,
                "base_scene": self.base_scene, "base_error": self.base_error}


# what must agree for --resume (not the name, nor how the definition was given)
RESUME_FIELDS = ("scene", "preset", "sets", "grid", "render", "arch", "base_scene")


def _read_toml(path: Path) -> dict:
    try:
        return tomllib.loads(path.read_bytes().decode("utf-8"))
    except FileNotFoundError:
        raise SweepError(f"{path}: file not found") from None
    except (UnicodeDecodeError, tomllib.TOMLDecodeError, ValueError, RecursionError) as e:
        raise SweepError(f"{path}: not a readable TOML file: {one_line(e, typed=True)}") from None
    except OSError as e:
        raise SweepError(f"{path}: cannot read: {e.strerror or e}") from None


def _flatten(table: Mapping, prefix: str = "") -> list[tuple[str, Any]]:
    """A [grid] table as (dotted key, spec): quoted dotted keys and nested tables both work."""
    out = []
    for k, v in table.items():
        key = f"{prefix}.{k}" if prefix else str(k)
        if isinstance(v, Mapping):
            out.extend(_flatten(v, key))
        else:
            out.append((key, v))
    return out


def _is_definition(data: dict) -> bool:
    return isinstance(data.get("scene"), str) or isinstance(data.get("grid"), dict)


def load_definition(path: str | Path, grid: Iterable[str | Axis] = (), preset: str | None = None,
                    sets: Iterable[str] = (), render: bool | None = None, arch: str = "cpu",
                    *, option: str = "--grid") -> SweepDefinition:
    """The sweep of ``path`` (a sweep definition file or a scene file) with extra ``grid`` axes
    (``KEY=SPEC``: an axis with the same key replaces the file's), ``preset`` (replaces the
    file's) and fixed ``sets`` (``KEY=VALUE``, applied after the file's).  ``option``: how the
    messages name the option that gave the axes (``lcetaichi threshold`` says ``--vary``)."""
    path = Path(path)
    data = _read_toml(path)
    axes: dict[str, Axis] = {}
    file_sets: list[str] = []
    file_preset, file_render, name, source = None, False, path.stem, None
    if _is_definition(data):
        source = path.resolve()
        for k in data:
            if k not in _DEF_KEYS:
                raise SweepError(f"{path}: unknown key {k!r} in a sweep definition; valid keys: "
                                 + ", ".join(_DEF_KEYS))
        if not isinstance(data.get("scene"), str):
            raise SweepError(f"{path}: scene = \"FILE.toml\" is missing (the scene to sweep, "
                             f"relative to this file)")
        scene = (path.parent / data["scene"])
        name = data.get("name", path.stem)
        file_preset = data.get("preset")
        file_sets = data.get("set", [])
        file_render = data.get("render", False)
        if not isinstance(name, str) or not name.strip():
            raise SweepError(f"{path}: name must be a non-empty string")
        if file_preset is not None and not isinstance(file_preset, str):
            raise SweepError(f"{path}: preset must be a string, e.g. \"draft\"")
        if not (isinstance(file_sets, list) and all(isinstance(s, str) for s in file_sets)):
            raise SweepError(f"{path}: set must be an array of \"KEY=VALUE\" strings")
        if not isinstance(file_render, bool):
            raise SweepError(f"{path}: render must be true or false")
        table = data.get("grid", {})
        if not isinstance(table, dict):
            raise SweepError(f"{path}: grid must be a table, written [grid]")
        for key, spec in _flatten(table):
            key = check_key(key)
            try:
                axes[key] = Axis(key, parse_values(spec, key))
            except SweepError as e:
                raise SweepError(f"{path}: {e}") from None
    else:
        scene = path
    for item in grid:
        axis = item if isinstance(item, Axis) else parse_axis(item)
        axes[axis.key] = axis  # replaces the file's axis, or adds one
    if not axes:
        raise SweepError(f"{path}: no grid: give --grid KEY=A:B:N (or KEY=v1,v2,...), "
                         f"or a [grid] table in a sweep definition file")
    preset = preset or file_preset
    all_sets = tuple(file_sets) + tuple(sets)
    for s in all_sets:
        if "=" not in s:
            raise SweepError(f"--set {s!r}: expected KEY=VALUE")
        if check_key(s.split("=", 1)[0]) in axes:
            raise SweepError(f"--set {s!r}: the key is also a grid axis" if option == "--grid"
                             else f"--set {s!r}: the key is also the {option} key")
    if not scene.is_file():
        raise SweepError(f"{scene}: scene file not found")
    defn = SweepDefinition(name=re.sub(r"[^A-Za-z0-9._-]+", "_", name).strip("._") or "sweep",
                           scene=scene.resolve(), preset=preset, sets=all_sets,
                           axes=tuple(axes.values()), render=file_render if render is None else render,
                           arch=arch, source=source)
    defn = _with_base(defn)
    check_grid(defn, option=option)
    return defn


def base_overrides(preset: str | None, render: bool, sets: Sequence[str]) -> list[str]:
    """The --set overrides of every point: the preset's, no frames unless ``render``, ``sets``."""
    from lcetaichi.scene.presets import apply_preset

    return ((apply_preset(preset) if preset else []) + ([] if render else ["output.render=false"])
            + list(sets))


def _with_base(defn: SweepDefinition) -> SweepDefinition:
    """Validate the preset (a bad one stops the sweep) and record the base scene."""
    from lcetaichi.scene.model import SceneError
    from lcetaichi.scene.schema import load_scene

    overrides = base_overrides(defn.preset, defn.render, defn.sets)  # raises on a bad preset
    try:
        base, error = load_scene(defn.scene, overrides).raw, None
    except SceneError as e:
        base, error = None, str(e)
    return SweepDefinition(**{**defn.__dict__, "base_scene": base, "base_error": error})


# An axis of at most this many values has every value checked; a longer one (a fine A:B:N
# range) its first, last, smallest and largest (a scene key's range is an interval).
CHECK_ALL_VALUES = 1000


def _checked_values(values: tuple) -> list:
    if len(values) <= CHECK_ALL_VALUES:
        return list(values)
    picked = [values[0], values[-1]]
    numbers = [v for v in values if isinstance(v, (int, float)) and not isinstance(v, bool)]
    if numbers:
        picked += [min(numbers), max(numbers)]
    return list({toml_value(v): v for v in picked}.values())


def _grid_error(defn: SweepDefinition, message: str, key: str | None, value: Any = None,
                option: str = "--grid") -> SweepError:
    """A scene error met while checking the grid, as one line naming the axis (and value) as
    given by ``option``."""
    for axis in defn.axes:  # the loader says "--set KEY": here the value came from the grid
        message = message.replace(f"(from --set {axis.key})", f"(from {option})")
        message = message.replace(f"--set {axis.key}=", f"{option} {axis.key}=")
    if key is None:
        return SweepError(f"no point of the sweep can run: {message}")
    if f"{option} {key}=" in message:  # the loader has named the axis and value already
        return SweepError(message)
    # the value, unless the key itself is wrong
    shown = "" if value is None or ": unknown " in message else f"={value_text(value)}"
    return SweepError(f"{option} {key}{shown}: {message}")


def _culprit(defn: SweepDefinition, message: str) -> str | None:
    """The grid key a scene error names (as the loader writes an override), if any."""
    for axis in defn.axes:
        if f"(from --set {axis.key})" in message or f"--set {axis.key}=" in message:
            return axis.key
    return None


def check_grid(defn: SweepDefinition, *, option: str = "--grid") -> None:
    """Refuse a grid whose points cannot load, before any point runs: the scene is loaded (as
    `run_point` loads it, no Taichi) at every axis's first values, then with each value of each
    axis (`CHECK_ALL_VALUES`) in turn, the other axes at their first value.  A mistyped key,
    a value out of its range or a bad choice is one SweepError naming the axis, the value and
    the loader's reason (with its "did you mean ...").  A value that every point refuses stops
    the sweep here; a combination of values that are each valid (a ramp longer than its stage
    at one corner of the grid) is a failed point of the table, as a blow-up is.  ``option``
    names the axes' option in the messages (`_grid_error`)."""
    from lcetaichi.scene.model import SceneError
    from lcetaichi.scene.schema import load_scene

    base = base_overrides(defn.preset, defn.render, defn.sets)
    first = {a.key: a.values[0] for a in defn.axes}

    def problem(values: Mapping[str, Any]) -> str | None:
        try:
            load_scene(defn.scene, base + [f"{k}={toml_value(v)}" for k, v in values.items()])
        except SceneError as e:
            return str(e)
        return None

    message = problem(first)
    if message is not None:
        key = _culprit(defn, message)
        raise _grid_error(defn, message, key, first[key] if key else None, option)
    for axis in defn.axes:
        for value in _checked_values(axis.values)[1:]:  # [0] is the axis's first value
            message = problem({**first, axis.key: value})
            if message is not None:
                raise _grid_error(defn, message, axis.key, value, option)


def definition_from_dict(d: Mapping) -> SweepDefinition:
    """The definition recorded in a sweep.json."""
    return SweepDefinition(
        name=d["name"], scene=Path(d["scene"]), preset=d["preset"], sets=tuple(d["sets"]),
        axes=tuple(Axis(a["key"], tuple(a["values"])) for a in d["grid"]), render=d["render"],
        arch=d["arch"], source=Path(d["source"]) if d.get("source") else None,
        base_scene=d.get("base_scene"), base_error=d.get("base_error"))


def write_definition(out_dir: str | Path, defn: SweepDefinition) -> None:
    """Write ``out_dir/sweep.json``: the definition, the table's columns and every point."""
    from lcetaichi.io import output

    output.write_json(Path(out_dir) / SWEEP_FILE, {
        "format": FORMAT, "definition": defn.to_dict(), "columns": defn.columns(),
        "points": [{"index": p.index, "folder": p.folder, "values": p.values} for p in defn.points()],
        "started": time.strftime("%Y-%m-%dT%H:%M:%S%z"), "lcetaichi": __version__})
