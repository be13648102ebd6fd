"""What each ``analytic`` command computes, as plain functions returning dicts (no files, no plots).

Each report carries ``inputs`` (every parameter used) next to its results, so the command
line only has to write and draw them.
"""

from __future__ import annotations

import time
from dataclasses import asdict, replace
from pathlib import Path

import numpy as np

from lcetaichi.analytic.blas import blas_threads
from lcetaichi.analytic.kkt import DiscreteState
from lcetaichi.analytic.equilibria import DEFAULT_ELEMENTS, lowest_states, problem_at
from lcetaichi.analytic.free_strip import TABLE_NAMES, FreeStripTable, load_free_strip_table
from lcetaichi.analytic.phase import island_bounds, phase_diagram, snap_threshold
from lcetaichi.analytic.problem import BeamSetup, energy_scale
from lcetaichi.analytic.small_angle import SmallAngleState

__all__ = ["energies_report", "shapes_report", "phase_report", "threshold_report", "inputs_of"]


def table_name(source: str) -> str:
    """``fe`` / ``laminate`` for the packaged tables, ``custom`` for any other file."""
    for name, path in TABLE_NAMES.items():
        if Path(source).resolve() == path.resolve():
            return name
    return "custom"


def inputs_of(setup: BeamSetup, table: FreeStripTable, **extra) -> dict:
    """Every input of a report: the setup, the table (path and header) and extras."""
    return {"setup": asdict(setup), "free_strip_table": table.source,
            "free_strip_table_name": table_name(table.source),
            "free_strip_table_header": table.header, "energy_scale": energy_scale(setup), **extra}


def _small_summary(s: SmallAngleState | None, setup: BeamSetup) -> dict | None:
    if s is None:
        return None
    L0 = setup.length_um
    reg = s.regions
    regions = []
    for j in range(len(reg.widths)):
        regions.append({
            "lit": bool(reg.lit[j]),
            "alpha_start": reg.edges[j], "alpha_end": reg.edges[j + 1],
            "length_ratio": reg.length_ratio[j], "stiffness": reg.stiffness[j],
            "kappa_per_alpha": reg.kappa[j],
            "omega_per_alpha": float(np.real(s.omega[j])) if s.force > 0 else float(
                -np.imag(s.omega[j])),  # tension: the decay rate, omega = i nu
            "wavelength_material_um": s.wavelengths()[j] * L0,
            "wavelength_lab_um": s.lab_wavelengths()[j] * L0,
        })
    return {"energy": s.energy, "force": s.force, "mid_deflection_um": s.mid_deflection * L0,
            "regions": regions}


def _big_summary(s: DiscreteState | None, setup: BeamSetup) -> dict | None:
    if s is None:
        return None
    return {"energy": s.energy, "force": s.force, "mid_deflection_um": s.mid_deflection * setup.length_um,
            "lowest_eigenvalue": s.lowest_eigenvalue, "stable": s.stable,
            "max_slope_deg": float(np.degrees(np.max(np.abs(s.theta))))}


def energies_report(setup: BeamSetup, intensities: np.ndarray | None = None,
                    widths: np.ndarray | None = None, table: FreeStripTable | None = None,
                    n_elements: int = DEFAULT_ELEMENTS) -> dict:
    """Up and down energies (small-angle and discrete) along intensities at ``setup.width_um``
    or along widths at ``setup.intensity_mW_cm2`` (exactly one of the two arrays)."""
    table = table if table is not None else load_free_strip_table(setup.table or None)
    if (intensities is None) == (widths is None):
        raise ValueError("give either intensities or widths")
    sweep = "intensity" if intensities is not None else "width"
    values = np.asarray(intensities if intensities is not None else widths, float)
    cols: dict[str, list] = {k: [] for k in (
        "intensity_mW_cm2", "width_um", "energy_up_small", "energy_down_small", "energy_up",
        "energy_down", "eigenvalue_up", "eigenvalue_down", "deflection_up_um", "deflection_down_um")}
    t0 = time.perf_counter()
    states = None
    with blas_threads(1):
        for v in values:
            s = replace(setup, **({"intensity_mW_cm2": float(v)} if sweep == "intensity"
                                  else {"width_um": float(v)}))
            states = lowest_states(problem_at(s, table), n_elements, near=states)  # warm: the last
            cols["intensity_mW_cm2"].append(s.intensity_mW_cm2)
            cols["width_um"].append(s.width_um)
            for br in ("up", "down"):
                small, big = states[br]
                cols[f"energy_{br}_small"].append(small.energy if small else np.nan)
                cols[f"energy_{br}"].append(big.energy if big else np.nan)
                cols[f"eigenvalue_{br}"].append(big.lowest_eigenvalue if big else np.nan)
                cols[f"deflection_{br}_um"].append(big.mid_deflection * s.length_um if big else np.nan)
    return {
        "inputs": inputs_of(setup, table, sweep=sweep, values=values, n_elements=n_elements),
        "columns": {k: np.array(v) for k, v in cols.items()},
        "units": {"energy": "B0/L0 per unit width (see energy_scale)",
                  "eigenvalue": "B0/L0 per rad^2 (int dtheta^2 dalpha = 1)"},
        "wall_time_s": time.perf_counter() - t0,
    }


def shapes_report(setup: BeamSetup, table: FreeStripTable | None = None,
                  n_elements: int = DEFAULT_ELEMENTS) -> dict:
    """Lowest-energy up and down states: summaries and sampled shapes (um, rad)."""
    table = table if table is not None else load_free_strip_table(setup.table or None)
    t0 = time.perf_counter()
    problem = problem_at(setup, table)
    with blas_threads(1):
        states = lowest_states(problem, n_elements)
    L0 = setup.length_um
    alpha = np.linspace(0.0, 1.0, 401)
    out = {"inputs": inputs_of(setup, table, n_elements=n_elements),
           "mask_lab_um": {"kind": problem.mask.kind, "lo": problem.mask.lo * L0,
                           "hi": problem.mask.hi * L0, "span": problem.span * L0},
           "states": {}, "curves": {}}
    for br, (small, big) in states.items():
        entry = {"small_angle": _small_summary(small, setup), "large_angle": _big_summary(big, setup)}
        if small is not None and big is not None:
            entry["small_vs_large"] = {
                "energy_rel": small.energy / big.energy - 1.0,
                "deflection_rel": small.mid_deflection / big.mid_deflection - 1.0,
            }
        out["states"][br] = entry
        curves = {}
        if small is not None:
            sm = small.sample(alpha)
            curves["small"] = {"alpha": alpha, "x_um": sm["x"] * L0, "y_um": sm["y"] * L0,
                               "theta": sm["theta"]}
        if big is not None:
            curves["large"] = {"alpha": big.alpha, "theta": big.theta, "x_um": big.node_x * L0,
                               "y_um": big.node_y * L0, "mode": big.mode}
        out["curves"][br] = curves
    if states["up"][1] is not None and states["down"][1] is not None:
        out["energy_difference_down_minus_up"] = states["down"][1].energy - states["up"][1].energy
    out["wall_time_s"] = time.perf_counter() - t0
    return out


def phase_report(setup: BeamSetup, intensities: np.ndarray, widths: np.ndarray,
                 table: FreeStripTable | None = None, n_elements: int = 48) -> dict:
    """Snap prediction on the (width x intensity) grid with the island's extent."""
    table = table if table is not None else load_free_strip_table(setup.table or None)
    t0 = time.perf_counter()
    d = phase_diagram(setup, intensities, widths, table, n_elements)
    ww, ii = np.meshgrid(d.widths, d.intensities, indexing="ij")
    return {
        "inputs": inputs_of(setup, table, intensities=d.intensities, widths=d.widths,
                            n_elements=n_elements, initial_state=d.initial),
        "island": island_bounds(d),
        "diagram": d,
        "columns": {"width_um": ww.ravel(), "intensity_mW_cm2": ii.ravel(),
                    "snap": d.snap.ravel(), "initial_state_found": d.found.ravel(),
                    "lowest_eigenvalue": d.eigenvalue.ravel(),
                    "deflection_um": d.deflection.ravel() * setup.length_um},
        "wall_time_s": time.perf_counter() - t0,
    }


# what gave a threshold (threshold_report's "criterion")
CRITERIA = {"instability": "the initial state loses stability (its lowest constrained "
                           "eigenvalue crosses zero)",
            "fold": "the initial state's branch folds (past it the state does not exist)"}


def threshold_report(setup: BeamSetup, parameter: str, start: float, end: float,
                     table: FreeStripTable | None = None, n_elements: int = DEFAULT_ELEMENTS
                     ) -> dict:
    """Pseudo-arclength continuation of the initial state; fold and eigenvalue crossing."""
    table = table if table is not None else load_free_strip_table(setup.table or None)
    t0 = time.perf_counter()
    b = snap_threshold(setup, parameter, start, end, table, n_elements)
    pts = b.points
    # the threshold is whichever the continuation from `start` meets first: past an eigenvalue
    # crossing the state is unstable (it snaps there), past a fold it no longer exists
    met = [(abs(v - start), v, why) for v, why in ((b.instability, CRITERIA["instability"]),
                                                   (b.fold, CRITERIA["fold"])) if v is not None]
    first = min(met) if met else (None, None, None)
    return {
        "inputs": inputs_of(setup, table, parameter=parameter, start=start, end=end,
                            n_elements=n_elements),
        "threshold": first[1], "criterion": first[2],
        "fold": b.fold, "instability": b.instability, "eigenvalue_at_fold": b.eigenvalue_at_fold,
        "stop_reason": b.stop_reason,
        "columns": {"parameter": np.array([p.parameter for p in pts]),
                    "energy": np.array([p.energy for p in pts]),
                    "deflection_um": np.array([p.mid_deflection for p in pts]) * setup.length_um,
                    "lowest_eigenvalue": np.array([p.lowest_eigenvalue for p in pts]),
                    "force": np.array([p.force for p in pts])},
        "wall_time_s": time.perf_counter() - t0,
    }
