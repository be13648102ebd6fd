"""Frames of a run, drawn offscreen: the deformed strip coloured by cis fraction, the light.

Headless by construction: a `matplotlib.figure.Figure` on the Agg canvas, never pyplot, so no
window opens whatever MPLBACKEND says; GIFs go through imageio (Pillow), never ffmpeg. Every
file is written atomically (`lcetaichi.io.output.write_bytes`), so a watcher or a killed run only
ever sees complete images.

What a frame shows (SPEC section 6), in the lab frame (x along the strip, +y up):

- the deformed Q9 mesh, each element cut into 8 linear sub-triangles through its 9 nodes
  (`lcetaichi.fe.mesh.sub_triangles`, the split the light kernels use), Gouraud-shaded by
  the node cis fraction on a fixed map (cividis: 0 dark blue, 1 yellow; vmin 0, vmax 1) with
  a colour bar "cis fraction";
- the light, which comes from BELOW: translucent violet bands from the bottom of the view up to
  the strip's lowest surface over each lit lab-frame interval (above the strip where none is);
- the aperture/screen: dark horizontal bars near the bottom over the opaque intervals;
- clamps as dark blocks at the ends, a scale bar in um and the time label "t = 1.23 s".

The light comes from the scene echo (`summary.json["scene"]`, file units) through the
Illumination the run used (`lcetaichi.io.bands`).  A material-frame mask (``mask =
"material"``) lights the whole strip (the light is uniform; only the patterned material
responds): it is drawn as uniform light, with the isomerizable material intervals outlined
(dashed) on the deformed strip.  A stage with the light off (or at zero intensity) draws no
beam and no screen.
"""

from __future__ import annotations

import json
import time
import warnings
from pathlib import Path

import numpy as np

from lcetaichi.fe.mesh import sub_triangles
from lcetaichi.io.bands import (SceneLight, grid_rows, lowest_surface, material_outline,
                                mid_surface_ends, boundary_edges)
from lcetaichi.io.output import write_bytes
from lcetaichi.io.render_options import render_options
from lcetaichi.io.results import GIF_FILE, LATEST_FILE, SUMMARY_FILE, TRAJECTORY_FILE
from lcetaichi.scene.model import first_lit_stage
from lcetaichi.io.transit import MIN_TRANSIT_FRAMES, in_transit, pick_frames, transit_interval

__all__ = [
    "CMAP", "boundary_edges", "render_frame", "stage_start_times", "auto_view", "frame_size",
    "encode_png", "save_png", "write_gif", "frames_from_run", "render_run", "LiveRenderer",
    "register",
]

CMAP = "cividis"  # 0 dark blue -> 1 yellow, perceptually uniform, fixed for every frame
BEAM_COLOR = "#8e6cd8"
BEAM_ALPHA = 0.30
SCREEN_COLOR = "0.12"
CLAMP_COLOR = "0.25"


def auto_view(positions, pad: float = 0.06, mirror_about: float | None = None) -> tuple:
    """A view box (xmin, xmax, ymin, ymax) [m] holding every (N, 2) array in `positions`, with
    room below the strip for the beam and the screens.  `mirror_about`: a height to make the box
    symmetric about (the clamp line: a strip that snaps lands on the mirror image)."""
    pts = np.concatenate([np.asarray(p).reshape(-1, 2) for p in positions])
    xmin, ymin = pts.min(axis=0)
    xmax, ymax = pts.max(axis=0)
    if mirror_about is not None:
        reach = max(ymax - mirror_about, mirror_about - ymin)
        ymin, ymax = mirror_about - reach, mirror_about + reach
    w = xmax - xmin
    h = max(ymax - ymin, 0.08 * w)
    xpad = pad * w + 0.02 * h
    return (float(xmin - xpad), float(xmax + xpad),
            float(ymin - 0.3 * h - 0.04 * w), float(ymax + 0.2 * h + 0.06 * w))


# --------------------------------------------------------------------------------------------
# Stage clocks

def stage_start_times(time_s, stage) -> dict[int, float]:
    """Physical start time of each stage seen in a sampled trajectory: the last sample of the
    stage before it (the first sample for the first stage)."""
    t, s = np.asarray(time_s, dtype=float), np.asarray(stage)
    if len(t) == 0:
        return {}
    starts = {}
    for k in np.unique(s):
        before = np.nonzero(s < k)[0]
        starts[int(k)] = float(t[before[-1]]) if len(before) else float(t[0])
    return starts


# --------------------------------------------------------------------------------------------
# Drawing

def _time_label(time_s: float) -> str:
    return f"t = {time_s:.2f} s" if abs(time_s) >= 1.0 or time_s == 0 else f"t = {time_s:.3g} s"


def _clip(intervals, lo: float, hi: float) -> list[tuple[float, float]]:
    out = []
    for a, b in intervals or ():
        a, b = max(a, lo), min(b, hi)
        if b > a:
            out.append((a, b))
    return out


# Frame layout in inches: margins around the strip's axes, a band on the right for the colour
# bar (and, in a run's frames, the thickness-slice inset), one on top for the title and one at
# the bottom for the legend.
_MARGIN_IN, _TOP_IN, _CBAR_IN = 0.08, 0.32, 1.0
_PANEL_IN, _PANEL_TOP_IN, _LEGEND_IN = 2.5, 0.55, 0.42
# A run's frames are this wide by default (800 px at 100 dpi: readable on a laptop screen).
FRAME_WIDTH_IN = 8.0


def _axes_rect(W: float, H: float, panel: bool = False) -> tuple[float, float, float, float]:
    right, top = (_PANEL_IN, _PANEL_TOP_IN) if panel else (_CBAR_IN, _TOP_IN)
    bottom = _LEGEND_IN if panel else _MARGIN_IN
    return (_MARGIN_IN / W, bottom / H, (W - _MARGIN_IN - right) / W, (H - bottom - top) / H)


def frame_size(view, height: float | None = None, max_width: float = 12.0,
               width: float | None = None, panel: bool = False) -> tuple[float, float]:
    """Figure size (inches) whose strip axes fit the view box's aspect.

    With `height` (the old form, no panel): that height and the width that fits.  Otherwise
    `width` (default FRAME_WIDTH_IN) and the height that fits, the strip axes between 2.6 and
    4.6 inches tall (with the colour-bar/inset panel and the legend band when `panel`)."""
    xmin, xmax, ymin, ymax = view
    aspect = (ymax - ymin) / (xmax - xmin)
    if height is not None or (width is None and not panel):
        height = 3.2 if height is None else height
        ax_h = height - _MARGIN_IN - _TOP_IN
        w = ax_h / aspect + _MARGIN_IN + _CBAR_IN
        w = min(max(w, 3.0), max_width)
        return round(w * 50) / 50, height  # whole pixels at 100 dpi (even at 50)
    width = FRAME_WIDTH_IN if width is None else width
    right, top, bottom = ((_PANEL_IN, _PANEL_TOP_IN, _LEGEND_IN) if panel
                          else (_CBAR_IN, _TOP_IN, _MARGIN_IN))
    ax_h = min(max((width - _MARGIN_IN - right) * aspect, 2.6), 4.6)
    return width, round((ax_h + top + bottom) * 50) / 50


def _frame_axes(size, dpi, view, panel: bool = False):
    """(figure, strip axes, colour-bar axes) of an Agg figure (never pyplot)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=size, dpi=dpi, facecolor="white")
    FigureCanvasAgg(fig)
    W, H = size
    ax = fig.add_axes(_axes_rect(W, H, panel))
    if panel:  # the colour bar in the panel's upper half (the inset goes below it)
        cax = fig.add_axes(((W - _PANEL_IN + 0.3) / W, 0.52, 0.14 / W,
                            1.0 - 0.52 - (_PANEL_TOP_IN + 0.1) / H))
    else:
        cax = fig.add_axes(((W - _CBAR_IN + 0.25) / W, 0.12, 0.14 / W, 0.70))
    xmin, xmax, ymin, ymax = view
    if panel:  # widen (or heighten) the view to fill the axes: more lab, no blank margins
        _, _, aw, ah = _axes_rect(W, H, panel)
        box = (aw * W) / (ah * H)
        if (xmax - xmin) < box * (ymax - ymin):
            grow = 0.5 * (box * (ymax - ymin) - (xmax - xmin))
            xmin, xmax = xmin - grow, xmax + grow
        else:
            grow = 0.5 * ((xmax - xmin) / box - (ymax - ymin))
            ymin, ymax = ymin - grow, ymax + grow
    ax.set_xlim(xmin, xmax)
    ax.set_ylim(ymin, ymax)
    ax.set_aspect("equal", adjustable="box")
    ax.set_xticks([])
    ax.set_yticks([])
    for spine in ax.spines.values():
        spine.set_color("0.6")
    return fig, ax, cax


def _draw_light(ax, x, edges, lit, screens, view) -> None:
    """The beam from below up to the strip's lowest surface (or through the view beside it),
    and the screens as dark bars near the bottom."""
    from matplotlib.patches import Rectangle

    xmin, xmax, ymin, ymax = view
    vw, vh = xmax - xmin, ymax - ymin
    for a, b in _clip(lit, xmin, xmax):
        n = max(2, int(round(600 * (b - a) / vw)))
        xs = np.linspace(a, b, n)
        top = lowest_surface(xs, x, edges)
        top = np.where(np.isnan(top), ymax, top)
        ax.fill_between(xs, ymin, top, color=BEAM_COLOR, alpha=BEAM_ALPHA, lw=0, zorder=1)
    bar_h = 0.035 * vh
    bar_y = ymin + 0.05 * vh
    for a, b in _clip(screens, xmin, xmax):
        ax.add_patch(Rectangle((a, bar_y), b - a, bar_h, color=SCREEN_COLOR, lw=0, zorder=2))


def _draw_clamps(ax, node_X, clamps, view) -> None:
    """Dark blocks outside the strip's ends at the clamp points [(x, y), (x, y)]."""
    from matplotlib.patches import Rectangle

    xmin, xmax, ymin, ymax = view
    thick = float(np.ptp(node_X[:, 1]))
    cw, ch = 0.025 * (xmax - xmin), max(3.0 * thick, 0.06 * (ymax - ymin))
    left = min(range(len(clamps)), key=lambda i: clamps[i][0])
    for i, (cx, cy) in enumerate(clamps):
        x0 = cx - cw if i == left else cx
        ax.add_patch(Rectangle((x0, cy - 0.5 * ch), cw, ch, color=CLAMP_COLOR, lw=0, zorder=5))


def _draw_labels(fig, ax, time_text, title, scale_bar_um, view, size, panel=False) -> None:
    """Scale bar (µm), time label and title (wrapped inside the figure's top band)."""
    from mpl_toolkits.axes_grid1.anchored_artists import AnchoredSizeBar

    vh = view[3] - view[2]
    W, H = size
    big = 1.25 if panel else 1.0
    if scale_bar_um:
        bar = AnchoredSizeBar(ax.transData, scale_bar_um * 1e-6, f"{scale_bar_um:g} µm",
                              loc="upper left", frameon=False, size_vertical=0.012 * vh,
                              color="black", fontproperties={"size": 9 * big}, pad=0.4, sep=3)
        ax.add_artist(bar)
    ax.text(0.985, 0.97, time_text, transform=ax.transAxes, ha="right", va="top",
            fontsize=10 * big if "\n" not in time_text else 9.5 * big, family="monospace",
            zorder=6, linespacing=1.3)
    if title:
        fs = (11 if W > 6 else 9) if panel else (9 if W > 5 else 7)
        fig.text(_MARGIN_IN / W, 1.0 - 0.06 / H, title, ha="left", va="top", fontsize=fs,
                 wrap=True)


def _draw_snap_badge(ax) -> None:
    """The red "snap" label of the frames in transit between the two states (below the time
    label's three lines: the times and the slow-motion factor)."""
    ax.text(0.985, 0.76, "snap", transform=ax.transAxes, ha="right", va="top", fontsize=14,
            fontweight="bold", color="white", zorder=7,
            bbox=dict(boxstyle="round,pad=0.25", facecolor="tab:red", edgecolor="none"))


def _draw_legend(fig, ax, lit, screens, clamps, material, size) -> None:
    """One row under the strip: the beam, the mask's opaque parts, the clamps, the material."""
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    handles = []
    if lit:
        handles.append(Patch(color=BEAM_COLOR, alpha=BEAM_ALPHA + 0.15,
                             label="light (from below)"))
    else:
        handles.append(Patch(facecolor="white", edgecolor="0.6", label="light off"))
    if screens:
        handles.append(Patch(color=SCREEN_COLOR, label="opaque mask"))  # an aperture's or a screen's
    if clamps:
        handles.append(Patch(color=CLAMP_COLOR, label="clamp"))
    if material:
        handles.append(Line2D([], [], ls="--", color="0.35", label="isomerizable material"))
    W, H = size
    fig.legend(handles=handles, loc="lower left", ncol=len(handles), frameon=False,
               fontsize=9, bbox_to_anchor=(_MARGIN_IN / W, 0.02 / H), handlelength=1.6,
               columnspacing=1.2)


def _draw_slice_inset(fig, ax, node_X, x, cis, size) -> None:
    """A magnified thickness slice at mid-span (or, where mid-span holds less than half the
    cis of the most isomerized column, at that column): the cis fraction against the height
    above the lit face (reference µm), as a colour column and a curve; its place marked on the
    strip by a white line."""
    W, H = size
    rows = grid_rows(node_X)  # (gy, gx): node columns are rows[:, j], lit face first
    j = rows.shape[1] // 2
    if cis[rows[:, j]].sum() < 0.5 * cis[rows].sum(axis=0).max():
        j = int(np.argmax(cis[rows].sum(axis=0)))  # mid-span is dark: the most isomerized column
    col = rows[:, j]
    z = (node_X[col, 1] - node_X[col[0], 1]) * 1e6
    c = np.clip(cis[col], 0.0, 1.0)
    ax.plot(x[col, 0], x[col, 1], color="white", lw=1.2, zorder=4.6)
    left = W - _PANEL_IN + 0.95
    inset = fig.add_axes((left / W, (_LEGEND_IN + 0.45) / H, (W - 0.2 - left) / W,
                          0.48 - (_LEGEND_IN + 0.45) / H - 0.12))
    zz = np.linspace(z[0], z[-1], 200)
    inset.imshow(np.interp(zz, z, c)[:, None], cmap=CMAP, vmin=0.0, vmax=1.0, aspect="auto",
                 origin="lower", extent=(-0.34, -0.12, z[0], z[-1]))
    inset.plot(c, z, "o-", color="black", ms=3, lw=1)
    inset.set_xlim(-0.36, 1.04)
    inset.set_ylim(z[0], z[-1])
    inset.set_xticks([0, 0.5, 1])
    inset.tick_params(labelsize=8)
    inset.set_xlabel("cis fraction", fontsize=8, labelpad=1)
    inset.set_ylabel("height above\nlit face (µm)", fontsize=8)
    where = "mid-span" if j == rows.shape[1] // 2 else f"X = {node_X[col[0], 0] * 1e6:.0f} µm"
    inset.set_title(f"thickness slice\n{where}", fontsize=8.5)


def render_frame(node_X, elem_nodes, x, cis, time_s, *, lit=None, screens=None, clamps=None,
                 title=None, scale_bar_um=100, size=(8, 3.2), dpi=100, view=None,
                 material=None, shading="gouraud", time_text=None, snap=False,
                 panel=False) -> np.ndarray:
    """One frame as an (H, W, 3) uint8 RGB array (H = size[1] dpi, W = size[0] dpi).

    node_X (N, 2) reference and x (N, 2) current positions [m]; elem_nodes (E, 9) Q9
    connectivity; cis (N,) cis fraction; time_s physical time.  lit / screens: lab-frame lit and
    opaque intervals [(x0, x1), ...] in m (see `lcetaichi.io.bands.Bands`); clamps: [(x, y),
    (x, y)] clamp points or None (free strip); view: (xmin, xmax, ymin, ymax) in m, fixed
    across the frames of a movie (default `auto_view([x])`); material: reference-X intervals to
    outline (material mask); shading: "gouraud" (interpolated) or "flat" (one colour per
    sub-triangle).  time_text: the time label (default "t = 1.23 s"); snap: draw the "snap"
    label; panel: a run's frame layout, with the legend of the light, mask and clamps under
    the strip and an inset of the mid-span thickness slice under the colour bar.
    """
    from matplotlib.collections import LineCollection

    node_X = np.asarray(node_X, dtype=float)
    x = np.asarray(x, dtype=float)
    cis = np.clip(np.asarray(cis, dtype=float), 0.0, 1.0)
    tris = sub_triangles(elem_nodes)
    edges = boundary_edges(tris)
    if view is None:
        view = auto_view([x])
    fig, ax, cax = _frame_axes(size, dpi, view, panel)
    view = (*ax.get_xlim(), *ax.get_ylim())  # as filled out to the axes (panel layout)
    _draw_light(ax, x, edges, lit, screens, view)
    mesh = ax.tripcolor(x[:, 0], x[:, 1], tris, cis, shading=shading, cmap=CMAP,
                        vmin=0.0, vmax=1.0, zorder=3)
    ax.add_collection(LineCollection(x[edges], colors="0.15", linewidths=0.6, zorder=4))
    for X0, X1 in material or ():
        loop = material_outline(node_X, x, X0, X1)
        if len(loop):
            ax.plot(loop[:, 0], loop[:, 1], ls="--", lw=0.9, color="white", zorder=4.5)
    if clamps:
        _draw_clamps(ax, node_X, clamps, view)
    _draw_labels(fig, ax, _time_label(time_s) if time_text is None else time_text, title,
                 scale_bar_um, view, size, panel)
    if snap:
        _draw_snap_badge(ax)
    cbar = fig.colorbar(mesh, cax=cax)
    cbar.set_label("cis fraction", fontsize=9)
    cbar.ax.tick_params(labelsize=8)
    if panel:
        _draw_legend(fig, ax, lit, screens, clamps, material, size)
        _draw_slice_inset(fig, ax, node_X, x, cis, size)

    fig.canvas.draw()
    return np.asarray(fig.canvas.buffer_rgba())[..., :3].copy()


# --------------------------------------------------------------------------------------------
# Files

def encode_png(image: np.ndarray) -> bytes:
    import imageio.v3 as iio
    return iio.imwrite("<bytes>", np.asarray(image, dtype=np.uint8), extension=".png")


def save_png(path, image: np.ndarray) -> Path:
    """Write an (H, W, 3) uint8 image as PNG, atomically."""
    write_bytes(path, encode_png(image))
    return Path(path)


def write_gif(path, images, fps: float = 10.0, loop: int = 0) -> Path:
    """Write frames as an animated GIF (Pillow through imageio, no ffmpeg), atomically.
    Note: Pillow merges consecutive identical frames."""
    import imageio.v3 as iio
    stack = np.stack([np.asarray(im, dtype=np.uint8) for im in images])
    data = iio.imwrite("<bytes>", stack, extension=".gif", duration=1000.0 / fps, loop=loop)
    write_bytes(path, data)
    return Path(path)


# --------------------------------------------------------------------------------------------
# Whole runs

def _frame_time_text(t: float, light_on: float | None, slow_motion: float | None = None,
                     compression: float | None = None) -> str:
    """'t = 0.467 s after light on' (run time below), or 'before light' for the dark start.
    slow_motion: a frame of a snap, shown that many times slower than it happened: times to
    0.01 ms and the factor below them.  compression: light_clock_compression, said when > 1."""
    digits = 3 if slow_motion is None else 5
    if light_on is None:
        text = f"t = {t:.{digits}f} s"
    elif t < light_on - 1e-12:
        text = f"before light\nrun time {t:.{digits}f} s"
    else:
        text = f"t = {t - light_on:.{digits}f} s after light on\nrun time {t:.{digits}f} s"
    if slow_motion is not None:
        text += f"\nslow motion ×{_two_figures(slow_motion)}"
    if compression is not None and compression > 1.0 + 1e-9:
        text += f"\nlight clock ×{_two_figures(compression)}"
    return text


def _two_figures(value: float) -> str:
    """3140.6 -> '3,100', 0.47 -> '0.47': a factor to two significant figures."""
    rounded = float(f"{value:.2g}")
    return f"{rounded:,.0f}" if rounded >= 10 else f"{rounded:g}"


def slow_motion_factor(times, fps: float) -> float | None:
    """How much slower than real time a movie shows the frames at `times` [s] (those of a
    snap's transit), at fps frames a second: None without two of them."""
    steps = np.diff(np.asarray(times, dtype=float))
    steps = steps[steps > 0]
    return None if len(steps) == 0 else float((1.0 / fps) / np.median(steps))


class _RunFrames:
    """A run folder's arrays and scene, with what every frame of it shares (view, clamps, the
    snap's transit interval)."""

    def __init__(self, run_dir):
        self.run_dir = Path(run_dir)
        with np.load(self.run_dir / TRAJECTORY_FILE) as data:
            self.arrays = {k: data[k] for k in data.files}
        summary_path = self.run_dir / SUMMARY_FILE
        self.summary = json.loads(summary_path.read_text()) if summary_path.exists() else {}
        self.scene = self.summary.get("scene")
        a = self.arrays
        self.snap_time = a["snap_time"]
        self.view = auto_view(list(a["snap_x"]))
        self.light = SceneLight(self.scene, a["node_X"]) if self.scene else None
        self.clamped = self.light is not None and self.light.held is not None
        self.starts = stage_start_times(a["time"], a["stage"])
        self.light_on = self.summary.get("light_on_s")
        self.compression = self.summary.get("light_clock_compression")
        snap = self.summary.get("snap_time_s") if self.summary.get("snapped") else None
        self.transit = transit_interval(a["time"], a["mid_deflection"], snap)

    def indices(self, count: int, t_from: float | None = None,
                t_to: float | None = None) -> list[int]:
        """Up to `count` snapshot indices spread evenly in time, at least MIN_TRANSIT_FRAMES of
        them in a snap's transit (`lcetaichi.io.transit.pick_frames`)."""
        return pick_frames(self.snap_time, count, self.transit, t_from, t_to)

    def render(self, i: int, **kwargs) -> np.ndarray:
        a = self.arrays
        x, k, t = a["snap_x"][i], int(a["snap_stage"][i]), float(a["snap_time"][i])
        lit = screens = material = None
        title = None
        if self.light is not None:
            bands = self.light.bands(k, x, t - self.starts.get(k, 0.0))
            lit, screens, material = bands.lit, bands.screens, bands.material
            title = f"{self.scene.get('name', '')}: {self.light.caption(k)}"
        clamps = mid_surface_ends(a["node_X"], x) if self.clamped else None
        kwargs.setdefault("size", frame_size(self.view, panel=True))
        kwargs.setdefault("panel", True)
        slow = kwargs.pop("slow_motion", None)  # the movie's, for its frames of the snap
        moving = bool(in_transit([t], self.transit)[0])
        kwargs.setdefault("time_text", _frame_time_text(t, self.light_on, slow if moving else None,
                                                        self.compression))
        kwargs.setdefault("snap", moving)
        return render_frame(a["node_X"], a["elem_nodes"], x, a["snap_cis"][i], t, lit=lit,
                            screens=screens, clamps=clamps, title=title, view=self.view,
                            material=material, **kwargs)


def frames_from_run(run_dir, count: int, **kwargs) -> list[np.ndarray]:
    """`count` frames of a run folder (fewer when the run kept fewer distinct snapshots),
    spread in time as `render_run` picks them, on one fixed view box."""
    run = _RunFrames(run_dir)
    return [run.render(i, **kwargs) for i in run.indices(count)]


def render_run(run_dir, frames: int | None = None, fps: float = 10.0, t_from: float | None = None,
               t_to: float | None = None, dpi: int = 100,
               size_px: tuple[int, int] | None = None, out_dir=None) -> dict:
    """Draw a finished (or killed) run: frames/frame_0000.png ..., run.gif and latest.png (the
    last snapshot) in the run folder, or in out_dir (made if missing; the run's own are then
    left as they are).  frames: how many (default the scene's output.frames;
    0 = only latest.png), spread in time over [t_from, t_to] (run time, s; default the whole
    run) with at least MIN_TRANSIT_FRAMES in a snap's transit; dpi and size_px (W, H pixels;
    default 800 px wide at 100 dpi, the height fitting the view).  When fewer frames than asked
    can be drawn, says so on stderr in one line.  Returns the paths written, the snapshot
    indices drawn and the mean cost of a frame (ms)."""
    import sys

    run = _RunFrames(run_dir)
    asked = frames is not None  # by the caller, else the scene's output.frames
    if frames is None:
        frames = int((run.scene or {}).get("output", {}).get("frames", 40))
    size = (frame_size(run.view, panel=True) if size_px is None
            else (size_px[0] / dpi, size_px[1] / dpi))
    t0 = time.perf_counter()
    picked = run.indices(frames, t_from, t_to) if frames > 0 else [len(run.snap_time) - 1]
    if not picked:
        picked = [len(run.snap_time) - 1]
    if 0 < len(picked) < frames:
        # the recorder thins its snapshots only when it holds output.snapshots of them, and keeps
        # at least half as many after: below that it kept every one the run took
        capacity = int((run.scene or {}).get("output", {}).get("snapshots", 0))
        advice = ("raise output.snapshots for more" if 2 * len(run.snap_time) >= capacity
                  else "every one the run took")
        print(f"lcetaichi: note: {f'{frames} frames asked' if asked else f'output.frames = {frames}'}"
              f", {len(picked)} drawn: the run kept "
              f"{len(run.snap_time)} snapshots"
              + ("" if t_from is None and t_to is None else " (fewer in the --from/--to window)")
              + f"; {advice}", file=sys.stderr)
    moving = in_transit(run.snap_time[picked], run.transit)
    slow = slow_motion_factor(run.snap_time[picked][moving], fps) if frames > 0 else None
    images = [run.render(i, size=size, dpi=dpi, slow_motion=slow) for i in picked]
    ms = 1e3 * (time.perf_counter() - t0) / max(1, len(images))
    out = run.run_dir if out_dir is None else Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    written = {"latest": save_png(out / LATEST_FILE, images[-1]), "frames": [], "gif": None,
               "indices": picked}
    if frames > 0:
        frame_dir = out / "frames"
        for n, image in enumerate(images):
            written["frames"].append(save_png(frame_dir / f"frame_{n:04d}.png", image))
        for stale in frame_dir.glob("frame_*.png"):  # left by an earlier, longer render
            if stale not in written["frames"]:
                stale.unlink()
        written["gif"] = write_gif(out / GIF_FILE, images, fps=fps)
    written["ms_per_frame"] = ms
    return written


class LiveRenderer:
    """Draws a run while it goes: pass it as the runner's ``on_chunk(sim, recorder)``.

    At most every `every_wall_s` seconds of wall time, when the recorder holds a snapshot newer
    than the last one drawn, it draws that snapshot (``recorder.traj.snap_x[-1]``,
    ``snap_cis[-1]``, ``snap_stage[-1]``, ``snap_time[-1]``; mesh from ``sim.mesh``) to
    ``latest.png`` and to the next numbered ``snapshots/snap_0000.png`` (atomically).  The view
    box is fixed from the first snapshot (mirrored about the clamp line for a clamped strip, so
    a snap stays in frame) and only grows if the strip leaves it.  ``finish`` draws the final
    snapshot regardless of the clock.  ``ms_per_frame`` holds the cost of each drawing.

    A drawing error does not stop the run: it is warned once (RuntimeWarning) and kept in
    ``error``, and the renderer switches itself off.
    """

    def __init__(self, run_dir, scene_raw: dict, every_wall_s: float = 2.0,
                 clock=time.perf_counter):
        self.run_dir = Path(run_dir)
        self.scene = scene_raw
        self.every_wall_s = float(every_wall_s)
        self.clock = clock
        self.light: SceneLight | None = None  # built at the first drawing, from sim.mesh
        self.view = None
        self.count = 0
        self.ms_per_frame: list[float] = []
        self.error: str | None = None
        self._last_wall = None
        self._last_snap = None
        self._starts: dict[int, float] = {}

    def __call__(self, sim, recorder) -> None:
        if self.error is not None:
            return
        now = self.clock()
        if self._last_wall is not None and now - self._last_wall < self.every_wall_s:
            return
        self.draw(sim, recorder)

    def finish(self, sim, recorder) -> None:
        """Draw the newest snapshot now (call after the stages, also after a failure)."""
        if self.error is None:
            self.draw(sim, recorder)

    def draw(self, sim, recorder) -> bool:
        tr = recorder.traj
        if not tr.snap_time or tr.snap_time[-1] == self._last_snap:
            return False
        try:
            t0 = time.perf_counter()
            image = self._render(sim, tr)
            data = encode_png(image)
            write_bytes(self.run_dir / "snapshots" / f"snap_{self.count:04d}.png", data)
            write_bytes(self.run_dir / LATEST_FILE, data)
            self.ms_per_frame.append(1e3 * (time.perf_counter() - t0))
        except Exception as err:  # noqa: BLE001 - a preview must not kill the run
            self.error = f"live rendering switched off: {type(err).__name__}: {err}"
            warnings.warn(self.error, RuntimeWarning, stacklevel=2)
            return False
        self.count += 1
        self._last_snap = tr.snap_time[-1]
        self._last_wall = self.clock()
        return True

    def _render(self, sim, tr) -> np.ndarray:
        node_X, elem_nodes = sim.mesh.node_X, sim.mesh.elem_nodes
        x = np.asarray(tr.snap_x[-1])
        k, t = int(tr.snap_stage[-1]), float(tr.snap_time[-1])
        if self.light is None:
            self.light = SceneLight(self.scene, node_X)
        clamped = self.light.held is not None
        if self.view is None:
            mirror = 0.5 * float(np.ptp(node_X[:, 1])) if clamped else None
            self.view = auto_view([x], mirror_about=mirror)
        else:
            xmin, xmax, ymin, ymax = self.view
            lo, hi = x.min(axis=0), x.max(axis=0)
            if lo[0] < xmin or hi[0] > xmax or lo[1] < ymin or hi[1] > ymax:
                grown = auto_view([x, np.array([[xmin, ymin], [xmax, ymax]])], pad=0.0)
                self.view = (min(xmin, grown[0]), max(xmax, grown[1]),
                             min(ymin, grown[2]), max(ymax, grown[3]))
        if k not in self._starts:
            self._starts.update(stage_start_times(tr.time, tr.stage))
        bands = self.light.bands(k, x, t - self._starts.get(k, t))
        clamps = mid_surface_ends(node_X, x) if clamped else None
        title = f"{self.scene.get('name', '')}: {self.light.caption(k)}"
        # the run's frame layout and clock (light on: the first lit stage's start, as summarize)
        first_lit = first_lit_stage(self.light.scene.stages)
        light_on = 0.0 if first_lit == 0 else self._starts.get(first_lit)
        return render_frame(node_X, elem_nodes, x, tr.snap_cis[-1], t, lit=bands.lit,
                            screens=bands.screens, clamps=clamps, title=title, view=self.view,
                            size=frame_size(self.view, panel=True), material=bands.material,
                            panel=True, time_text=_frame_time_text(
                                t, light_on, compression=1.0 / sim.mech_per_second))


# --------------------------------------------------------------------------------------------
# Command line: lcetaichi render RUN_DIR

def _cmd_render(args) -> int:
    import sys
    run_dir = Path(args.run_dir)
    if not (run_dir / TRAJECTORY_FILE).exists():
        raise FileNotFoundError(2, "no trajectory.npz (not a run folder?)",
                                str(run_dir / TRAJECTORY_FILE))
    with np.load(run_dir / TRAJECTORY_FILE) as data:
        end = float(data["time"][-1]) if len(data["time"]) else 0.0
    written = render_run(run_dir, **render_options(args, end), out_dir=args.out)
    print(f"{args.out or run_dir}: {len(written['frames'])} frames, latest.png"
          f"{', run.gif' if written['gif'] else ''} ({written['ms_per_frame']:.0f} ms/frame)",
          file=sys.stderr)
    return 0


def register(subparsers) -> None:
    p = subparsers.add_parser("render", help="draw the frames and GIF of a run folder", description=(
        "Draw frames/frame_NNNN.png, run.gif and latest.png of a run folder (offscreen). Frames "
        f"are spread evenly in time, with at least {MIN_TRANSIT_FRAMES} in a snap's jump."))
    p.add_argument("run_dir", metavar="RUN_DIR", help="a run output folder")
    p.add_argument("--frames", default=None, metavar="N",
                   help="number of frames (default: the scene's output.frames; "
                        "0 = latest.png only)")
    p.add_argument("--from", dest="t_from", default=None, metavar="T",
                   help="first time to draw, in the run's time (s; default the start)")
    p.add_argument("--to", dest="t_to", default=None, metavar="T",
                   help="last time to draw, in the run's time (s; default the end)")
    p.add_argument("--dpi", default=None, metavar="N",
                   help="pixels per inch (default 100; at a given --size, larger text)")
    p.add_argument("--size", default=None, metavar="WxH",
                   help="frame size in pixels (default 800 wide, the height fitting the strip)")
    p.add_argument("--fps", type=float, default=10.0, help="GIF frame rate (default 10)")
    p.add_argument("--out", metavar="DIR", default=None,
                   help="write the frames, run.gif and latest.png here (default: the run "
                        "folder, replacing its own)")
    p.set_defaults(func=_cmd_render)
