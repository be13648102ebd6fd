"""Small steady scenes and their closed forms, shared by tests/test_statics.py and
benchmarks/validation.py (the engine's validation figures of docs/engine.md)."""

from __future__ import annotations

import numpy as np

from lcetaichi.analytic.elastica import clamped_elastica
from lcetaichi.fe.material import MaterialParams
from lcetaichi.sim.recorder import Recorder
from lcetaichi.sim.simulation import Simulation
from lcetaichi.sim.stages import run_stages
from lcetaichi.scene.schema import scene_from_dict

MAT = MaterialParams()


def relax(data, overrides=()):
    sim = Simulation(scene_from_dict(data, overrides=overrides))
    reports = run_stages(sim, Recorder(sim, 4))
    assert all(r["steady"] for r in reports), reports
    return sim, sim.engine.positions()


def free_strip(length_um, cis, director="along", rows=4, tol=1e-6):
    return {"name": "t", "strip": {"boundary": "free", "length_um": length_um, "director": director},
            "mesh": {"rows": rows}, "dynamics": {"steady_tolerance": tol},
            "stages": [{"cis_fraction": cis}]}


def beam_theory_curvature(bottom, top, thickness, mat=MAT):
    """Linear plane-strain beam with the nematic eigenstress s0 = a mu c (n n - I/3), n = x:
    the free-strip eigenstrain along x is -(s0_xx - lambda/(lambda + 2 mu) s0_yy) / E', and a
    free strip takes its linear-in-y part as curvature (positive = towards the light, bottom)."""
    lam, mu = mat.lame_lambda, mat.shear_modulus
    per_cis = -mat.coupling * mu * (2.0 / 3.0 + lam / (3.0 * (lam + 2.0 * mu))) / mat.plane_strain_modulus
    return per_cis * (top - bottom) / thickness


def clamped(prestrain, initial="down", rows=4, tol=1e-6, boundary="clamped", solver="explicit"):
    """A dark held strip relaxed until steady: by the explicit dynamics (its steady test at
    `tol`) or, with solver = "quasistatic", as one Newton equilibrium (the same state, found in a
    fraction of the time)."""
    return {"name": "t", "strip": {"prestrain": prestrain, "initial": initial, "boundary": boundary},
            "mesh": {"rows": rows}, "dynamics": {"steady_tolerance": tol, "solver": solver},
            "stages": [{}]}


def extensible_elastica_deflection(prestrain, mat=MAT, length=1e-3, thickness=30e-6,
                                   elastica=clamped_elastica):
    """The exact elastica, corrected to first order for the centreline's axial strain
    N / (E' h) with N = P cos(theta) from the elastica's own end force P: the bent shape is
    that of the inextensible elastica with the slightly smaller compression
    eps - (P / E' h) <cos^2 theta>."""
    e = elastica(prestrain)
    axial = e.force_ratio * thickness ** 2 / (12.0 * length ** 2)  # P L^2/B * B/(E' h L^2)
    eps = prestrain - axial * np.mean(np.cos(e.theta) ** 2)
    return elastica(eps).deflection_ratio * length
