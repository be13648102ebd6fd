"""Every shipped scene loads and runs end to end at a tiny size (a 200 um strip, 1 row, 5 ms
stages), writing its results and keeping the state a few ms of light cannot change; the cheap
scenes run at the draft preset give the outcome of docs/runs.md; one runs through the CLI with
rendering on."""

import json
import subprocess
import sys
import tomllib
from pathlib import Path

import numpy as np
import pytest

from lcetaichi.sim.runner import run_scene
from lcetaichi.scene.presets import apply_preset
from lcetaichi.scene.schema import load_scene

ROOT = Path(__file__).resolve().parents[1]
SCENES = sorted(p for p in (ROOT / "scenes").glob("*.toml") if not p.name.startswith("sweep-"))


def tiny(path):
    """--set overrides for a tiny run: each of the file's stage tables (a repeated block's: its
    entries, run twice) 5 ms long, with ramps, widths and start widths to fit a 200 um strip."""
    sets = ["strip.length_um=200", "mesh.rows=1", "output.render=false", "dynamics.max_steady_s=0.005"]
    tables = tomllib.loads(Path(path).read_text()).get("stages", [{}])
    for k, table in enumerate(tables):
        entries = [(f"stages.{k}", table)]
        if "block" in table:
            sets.append(f"stages.{k}.repeat=2")
            entries = [(f"stages.{k}.block.{j}", entry) for j, entry in enumerate(table["block"])]
        for key, entry in entries:
            sets.append(f"{key}.duration=0.005")
            if entry.get("ramp_s"):
                sets.append(f"{key}.ramp_s=0.002")
            if entry.get("width_um") is not None and entry["width_um"] > 150:
                sets.append(f"{key}.width_um=100")
            if entry.get("start_width_um") is not None:
                sets.append(f"{key}.start_width_um=180")
    return sets


def expected_at_tiny_size(scene):
    """What a tiny run of ``scene`` must end in, whatever the length: (final state, why).

    The outcomes of docs/runs.md take seconds of light (snaps 0.5-1.5 s after light on, a flat
    strip buckles or a free strip bends over seconds); 5 ms of light changes the cis fraction
    by well under 1 %, so every strip keeps its initial state: a clamped or pinned strip stays
    down, up or flat (no snap), a free strip stays flat (|mid-span deflection| < 5 % of h).
    """
    if scene.strip.boundary == "free":
        return "flat", "a free strip lit for a few ms (or a uniform cis fraction) does not bend"
    return scene.strip.initial, f"a {scene.strip.boundary} strip keeps its initial state over a few ms"


# The tiny runs in two fresh interpreters side by side, each scene on a fresh Taichi runtime:
# Taichi's offline cache keys a kernel by the SNode ids of its fields, which only grow within
# one runtime, so a second Engine in the same runtime compiles every kernel anew (~11 s for a
# tiny run against ~3 s from the cache; see tests/conftest.py).
TINY_RUNS = """
import json, sys
from lcetaichi import backend
from lcetaichi.scene.schema import load_scene
from lcetaichi.sim.runner import run_scene
for path, sets, out in json.loads(sys.argv[1]):
    backend.init("cpu", 64)
    try:
        run_scene(load_scene(path, sets), out, quiet=True)
    except Exception as e:  # the scene's test reports it
        print(f"{path}: {type(e).__name__}: {e}", file=sys.stderr)
"""


@pytest.fixture(scope="module")
def tiny_runs(tmp_path_factory):
    """{scene path: (run folder, the runs' stderr)} of every shipped scene at its tiny size."""
    root = tmp_path_factory.mktemp("tiny")
    jobs = [(str(p), tiny(p), str(root / p.stem)) for p in SCENES]
    # two interpreters at a time (the runs are short: mostly one core's Python each)
    half = (len(jobs) + 1) // 2
    procs = [subprocess.Popen([sys.executable, "-c", TINY_RUNS, json.dumps(part)], cwd=ROOT,
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
             for part in (jobs[:half], jobs[half:])]
    stderr = "".join(proc.communicate(timeout=1200)[1] for proc in procs)
    return {p: (root / p.stem, stderr) for p in SCENES}


@pytest.mark.parametrize("path", SCENES, ids=[p.stem for p in SCENES])
def test_shipped_scene_runs(path, tiny_runs):
    scene = load_scene(path, tiny(path))
    folder, stderr = tiny_runs[path]
    assert (folder / "summary.json").exists(), stderr[-3000:]
    summary = json.loads((folder / "summary.json").read_text())
    assert summary["status"] == "completed", summary["message"]
    state, why = expected_at_tiny_size(scene)
    assert (summary["initial_state"], summary["final_state"]) == (state, state), why
    assert not summary["snapped"]
    if scene.strip.boundary != "free" and state != "flat":
        # well buckled, not near the flat threshold: the clamped elastica of a 200 um strip
        # at eps = 0.3 has a mid-span deflection of about 60 um
        sign = 1 if state == "up" else -1
        assert sign * summary["mid_deflection_um"] > 30, summary["mid_deflection_um"]
    uniform = [st.cis_fraction for st in scene.stages if isinstance(st.cis_fraction, float)]
    if uniform and max(uniform) > 0.5 and scene.strip.director_deg in (0.0, 90.0):
        # a uniform cis fraction contracts the strip along the director and thickens it (or,
        # director across, the reverse) at any length: docs/runs.md's 0.75 / 1.33 at the draft
        # size, not reached in 5 ms at 1 row
        along = scene.strip.director_deg == 0.0
        ratios = (summary["length_ratio"], summary["thickness_ratio"])
        assert (ratios[0] < 0.9 and ratios[1] > 1.1) if along else (ratios[0] > 1.1 and ratios[1] < 0.9), ratios
    traj = np.load(folder / "trajectory.npz")
    assert np.all(np.isfinite(traj["snap_x"])) and np.all((traj["snap_cis"] >= 0) & (traj["snap_cis"] <= 1))


# The cheap scenes at the draft preset give their outcome of docs/runs.md (8 s each there); a few
# seconds of run each here, most of it Taichi compiling the kernels for the mesh.
@pytest.mark.parametrize("name, deflection_um", [("clamped-dark-down", -315.9), ("clamped-dark-up", 315.9)])
def test_dark_clamped_strip_keeps_its_state_at_draft(name, deflection_um, tmp_path):
    path = ROOT / "scenes" / f"{name}.toml"
    summary = run_scene(load_scene(path, apply_preset("draft") + ["output.render=false"]), tmp_path, quiet=True)
    state = "up" if deflection_um > 0 else "down"
    assert (summary["status"], summary["initial_state"], summary["final_state"]) == ("completed", state, state)
    assert summary["mid_deflection_um"] == pytest.approx(deflection_um, abs=1.5)


def test_uniform_cis_free_strip_at_draft(tmp_path):
    """Cis fraction 1 everywhere, director along: 3/4 of the length, 4/3 of the thickness, no bend."""
    path = ROOT / "scenes" / "free-uniform-cis.toml"
    summary = run_scene(load_scene(path, apply_preset("draft") + ["output.render=false"]), tmp_path, quiet=True)
    assert summary["status"] == "completed" and summary["final_state"] == "flat"
    assert summary["length_ratio"] == pytest.approx(0.75, rel=0.02)
    assert summary["thickness_ratio"] == pytest.approx(1.33, rel=0.02)
    assert abs(summary["curvature_rad_per_um"]) * 30 < 1e-3


def test_cli_run_with_rendering(tmp_path):
    path = ROOT / "scenes" / "aperture-300um-45mW.toml"
    sets = [s for s in tiny(path) if s != "output.render=false"] + ["output.frames=4"]
    cmd = [sys.executable, "-m", "lcetaichi", "run", str(path), "--out", str(tmp_path)]
    for s in sets:
        cmd += ["--set", s]
    proc = subprocess.run(cmd, capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    assert json.loads((tmp_path / "summary.json").read_text())["status"] == "completed"
    for name in ("latest.png", "run.gif"):
        assert (tmp_path / name).stat().st_size > 0
    assert len(list((tmp_path / "frames").glob("*.png"))) >= 2
