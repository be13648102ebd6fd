"""Through-thickness laminate estimate of a free LCE strip lit from below (director along it).

An independent, FE-free estimate of the free-strip curves (length ratio, thickness ratio and
curvature against intensity) used as the provisional input of the beam model and as a
cross-check of the FE calibration (SPEC section 3).

Light (Corbett-Warner, non-absorbing cis): along the depth ``z`` from the lit face,
``dI/dz = -I n_t / d`` with the steady trans fraction ``n_t = 1 / (1 + I / I_s)``.  Separating
variables, ``(1/I + 1/I_s) dI = -dz/d``, gives the exact implicit solution
``ln(I/I0) + (I - I0)/I_s = -z/d`` (note the sign of the linear term: the bleached layer
lets light through, so the decay is slower than Beer's law), solved in closed form with the
principal Lambert W branch: ``u = I/I_s = W0(u0 exp(u0 - z/d))``.  Low intensity
(``I << I_s``): Beer's law ``I = I0 exp(-z/d)``; high intensity: a nearly linear decay
``I ~ I0 - I_s z/d`` across the bleached layer, then Beer's law behind the front.

Eigenstrain (APPROXIMATION): the stress-free stretch of a layer with cis fraction ``n_c`` is
taken log-linear in ``n_c`` between the dark state and the measured fully isomerized state,
``lambda_along* = 0.75**n_c`` and ``lambda_thick* = 1.33**n_c`` (instead of minimising the
plane-strain Gent + nematic energy layer by layer).

Laminate (plane strain, uniform modulus, Kirchhoff kinematics in the current thickness): the
along stretch is linear in the current distance ``zeta`` from the material mid-plane,
``lambda(z) = lambda_m + kappa zeta(z)``; the along stress ``sigma = E' (ln lambda - ln
lambda_along*)`` (Hencky); the elastic part is isochoric in plane strain, so a layer's thickness
stretch is ``lambda_thick* lambda_along* / lambda``; ``zeta`` integrates that thickness profile.
Zero resultant force and moment, ``int sigma dzeta = int sigma zeta dzeta = 0``, fix
``lambda_m`` and ``kappa``; ``E'`` cancels.  ``kappa > 0`` is bending TOWARDS the light (the lit
face is on the concave side): the lab tangent angle changes at ``d theta/dS0 = -kappa`` per
reference length for a strip lying along +x with the light below it.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
from scipy.special import lambertw

__all__ = [
    "LaminateParams",
    "FreeStripState",
    "intensity_profile",
    "trans_fraction",
    "free_strip_state",
    "free_strip_table",
    "write_free_strip_table",
    "TABLE_COLUMNS",
]

TABLE_COLUMNS = (
    "intensity_mW_cm2",
    "length_ratio",
    "thickness_ratio",
    "curvature_rad_per_um",
    "curvature_per_current_rad_per_um",
)


@dataclass(frozen=True)
class LaminateParams:
    """Inputs of the laminate estimate (units in the names)."""

    thickness_um: float = 30.0
    penetration_depth_um: float = 4.5  # d, all-trans material
    saturation_intensity_mW_cm2: float = 16.0  # I_s = 1 / (Gamma tau)
    full_length_ratio: float = 0.75  # free strip, fully isomerized, along the director
    full_thickness_ratio: float = 1.33  # free strip, fully isomerized
    layers: int = 601  # quadrature points through the thickness (Simpson, odd)


@dataclass(frozen=True)
class FreeStripState:
    """Steady free strip at one intensity.

    ``curvature_rad_per_um`` is per reference length (d theta / dS0, SPEC section 3),
    ``curvature_per_current_rad_per_um`` per current mid-plane length; positive = towards
    the light.
    """

    intensity_mW_cm2: float
    length_ratio: float
    thickness_ratio: float
    curvature_rad_per_um: float
    curvature_per_current_rad_per_um: float


def intensity_profile(depth_um: np.ndarray, intensity_mW_cm2: float, d_um: float,
                      saturation_mW_cm2: float) -> np.ndarray:
    """Steady intensity (mW/cm^2) at ``depth_um`` below the lit face, exact Corbett-Warner."""
    z = np.asarray(depth_um, dtype=float)
    if intensity_mW_cm2 <= 0.0:
        return np.zeros_like(z)
    u0 = intensity_mW_cm2 / saturation_mW_cm2
    # u e^u = u0 e^{u0} e^{-z/d}; the argument is positive, so W0 is real and unique
    u = lambertw(u0 * np.exp(u0 - z / d_um), 0).real
    return u * saturation_mW_cm2


def trans_fraction(intensity_mW_cm2: np.ndarray, saturation_mW_cm2: float) -> np.ndarray:
    """Steady trans fraction ``1 / (1 + I / I_s)`` (dimensionless)."""
    return 1.0 / (1.0 + np.asarray(intensity_mW_cm2, dtype=float) / saturation_mW_cm2)


def _simpson_weights(n: int, h: float) -> np.ndarray:
    if n % 2 == 0 or n < 3:
        raise ValueError("Simpson quadrature needs an odd number >= 3 of points")
    w = np.ones(n)
    w[1:-1:2] = 4.0
    w[2:-1:2] = 2.0
    return w * h / 3.0


def free_strip_state(intensity_mW_cm2: float, params: LaminateParams = LaminateParams()
                     ) -> FreeStripState:
    """Laminate estimate of the steady free strip at one intensity (see module docstring)."""
    h0 = params.thickness_um
    z0 = np.linspace(0.0, h0, params.layers)  # reference depth from the lit face, um
    wq = _simpson_weights(params.layers, z0[1] - z0[0])
    intensity = intensity_profile(z0, intensity_mW_cm2, params.penetration_depth_um,
                                  params.saturation_intensity_mW_cm2)
    n_c = 1.0 - trans_fraction(intensity, params.saturation_intensity_mW_cm2)
    e_along = n_c * np.log(params.full_length_ratio)  # ln lambda_along*
    e_thick = n_c * np.log(params.full_thickness_ratio)  # ln lambda_thick*
    mid = params.layers // 2

    lam_t = np.exp(e_thick)
    lam_m, kappa = 1.0, 0.0
    for _outer in range(100):
        # current height above the lit face, then distance from the material mid-plane
        seg = 0.5 * (lam_t[1:] + lam_t[:-1]) * np.diff(z0)
        height = np.concatenate([[0.0], np.cumsum(seg)])
        zeta = height - height[mid]
        wz = wq * lam_t  # d zeta = lam_t dz0
        for _newton in range(50):
            lam = lam_m + kappa * zeta
            sig = np.log(lam) - e_along
            res = np.array([wz @ sig, wz @ (sig * zeta)])
            jac = np.array([[wz @ (1 / lam), wz @ (zeta / lam)],
                            [wz @ (zeta / lam), wz @ (zeta**2 / lam)]])
            step = np.linalg.solve(jac, -res)
            lam_m += step[0]
            kappa += step[1]
            if np.max(np.abs(step)) < 1e-15:
                break
        lam = lam_m + kappa * zeta
        new_t = np.exp(e_thick + e_along) / lam
        change = np.max(np.abs(new_t - lam_t))
        lam_t = new_t
        if change < 1e-14:
            break
    thickness = float(wq @ lam_t) / h0
    return FreeStripState(
        intensity_mW_cm2=float(intensity_mW_cm2),
        length_ratio=float(lam_m),
        thickness_ratio=thickness,
        curvature_rad_per_um=float(kappa),
        curvature_per_current_rad_per_um=float(kappa / lam_m),
    )


def free_strip_table(intensities_mW_cm2: np.ndarray, params: LaminateParams = LaminateParams()
                     ) -> dict[str, np.ndarray]:
    """Columns ``TABLE_COLUMNS`` of the laminate free-strip table at the given intensities."""
    states = [free_strip_state(float(i), params) for i in np.asarray(intensities_mW_cm2)]
    return {c: np.array([getattr(s, c) for s in states]) for c in TABLE_COLUMNS}


def write_free_strip_table(path: str | Path, intensities_mW_cm2: np.ndarray | None = None,
                           params: LaminateParams = LaminateParams()) -> Path:
    """Write the laminate table as CSV; the parameters go in ``#`` header comment lines."""
    if intensities_mW_cm2 is None:
        intensities_mW_cm2 = np.arange(0.0, 200.0 + 1e-9, 2.5)
    table = free_strip_table(intensities_mW_cm2, params)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    lines = [
        "# free-strip curves, director along the strip, lit from below, steady state",
        "# source: laminate estimate (lcetaichi.analytic.laminate), provisional until the FE",
        "#   regenerates this table with `lcetaichi free-strip`",
        "# eigenstrain approximation: lambda_along* = 0.75**n_c, lambda_thick* = 1.33**n_c",
        "# curvature: d(theta)/dS0 per reference length, positive = towards the light",
    ]
    lines += [f"# {k} = {v}" for k, v in asdict(params).items()]
    lines.append(",".join(TABLE_COLUMNS))
    n = len(table[TABLE_COLUMNS[0]])
    for i in range(n):
        lines.append(",".join(f"{table[c][i]:.10g}" for c in TABLE_COLUMNS))
    path.write_text("\n".join(lines) + "\n")
    return path
