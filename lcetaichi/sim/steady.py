"""The quasi-static steady state of a strip under constant light: a fixed point of the exact
steady light (`LightModel.compute_steady`) and the mechanics relaxed with that cis field held
(`stages.relax_mechanics`).  What the `free-strip` command computes (sim.freestrip); scenes use
the time-resolved path (sim.drivers.LightDriver) instead.
"""

from __future__ import annotations

import numpy as np

from lcetaichi.fe import measure
from lcetaichi.light import masks
from lcetaichi.sim.drivers import light_model
from lcetaichi.sim.stages import relax_mechanics


def solve_steady(sim, illumination: masks.Illumination, incidence: str = "lab",
                 tol: float = 1e-3, max_iter: int = 30, under_relax: float = 1.0,
                 relax_cap: float | None = None, log=None) -> dict:
    """Quasi-static steady state under constant light: a fixed point of light and mechanics.

    Repeat: exact steady Corbett-Warner intensities and cis fractions from the current
    positions (`LightModel.compute_steady`), then relax the mechanics with that cis held
    (switched on from the previous field over drivers.CIS_RAMP_RADIANS of the first mode),
    until the curvature, length and thickness ratios change by less than `tol` (relative;
    curvature against max(|kappa|, 0.01/h0)) between two relaxations.

    incidence: "lab" - vertical lab-frame rays through the deformed strip (the scenes' light);
               "normal" - each grid column is lit along its own length, as if the strip were
               unbent (light normal to the strip everywhere, through the current thickness).
    under_relax: weight of the new cis field (1 = plain fixed-point iteration).
    Returns observables (SI), iteration history and the steady cis at the mid-span column.
    """
    if incidence not in ("lab", "normal"):
        raise ValueError(f"incidence must be 'lab' or 'normal', got {incidence!r}")
    eng, mesh, light = sim.engine, sim.mesh, sim.scene.light
    model = light_model(sim)
    t_end = max(illumination.ramp, 0.0)
    model.set_illumination(illumination, t_end)
    intensity = illumination.intensity_at(t_end)
    kappa_floor = 0.01 / mesh.thickness
    history, prev, steps, converged = [], None, 0, False
    for it in range(max_iter):
        old = eng.cis()
        if intensity > 0.0:
            if incidence == "normal":
                model.straighten(eng.pool.node_x, eng.node_base)
                field, base = model.x_work, 0
            else:
                field, base = eng.pool.node_x, eng.node_base
            model.compute_steady(field, intensity, light.saturation_intensity, light.penetration_depth,
                                 base)
            new = model.read()[1]
        else:
            new = np.zeros_like(old)
        cis = np.clip(new if it == 0 else old + under_relax * (new - old), 0.0, 1.0)
        n, ok = relax_mechanics(sim, relax_cap, cis_from=old, cis_to=cis)
        steps += n
        x = eng.positions()
        k_ref, k_cur = measure.curvature(mesh, x)
        obs = {"curvature": k_ref, "curvature_current": k_cur,
               "length_ratio": measure.length_ratio(mesh, x),
               "thickness_ratio": measure.thickness_ratio(mesh, x),
               "cis_change": float(np.max(np.abs(new - old))), "steps": n, "mech_steady": ok}
        history.append(obs)
        if log is not None:
            log(f"  iteration {it + 1}: kappa = {k_ref * 1e-6:.5g} rad/µm, l = {obs['length_ratio']:.5f}, "
                f"h = {obs['thickness_ratio']:.5f}, max dcis = {obs['cis_change']:.2g}, {n} steps")
        if prev is not None:
            dk = abs(k_ref - prev["curvature"]) / max(abs(k_ref), kappa_floor)
            dl = abs(obs["length_ratio"] - prev["length_ratio"])
            dh = abs(obs["thickness_ratio"] - prev["thickness_ratio"])
            if dk < tol and dl < tol and dh < tol:
                converged = True
                break
        if intensity <= 0.0 and it >= 1:
            converged = True
            break
        prev = obs
    col = mesh.column(mesh.nx)
    x = eng.positions()
    cis = eng.cis()
    depth_current = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(x[col], axis=0).T))])
    return {
        **{k: history[-1][k] for k in ("curvature", "curvature_current", "length_ratio", "thickness_ratio")},
        "converged": converged, "iterations": len(history), "steps": steps, "history": history,
        "profile_depth_ref": mesh.node_X[col, 1].copy(), "profile_depth_current": depth_current,
        "profile_cis": cis[col].copy(),
        "profile_intensity": model.read()[0][col].copy(),
    }
