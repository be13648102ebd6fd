"""Snap-through phase diagram over (intensity, width) and the continuation threshold.

Criterion (SPEC section 5): the initial state (down under an aperture, up under a screen) is
followed in intensity at each width, from the dark state upwards (Newton steps warm-started
from the previous intensity, refined where the state changes character).  Snap is predicted
where that state is unstable (lowest constrained eigenvalue < 0) or no longer exists.  When
the intensity path has lost the state, it is looked for again at the next intensities by
switching the light on from the dark state at that (intensity, width) (``switch_on``), so
an island can close again at high intensity.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lcetaichi.analytic.blas import blas_threads
from lcetaichi.analytic.continuation import Branch, follow_branch, switch_on
from lcetaichi.analytic.equilibria import dark_state, initial_branch, model_like, problem_at
from lcetaichi.analytic.kkt import DiscreteState, KktModel, NoEquilibrium
from lcetaichi.analytic.free_strip import FreeStripTable, load_free_strip_table
from lcetaichi.analytic.problem import BeamSetup

__all__ = ["PhaseDiagram", "phase_diagram", "island_bounds", "snap_threshold"]


@dataclass
class PhaseDiagram:
    """Arrays of shape (n_widths, n_intensities).

    ``snap``: snap predicted; ``found``: the initial state exists there; ``eigenvalue``: its
    lowest constrained eigenvalue (NaN where not found); ``deflection``: its mid-span
    deflection (units of L0).
    """

    intensities: np.ndarray
    widths: np.ndarray
    initial: str
    snap: np.ndarray
    found: np.ndarray
    eigenvalue: np.ndarray
    deflection: np.ndarray


def _solve_or_none(model: KktModel, z, lam, branch: str) -> DiscreteState | None:
    try:
        st = model.solve(z, lam, max_iter=20)
    except NoEquilibrium:
        return None
    return st if st.branch == branch else None


def _advance(model_at, path: list[tuple[float, DiscreteState]], target: float, branch: str,
             d_min: float) -> tuple[DiscreteState | None, list[tuple[float, DiscreteState]]]:
    """Carry the last state of ``path`` to intensity ``target`` (secant predictor from the
    last two states); returns the state (None if lost) and the updated path."""
    I1, s1 = path[-1]
    z1, l1 = KktModel.pack(s1)
    model = model_at(target)
    st = None
    if len(path) > 1 and I1 > path[-2][0]:
        I0, s0 = path[-2]
        z0, l0 = KktModel.pack(s0)
        f = (target - I1) / (I1 - I0)
        st = _solve_or_none(model, z1 + f * (z1 - z0), l1 + f * (l1 - l0), branch)
    if st is None:
        st = _solve_or_none(model, z1, l1, branch)
    suspicious = st is None or (s1.lowest_eigenvalue > 0.0 > st.lowest_eigenvalue)
    if suspicious and target - I1 > d_min:
        mid, path = _advance(model_at, path, 0.5 * (I1 + target), branch, d_min)
        if mid is None:
            return None, path
        return _advance(model_at, path, target, branch, d_min)
    if st is None:
        return None, path
    return st, (path + [(target, st)])[-2:]


def phase_diagram(setup: BeamSetup, intensities: np.ndarray, widths: np.ndarray,
                  table: FreeStripTable | None = None, n_elements: int = 48,
                  d_intensity_min: float = 0.25) -> PhaseDiagram:
    """Snap prediction on the grid ``widths`` (um) x ``intensities`` (mW/cm^2).

    Between grid intensities the state is carried by Newton steps; a step that fails or
    turns a stable state unstable is split in halves down to ``d_intensity_min`` (mW/cm^2),
    so the followed state cannot jump between neighbouring branches (which an imperfect,
    asymmetric mask puts close together near a symmetry-breaking bifurcation).
    """
    table = table if table is not None else load_free_strip_table(setup.table or None)
    intensities = np.asarray(intensities, float)
    widths = np.asarray(widths, float)
    order = np.argsort(intensities)
    branch = initial_branch(setup.mask)
    shape = (widths.size, intensities.size)
    snap = np.zeros(shape, bool)
    found = np.zeros(shape, bool)
    eig = np.full(shape, np.nan)
    defl = np.full(shape, np.nan)
    with blas_threads(1):
        for iw, w in enumerate(widths):
            dark_problem = problem_at(setup, table, intensity_mW_cm2=0.0, width_um=float(w))
            dark = dark_state(dark_problem, branch, n_elements)
            path: list[tuple[float, DiscreteState]] = [(0.0, dark)]
            for ii in order:
                I = float(intensities[ii])

                def model_at(x: float, w=float(w)) -> KktModel:
                    return model_like(problem_at(setup, table, intensity_mW_cm2=x, width_um=w), dark)

                st = None
                if path:
                    st, path = _advance(model_at, path, I, branch, d_intensity_min)
                if st is None:
                    problem = problem_at(setup, table, intensity_mW_cm2=I, width_um=float(w))
                    st = switch_on(lambda t: model_like(problem.with_light_fraction(t), dark), dark)
                    path = [(I, st)] if st is not None else []
                if st is None:
                    snap[iw, ii] = True
                    continue
                found[iw, ii] = True
                eig[iw, ii] = st.lowest_eigenvalue
                defl[iw, ii] = st.mid_deflection
                snap[iw, ii] = st.lowest_eigenvalue < 0.0
    return PhaseDiagram(intensities, widths, branch, snap, found, eig, defl)


def island_bounds(diagram: PhaseDiagram) -> dict[str, float | None]:
    """Extent of the snap region on the grid: min/max intensity and width that snap."""
    if not diagram.snap.any():
        return {"intensity_min": None, "intensity_max": None, "width_min": None, "width_max": None}
    iw, ii = np.nonzero(diagram.snap)
    return {
        "intensity_min": float(diagram.intensities[ii].min()),
        "intensity_max": float(diagram.intensities[ii].max()),
        "width_min": float(diagram.widths[iw].min()),
        "width_max": float(diagram.widths[iw].max()),
    }


def snap_threshold(setup: BeamSetup, parameter: str, start: float, end: float,
                   table: FreeStripTable | None = None, n_elements: int = 80) -> Branch:
    """Continuation of the initial state in ``parameter`` ("intensity" or "width") from
    ``start`` to ``end``; returns the branch with its fold and eigenvalue crossing."""
    table = table if table is not None else load_free_strip_table(setup.table or None)
    key = {"intensity": "intensity_mW_cm2", "width": "width_um"}[parameter]
    lo, hi = (table.intensity_range if parameter == "intensity" else (0.0, np.inf))
    p_scale = 10.0 if parameter == "intensity" else 100.0
    branch = initial_branch(setup.mask)

    if parameter == "width":
        span_um = (1.0 - setup.prestrain) * setup.length_um
        hi = span_um - 2.0 * abs(setup.offset_um) - 1e-6  # both edges stay inside the span
        lo = 1e-3

    with blas_threads(1):
        first = problem_at(setup, table, **{key: start})
        st = switch_on(lambda t: model_like(first.with_light_fraction(t), dark),
                       dark := dark_state(first, branch, n_elements))
        if st is None:
            return Branch(stop_reason=f"the {branch} state does not exist at the start {start}")

        def model_at(p: float) -> KktModel:
            return model_like(problem_at(setup, table, **{key: min(max(p, lo), hi)}), st)

        return follow_branch(model_at, st, start, end, p_scale, p_bounds=(lo, hi))
