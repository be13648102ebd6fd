"""The Python API: ``lcetaichi.run(scene) -> Run`` and ``lcetaichi.load_run(folder) -> Run``
(docs/api.md).

`run` validates the scene exactly as ``lcetaichi run`` does (a preset, then the overrides), runs
it with `lcetaichi.sim.runner.run_scene` and reads the folder back as a `Run`
(`lcetaichi.io.runfolder`).  Taichi is imported only when a run starts, so a bad scene is
reported without starting a backend, and ``import lcetaichi`` / `load_run` never start it.

Nothing in the package imports this module except ``lcetaichi.__getattr__``.
"""

from __future__ import annotations

import tempfile
from collections.abc import Mapping
from pathlib import Path

from lcetaichi.errors import LceError
from lcetaichi.io.runfolder import Run, load_run
from lcetaichi.scene.model import Scene, SceneError
from lcetaichi.scene.overrides import toml_value

__all__ = ["run", "load_run", "Run"]


def override_list(overrides) -> list[str]:
    """``{"strip.prestrain": 0.1}``, ``["strip.prestrain=0.1"]`` or None as ``--set`` strings."""
    if overrides is None:
        return []
    if isinstance(overrides, Mapping):
        for key in overrides:
            if not isinstance(key, str):
                raise SceneError(f"overrides: the key {key!r} is not a dotted key string, e.g. "
                                 f"'strip.prestrain'")
        sets = []
        for key, value in overrides.items():
            try:
                sets.append(f"{key}={toml_value(value)}")
            except SceneError as e:
                raise SceneError(f"overrides: {key}: {e}") from None
        return sets
    if isinstance(overrides, str):
        return [overrides]
    if isinstance(overrides, (list, tuple)):
        return list(overrides)  # scene.overrides checks each is a KEY=VALUE string
    raise SceneError(f"overrides must be a dict {{'key.path': value}} or a list of 'KEY=VALUE' "
                     f"strings, not {type(overrides).__name__}")


def _scene(scene_or_path, sets: list[str]) -> Scene:
    from lcetaichi.scene.schema import load_scene, scene_from_dict

    if isinstance(scene_or_path, Scene):
        if not sets:
            return scene_or_path
        source = str(scene_or_path.path) if scene_or_path.path is not None else scene_or_path.name
        return scene_from_dict(scene_or_path.raw, source=source, overrides=sets)
    if isinstance(scene_or_path, Mapping):
        return scene_from_dict(scene_or_path, source="<dict>", overrides=sets)
    if isinstance(scene_or_path, (str, Path)):
        return load_scene(scene_or_path, sets)
    raise LceError(f"lcetaichi.run: scene_or_path must be a path to a TOML scene, a dict in the "
                   f"scene schema or a Scene, not {type(scene_or_path).__name__}")


def run(scene_or_path, out=None, preset: str | None = None, overrides=None, arch: str = "cpu",
        force: bool = False, quiet: bool = False) -> Run:
    """Run a scene and return its results as a `Run`.

    scene_or_path: a TOML scene file, a dict in the scene schema (as the TOML file would read)
    or a `Scene` (`lcetaichi.scene.schema.load_scene`).
    out: the run folder; None gives a fresh folder under the system's temporary directory
    (``lcetaichi-<name>-XXXXXXXX``, see ``Run.folder``), so calling `run` again, or in a loop,
    never refuses or overwrites an earlier run.  Give ``out`` to keep the results.
    preset: a preset name ("draft", "standard", "fine": quasi-static; "explicit-draft", ...;
        `lcetaichi.scene.presets.PRESETS`), applied before the overrides (as ``--preset``).
    overrides: ``{"strip.prestrain": 0.1, "stages.1.duration": 2.0}`` or the ``--set`` strings
    ``["strip.prestrain=0.1"]``.
    arch: "cpu" or "gpu"; force: overwrite a folder holding another run; quiet: no result line.
    A bad scene, key, value or preset raises an `LceError` (one line) before any work starts;
    a run that fails raises RunError after writing its folder; Ctrl-C leaves an interrupted
    folder and raises KeyboardInterrupt.
    """
    from lcetaichi.scene.presets import apply_preset

    sets = (apply_preset(preset) if preset is not None else []) + override_list(overrides)
    scene = _scene(scene_or_path, sets)
    if arch not in ("cpu", "gpu"):
        raise LceError(f"lcetaichi.run: arch={arch!r} is not a backend: must be 'cpu' or 'gpu'")
    if out is None:
        folder = Path(tempfile.mkdtemp(prefix=f"lcetaichi-{scene.name}-"))
    else:
        folder = Path(out)

    from lcetaichi.sim.runner import run_scene  # Taichi starts here

    run_scene(scene, folder, arch=arch, force=force, quiet=quiet)
    return load_run(folder)
