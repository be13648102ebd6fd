"""The light a frame shows: lit lab intervals, screens and patterned material, from the same
Illumination the run used (`lcetaichi.light.masks`, numpy; never Taichi).

A scene echo (``summary.json["scene"]``, file units) is rebuilt into its Stage objects
(`lcetaichi.scene.schema.scene_from_dict`) and each stage's Illumination is resolved by
`masks.resolve_illumination`, the rule the run applies at the stage start: the default lab
centre is the middle of the held end nodes (the centre of mass of a free strip) plus
light.mask_offset.  The run resolves it from the positions at the stage start, a frame from the
positions it shows; both give the same centre, since the held nodes do not move and a free
strip's centre of mass does not either (no external force).

A frame draws light where the run shines it: a lit stage whose intensity at that time is
above 0 (as `LightDriver.before_chunk` decides); a dark stage, or one at zero intensity, draws
no beam and no screen.  A material-frame mask lights the whole lab; its isomerizable material
(reference-X intervals) is outlined on the strip.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from lcetaichi.fe.mesh import build_strip_mesh, held_of_faces
from lcetaichi.light import masks
from lcetaichi.scene.model import beam_angle
from lcetaichi.scene.schema import scene_from_dict

__all__ = ["Bands", "SceneLight", "end_faces", "held_nodes", "merge", "complement", "shines",
           "boundary_edges", "stage_caption"]

INF = math.inf


def end_faces(node_X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Node ids of the strip's two end faces (smallest and largest reference X), bottom to top."""
    node_X = np.asarray(node_X, dtype=float)
    X = node_X[:, 0]
    tol = 1e-12 + 1e-9 * np.ptp(X)
    faces = []
    for X_end in (X.min(), X.max()):
        face = np.nonzero(np.abs(X - X_end) <= tol)[0]
        faces.append(face[np.argsort(node_X[face, 1])])
    return faces[0], faces[1]


def held_nodes(node_X: np.ndarray, boundary: str):
    """(left, right) node ids the run holds: the whole end faces (clamped), their mid-surface
    nodes (pinned); None for a free strip.  Ordered as the mesh's faces, bottom to top."""
    if boundary == "free":
        return None
    return held_of_faces(*end_faces(node_X), boundary)


def _unbounded(v: float) -> float:
    return -INF if v <= -masks.FAR else INF if v >= masks.FAR else float(v)


def merge(intervals) -> list[tuple[float, float]]:
    """The union of closed intervals as sorted disjoint ones; ends at +-masks.FAR read +-inf."""
    out: list[list[float]] = []
    for a, b in sorted((_unbounded(min(a, b)), _unbounded(max(a, b))) for a, b in intervals):
        if out and a <= out[-1][1]:
            out[-1][1] = max(out[-1][1], b)
        else:
            out.append([a, b])
    return [(a, b) for a, b in out]


def complement(intervals) -> list[tuple[float, float]]:
    """The rest of the line, as sorted intervals (to +-inf)."""
    out, left = [], -INF
    for a, b in merge(intervals):
        if a > left:
            out.append((left, a))
        left = b
    if left < INF:
        out.append((left, INF))
    return out


def shines(illumination: masks.Illumination, t_stage: float) -> bool:
    """True while the run shines light: a lit stage at an intensity above 0 at t_stage [s]."""
    return illumination.lit and illumination.intensity_at(t_stage) > 0.0


@dataclass(frozen=True)
class Bands:
    """The light of one frame [m]; an interval may run to +-inf (the renderer clips it).

    lit:      lit lab-frame intervals, sorted and disjoint ([] while no light shines)
    screens:  the opaque ones, the rest of the lab while light shines ([] otherwise)
    material: reference-X intervals that may isomerize (material mask), else None
    """

    lit: list
    screens: list
    material: list | None


class SceneLight:
    """A scene echo's stages with the run's light rule, for the frames of one mesh.

    scene_raw: the scene echo (file units, as in summary.json); node_X (N, 2): the reference
    node positions [m] of the frames' mesh.
    """

    def __init__(self, scene_raw: dict, node_X: np.ndarray):
        self.raw = scene_raw
        self.scene = scene_from_dict(scene_raw, source="scene echo")
        self.node_X = np.asarray(node_X, dtype=float)
        self.held = held_nodes(self.node_X, self.scene.strip.boundary)
        self._mass = None

    def node_mass(self) -> np.ndarray:
        """Lumped node masses [kg/m] as the run's Engine has them (a free strip's centre)."""
        if self._mass is None:
            sc = self.scene
            mesh = build_strip_mesh(sc.strip.length, sc.strip.thickness, sc.mesh.rows,
                                    aspect=sc.mesh.aspect)
            if mesh.node_X.shape != self.node_X.shape or not np.allclose(
                    mesh.node_X, self.node_X, rtol=0.0, atol=1e-12):
                raise ValueError("the frames' mesh is not the scene's: no node masses to find "
                                 "the free strip's centre of mass")
            self._mass = mesh.node_volume * sc.material.density * sc.dynamics.mass_scaling
        return self._mass

    def illumination(self, index: int, x: np.ndarray) -> masks.Illumination:
        """Stage `index`'s Illumination, default centres resolved at positions x (N, 2) [m]."""
        sc = self.scene
        mass = self.node_mass() if self.held is None else None
        return masks.resolve_illumination(sc.stages, index, np.asarray(x, dtype=float), mass,
                                          self.held, sc.light.mask_offset, 0.5 * sc.strip.length)

    def bands(self, index: int, x: np.ndarray, t_stage: float) -> Bands:
        """What a frame of stage `index` at positions x, t_stage [s] after its start, draws."""
        ill = self.illumination(index, x)
        material = ill.material_intervals(t_stage)
        material = None if material is None else merge(material)
        if not shines(ill, t_stage):
            return Bands([], [], material)
        lab = ill.lab_intervals(t_stage)
        lit = [(-INF, INF)] if lab is None else merge(lab)
        return Bands(lit, complement(lit), material)

    def caption(self, index: int) -> str:
        """'stage k: 45 mW/cm$^2$, aperture 300 µm' (file units), '... dark', '... prescribed'."""
        return stage_caption(self.raw, index, self.scene)


def stage_caption(scene_raw: dict, index: int, scene=None) -> str:
    """'stage k: 45 mW/cm$^2$, aperture 300 µm' (file units), 'stage k: dark', 'stage k: cis
    fraction prescribed', from a scene echo (summary.json["scene"])."""
    sc = scene_from_dict(scene_raw, source="scene echo") if scene is None else scene
    stage = scene_raw["stages"][index]
    if sc.stages[index].cis_fraction is not None:
        return f"stage {index}: cis fraction prescribed"
    # the centres do not decide whether a stage is lit
    if not masks.illumination_for(sc.stages[index], masks.previous_intensity(sc.stages, index),
                                  0.0, 0.0).lit:
        return f"stage {index}: dark"
    mask = sc.stages[index].mask
    text = f"stage {index}: {stage['intensity_mW_cm2']:g} mW/cm$^2$, {mask}"
    if mask in ("aperture", "screen", "material") and stage.get("width_um") is not None:
        text += f" {stage['width_um']:g} µm"
    angle = beam_angle(sc, sc.stages[index])
    if angle:  # a tilted beam (the bands are drawn vertical: the tilt is said here)
        text += f", beam {math.degrees(angle):g}° from vertical"
    return text


# --------------------------------------------------------------------------------------------
# Frame geometry (numpy): the outline, the light's reach, clamp points, material outlines

def boundary_edges(triangles: np.ndarray) -> np.ndarray:
    """(M, 2) node pairs of the edges that belong to one triangle only: the strip's outline."""
    e = np.concatenate([triangles[:, [0, 1]], triangles[:, [1, 2]], triangles[:, [2, 0]]])
    key = np.sort(e, axis=1)
    _, inverse, counts = np.unique(key, axis=0, return_inverse=True, return_counts=True)
    return e[counts[inverse.ravel()] == 1]


def lowest_surface(xs: np.ndarray, x: np.ndarray, edges: np.ndarray) -> np.ndarray:
    """Lowest height of the strip's outline above each abscissa xs (NaN where it is absent)."""
    p0, p1 = x[edges[:, 0]], x[edges[:, 1]]
    dx = p1[:, 0] - p0[:, 0]
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (xs[:, None] - p0[None, :, 0]) / dx[None, :]
    hit = (t >= 0.0) & (t <= 1.0) & (dx[None, :] != 0.0)
    y = np.where(hit, p0[None, :, 1] + t * (p1[None, :, 1] - p0[None, :, 1]), np.inf)
    low = y.min(axis=1)
    return np.where(np.isfinite(low), low, np.nan)


def mid_surface_ends(node_X: np.ndarray, x: np.ndarray) -> list[tuple[float, float]]:
    """Current positions of the mid-surface nodes of the two end faces (the clamp points)."""
    return [(float(x[face[len(face) // 2], 0]), float(x[face[len(face) // 2], 1]))
            for face in end_faces(node_X)]


def grid_rows(node_X: np.ndarray) -> np.ndarray:
    """(gy, gx) node ids of the structured grid (node i + gx j, rows bottom to top)."""
    y0 = node_X[0, 1]
    gx = int(np.count_nonzero(np.isclose(node_X[:, 1], y0, rtol=0, atol=1e-12)))
    gy = node_X.shape[0] // gx
    return np.arange(gx * gy).reshape(gy, gx)


def material_outline(node_X: np.ndarray, x: np.ndarray, X0: float, X1: float) -> np.ndarray:
    """Closed polyline (K, 2) around the material between reference X0 and X1, deformed."""
    rows = grid_rows(node_X)
    Xr = node_X[rows[0], 0]
    X0, X1 = max(X0, Xr[0]), min(X1, Xr[-1])
    if X1 <= X0:
        return np.zeros((0, 2))
    inner = Xr[(Xr > X0) & (Xr < X1)]
    s = np.concatenate([[X0], inner, [X1]])

    def along(j):
        return np.stack([np.interp(s, Xr, x[rows[j], k]) for k in (0, 1)], axis=1)

    def across(Xs):
        return np.array([[np.interp(Xs, Xr, x[r, k]) for k in (0, 1)] for r in rows])

    bottom, top = along(0), along(-1)
    return np.concatenate([bottom, across(X1), top[::-1], across(X0)[::-1], bottom[:1]])
