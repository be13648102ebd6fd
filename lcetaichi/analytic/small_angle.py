"""Small-angle piecewise-sine solution of the beam model (SPEC section 5).

Energy ``E = int 1/2 b (theta' - kappa)^2 d alpha`` with constraints ``int l cos theta = 1 - eps``
and ``int l sin theta = 0``.  With multipliers ``P`` (compressive end force) and ``Q`` the
Euler-Lagrange equation and natural conditions are

    (b (theta' - kappa))' + P l sin(theta) - Q l cos(theta) = 0,
    theta and the moment m = b (theta' - kappa) continuous at region boundaries,
    clamped: theta(0) = theta(1) = 0;   pinned: m(0) = m(1) = 0.

(The moment that the stated energy balances is ``b (theta' - kappa) = (h^p/l)(theta' - kappa)``;
SPEC's ``h^2 (theta' - kappa)/l^2`` is not the natural boundary term of that energy.)

Small angles (sin -> theta, cos -> 1): with ``psi = theta - C``, ``C = Q/P``, in every region
``psi'' + omega_j^2 psi = 0``, ``omega_j^2 = P l_j / b_j`` (so ``omega^2 b / l = omega^2 h^p/l^2 = P``
is common to all regions), i.e. ``theta = A_j sin(omega_j alpha + phi_j) + C``.  The end-to-end
constraint becomes ``int l theta^2 / 2 = sum_j l_j Delta_j - (1 - eps)`` (the lit contraction
shortens the contour and reduces the effective end shortening) and ``int l theta = 0``.

For a given P the problem is linear: two unknowns (C and the end moment, or C and the end
angle for pinned ends) propagated through the regions by transfer maps, fixed by the far-end
condition and ``int l theta = 0``.  ``P`` is then a root of the quadratic constraint
``g(P) = int l theta^2/2 - eps_eff``.  In the dark (or with a uniform kappa over a uniform
strip, which clamped ends do not feel since ``int theta' = 0``) the forcing vanishes and
solutions exist only at the eigenvalues ``det D(P) = 0``, with amplitude ``+-`` fixed by the
constraint: the up/down pair.  Light breaks the degeneracy into two roots flanking each
eigenvalue.

The lit region is fixed in the lab frame: region boundaries in alpha solve
``x(alpha) = x_edge`` on the state's own shape, iterated to self-consistency
(``solve_state``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import brentq

from lcetaichi.analytic.problem import BeamProblem, Material

__all__ = ["Regions", "SmallAngleState", "solve_family", "solve_state", "dark_regions",
           "regions_for"]


@dataclass(frozen=True)
class Regions:
    """Piecewise-constant regions along alpha: ``edges`` (n+1,), per-region arrays (n,)."""

    edges: np.ndarray
    length_ratio: np.ndarray
    stiffness: np.ndarray
    kappa: np.ndarray
    lit: np.ndarray

    @property
    def widths(self) -> np.ndarray:
        return np.diff(self.edges)

    @property
    def contour(self) -> float:
        """Lab contour length ``sum l_j Delta_j`` (units of L0)."""
        return float(self.length_ratio @ self.widths)


def regions_for(problem: BeamProblem, alpha_breaks: list[float]) -> Regions:
    """Regions whose alpha boundaries ``alpha_breaks`` sit at the mask's lab edges (in order).

    Each region is lit or dark according to the mask at the middle of its lab interval.
    """
    span = problem.span
    lab = [0.0] + list(problem.mask.edges(span)) + [span]
    if len(alpha_breaks) != len(lab) - 2:
        raise ValueError("one alpha break per lab light edge is needed")
    edges = np.array([0.0] + list(alpha_breaks) + [1.0])
    lit = problem.mask.is_lit(0.5 * (np.array(lab[1:]) + np.array(lab[:-1])))
    mats: list[Material] = [problem.lit if f else problem.dark for f in lit]
    return Regions(
        edges=edges,
        length_ratio=np.array([m.length_ratio for m in mats]),
        stiffness=np.array([m.stiffness for m in mats]),
        kappa=np.array([m.kappa for m in mats]),
        lit=np.asarray(lit, bool),
    )


def dark_regions(problem: BeamProblem) -> Regions:
    """Regions placed as on the flat, uniformly shortened strip ``x = (1 - eps) alpha``."""
    span = problem.span
    return regions_for(problem, [e / span for e in problem.mask.edges(span)])


@dataclass
class SmallAngleState:
    """One small-angle equilibrium: regions, force, per-region sine coefficients.

    In region j (``t = alpha - edges[j]``): ``theta = a_j cos(omega_j t) + c_j sin(omega_j t) + C``.
    ``energy`` in units of B0/L0; ``force`` = P (units of B0/L0^2 in alpha units).
    """

    regions: Regions
    ends: str
    prestrain: float
    force: float
    offset: float  # C = Q / P
    a: np.ndarray
    c: np.ndarray
    omega: np.ndarray
    energy: float = 0.0
    mid_deflection: float = 0.0  # y at lab x = (1 - eps)/2, units of L0
    # where solve_state left the regions' light edges (alpha) and its Jacobian there: a warm
    # start for the next state of a sweep
    breaks: np.ndarray | None = None
    jacobian: np.ndarray | None = None

    @property
    def branch(self) -> str:
        return "up" if self.mid_deflection > 0 else "down"

    def wavelengths(self) -> np.ndarray:
        """Wavelength ``2 pi / omega_j`` per region, in alpha units (material, units of L0);
        infinite for a state under tension (``force < 0``: no oscillation, cosh/sinh)."""
        if self.force <= 0:
            return np.full(self.omega.shape, np.inf)
        return 2.0 * np.pi / self.omega

    def lab_wavelengths(self) -> np.ndarray:
        """Wavelength per region in lab length (``l_j 2 pi / omega_j``), units of L0."""
        return self.regions.length_ratio * self.wavelengths()

    def _starts(self) -> tuple[np.ndarray, np.ndarray]:
        """Lab x, y at each region start."""
        r = self.regions
        dx, dy = [], []
        for j, width in enumerate(r.widths):
            ip, ip2 = _integrals(self.a[j], self.c[j], self.omega[j], width)
            C = self.offset
            l = r.length_ratio[j]
            dx.append(np.real(l * (width - 0.5 * (ip2 + 2 * C * ip + C * C * width))))
            dy.append(np.real(l * (ip + C * width)))
        return (np.concatenate([[0.0], np.cumsum(dx)]), np.concatenate([[0.0], np.cumsum(dy)]))

    def sample(self, alpha: np.ndarray) -> dict[str, np.ndarray]:
        """theta, theta', x, y (normalised) at the material points ``alpha``.

        ``x = int l (1 - theta^2/2)``, ``y = int l theta``: the small-angle kinematics that the
        constraints use, so ``x(1) = 1 - eps`` and ``y(1) = 0`` exactly.
        """
        alpha = np.atleast_1d(np.asarray(alpha, dtype=float))
        r = self.regions
        j = np.clip(np.searchsorted(r.edges, alpha, side="right") - 1, 0, len(r.widths) - 1)
        t = alpha - r.edges[j]
        a, c, w, C, l = self.a[j], self.c[j], self.omega[j], self.offset, r.length_ratio[j]
        x0, y0 = self._starts()
        psi = a * np.cos(w * t) + c * np.sin(w * t)
        dpsi = w * (-a * np.sin(w * t) + c * np.cos(w * t))
        ip, ip2 = _integrals(a, c, w, t)
        x = x0[j] + l * (t - 0.5 * (ip2 + 2 * C * ip + C * C * t))
        y = y0[j] + l * (ip + C * t)
        return {"theta": np.real(psi) + C, "dtheta": np.real(dpsi), "x": np.real(x), "y": np.real(y)}

    def alpha_at_x(self, x_lab: float) -> float:
        """Material point whose small-angle lab position is ``x_lab`` (x increases with alpha)."""
        return float(brentq(lambda s: self.sample(s)["x"][0] - x_lab, 0.0, 1.0, xtol=1e-14))


def _integrals(a, c, w, t):
    """``int_0^t psi`` and ``int_0^t psi^2`` for ``psi = a cos(w s) + c sin(w s)``."""
    s, co, s2 = np.sin(w * t), np.cos(w * t), np.sin(2 * w * t)
    ip = (a * s + c * (1.0 - co)) / w
    ip2 = a * a * (0.5 * t + s2 / (4 * w)) + c * c * (0.5 * t - s2 / (4 * w)) + a * c * s * s / w
    return ip, ip2


def _sqrt(x: np.ndarray) -> np.ndarray:
    """np.emath.sqrt (complex where x < 0) without its per-call checks (the root searches call
    this thousands of times on one-element arrays)."""
    return np.sqrt(x) if np.all(x >= 0.0) else np.sqrt(x.astype(complex))


def _transfer(P: np.ndarray, reg: Regions, ends: str):
    """Affine propagation for an array of forces ``P`` (shape (nP,)).

    Returns the 2x2 systems ``D`` (nP, 2, 2), right-hand sides ``f`` (nP, 2) for the unknowns
    ``u`` = (C, M0) clamped or (C, theta0) pinned, and per-region coefficient columns
    ``a, c`` of shape (n_regions, nP, 3) = (forcing, u1, u2).
    """
    P = np.atleast_1d(np.asarray(P, dtype=float))
    P = np.where(P == 0.0, 1e-12, P)  # P = 0 is a removable singularity of the sine forms
    nP = P.size
    psi = np.zeros((nP, 3))
    m = np.zeros((nP, 3))
    if ends == "clamped":
        psi[:, 1] = -1.0
        m[:, 2] = 1.0
    else:
        psi[:, 1] = -1.0
        psi[:, 2] = 1.0
    forcing = np.array([1.0, 0.0, 0.0])
    int_l_psi = np.zeros((nP, 3))
    a_all, c_all, w_all = [], [], []
    for l, b, k, width in zip(reg.length_ratio, reg.stiffness, reg.kappa, reg.widths):
        # tension (P < 0): omega imaginary, the sines become sinh/cosh; every quantity the
        # callers use is an even analytic function of omega, hence real
        w = _sqrt(P * l / b)[:, None]
        a = psi
        c = (m / b + k * forcing) / w
        s, co = np.sin(w * width), np.cos(w * width)
        int_l_psi = int_l_psi + l * (a * s + c * (1.0 - co)) / w
        psi = a * co + c * s
        m = b * (w * (-a * s + c * co) - k * forcing)
        a_all.append(a)
        c_all.append(c)
        w_all.append(w[:, 0])
    contour = reg.contour
    if ends == "clamped":
        row1 = psi + np.array([0.0, 1.0, 0.0])  # theta(1) = psi(1) + C
    else:
        row1 = m  # m(1) = 0
    row2 = int_l_psi + np.array([0.0, contour, 0.0])  # int l theta = 0
    D = np.stack([row1[:, 1:], row2[:, 1:]], axis=1)
    f = -np.stack([row1[:, 0], row2[:, 0]], axis=1)
    return D, f, np.array(a_all), np.array(c_all), np.array(w_all)


def _coefficients(a_cols, c_cols, u):
    """Combine coefficient columns (n_reg, nP, 3) with unknowns u (nP, 2)."""
    full = np.concatenate([np.ones((u.shape[0], 1)), u], axis=1)  # (nP, 3)
    return np.einsum("rpk,pk->rp", a_cols, full), np.einsum("rpk,pk->rp", c_cols, full)


def _constraint_and_energy(reg: Regions, a, c, w, C, eps_eff):
    """g = int l theta^2/2 - eps_eff and the energy, for coefficients (n_reg, nP)."""
    widths = reg.widths[:, None]
    ip, ip2 = _integrals(a, c, w, widths)
    l = reg.length_ratio[:, None]
    g = np.sum(0.5 * l * (ip2 + 2 * C * ip + C * C * widths), axis=0) - eps_eff
    s, co, s2 = np.sin(w * widths), np.cos(w * widths), np.sin(2 * w * widths)
    idp2 = w * w * (a * a * (0.5 * widths - s2 / (4 * w)) + c * c * (0.5 * widths + s2 / (4 * w))
                    - a * c * s * s / w)
    idp = a * co + c * s - a
    k = reg.kappa[:, None]
    b = reg.stiffness[:, None]
    energy = np.sum(0.5 * b * (idp2 - 2 * k * idp + k * k * widths), axis=0)
    return g, energy


def _g_of_P(P, reg: Regions, ends: str, eps_eff: float) -> np.ndarray:
    D, f, ac, cc, w = _transfer(P, reg, ends)
    det = D[:, 0, 0] * D[:, 1, 1] - D[:, 0, 1] * D[:, 1, 0]
    u = np.stack([D[:, 1, 1] * f[:, 0] - D[:, 0, 1] * f[:, 1],
                  -D[:, 1, 0] * f[:, 0] + D[:, 0, 0] * f[:, 1]], axis=1) / det[:, None]
    a, c = _coefficients(ac, cc, u)
    g, _e = _constraint_and_energy(reg, a, c, w, u[:, 0], eps_eff)
    return np.real(g)


def _det_of_P(P, reg: Regions, ends: str) -> np.ndarray:
    D = _transfer(P, reg, ends)[0]
    return np.real(D[:, 0, 0] * D[:, 1, 1] - D[:, 0, 1] * D[:, 1, 0])


def _make_state(P: float, u: np.ndarray, reg: Regions, ends: str, prestrain: float
                ) -> SmallAngleState:
    _D, _f, ac, cc, w = _transfer(np.array([P]), reg, ends)
    a, c = _coefficients(ac, cc, u[None, :])
    _g, energy = _constraint_and_energy(reg, a, c, w, np.array([u[0]]), reg.contour - (1 - prestrain))
    if P > 0:  # keep real arrays for compression; tension keeps the imaginary omega
        a, c, w = np.real(a), np.real(c), np.real(w)
    state = SmallAngleState(reg, ends, prestrain, float(P), float(np.real(u[0])), a[:, 0], c[:, 0],
                            w[:, 0], energy=float(np.real(energy[0])))
    x_mid = 0.5 * (1.0 - prestrain)
    grid = state.sample(np.linspace(0.0, 1.0, 257))
    state.mid_deflection = float(np.interp(x_mid, grid["x"], grid["y"]))
    return state


def solve_family(reg: Regions, prestrain: float, ends: str = "clamped", modes: float = 2.0
                 ) -> list[SmallAngleState]:
    """All small-angle equilibria with ``omega`` below about ``modes`` x the first mode.

    Empty when the lit contraction leaves no end shortening (``eps_eff <= 0``).
    """
    eps_eff = reg.contour - (1.0 - prestrain)
    if eps_eff <= 0.0:
        return []
    root = np.max(np.sqrt(reg.stiffness / reg.length_ratio))
    omega_max = (modes + 0.5) * 2.0 * np.pi * root
    grid = np.linspace(0.05 * root, omega_max, int(160 * modes)) ** 2

    det = _det_of_P(grid, reg, ends)
    poles = []
    for i in np.nonzero(np.sign(det[1:]) != np.sign(det[:-1]))[0]:
        poles.append(brentq(lambda p: _det_of_P(np.array([p]), reg, ends)[0], grid[i], grid[i + 1],
                            xtol=1e-14, rtol=1e-15))
    states: list[SmallAngleState] = []
    samples = [grid]
    for pn in poles:
        D, f, *_ = _transfer(np.array([pn]), reg, ends)
        U, sv, Vt = np.linalg.svd(D[0])
        # f is O(kappa / omega) unless the forcing cancels exactly (dark, or a uniform kappa
        # that clamped ends do not feel): then the pole itself carries the up/down pair
        scale = np.linalg.norm(f[0]) + np.max(np.abs(reg.kappa)) / np.sqrt(pn)
        # (a forcing that only rounding leaves, e.g. a table row at I = 0 that is 1e-15 off
        # the dark values, puts the two flanking roots within ~1e-13 pn of the pole, closer
        # than the sampling below resolves: the pole pair is then the answer to that accuracy)
        f_perp = abs(U[:, 1] @ f[0])
        consistent = (f_perp <= 1e-9 * scale or f_perp <= 1e-11 * sv[0]
                      or np.linalg.norm(f[0]) == 0.0)
        if consistent:
            up = Vt[0] * (U[:, 0] @ f[0]) / sv[0]
            v = Vt[1]
            gs = []
            for t in (-1.0, 0.0, 1.0):
                _D, _f, ac, cc, w = _transfer(np.array([pn]), reg, ends)
                uu = (up + t * v)[None, :]
                a, c = _coefficients(ac, cc, uu)
                gs.append(_constraint_and_energy(reg, a, c, w, uu[:, 0], eps_eff)[0][0])
            qa = 0.5 * (gs[0] + gs[2]) - gs[1]
            qb = 0.5 * (gs[2] - gs[0])
            disc = qb * qb - 4 * qa * gs[1]
            if qa > 0 and disc >= 0:
                for t in ((-qb + np.sqrt(disc)) / (2 * qa), (-qb - np.sqrt(disc)) / (2 * qa)):
                    states.append(_make_state(pn, up + t * v, reg, ends, prestrain))
        else:
            offs = np.geomspace(1e-13 * pn, 0.02 * pn, 24)
            samples += [pn - offs, pn + offs]
    # tensile states (P < 0: no buckling eigenvalue there, g is smooth and tends to -eps_eff):
    # a strong favourable curvature can overshoot the end shortening even at P = 0
    # (moderate tension only: for nu = sqrt(-P l/b) >> 1 the cosh/sinh forms cancel badly)
    samples.append(-np.geomspace(1e-4, 1e2, 40) * root**2)
    P_all = np.unique(np.concatenate(samples))
    P_all = P_all[P_all != 0]
    g = _g_of_P(P_all, reg, ends, eps_eff)
    for i in np.nonzero((np.sign(g[1:]) != np.sign(g[:-1])) & np.isfinite(g[1:]) & np.isfinite(g[:-1]))[0]:
        lo, hi = P_all[i], P_all[i + 1]
        if any(lo < pn < hi for pn in poles):
            continue
        pr = brentq(lambda p: _g_of_P(np.array([p]), reg, ends, eps_eff)[0], lo, hi,
                    xtol=1e-15, rtol=1e-15)
        D, f, *_ = _transfer(np.array([pr]), reg, ends)
        state = _make_state(pr, np.real(np.linalg.solve(D[0], f[0])), reg, ends, prestrain)
        end = state.sample(np.array([1.0]))
        if pr < 0 and not (abs(end["x"][0] - (1.0 - prestrain)) < 1e-8 and abs(end["y"][0]) < 1e-8):
            continue  # a tensile root lost to cancellation, not an equilibrium
        states.append(state)
    return states


def _track(reg: Regions, prestrain: float, ends: str, near: SmallAngleState) -> SmallAngleState | None:
    """The equilibrium that continues `near` (a root of g(P), solved at nearby regions) to
    `reg`: the nearest sign change of g around near's P with no pole of the transfer between,
    refined by brentq.  None where there is none close (a pole-borne state, or a root gone):
    the caller solves the whole family then.  A fraction of `solve_family`'s cost: the
    Newton and Jacobian steps of `solve_state` move the regions by little."""
    eps_eff = reg.contour - (1.0 - prestrain)
    P0 = near.force
    if eps_eff <= 0.0 or not P0 > 0.0:
        return None
    steps = abs(P0) * 1e-7 * 4.0 ** np.arange(10)  # up to 2.6 % of P
    P = np.concatenate([P0 - steps[::-1], [P0], P0 + steps])
    g = _g_of_P(P, reg, ends, eps_eff)
    det = _det_of_P(P, reg, ends)
    mid = len(steps)
    if abs(det[mid]) < 1e-6 * np.max(np.abs(det)):
        return None  # near sits on a pole of the transfer (a pole-borne pair): not a g root
    for k in range(len(steps)):  # brackets outwards from P0, the nearer side first
        for lo, hi in sorted([(mid - k - 1, mid - k), (mid + k, mid + k + 1)],
                             key=lambda b: min(abs(g[b[0]]), abs(g[b[1]]))):
            if np.sign(g[lo]) != np.sign(g[hi]) and np.sign(det[lo]) == np.sign(det[hi]):
                pr = brentq(lambda p: _g_of_P(np.array([p]), reg, ends, eps_eff)[0], P[lo], P[hi],
                            xtol=1e-15, rtol=1e-15)
                D, f, *_ = _transfer(np.array([pr]), reg, ends)
                state = _make_state(pr, np.real(np.linalg.solve(D[0], f[0])), reg, ends, prestrain)
                return state if state.branch == near.branch else None
    return None


def _continued(problem: BeamProblem, breaks, near: SmallAngleState | None, branch: str):
    """The branch's state at these breaks: `near` continued, else (or near None) the family's
    lowest."""
    reg = regions_for(problem, list(breaks))
    tracked = _track(reg, problem.prestrain, problem.ends, near) if near is not None else None
    return tracked or _lowest(solve_family(reg, problem.prestrain, problem.ends), branch)


def _lowest(states: list[SmallAngleState], branch: str) -> SmallAngleState | None:
    chosen = [s for s in states if s.branch == branch]
    return min(chosen, key=lambda s: s.energy) if chosen else None


def solve_state(problem: BeamProblem, branch: str, tol: float = 1e-11, max_iter: int = 200,
                start: SmallAngleState | None = None) -> SmallAngleState | None:
    """Lowest-energy small-angle state of ``branch`` ("up"/"down"), lab-frame self-consistent.

    The alpha positions of the light edges are iterated until ``x(alpha_edge) = x_edge`` on the
    state's own shape: Newton with a finite-difference Jacobian, then Broyden updates of it (a
    family solve an iteration instead of one per edge more), the Jacobian refreshed when a step
    does not halve the residual.  ``start``: a state of the same problem type solved nearby
    (the previous intensity of a sweep): its breaks and Jacobian start the iteration, and a
    cold start is the fallback.  Returns None when no such state exists.
    """
    lab_edges = problem.mask.edges(problem.span)
    warm = (start is not None and bool(lab_edges) and start.breaks is not None
            and len(start.breaks) == len(lab_edges))
    reg = regions_for(problem, list(start.breaks)) if warm else dark_regions(problem)
    state = _lowest(solve_family(reg, problem.prestrain, problem.ends), branch)
    if state is None:
        return solve_state(problem, branch, tol, max_iter) if warm else None
    if not lab_edges:
        return _refined(state)

    def residual(st, b):
        return np.array([st.alpha_at_x(e) for e in lab_edges]) - b

    breaks = np.array(reg.edges[1:-1])
    F = residual(state, breaks)
    jac = np.array(start.jacobian) if warm and start.jacobian is not None else None
    tracking = True
    for _ in range(max_iter):
        if np.max(np.abs(F)) < tol:
            lowest = _lowest(solve_family(regions_for(problem, list(breaks)), problem.prestrain,
                                          problem.ends), branch)
            if (tracking and lowest is not None
                    and lowest.energy < state.energy - 1e-12 * abs(state.energy)):
                # a lower state took over: from it on, the whole family at every step
                state, F, jac, tracking = lowest, residual(lowest, breaks), None, False
                continue
            state.breaks, state.jacobian = breaks, jac
            return _refined(state)
        if jac is None:
            jac = _edge_jacobian(problem, branch, residual, breaks, F, state if tracking else None)
            if jac is None:
                return None
        try:
            step = np.linalg.solve(jac, -F)
        except np.linalg.LinAlgError:
            step = F
        if not np.all(np.isfinite(step)) or np.max(np.abs(step)) > 0.2:
            step = F
        new_breaks = np.clip(breaks + step, 1e-6, 1 - 1e-6)
        new = _continued(problem, new_breaks, state if tracking else None, branch)
        if new is None:
            return solve_state(problem, branch, tol, max_iter) if warm else None
        new_F = residual(new, new_breaks)
        ds, dF = new_breaks - breaks, new_F - F
        if np.max(np.abs(new_F)) > 0.5 * np.max(np.abs(F)):
            jac = None  # a poor step: a fresh Jacobian next
        elif ds @ ds > 0.0:
            jac = jac + np.outer(dF - jac @ ds, ds) / (ds @ ds)  # Broyden's good update
        breaks, state, F = new_breaks, new, new_F
    return None


def _edge_jacobian(problem, branch, residual, breaks, F, state, h: float = 1e-7):
    """d residual/d(breaks) by forward differences, F the residual at breaks (the state
    continued to each probe; residual(state, breaks) = alpha_edge - breaks)."""
    jac = np.empty((breaks.size, breaks.size))
    for k in range(breaks.size):
        probe = breaks.copy()
        probe[k] += h
        other = _continued(problem, probe, state, branch)
        if other is None:
            return None
        jac[:, k] = (residual(other, probe) - F) / h
    return jac


def _refined(state: SmallAngleState) -> SmallAngleState:
    """Mid-span deflection evaluated exactly (not from the classification grid)."""
    x_mid = 0.5 * (1.0 - state.prestrain)
    state.mid_deflection = float(state.sample(state.alpha_at_x(x_mid))["y"][0])
    return state
