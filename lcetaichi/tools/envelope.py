"""The stability envelope's cases and physical checks (SPEC section 8, docs/stability.md).

Two base scenes, each swept one axis at a time over the extremes (``CASES``; the axes and the
classes are described in benchmarks/envelope.py, which runs them all and writes
docs/stability.md; tests/test_envelope.py runs a subset). ``run_case`` runs one case in this
process and classifies it from what it wrote, with the checks of ``check_outputs``.
"""

from __future__ import annotations

import copy
import json
import math
import time
from pathlib import Path

import numpy as np

MU_KPA = 570.0
REMEDY_KEYS = ("mesh.dt_factor", "material.gent_Jm", "mesh.rows", "dynamics.mass_damping_ratio",
               "material.coupling")
ENERGY_TOL = 1e-3  # relative growth allowed in a source-free stage (round-off, sampling)

FREE = {
    "name": "env-free",
    "strip": {"boundary": "free", "length_um": 200.0, "thickness_um": 30.0, "prestrain": 0.0,
              "initial": "flat"},
    "mesh": {"rows": 2},
    "output": {"render": False, "snapshots": 20},
    "stages": [{"mask": "uniform", "intensity_mW_cm2": 45.0, "duration": 0.02}],
}

APERTURE = {
    "name": "env-aperture",
    "strip": {"boundary": "clamped", "length_um": 300.0, "thickness_um": 30.0, "prestrain": 0.3},
    "mesh": {"rows": 2},
    "dynamics": {"max_steady_s": 0.01},
    "output": {"render": False, "snapshots": 20},
    "stages": [{}, {"mask": "aperture", "width_um": 100.0, "intensity_mW_cm2": 45.0,
                    "duration": 0.02}],
}

BASES = {"free": FREE, "aperture": APERTURE}


def bulk(ratio: float) -> float:
    """material.bulk_modulus_MPa for K / mu = ratio."""
    return ratio * MU_KPA * 1e-3


def _cases() -> list[dict]:
    cases = []

    def add(name, base, **over):
        cases.append({"name": name, "base": base, "overrides": over})

    for b in ("free", "aperture"):
        lit = "stages.-1."
        for I, label in ((0.0, "0"), (1.0, "1"), (45.0, "45"), (1e3, "1e3"), (1e5, "1e5")):
            add(f"{b}-I{label}", b, **{lit + "intensity_mW_cm2": I})
        add(f"{b}-h5", b, **{"strip.thickness_um": 5.0})
        over = {"strip.thickness_um": 200.0, "strip.length_um": 1000.0}
        if b == "aperture":
            over["stages.-1.width_um"] = 300.0
        add(f"{b}-h200", b, **over)
        if b == "aperture":
            for eps in (0.0, 0.1, 0.5):
                add(f"{b}-eps{eps:g}", b, **{"strip.prestrain": eps})
        for r in (10, 1000):
            add(f"{b}-K{r}mu", b, **{"material.bulk_modulus_MPa": bulk(r), lit + "duration": 0.005})
        for jm in (3.0, 1000.0):
            add(f"{b}-Jm{jm:g}", b, **{"material.gent_Jm": jm})
        for f in (0.9, 1.0, 1.5, 3.0):
            add(f"{b}-dt{f:g}", b, **{"mesh.dt_factor": f})
        add(f"{b}-rows8", b, **{"mesh.rows": 8, lit + "duration": 0.005})
        over = {"mesh.rows": 32, "strip.length_um": 120.0, lit + "duration": 0.001,
                "dynamics.max_steady_s": 0.001}
        if b == "aperture":
            over["stages.-1.width_um"] = 40.0
        else:
            del over["dynamics.max_steady_s"]
        add(f"{b}-rows32", b, **over)
        add(f"{b}-f32", b, **{"mesh.float_bits": 32})
        add(f"{b}-f32-I1e5", b, **{"mesh.float_bits": 32, lit + "intensity_mW_cm2": 1e5})
    # remedy cases: each reaches one stop message (tests/test_envelope.py runs them too)
    add("remedy-lockup", "free", **{"material.gent_Jm": 0.5, "material.coupling": 10.0,
                                    "stages.-1.intensity_mW_cm2": 1e5})
    add("remedy-dt", "aperture", **{"mesh.dt_factor": 3.0, "stages.-1.duration": 0.005})
    # the bases themselves (intensity 45, thickness 30, prestrain 0.3, K 49 mu, Jm 30, dt 0.5,
    # rows 2, float64)
    add("free-base", "free")
    add("aperture-base", "aperture")
    return cases


CASES = _cases()


def set_path(d: dict, path: str, value) -> None:
    """Set a dotted key; `stages.N.key` indexes the stage list (N may be negative)."""
    parts = path.split(".")
    node = d
    for p in parts[:-1]:
        node = node[int(p)] if isinstance(node, list) else node.setdefault(p, {})
    node[parts[-1]] = value


def scene_dict(case: dict) -> dict:
    d = copy.deepcopy(BASES[case["base"]])
    d["name"] = f"env-{case['name']}"
    for k, v in case["overrides"].items():
        set_path(d, k, v)
    return d


# ---- checks on the outputs ---------------------------------------------------------------

def _finite_json(obj, path="") -> list[str]:
    bad = []
    if isinstance(obj, float) and not math.isfinite(obj):
        bad.append(path)
    elif isinstance(obj, dict):
        for k, v in obj.items():
            bad += _finite_json(v, f"{path}.{k}")
    elif isinstance(obj, list):
        for i, v in enumerate(obj):
            bad += _finite_json(v, f"{path}[{i}]")
    return bad


def min_det_f(traj, index: int = -1) -> float:
    """Smallest det F over every Q9 quadrature point of snapshot `index`.  The shape gradients
    are `build_strip_mesh(...).qp_grad` of one element of the run's element size (the mesh is
    uniform); connectivity and reference nodes come from trajectory.npz itself."""
    from lcetaichi.fe.mesh import build_strip_mesh

    X, elems = traj["node_X"], traj["elem_nodes"]
    e0 = X[elems[0]]
    ex, ey = np.ptp(e0[:, 0]), np.ptp(e0[:, 1])
    ny = (int(traj["grid_shape"][1]) - 1) // 2
    mesh = build_strip_mesh(np.ptp(X[:, 0]), np.ptp(X[:, 1]), ny, aspect=ex / ey)
    assert mesh.node_count == len(X) and np.allclose(mesh.node_X, X), "mesh does not match the run"
    grad = mesh.qp_grad
    x = traj["snap_x"][index]
    F = np.einsum("eai,gaj->egij", x[elems], grad)  # (E, 9, 2, 2)
    det = F[..., 0, 0] * F[..., 1, 1] - F[..., 0, 1] * F[..., 1, 0]
    return float(det.min())


def check_outputs(out: Path) -> dict:
    """The physical checks on a run's summary.json and trajectory.npz."""
    from lcetaichi.io.results import SUMMARY_FILE, TRAJECTORY_FILE
    problems = []
    summary = json.loads((out / SUMMARY_FILE).read_text())
    bad = _finite_json({k: v for k, v in summary.items() if k != "scene"})
    if bad:
        problems.append("non-finite in summary.json: " + ", ".join(bad[:4]))
    traj = np.load(out / TRAJECTORY_FILE)
    for key in traj.files:
        a = traj[key]
        if a.dtype.kind == "f" and not np.all(np.isfinite(a)):
            problems.append(f"non-finite in trajectory.npz:{key}")
    cis = traj["snap_cis"]
    cmin, cmax = float(cis.min()), float(cis.max())
    if cmin < -1e-9 or cmax > 1 + 1e-9:
        problems.append(f"n_c outside [0, 1]: [{cmin:.3g}, {cmax:.3g}]")
    detmin = min_det_f(traj) if np.all(np.isfinite(traj["snap_x"][-1])) else float("nan")
    if not detmin > 0:
        problems.append(f"inverted element at the last snapshot (min det F = {detmin:.3g})")
    # energy in source-free stages: dark (or zero intensity) and no cis anywhere in the stage
    growth = 0.0
    stages = summary["scene"]["stages"]
    E = traj["energy_elastic"] + traj["energy_nematic"] + traj["energy_kinetic"]
    area = summary["scene"]["strip"]["length_um"] * summary["scene"]["strip"]["thickness_um"] * 1e-12
    floor = MU_KPA * 1e3 * area * 1e-9
    for k, st in enumerate(stages):
        lit = st.get("light") == "on" and (st.get("intensity_mW_cm2") or 0) > 0
        sel = traj["stage"] == k
        ssel = traj["snap_stage"] == k
        if lit or st.get("cis_fraction") is not None or sel.sum() < 2:
            continue
        if ssel.any() and cis[ssel].max() > 1e-12:
            continue
        e = E[sel]
        g = float((np.max(e) - e[0]) / max(abs(e[0]), floor))
        growth = max(growth, g)
        if g > ENERGY_TOL and np.max(e) > e[0] + floor:
            problems.append(f"energy grew {g:.3g}x its start in source-free stage {k}")
    return {"problems": problems, "cis_range": [cmin, cmax], "min_det_F": detmin,
            "source_free_energy_growth": growth, "snapshots": int(len(traj["snap_time"])),
            "samples": int(len(traj["time"])), "status": summary["status"],
            "message": summary["message"], "steps": summary["steps"],
            "dt_over_limit": summary["time_step_s"] / summary["time_step_limit_s"],
            "final_state": summary["final_state"], "run_wall_s": summary["wall_s"]}


def run_case(case: dict, out: Path) -> dict:
    """In this process: run one case into `out` and classify it."""
    import warnings

    from lcetaichi.errors import RunError
    from lcetaichi.sim.runner import run_scene
    from lcetaichi.scene.schema import scene_from_dict

    scene = scene_from_dict(scene_dict(case))
    t0 = time.perf_counter()
    error = None
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        try:
            run_scene(scene, out, quiet=True, force=True)
        except RunError as err:
            error = str(err)
    res = {"name": case["name"], "base": case["base"], "overrides": case["overrides"],
           "wall_s": time.perf_counter() - t0}
    res.update(check_outputs(out))
    if res["problems"]:
        res["class"] = "NON-PHYSICAL"
    elif error is not None:
        res["class"] = "stopped"
        res["message"] = error
        res["names_remedy"] = [k for k in REMEDY_KEYS if k in error]
    else:
        res["class"] = "physical"
    return res
