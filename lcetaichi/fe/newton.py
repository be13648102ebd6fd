"""Newton's method with a backtracking line search: the one driver of the static equilibrium
(fe/equilibrium.py) and of the generalized-alpha step (fe/implicit.py).

A problem hands `newton` its pieces (FElupe's newtonraphson has the same seams):
    at(u) -> Point                the residual, merit and status flags at the unknowns u
    tangent(point) -> factor      a factorised tangent there
    direction(factor, point)      -> (step, slope): the Newton step over the unknowns, and the
                                  merit's slope along it (d merit / d alpha at alpha = 0)
    after_failed_search(point)    (optional) called when a line search finds no point
Modified Newton: a tangent is kept while it contracts the residual at least fourfold an
iteration (a factorisation costs several force evaluations), else refreshed; `modified=False`
refreshes it every iteration (full Newton).  A line search that fails on a kept tangent is
tried once more on a fresh one; on a fresh tangent it ends Newton, and the result says why.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from lcetaichi.fe.measure import largest_move
from lcetaichi.fe.report import status_reason


@dataclass
class Point:
    """One state Newton or its line search has evaluated."""
    x: np.ndarray  # the unknowns
    residual: np.ndarray  # the force imbalance over the free dofs; Newton drives it to zero
    merit: float  # what the line search lowers: the energy, or a step's potential
    status: int  # the engine's status flags there (fe/report.py; 0: a valid point)


@dataclass
class NewtonResult:
    """What `newton` found, and why it stopped where it did not converge."""
    point: Point  # the last point Newton accepted (the start if none)
    converged: bool
    residual: float  # largest free force over the stress scale (mu * node spacing)
    reason: str = ""  # why it stopped, when not converged
    iterations: int = 0  # steps taken
    history: list = field(default_factory=list)  # residual after each iteration
    tangents: int = 0  # tangents assembled and factorised
    factor: object = None  # the last tangent (factorised here, or the one given)
    # the tangent factorised at the start of the last step, when that step moved no node more
    # than `near_move`: it stands for the tangent at x (inertia, lowest mode)
    near_factor: object = None

    @property
    def x(self) -> np.ndarray:
        return self.point.x

    @property
    def energy(self) -> float:
        """The merit at x: the energy [J/m] of a static solve."""
        return self.point.merit


def scaled_residual(f: np.ndarray, scale: float) -> float:
    """The largest entry of the force imbalance f, over `scale`."""
    return float(np.max(np.abs(f))) / scale if f.size else 0.0


def accepts(new: float, old: float, armijo: float, noise: float, residual_fell: bool) -> bool:
    """A line-search point: it lowers the merit by Armijo's share (armijo < 0) of the slope,
    by more than the merit's round-off; within round-off the merit cannot tell (near a
    converged state the decrement is far below it, and a step that "lowers" it by noise may
    walk along a soft mode to another equilibrium), so the residual must fall instead."""
    if abs(new - old) <= noise:
        return residual_fell
    return new <= old + armijo


class LineSearch:
    """Backtracking along a Newton step until the merit falls (Armijo) or, within its round-off,
    the residual does (`accepts`).

    max_step: the largest nodal move of a trial [m] (a longer step is cut to it); tries: the
    points tried, the cut step and then each halving of it; scale: the residual's unit [N/m];
    solver, merit: their names in the failure reasons; ascent: the reason when the step does
    not descend (slope >= 0), or None to say only that no point lowered the merit."""

    ARMIJO = 1e-4  # the share of the linear decrease a point must achieve
    NOISE = 1e-12  # the merit's round-off, relative

    def __init__(self, max_step: float, tries: int, scale: float, solver: str = "Newton",
                 merit: str = "the energy", ascent: str | None = None):
        self.max_step, self.tries, self.scale = float(max_step), int(tries), float(scale)
        self.solver, self.merit, self.ascent = solver, merit, ascent

    def residual_of(self, f: np.ndarray) -> float:
        return scaled_residual(f, self.scale)

    def search(self, at, start: Point, step: np.ndarray, slope: float,
               admissible=None) -> tuple[Point | None, str]:
        """The first acceptable point start.x + alpha step (alpha = 1, cut to max_step, then
        halved), and "" ; or None and why none was.  admissible(x) -> bool: points it refuses
        are not taken (a basin to stay in)."""
        move = largest_move(step)
        alpha = min(1.0, self.max_step / move) if move > 0 else 1.0
        res0 = self.residual_of(start.residual)
        noise = self.NOISE * max(abs(start.merit), 1e-30)
        reason = f"{self.solver}: no step along the Newton direction lowers {self.merit}"
        if slope >= 0.0 and self.ascent is not None:
            reason = f"{self.solver}: {self.ascent}"
        for _ in range(self.tries):
            trial = at(start.x + alpha * step)
            if trial.status:
                reason = f"{self.solver}: {status_reason(trial.status)} along every step tried"
            elif admissible is not None and not admissible(trial.x):
                reason = f"{self.solver}: every step tried leaves the basin of the initial state"
            elif accepts(trial.merit, start.merit, self.ARMIJO * alpha * slope, noise,
                         self.residual_of(trial.residual) < res0):
                return trial, ""
            alpha *= 0.5
        return None, reason


def newton(start: Point, *, at, tangent, direction, search: LineSearch, tol: float,
           max_iter: int, factor=None, modified: bool = True, admissible=None,
           after_failed_search=None, near_move: float | None = None,
           stall: int | None = None) -> NewtonResult:
    """Newton from `start` until the residual is below tol (search.residual_of), at most
    max_iter steps.  factor: a tangent to start with; near_move: keep `near_factor` (see
    NewtonResult); stall: stop when over that many iterations neither the residual nor the
    merit has moved.  The problem's pieces: see the module's docstring."""
    if start.status:
        return NewtonResult(start, False, np.inf, status_reason(start.status), factor=factor)
    point, res = start, search.residual_of(start.residual)
    out = NewtonResult(point, res < tol, res, factor=factor)
    merits, prior, near = [start.merit], np.inf, None

    def take_step(factor):
        step, slope = direction(factor, point)
        trial, reason = search.search(at, point, step, slope, admissible)
        if trial is None and after_failed_search is not None:
            after_failed_search(point)
        return trial, reason

    while not out.converged and out.iterations < max_iter:
        fresh = factor is None or not modified or res > 0.25 * prior
        if fresh:
            factor = tangent(point)
            out.tangents += 1
        prior = res
        trial, reason = take_step(factor)
        if trial is None and not fresh:  # a kept tangent: refresh it and try again
            factor, fresh = tangent(point), True
            out.tangents += 1
            trial, reason = take_step(factor)
        if trial is None:
            out.reason = reason
            break
        if near_move is not None:
            near = factor if fresh and largest_move(trial.x - point.x) <= near_move else None
        point, res = trial, search.residual_of(trial.residual)
        out.iterations += 1
        out.history.append(res)
        merits.append(point.merit)
        out.point, out.residual, out.converged = point, res, res < tol
        if (stall and len(out.history) >= stall and res > 0.9 * out.history[-stall]
                and merits[-stall - 1] - point.merit <= 1e-12 * abs(point.merit)):
            out.reason = (f"Newton stalled: the largest free force stays at {res:.3g} x mu h "
                          f"after {out.iterations} iterations")
            break
    out.factor = factor
    if out.converged and out.iterations:
        out.near_factor = near
    return out
