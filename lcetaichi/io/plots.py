"""PNG figures of results: an extraction from a run folder (`plot_extraction`, with its data as
JSON beside it) and the free-strip curves (`plot_free_strip`, SPEC section 3, the paper's Fig. 1).

Headless: a `matplotlib.figure.Figure` on the Agg canvas, never pyplot (no global figure state,
no GUI backend chosen by importing); matplotlib is imported inside the functions, so importing
this module costs nothing.  Every file is written atomically.
"""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np

from lcetaichi.io.output import write_bytes, write_json
from lcetaichi.fe.report import ENERGY_KEYS

__all__ = ["plot_extraction", "plot_free_strip", "plot_drift"]

SNAP_COLOUR = "0.15"  # the snap's marker: not the kinetic energy's red


def _figure(figsize):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=figsize)
    FigureCanvasAgg(fig)
    return fig


def _png_bytes(fig, **savefig) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", **savefig)
    return buf.getvalue()


# --------------------------------------------------------------------------------------------
# Extractions (`lcetaichi extract --plot`)

def _stage_names(summary: dict) -> dict[int, str]:
    """Stage index -> its caption ('stage 1: 45 mW/cm$^2$, aperture 300 µm', 'stage 2: dark'),
    from the run's scene echo; 'stage k' when there is none."""
    from lcetaichi.io.bands import stage_caption

    raw = (summary or {}).get("scene")
    if not raw:
        return {}
    try:
        return {k: stage_caption(raw, k) for k in range(len(raw.get("stages", [])))}
    except Exception:  # noqa: BLE001 - an old or foreign echo: plain numbers instead
        return {}


def _stage_lines(ax, time, stage, names: dict | None = None, label: bool = True) -> None:
    """A dotted line at each stage start, and (label) the stage's name beside it, rotated,
    at the top of the axes."""
    from matplotlib.transforms import blended_transform_factory

    stage, time = np.asarray(stage), np.asarray(time)
    if len(stage) == 0:
        return
    names = names or {}
    starts = [0] + [int(i) + 1 for i in np.nonzero(np.diff(stage) != 0)[0]]
    trans = blended_transform_factory(ax.transData, ax.transAxes)
    begins = [time[i - 1] if i > 0 else time[0] for i in starts]
    for n, i in enumerate(starts):
        t0 = begins[n]
        if i > 0:
            ax.axvline(t0, color="0.6", lw=0.8, ls=":")
        # a stage of no length (a quasi-static dark relax is one equilibrium) shares its
        # line with the next: only the next is named there, not two labels on top of each other
        if label and not (n + 1 < len(starts) and begins[n + 1] == t0):
            k = int(stage[i])
            # the first in the margin before the start (a preparation stage is often short),
            # every other one just after its line
            ax.text(t0, 0.97, names.get(k, f"stage {k}"), transform=trans, rotation=90,
                    ha="right" if n == 0 else "left", va="top", fontsize=7, color="0.35")


def plot_extraction(what: str, data: dict, path, summary: dict | None = None) -> Path:
    """Write the plot of an extraction (`lcetaichi.io.extract`: midspan, surface, energies or
    shape) as PNG, and its data as JSON with the same stem."""
    from lcetaichi.io.render import CMAP

    summary = summary or {}
    name = summary.get("name") or (summary.get("scene") or {}).get("name") or ""
    um = 1e6
    names = _stage_names(summary)
    fig = _figure((7.0, 4.6))
    if what == "midspan":
        ax1, ax2 = fig.subplots(2, 1, sharex=True)
        t = data["time"]
        ax1.plot(t, (data["x"] - data["x"][0]) * um, color="tab:orange")
        ax1.set_ylabel("mid-span x - x(0) (µm)")
        ax2.plot(t, data["deflection"] * um, color="tab:blue")
        ax2.axhline(0.0, color="0.3", lw=0.6)
        ax2.set_ylabel("deflection (µm)")
        ax2.set_xlabel(_time_label(summary))
        snap = summary.get("snap_time_s")
        for ax in (ax1, ax2):
            _stage_lines(ax, t, data["stage"], names, label=ax is ax2)
            if snap is not None:
                ax.axvline(snap, color=SNAP_COLOUR, lw=0.8, ls="--")
        ax1.set_title(f"{name}: mid-span trajectory" + _snap_text(summary))
    elif what == "surface":
        ax = fig.subplots()
        X, t, cis = data["X"] * um, data["t"], data["cis"]
        if len(t) > 1:
            # gouraud: colours interpolated between snapshots (nearest shading drew the sparse
            # snapshots after a snap as tall blocks)
            mesh = ax.pcolormesh(X, t, cis, cmap=CMAP, vmin=0.0, vmax=1.0, shading="gouraud")
        else:
            mesh = ax.imshow(cis, cmap=CMAP, vmin=0.0, vmax=1.0, aspect="auto",
                             extent=(X[0], X[-1], t[0] - 0.5, t[0] + 0.5))
        fig.colorbar(mesh, ax=ax, label="cis fraction")
        ax.set_xlabel("material position X (µm)")
        ax.set_ylabel(_time_label(summary))
        ax.set_title(f"{name}: lit-face isomerization")
    elif what == "energies":
        _plot_energies(fig, data, summary, names, name)
    elif what == "shape":
        ax1, ax2 = fig.subplots(2, 1)
        ax1.plot(data["x"] * um, data["y"] * um, color="tab:blue")
        ax1.set_aspect("equal", adjustable="datalim")
        ax1.set_xlabel("x (µm)")
        ax1.set_ylabel("y (µm)")
        ax1.set_title(f"{name}: mid-surface at t = {data['time']:.4g} s")
        ax2.plot(data["S0"] * um, np.rad2deg(data["theta"]), color="tab:green")
        ax2.set_xlabel("reference arc length S0 (µm)")
        ax2.set_ylabel("θ (deg)")
    else:
        raise ValueError(what)
    fig.tight_layout()
    path = Path(path)
    write_bytes(path, _png_bytes(fig, dpi=120, bbox_inches="tight"))
    write_json(path.with_suffix(".json"), {"what": what, "run": name, "units": _UNITS[what],
                                           **{k: v for k, v in data.items()}})
    return path


def _time_label(summary: dict) -> str:
    """The time axis: run time; an explicit run's is the light's clock, compressed against the
    mechanics' (summary light_clock_compression), and says so."""
    factor = (summary or {}).get("light_clock_compression")
    if factor is not None and factor > 1.0 + 1e-9:
        return f"time (s, the light's clock: ×{factor:.3g} faster than the mechanics')"
    return "time (s)"


def _snap_text(summary: dict) -> str:
    """', snap 1.41 s after light-on (at 1.59 s)': the time the summary quotes, and the run time
    the marker stands at."""
    snap, after = (summary or {}).get("snap_time_s"), (summary or {}).get("snap_time_after_light_s")
    if snap is None:
        return ""
    if after is None or abs(after - snap) < 1e-12:
        return f", snap at {snap:.4g} s"
    return f", snap {after:.4g} s after light-on (at {snap:.4g} s)"


def strip_area(summary: dict) -> float | None:
    """The strip's reference area L0 h0 [m^2] (per unit depth: its volume) from the run's
    scene echo, or None."""
    strip = ((summary or {}).get("scene") or {}).get("strip") or {}
    try:
        return float(strip["length_um"]) * float(strip["thickness_um"]) * 1e-12
    except (KeyError, TypeError, ValueError):
        return None


def _plot_energies(fig, data: dict, summary: dict, names: dict, name: str) -> None:
    """Elastic, nematic and dissipated energy density (mJ/cm³, like summary.json's
    energy_density_mJ_cm3: J/m over the strip's area L0 h0) on the left axis; the kinetic
    energy, orders of magnitude smaller, on its own axis on the right."""
    ax = fig.subplots()
    t = data["time"]
    area = strip_area(summary)
    scale, unit = (1e-3 / area, "mJ/cm³") if area else (1.0, "J/m, per unit depth")
    colors = {"energy_elastic": "tab:blue", "energy_nematic": "tab:green",
              "energy_dissipated": "tab:gray", "energy_kinetic": "tab:red"}
    lines = [ax.plot(t, np.asarray(data[k]) * scale, color=colors.get(k),
                     label=k.removeprefix("energy_"))[0]
             for k in ENERGY_KEYS if k != "energy_kinetic"]
    ax.set_xlabel(_time_label(summary))
    ax.set_ylabel(f"energy density ({unit})")
    if "energy_kinetic" in data:
        ax_k = ax.twinx()
        lines += ax_k.plot(t, np.asarray(data["energy_kinetic"]) * scale, color="tab:red",
                           lw=0.9, label="kinetic (right axis)")
        ax_k.set_ylabel(f"kinetic energy density ({unit})", color="tab:red")
        ax_k.tick_params(axis="y", colors="tab:red")
    _stage_lines(ax, t, data["stage"], names)
    snap = (summary or {}).get("snap_time_s")
    if snap is not None:
        lines.append(ax.axvline(snap, color=SNAP_COLOUR, lw=0.8, ls="--", label="snap"))
    ax.legend(handles=lines, fontsize=8, loc="best")
    ax.set_title(f"{name}: energies" + _snap_text(summary))


_UNITS = {
    "midspan": {"time": "s", "x": "m", "y": "m", "deflection": "m"},
    "surface": {"X": "m", "t": "s", "cis": "cis fraction [t][X]"},
    "energies": {"time": "s", **{k: "J/m" for k in ENERGY_KEYS}},
    "shape": {"S0": "m", "x": "m", "y": "m", "theta": "rad", "stretch": "1", "time": "s"},
}


# --------------------------------------------------------------------------------------------
# Free-strip curves (`lcetaichi free-strip`)

def plot_free_strip(result: dict, path) -> Path:
    """Fig. 1 (A, C, D) style: length/thickness ratios, curvature, cis against depth, from
    `lcetaichi.sim.freestrip.free_strip_curve`'s result."""
    rows = result["rows"]
    I = np.array([r["intensity_mW_cm2"] for r in rows])
    fig = _figure((13, 4))
    ax = fig.subplots(1, 3)
    ax[0].plot(I, [r["length_ratio"] for r in rows], "o-", label="length / L0")
    ax[0].plot(I, [r["thickness_ratio"] for r in rows], "s-", label="thickness / h0")
    ax[0].set_xlabel("intensity (mW/cm$^2$)")
    ax[0].set_ylabel("ratio")
    ax[0].legend()
    ax[0].set_title("A: length and thickness")
    ax[1].plot(I, [1e3 * r["curvature_rad_per_um"] for r in rows], "o-",
               label="per reference length")
    ax[1].plot(I, [1e3 * r["curvature_per_current_rad_per_um"] for r in rows], "--",
               label="per current length")
    ax[1].set_xlabel("intensity (mW/cm$^2$)")
    ax[1].set_ylabel("curvature (10$^{-3}$ rad/$\\mu$m)")
    ax[1].legend()
    ax[1].set_title("C: curvature (towards the light > 0)")
    profiles = [p for p in result["profiles"] if p["intensity_mW_cm2"] > 0]
    if len(profiles) > 6:
        profiles = [profiles[int(round(k))] for k in np.linspace(0, len(profiles) - 1, 6)]
    for p in profiles:
        ax[2].plot(p["depth_ref_um"], p["cis_fraction"], ".-",
                   label=f"{p['intensity_mW_cm2']:g} mW/cm$^2$")
    ax[2].set_xlabel("reference depth from the lit face ($\\mu$m)")
    ax[2].set_ylabel("cis fraction")
    ax[2].set_ylim(0, 1)
    ax[2].legend(fontsize=8)
    ax[2].set_title("D: cis fraction at mid-span")
    par = result["parameters"]
    fig.suptitle(f"free strip, director {par['director']}: a = {par['coupling']:g}, "
                 f"I_s = {par['saturation_intensity_mW_cm2']:g} mW/cm$^2$, "
                 f"d = {par['penetration_depth_um']:g} $\\mu$m, "
                 f"{par['mesh_rows']} rows, {par['incidence']} incidence", fontsize=10)
    fig.tight_layout()
    path = Path(path)
    write_bytes(path, _png_bytes(fig, dpi=110))
    return path


def plot_drift(record: dict, path) -> Path:
    """`lcetaichi drift`: the drift's growth rate against time after light-on, and the snap
    time against the mask offset (runs and the law)."""
    fig = _figure((11, 4))
    ax = fig.subplots(1, 2)
    g = record["growth"]
    ax[0].plot([r["time_after_light_s"] for r in g], [r["growth_per_s"] for r in g], ".-")
    ax[0].axhline(0.0, color="0.6", lw=0.8)
    onset, rate = record["drift_onset_after_light_s"], record["drift_rate_per_s"]
    if onset is not None:
        ax[0].axvline(onset, color="C3", ls="--", lw=1, label=f"onset {onset:.3g} s")
        ax[0].plot([record["peak_growth_after_light_s"]], [rate], "o", color="C3",
                   label=f"rate {rate:.3g} /s")
        ax[0].legend(fontsize=8)
    ax[0].set_xlabel("time after light-on (s)")
    ax[0].set_ylabel("growth rate of the sideways drift (1/s)")
    ax[0].set_title("symmetric path (mask centred)")
    runs = [c for c in record["runs"] if c["snap_after_light_s"] is not None]
    if runs:
        ax[1].semilogx([c["offset_um"] for c in runs], [c["snap_after_light_s"] for c in runs],
                       "o", label="runs")
        if "law" in record:
            O = np.geomspace(min(c["offset_um"] for c in runs), max(c["offset_um"] for c in runs), 50)
            A = record["law"]["A_um"]
            ax[1].semilogx(O, onset + np.log(A / O) / rate, "-", color="C3",
                           label=record["law"]["text"].replace("um", "µm"))
        ax[1].legend(fontsize=8)
    ax[1].set_xlabel("mask offset (µm)")
    ax[1].set_ylabel("snap after light-on (s)")
    ax[1].set_title("snap time against the imperfection")
    fig.tight_layout()
    path = Path(path)
    write_bytes(path, _png_bytes(fig, dpi=110))
    return path
