"""Illumination masks and light schedules of one stage, in numpy (no Taichi).

A stage's light is an `Illumination`: an intensity and a mask, both functions of the physical
time t since the stage start (SPEC section 3).

Lab-frame masks (the lit region is fixed in space; material slides through it):
  uniform    lit everywhere
  aperture   lit where |x - xc| <= w/2
  screen     dark where |x - xc| < w/2, lit elsewhere
  intervals  lit on the given closed lab intervals [a, b] (absolute lab x, centre ignored)
Material-frame mask:
  material   uniform light, but only material points whose reference X satisfies
             |X - Xc| <= w/2 (or lies in the given intervals) may isomerize; the rest stays
             trans (and still absorbs as trans material).

Every mask is a union of closed intervals, in the lab frame (`lab_intervals`) or in the material
frame (`material_intervals`); `None` means "everywhere".  The light kernels evaluate exactly
the same rule (`in_intervals`), so these functions are the reference the tests hold them to;
the renderer (io/bands.py) draws its light from them and the beam model (analytic/problem.py)
takes its aperture/screen windows from `window_intervals`.

Default centres (stage.center is None):
  lab masks      the middle between the clamps, (left clamp x + right clamp x) / 2, i.e.
                 L0 (1 - eps) / 2 for the standard clamped strip; for a strip with no clamps
                 (boundary = "free") the centre of mass x at the stage start.  Either way the
                 centre is resolved once, at the stage start, and then stays fixed in the lab;
                 the run adds light.mask_offset to it (`resolve_illumination`).
  material mask  mid-span of the reference strip, L0 / 2.

Ramps (stage.ramp > 0, physical seconds from the stage start):
  without start_width: the intensity goes linearly from the previous stage's intensity (0 if
  there is none, or if it was dark or had a prescribed cis field) to this stage's;
  with start_width: the intensity is this stage's throughout and the width goes linearly from
  start_width to width.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

# Stands in for +-infinity in interval ends (lab and reference coordinates are O(1e-3) m).
FAR = 1e30

LAB_MASKS = ("uniform", "aperture", "screen", "intervals")
MATERIAL_MASKS = ("material",)


def window_intervals(kind: str, lo: float, hi: float) -> tuple[tuple[float, float], ...]:
    """Lit lab intervals of a window [lo, hi]: "aperture" lit on it (closed), "screen" dark on
    the open (lo, hi) and lit on the closed rest."""
    if kind == "aperture":
        return ((lo, hi),)
    if kind == "screen":
        return ((-FAR, lo), (hi, FAR))
    raise ValueError(f"a window is an aperture or a screen, not {kind!r}")


def beam_frame(x: np.ndarray, angle: float) -> np.ndarray:
    """Positions (N, 2) in the frame of a beam tilted by `angle` [rad] from +y towards +x: the
    beam runs up the second coordinate, masks lie along the first (LightModel.to_beam_frame)."""
    c, s = np.cos(angle), np.sin(angle)
    x = np.asarray(x, dtype=float)
    return np.stack([c * x[:, 0] - s * x[:, 1], s * x[:, 0] + c * x[:, 1]], axis=1)


def smooth_step(s):
    """The C1 unit step of the "smooth" edge: 0 for s <= -1, 1 for s >= 1, (1 + s)^2 / 2 and
    1 - (1 - s)^2 / 2 between (a box convolved with a box: the edge's light rises over 2)."""
    s = np.clip(np.asarray(s, dtype=float), -1.0, 1.0)
    return np.where(s < 0.0, 0.5 * (1.0 + s) ** 2, 1.0 - 0.5 * (1.0 - s) ** 2)


def in_intervals(x, intervals, edge_width: float = 0.0) -> np.ndarray:
    """1.0 where x lies in the union of the closed intervals, else 0.0 (None = everywhere).

    edge_width > 0 (light.mask_edge = "node"): the lit fraction of the segment of that width
    centred on x instead, so a row of nodes spaced edge_width apart carries exactly the lit
    length (sum f_i w = b - a) wherever the edges fall between them, and a node crossing an
    edge is lit gradually: the sharp rule's lit length jumps by a node spacing as an edge
    passes a node.

    edge_width < 0 (light.mask_edge = "smooth"): each edge a ramp |edge_width| wide (the
    mask's penumbra), the indicator convolved with a triangle: C1, so a node that enters the
    ramp starts at zero slope and the sum over the nodes of the light's sensitivity to their
    positions is a smooth function of where they are (the "node" rule's slope jumps from 0
    to 1/w as a node enters its window, which makes the sideways drift's growth rate jump
    with the mesh, docs/quasistatic.md)."""
    x = np.asarray(x, dtype=float)
    if intervals is None:
        return np.ones_like(x)
    if edge_width < 0.0:
        h = -0.5 * edge_width
        f = np.zeros(x.shape)
        for a, b in intervals:
            f += smooth_step((x - a) / h) - smooth_step((x - b) / h)
        return np.minimum(f, 1.0)
    if edge_width > 0.0:
        h = 0.5 * edge_width
        f = np.zeros(x.shape)
        for a, b in intervals:
            f += np.clip(np.minimum(b, x + h) - np.maximum(a, x - h), 0.0, None) / edge_width
        return np.minimum(f, 1.0)
    lit = np.zeros(x.shape, dtype=bool)
    for a, b in intervals:
        lit |= (x >= a) & (x <= b)
    return lit.astype(float)


@dataclass(frozen=True)
class Illumination:
    """The light of one stage (SI: W/m^2, m, s).

    kind: one of LAB_MASKS + MATERIAL_MASKS, or "dark".
    intensity: the stage's intensity (reached at the end of an intensity ramp).
    start_intensity: the intensity an intensity ramp starts from.
    ramp: ramp time [s] (0 = no ramp).
    width, start_width: mask width at the end and at the start of a width ramp [m].
    center: resolved mask centre [m] (lab x for lab masks, reference X for "material").
    intervals: explicit intervals [m] ("intervals" mask, or "material" with intervals).
    """

    kind: str
    intensity: float
    start_intensity: float = 0.0
    ramp: float = 0.0
    width: float | None = None
    start_width: float | None = None
    center: float | None = None
    intervals: tuple[tuple[float, float], ...] | None = None

    @property
    def lit(self) -> bool:
        return self.kind != "dark" and (self.intensity > 0.0 or self.start_intensity > 0.0)

    @property
    def ramps_width(self) -> bool:
        return self.ramp > 0.0 and self.start_width is not None

    @property
    def ramps_intensity(self) -> bool:
        return self.ramp > 0.0 and self.start_width is None and self.start_intensity != self.intensity

    def ramp_done(self, t: float) -> bool:
        return self.ramp <= 0.0 or t >= self.ramp

    def _progress(self, t: float) -> float:
        return 1.0 if self.ramp <= 0.0 else min(max(t / self.ramp, 0.0), 1.0)

    def intensity_at(self, t: float) -> float:
        """Intensity entering the lit region at time t [W/m^2]."""
        if self.kind == "dark":
            return 0.0
        if self.ramps_intensity:
            return self.start_intensity + (self.intensity - self.start_intensity) * self._progress(t)
        return self.intensity

    def width_at(self, t: float) -> float | None:
        if self.ramps_width:
            return self.start_width + (self.width - self.start_width) * self._progress(t)
        return self.width

    def lab_intervals(self, t: float):
        """Lit lab-frame intervals at time t; None = the whole lab is lit (or it is dark)."""
        if self.kind in ("uniform", "material", "dark"):
            return None
        if self.kind == "intervals":
            return self.intervals
        half = 0.5 * self.width_at(t)
        return window_intervals(self.kind, self.center - half, self.center + half)

    def material_intervals(self, t: float):
        """Reference-X intervals of material that may isomerize; None = all of it."""
        if self.kind != "material":
            return None
        if self.intervals is not None:
            return self.intervals
        half = 0.5 * self.width_at(t)
        return ((self.center - half, self.center + half),)

    def lab_factor(self, x, t: float, edge_width: float = 0.0) -> np.ndarray:
        """Lit fraction of the light entering from below at lab x, time t (0 or 1; between at
        an edge with edge_width > 0, see `in_intervals`)."""
        if self.kind == "dark":
            return np.zeros_like(np.asarray(x, dtype=float))
        return in_intervals(x, self.lab_intervals(t), edge_width)

    def material_factor(self, X, t: float) -> np.ndarray:
        """1 where the material at reference X may isomerize, else 0."""
        return in_intervals(X, self.material_intervals(t))

    def intensity_field(self, x, t: float) -> np.ndarray:
        """Intensity entering from below at lab x (before any attenuation) [W/m^2]."""
        return self.intensity_at(t) * self.lab_factor(x, t)


def lab_center(node_x: np.ndarray, node_mass: np.ndarray, clamp_nodes) -> float:
    """Default lab-frame mask centre: the middle between the clamps, or the centre of mass x.

    clamp_nodes: (left nodes, right nodes) of the prescribed ends, or None for a free strip.
    """
    if clamp_nodes is not None:
        left, right = clamp_nodes
        if len(left) and len(right):
            return 0.5 * (float(np.mean(node_x[left, 0])) + float(np.mean(node_x[right, 0])))
    return float(np.sum(node_mass * node_x[:, 0]) / np.sum(node_mass))


def previous_intensity(stages, index: int) -> float:
    """The intensity the previous stage ended at (0 if none, dark, or prescribed cis)."""
    if index <= 0:
        return 0.0
    prev = stages[index - 1]
    if prev.cis_fraction is not None or not prev.lit:
        return 0.0
    return float(prev.intensity)


def illumination_for(stage, start_intensity: float, lab_centre: float,
                     material_centre: float) -> Illumination:
    """The Illumination of a scene stage (scene.Stage, SI), with default centres resolved."""
    if not stage.lit:
        return Illumination(kind="dark", intensity=0.0)
    kind = stage.mask
    if kind == "material":
        centre = material_centre if stage.center is None else stage.center
    else:
        centre = lab_centre if stage.center is None else stage.center
    return Illumination(
        kind=kind, intensity=float(stage.intensity), start_intensity=float(start_intensity),
        ramp=float(stage.ramp), width=stage.width, start_width=stage.start_width,
        center=float(centre), intervals=stage.intervals)


def resolve_illumination(stages, index: int, node_x: np.ndarray, node_mass, clamp_nodes,
                         mask_offset: float, material_centre: float) -> Illumination:
    """The Illumination of stages[index] with its default centres resolved at positions node_x
    (N, 2) [m]: the lab centre is `lab_center` + mask_offset [m] (node_mass (N,) is read only
    for a strip without clamps), the material centre material_centre [m] (L0 / 2)."""
    centre = lab_center(node_x, node_mass, clamp_nodes)
    centre += mask_offset
    return illumination_for(stages[index], previous_intensity(stages, index), centre,
                            material_centre)
