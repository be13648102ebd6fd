"""Finding the up and down equilibria of a beam problem, small-angle and large-angle.

The building blocks the commands use: the dark buckled state of the discrete model (from the
exact elastica), the lowest-energy small-angle state of a branch and the discrete equilibrium
it leads to, and the state reached by switching the light on (``switch_on`` homotopy).  The
large-angle model is ``SharpEdgeModel``; a state remembers its discretisation (``layout``) so
that continuation rebuilds the same model at every parameter value.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from lcetaichi.analytic.continuation import switch_on
from lcetaichi.analytic.free_strip import FreeStripTable, load_free_strip_table
from lcetaichi.analytic.kkt import DiscreteState, NoEquilibrium
from lcetaichi.analytic.problem import BeamProblem, BeamSetup, build_problem
from lcetaichi.analytic.sharp_edge import SharpEdgeModel
from lcetaichi.analytic.small_angle import SmallAngleState, solve_state
from lcetaichi.analytic.elastica import clamped_elastica, pinned_elastica

__all__ = ["DEFAULT_ELEMENTS", "dark_state", "switched_on_state", "lowest_states",
           "problem_at", "initial_branch", "model_like"]

DEFAULT_ELEMENTS = 80


def initial_branch(mask: str) -> str:
    """The state a mask is meant to snap FROM: down under an aperture, up under a screen."""
    return "up" if mask == "screen" else "down"


def problem_at(setup: BeamSetup, table: FreeStripTable | None = None, **changes) -> BeamProblem:
    """``build_problem`` for ``setup`` with some fields replaced (e.g. ``intensity_mW_cm2``)."""
    return build_problem(replace(setup, **changes) if changes else setup,
                         table if table is not None else load_free_strip_table(setup.table or None))


def model_like(problem: BeamProblem, state: DiscreteState) -> SharpEdgeModel:
    """The sharp-edge model of ``problem`` with the discretisation of ``state``."""
    return SharpEdgeModel(problem, state.layout)


def dark_state(problem: BeamProblem, branch: str, n_elements: int = DEFAULT_ELEMENTS
               ) -> DiscreteState:
    """Equilibrium on ``branch`` of the strip with ``problem``'s mask but no light yet,
    started from the exact elastica."""
    dark = problem.with_light_fraction(0.0)
    exact = (clamped_elastica if problem.ends == "clamped" else pinned_elastica)(problem.prestrain)
    sign = 1.0 if branch == "up" else -1.0
    model, z0 = SharpEdgeModel.from_profile(dark, n_elements, exact.s, sign * exact.theta)
    return model.solve(z0)


def switched_on_state(problem: BeamProblem, branch: str, n_elements: int = DEFAULT_ELEMENTS
                      ) -> DiscreteState | None:
    """The ``branch`` state followed from the dark strip while the light's effect grows to
    full; None when it folds away on the way (it snaps)."""
    start = dark_state(problem, branch, n_elements)
    return switch_on(lambda t: model_like(problem.with_light_fraction(t), start), start)


def large_angle_from(problem: BeamProblem, small: SmallAngleState, n_elements: int
                     ) -> DiscreteState | None:
    """Newton for the discrete model from a small-angle shape; None if it fails or lands on
    the other branch."""
    alpha = np.linspace(0.0, 1.0, 2001)
    model, z0 = SharpEdgeModel.from_profile(problem, n_elements, alpha, small.sample(alpha)["theta"])
    try:
        big = model.solve(z0)
    except NoEquilibrium:
        return None
    return big if big.branch == small.branch else None


def lowest_states(problem: BeamProblem, n_elements: int = DEFAULT_ELEMENTS, near: dict | None = None
                  ) -> dict[str, tuple[SmallAngleState | None, DiscreteState | None]]:
    """For "up" and "down": the lowest-energy small-angle state and the discrete equilibrium.

    The discrete state is Newton from the small-angle shape; when that fails or lands on the
    other branch, the switched-on state is used instead.  ``near``: the result at a nearby
    problem (the previous point of a sweep): its small-angle states warm-start these.
    """
    out = {}
    for branch in ("up", "down"):
        small = solve_state(problem, branch, start=(near or {}).get(branch, (None,))[0])
        big = large_angle_from(problem, small, n_elements) if small is not None else None
        if big is None:
            big = switched_on_state(problem, branch, n_elements)
        out[branch] = (small, big)
    return out
