"""The phase diagram of a sweep folder: ``lcetaichi sweep plot DIR [--analytic]
[--boundary TRACE_DIR]...``.

Snapped / stayed / failed / pending points over the two swept keys, with the beam model's
(lcetaichi.analytic) snap region and the crossings of boundary traces (``lcetaichi threshold
... --across``, lcetaichi.sim.sweep.boundary) overlaid on request.  matplotlib is imported
inside.
"""

from __future__ import annotations

import io
import itertools
import time
from collections import Counter
from pathlib import Path
from typing import Any

from lcetaichi.sim.sweep.definition import SweepDefinition, definition_from_dict, value_text
from lcetaichi.sim.sweep.grid import SweepError
from lcetaichi.sim.sweep.points import STAGE_KEY, light_stage
from lcetaichi.sim.sweep.table import csv_text, read_meta, read_results

__all__ = ["plot_sweep"]


_LABELS = {"intensity_mW_cm2": "intensity (mW/cm$^2$)", "width_um": "width (µm)"}


def _axis_keys(keys: list[str]) -> tuple[str, str | None]:
    """The swept keys on x and y: intensity and width if swept, else the first keys."""
    x = next((k for k in keys if k.endswith("intensity_mW_cm2")), None)
    y = next((k for k in keys if k.endswith("width_um") and k != x), None)
    if x is None or y is None:
        rest = [k for k in keys if k not in (x, y)]
        x = x or (rest.pop(0) if rest else None)
        y = y or (rest.pop(0) if rest else None)
        if x is None:
            x, y = y, None
    return x, y


def _numeric(values: list) -> tuple[list[float], list[str] | None]:
    """Axis positions: the values if numbers, else 0, 1, 2... with the values as tick labels."""
    if all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values):
        return [float(v) for v in values], None
    labels = list(dict.fromkeys(value_text(v) for v in values))
    return [float(labels.index(value_text(v))) for v in values], labels


def _analytic_setup(defn: SweepDefinition, x_key: str, y_key: str | None):
    """The beam model's BeamSetup of the swept stage, the scene's initial state and the
    stage's duration (the FE's lit time)."""
    from lcetaichi.analytic.problem import BeamSetup

    mx = STAGE_KEY.match(x_key or "")
    my = STAGE_KEY.match(y_key or "")
    if not (mx and my and mx.group(2) == "intensity_mW_cm2" and my.group(2) == "width_um"
            and mx.group(1) == my.group(1)):
        raise SweepError("--analytic needs a sweep over stages.K.intensity_mW_cm2 and "
                         "stages.K.width_um of one stage")
    raw = defn.base_scene
    if raw is None:
        raise SweepError(f"--analytic needs the sweep's scene, which is invalid without the grid: "
                         f"{defn.base_error}")
    k = int(mx.group(1))
    stage, strip, material = raw["stages"][k], raw["strip"], raw["material"]
    if stage.get("mask") not in ("aperture", "screen"):
        raise SweepError(f"--analytic: stage {k} has mask = {stage.get('mask')!r}; the beam model "
                         f"draws aperture and screen diagrams")
    if strip["boundary"] not in ("clamped", "pinned"):
        raise SweepError(f"--analytic: strip.boundary = {strip['boundary']!r}; the beam model "
                         f"needs clamped or pinned ends")
    span = strip["length_um"] * (1.0 - strip["prestrain"])
    # the FE scene's own imperfection: its mask centre, else mid-span + light.mask_offset_um
    offset = (raw["light"]["mask_offset_um"] if stage.get("center_um") is None
              else stage["center_um"] - 0.5 * span)
    setup = BeamSetup(length_um=strip["length_um"], thickness_um=strip["thickness_um"],
                      prestrain=strip["prestrain"], ends=strip["boundary"], mask=stage["mask"],
                      offset_um=offset, shear_modulus_kPa=material["shear_modulus_kPa"],
                      bulk_modulus_MPa=material["bulk_modulus_MPa"])
    return setup, strip["initial"], stage.get("duration")


def _outcomes(pts: list[dict], done: dict, xs: list[float], ys: list[float]) -> list[dict]:
    """Each point's position and outcome: snapped, stayed, failed or pending."""
    table = []
    for p, x, y in zip(pts, xs, ys):
        row = done.get(p["index"])
        outcome = ("pending" if row is None else "failed" if row["status"] != "completed"
                   else "snapped" if row["snapped"] else "stayed")
        table.append({"index": p["index"], "x": x, "y": y, "outcome": outcome,
                      "error": None if row is None else row.get("error")})
    return table


def _overlay_analytic(ax, defn: SweepDefinition, x_key: str, y_key: str | None, xs: list[float],
                      ys: list[float], resolution: int, out: Path):
    """Shade the beam model's snap region over the grid's ranges and write phase_analytic.csv;
    returns the report's "analytic" entry, the scene's initial state and the legend handle."""
    import numpy as np
    from matplotlib.patches import Patch

    from lcetaichi.analytic.equilibria import initial_branch
    from lcetaichi.analytic.phase import phase_diagram
    from lcetaichi.io import output

    setup, initial, lit = _analytic_setup(defn, x_key, y_key)
    if resolution < 2 or len(set(xs)) < 2 or len(set(ys)) < 2:
        raise SweepError("--analytic needs at least two intensities and two widths "
                         "(and --resolution >= 2)")
    I = np.linspace(min(xs), max(xs), resolution)
    W = np.linspace(min(ys), max(ys), resolution)
    t0 = time.perf_counter()
    d = phase_diagram(setup, I, W)
    wall = time.perf_counter() - t0
    ax.contourf(I, W, d.snap.astype(float), levels=[-0.5, 0.5, 1.5],
                colors=["#ffffff00", "#f4a582"], zorder=0)
    if d.snap.any() and (~d.snap).any():
        ax.contour(I, W, d.snap.astype(float), levels=[0.5], colors="k", linewidths=1.0, zorder=1)
    # the two models' terms on the figure: the beam model's light is steady (its states at
    # each intensity), the FE's lasts the stage
    handle = Patch(facecolor="#f4a582", edgecolor="k",
                   label=f"beam model: snap (steady light, offset {setup.offset_um:g} µm)")
    lit_text = f"{lit:g} s of light" if isinstance(lit, (int, float)) else "light until steady"
    ax.annotate(f"FE: {lit_text}, mask offset {setup.offset_um:g} µm; "
                f"beam model: steady light, the same offset", (0.0, -0.16),
                xycoords="axes fraction", fontsize=7, color="0.3", annotation_clip=False)
    branch = initial_branch(setup.mask)
    report = {
        "setup": setup.to_dict(), "initial_state": branch, "scene_initial_state": initial,
        "intensities_mW_cm2": I, "widths_um": W, "snap": d.snap.astype(int),
        "initial_state_found": d.found.astype(int), "lowest_eigenvalue": d.eigenvalue,
        "wall_s": wall,
        "note": None if branch == initial else (
            f"the beam model follows the {branch} state, the scene starts {initial}")}
    output.write_text(out / "phase_analytic.csv", "width_um,intensity_mW_cm2,snap\n" + "".join(
        f"{w!r},{i!r},{int(d.snap[a, b])}\n" for a, w in enumerate(W) for b, i in enumerate(I)))
    return report, initial, handle


_BOUNDARY_COLORS = ("tab:blue", "tab:green", "tab:purple", "tab:orange", "tab:brown")


def _boundary_geometry(trace: dict, x_key: str, y_key: str | None, where: str) -> tuple[bool, list]:
    """Whether a trace's search key is the plot's x axis (its brackets horizontal), and its
    finished values in order as (value, [(low, high), ...])."""
    key, across = trace.get("key"), trace.get("across")
    if y_key is not None and (key, across) == (x_key, y_key):
        horizontal = True
    elif y_key is not None and (key, across) == (y_key, x_key):
        horizontal = False
    else:
        axes = f"{x_key} (x) and {y_key} (y)" if y_key else f"{x_key} only (a 1-D sweep)"
        raise SweepError(f"--boundary {where}: traces {key} across {across}, but the plot's axes "
                         f"are {axes}: a boundary needs a sweep over its two keys")
    rows = sorted((r for r in trace.get("results", []) if r.get("status") == "finished"),
                  key=lambda r: r["value"])
    return horizontal, [(float(r["value"]), [(float(c["low"]), float(c["high"]))
                                             for c in r["crossings"]]) for r in rows]


def _overlay_boundaries(ax, folders: list, x_key: str, y_key: str | None,
                        labels: tuple) -> tuple[list[dict], list, list[float], list[float]]:
    """Draw each trace's crossings: a bracket [low, high] as an error bar at its across value
    (along x when the trace's key is x), the midpoints of neighbouring finished values with the
    same number of crossings joined by lines.  Returns the report's entries, the legend handles
    and the drawn x and y positions (for the axis limits)."""
    from lcetaichi.sim.sweep.boundary import boundary_label, read_boundary

    if any(labels):
        raise SweepError("--boundary needs numeric sweep axes")
    traces = [(str(f), read_boundary(f)) for f in folders]
    names = [boundary_label(t) for _, t in traces]
    entries, handles, xs, ys = [], [], [], []
    for n, ((folder, trace), label) in enumerate(zip(traces, names)):
        horizontal, rows = _boundary_geometry(trace, x_key, y_key, folder)
        if names.count(label) > 1:
            label = f"{label}: {Path(folder).name}"
        color = _BOUNDARY_COLORS[n % len(_BOUNDARY_COLORS)]
        bars = [{"value": v, "low": lo, "high": hi, "mid": 0.5 * (lo + hi)}
                for v, brackets in rows for lo, hi in brackets]
        mids = [b["mid"] for b in bars]
        half = [0.5 * (b["high"] - b["low"]) for b in bars]
        at = [b["value"] for b in bars]
        bx, by = (mids, at) if horizontal else (at, mids)
        drawn_bars, lines = 0, []
        if bars:
            err = {"xerr" if horizontal else "yerr": half}
            container = ax.errorbar(bx, by, **err, fmt="o", ms=3, color=color, ecolor=color,
                                    elinewidth=1.5, capsize=3, zorder=4, label=label)
            handles.append(container)
            drawn_bars = sum(len(c.get_segments()) for c in container.lines[2])
        # runs of neighbouring finished values with the same number (> 0) of crossings
        for count, group in itertools.groupby(rows, key=lambda r: len(r[1])):
            group = list(group)
            if count == 0 or len(group) < 2:
                continue
            for j in range(count):
                line = [(0.5 * (b[j][0] + b[j][1]), v) for v, b in group]
                lx, ly = zip(*line) if horizontal else zip(*((v, m) for m, v in line))
                ax.plot(lx, ly, "-", color=color, lw=1.0, zorder=4)
                lines.append([list(p) for p in zip(lx, ly)])
        ends = [b["low"] for b in bars] + [b["high"] for b in bars]
        xs.extend(ends if horizontal else at)
        ys.extend(at if horizontal else ends)
        entries.append({"folder": folder, "key": trace["key"], "across": trace["across"],
                        "label": label, "status": trace.get("status"),
                        "orientation": "horizontal" if horizontal else "vertical",
                        "bars": bars, "lines": lines,
                        "drawn": {"bars": drawn_bars, "lines": len(lines)}})
    return entries, handles, xs, ys


_STYLES = {"snapped": dict(marker="o", color="k", s=36),
           "stayed": dict(marker="o", facecolors="none", edgecolors="k", s=36),
           "failed": dict(marker="x", color="tab:red", s=40),
           "pending": dict(marker=".", color="0.6", s=20)}


def _draw_points(ax, table: list[dict], handles: list) -> None:
    """The FE points, one marker per outcome, and the legend."""
    for outcome, style in _STYLES.items():
        sel = [t for t in table if t["outcome"] == outcome]
        if sel:
            handles.append(ax.scatter([t["x"] for t in sel], [t["y"] for t in sel], zorder=3,
                                      label=f"FE {outcome} ({len(sel)})", **style))
    if handles:
        ax.legend(handles=handles, fontsize=7, loc="upper left", bbox_to_anchor=(1.02, 1.0),
                  borderaxespad=0.0)


def _label_axes(ax, axes: tuple, mask: str | None) -> None:
    """Limits, labels and (for non-numeric values) ticks; ``axes`` holds (key, positions,
    labels) for x and y."""
    for set_lim, (_, values, _) in zip((ax.set_xlim, ax.set_ylim), axes):
        lo, hi = min(values, default=0.0), max(values, default=1.0)
        pad = 0.05 * (hi - lo) if hi > lo else 0.5 * max(abs(lo), 1.0)
        set_lim(lo - pad, hi + pad)  # whole markers at the edges of the grid
    for set_label, set_ticks, (key, _, labels) in zip((ax.set_xlabel, ax.set_ylabel),
                                                      (ax.set_xticks, ax.set_yticks), axes):
        if key is None:
            continue
        leaf = key.rsplit(".", 1)[-1]
        text = _LABELS.get(leaf, key)
        if leaf == "width_um" and mask:
            text = f"{mask} width (µm)"
        set_label(text)
        if labels:
            set_ticks(range(len(labels)), labels)


_ROWS = ("snapped", "stayed", "failed", "pending")


def _draw_1d(fig, table: list[dict], done: dict, axis: tuple, mask: str | None):
    """A 1-D sweep: the outcome of each point (one row per outcome) and, below, the snap time
    of the snapped points, against the swept value.  Returns the upper axes."""
    ax, ax_t = fig.subplots(2, 1, sharex=True, gridspec_kw={"height_ratios": [1, 2]})
    for outcome, style in _STYLES.items():
        sel = [t for t in table if t["outcome"] == outcome]
        if sel:
            ax.scatter([t["x"] for t in sel], [_ROWS.index(outcome)] * len(sel), zorder=3,
                       label=f"FE {outcome} ({len(sel)})", **style)
    ax.set_yticks(range(len(_ROWS)), _ROWS)
    ax.set_ylim(len(_ROWS) - 0.5, -0.5)
    ax.set_ylabel("outcome")
    snapped = [(t["x"], done[t["index"]].get("snap_time_s")) for t in table
               if t["outcome"] == "snapped" and done[t["index"]].get("snap_time_s") is not None]
    if snapped:
        xs, ts = zip(*sorted(snapped))
        ax_t.plot(xs, ts, "o-", color="k", ms=5)
    else:
        ax_t.text(0.5, 0.5, "no point snapped", transform=ax_t.transAxes, ha="center",
                  va="center", color="0.4")
    ax_t.set_ylabel("snap time (s, run time)")
    ax_t.grid(alpha=0.3)
    _label_axes(ax_t, (axis, (None, [0.0, 1.0], None)), mask)
    if snapped:
        ax_t.autoscale(axis="y")
        lo, hi = min(ts), max(ts)
        pad = 0.1 * (hi - lo) if hi > lo else 0.1 * max(abs(hi), 0.1)
        ax_t.set_ylim(lo - pad, hi + pad)
    return ax


def _phase_csv(pts: list[dict], table: list[dict], x_key: str, y_key: str | None) -> str:
    lines = [f"index,{x_key},{y_key or ''},outcome\n"]
    lines += [f"{t['index']},{csv_text(pts[i]['values'][x_key])},"
              f"{csv_text(pts[i]['values'][y_key]) if y_key else ''},{t['outcome']}\n"
              for i, t in enumerate(table)]
    return "".join(lines)


def plot_sweep(sweep_dir: str | Path, out_dir: str | Path | None = None, analytic: bool = False,
               resolution: int = 31, boundaries: list | tuple = ()) -> dict:
    """Phase diagram of a sweep folder: phase.png, phase.json and phase.csv in ``out_dir``
    (default: the sweep folder).  Snapped points are filled circles, stayed open circles,
    failed red crosses, pending grey dots; with ``analytic``, the beam model's snap region
    (lcetaichi.analytic.phase) over the same ranges is shaded and its boundary drawn; each
    folder of ``boundaries`` (a boundary trace, boundary.json) adds its crossings as error bars
    (`_overlay_boundaries`; what was drawn is the report's "boundaries").  Returns the counts,
    the files, the report and the matplotlib figure."""
    from matplotlib.figure import Figure

    from lcetaichi.io import output

    sweep_dir = Path(sweep_dir)
    out = Path(out_dir) if out_dir is not None else sweep_dir
    meta = read_meta(sweep_dir)
    defn = definition_from_dict(meta["definition"])
    done = {r["index"]: r for r in read_results(sweep_dir)}
    x_key, y_key = _axis_keys(defn.keys)
    pts = meta["points"]
    xs, x_labels = _numeric([p["values"][x_key] for p in pts])
    ys, y_labels = _numeric([p["values"][y_key] for p in pts]) if y_key else ([0.0] * len(pts), None)
    table = _outcomes(pts, done, xs, ys)

    fig = Figure(figsize=(6.4, 4.8))
    handles = []
    report: dict[str, Any] = {"sweep": defn.name, "folder": str(sweep_dir), "x": x_key, "y": y_key,
                              "points": table, "analytic": None, "boundaries": []}
    base = defn.base_scene or {}
    k = light_stage(base, defn.keys)
    mask = ((base.get("stages") or [{}])[k].get("mask") if k is not None and k < len(base.get("stages") or [])
            else None)
    initial = (base.get("strip") or {}).get("initial")
    if y_key is None and not analytic and not boundaries:  # 1-D: outcome and snap time
        ax = _draw_1d(fig, table, done, (x_key, xs, x_labels), mask)
    else:
        ax = fig.add_subplot()
        if analytic:
            report["analytic"], initial, handle = _overlay_analytic(ax, defn, x_key, y_key, xs,
                                                                    ys, resolution, out)
            handles.append(handle)
        bx, by = [], []
        if boundaries:
            report["boundaries"], more, bx, by = _overlay_boundaries(
                ax, list(boundaries), x_key, y_key, (x_labels, y_labels))
            handles.extend(more)
        _draw_points(ax, table, handles)
        _label_axes(ax, ((x_key, xs + bx, x_labels), (y_key, ys + by, y_labels)), mask)
    title = defn.name + (f": {mask}" if mask else "") + (f", start {initial}" if initial else "")
    ax.set_title(title)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=120, bbox_inches="tight")
    output.write_bytes(out / "phase.png", buf.getvalue())
    output.write_json(out / "phase.json", report)
    output.write_text(out / "phase.csv", _phase_csv(pts, table, x_key, y_key))
    counts = Counter(t["outcome"] for t in table)
    files = {"png": str(out / "phase.png"), "json": str(out / "phase.json"),
             "csv": str(out / "phase.csv")}
    if analytic:
        files["analytic_csv"] = str(out / "phase_analytic.csv")
    return {"counts": dict(counts), "files": files, "report": report, "figure": fig}
