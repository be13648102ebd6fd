"""What `lcetaichi run` shows at the terminal and leaves on disk: progress lines (piped) and
--quiet, the snap line, a finished run not silently overwritten (and --force clearing what it
left), and the summary's provenance.  (Ctrl-C / SIGTERM and their resume hint:
tests/test_interrupts.py.)"""

import io
import json
import os
import re
import subprocess
import sys
import time
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from lcetaichi import __version__
from lcetaichi.errors import RunError
from lcetaichi.scene.schema import scene_from_dict
from lcetaichi.sim import runner
from lcetaichi.sim.progress import Progress, stage_label

ROOT = Path(__file__).resolve().parents[1]

# a short clamped strip: a dark stage, then a strong prescribed cis gradient that pushes the
# mid-span across the clamp line (down -> up) within a few hundredths of a second
SNAP_SCENE = """
name = "term-snap"
[strip]
length_um = 300.0
prestrain = 0.1
initial = "down"
[mesh]
rows = 1
[output]
render = false
[[stages]]
duration = 0.02
[[stages]]
duration = 0.06
cis_fraction = {bottom = 1.0, top = 0.0}
"""


def lcetaichi(*args, **kw):
    env = dict(os.environ, PYTHONPATH=str(ROOT), PYTHONUNBUFFERED="1")
    return subprocess.Popen([sys.executable, "-m", "lcetaichi", *map(str, args)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env, **kw)


def finish(proc, timeout=600):
    out, err = proc.communicate(timeout=timeout)
    return proc.returncode, err


# ---------------------------------------------------------------------------- through the CLI

def test_progress_refusal_force_and_provenance(tmp_path):
    scene = tmp_path / "snap.toml"
    scene.write_text(SNAP_SCENE)
    out = tmp_path / "run"
    args = ("run", scene, "--out", out, "--preset", "draft")
    code, err = finish(lcetaichi(*args))  # stderr is a pipe: plain progress lines
    assert code == 0, err
    assert "term-snap: compiling kernels" in err
    assert re.search(r"^stage 0 of 0-1 dark relax: t = 0 s of 0\.02 s, 0 %$", err, re.M), err
    assert re.search(r"^stage 1 of 0-1 prescribed cis 1 \(bottom\) to 0 \(top\): t = .* of .*, 100 %",
                     err, re.M), err
    assert len(re.findall(r"^stage \d of 0-1 .*%", err, re.M)) >= 6  # every tenth at least
    snap = re.search(r"^term-snap: snapped down → up at t = (\S+) s \((\S+) s after light on\)$", err, re.M)
    assert snap, err
    # the work done: explicit time steps, or (quasi-static, the draft preset) its steps, Newton
    # iterations and snap steps
    assert re.search(r"^term-snap: .* mid-span -?[\d.]+ µm, (\d+ steps|\d+ quasi-static steps "
                     r"\(\d+ Newton iterations\) and \d+ snap steps)",
                     err, re.M), err
    summary = json.loads((out / "summary.json").read_text())
    # the live line times the crossing as the summary would (measure.first_crossing)
    traj = np.load(out / "trajectory.npz")
    from lcetaichi.fe.measure import first_crossing
    t_cross = first_crossing(traj["time"], traj["mid_deflection"], start=summary["light_on_s"])
    assert float(snap.group(1)) == pytest.approx(t_cross, rel=1e-3)
    assert float(snap.group(2)) == pytest.approx(t_cross - summary["light_on_s"], rel=1e-3)

    prov = summary["provenance"]
    assert prov["preset"] == "draft"
    assert prov["command"] == ["lcetaichi", *map(str, args)]
    assert prov["lcetaichi"] == __version__ and prov["arch"] == "cpu" and prov["resumed"] is False
    assert isinstance(prov["taichi_cpu_threads"], int) and prov["taichi_cpu_threads"] >= 1
    assert re.fullmatch(r"\d{4}-\d\d-\d\dT\d\d:\d\d:\d\d\+00:00", prov["started_utc"])
    assert prov["git_commit"] is None or re.fullmatch(r"[0-9a-f]{40}", prov["git_commit"])

    # the same command again: refused, the finished run untouched
    before = (out / "summary.json").read_bytes()
    code, err = finish(lcetaichi(*args), timeout=120)
    assert code == 2 and "Traceback" not in err
    assert err.splitlines()[-1] == (f"lcetaichi: error: {out} holds a finished run of this scene; use "
                                    f"--force to overwrite it or --resume to continue a killed run")
    assert (out / "summary.json").read_bytes() == before

    # --force: what the earlier run (and render/extract/export) left is removed, nothing else
    for name in ("paraview/snap_0000.vtu", "paraview/run.pvd", "frames/frame_0007.png",
                 "snapshots/snap_0003.png", "latest.png", "run.gif", "midspan.csv", "trajectory.csv"):
        (out / name).parent.mkdir(exist_ok=True)
        (out / name).write_text("stale")
    (out / "notes.txt").write_text("mine")
    (out / "paraview" / "mine.vtu.bak").write_text("mine")
    code, err = finish(lcetaichi(*args, "--force", "--quiet"))
    assert code == 0, err
    assert "compiling" not in err and "stage" not in err and "snapped" not in err and "µm" not in err
    assert [line for line in err.splitlines() if not line.startswith("[Taichi]")] == []
    left = sorted(str(p.relative_to(out)) for p in out.rglob("*"))
    assert left == ["notes.txt", "paraview", "paraview/mine.vtu.bak", "summary.json", "trajectory.npz"]
    assert json.loads((out / "summary.json").read_text())["status"] == "completed"


# A signal's summary, its resume hint and its exit status: tests/test_interrupts.py (with both
# solvers, at random moments, and the resume it hints at run bit for bit).


# ---------------------------------------------------------------------------- in process

def _scene(stages, **extra):
    return scene_from_dict({"name": "p", "strip": {"length_um": 300.0, "prestrain": 0.1},
                            "mesh": {"rows": 1}, "stages": stages, **extra})


def test_stage_labels():
    scene = _scene([{"duration": "steady"},
                    {"mask": "aperture", "width_um": 300.0, "intensity_mW_cm2": 45.0, "duration": 3.0},
                    {"light": "off", "duration": 2.0},
                    {"mask": "uniform", "intensity_mW_cm2": 15.0, "duration": 1.0},
                    {"mask": "screen", "width_um": 400.0, "start_width_um": 100.0, "ramp_s": 1.0,
                     "intensity_mW_cm2": 90.0, "duration": 1.0},
                    {"cis_fraction": 0.2, "duration": 1.0}])
    assert [stage_label(scene.stages, k) for k in range(6)] == [
        "dark relax", "aperture 300 µm at 45 mW/cm²", "light off", "uniform light at 15 mW/cm²",
        "screen 100 → 400 µm at 90 mW/cm²", "prescribed cis 0.2"]


class _Clock:
    def __init__(self):
        self.t = 0.0

    def __call__(self):
        return self.t


def _fake_run(h=30e-6):
    traj = SimpleNamespace(time=[0.0], mid_y=[0.5 * h - 300e-6], stage=[0])
    sim = SimpleNamespace(time=0.0, mesh=SimpleNamespace(thickness=h))
    return sim, SimpleNamespace(traj=traj)


def test_plain_lines_every_tenth_or_every_few_seconds_and_the_snap_line():
    scene = _scene([{"duration": 1.0},
                    {"mask": "aperture", "width_um": 300.0, "intensity_mW_cm2": 45.0, "duration": 2.0}])
    file, clock = io.StringIO(), _Clock()
    progress = Progress(scene, file=file, clock=clock)
    assert progress.tty is False  # a StringIO is not a terminal
    sim, rec = _fake_run()
    h = sim.mesh.thickness

    def chunk(t, d, stage, wall):
        sim.time, clock.t = t, wall
        rec.traj.time.append(t), rec.traj.mid_y.append(0.5 * h + d), rec.traj.stage.append(stage)
        progress.chunk(sim, rec)

    progress.stage_start(sim, 0, 0.0, 1.0)
    for i in range(1, 101):  # 100 chunks of 1 % each, 0.01 s of wall apart: one line a tenth
        chunk(0.01 * i, -300e-6, 0, 0.01 * i)
    lines = file.getvalue().splitlines()
    assert lines[0] == "stage 0 of 0-1 dark relax: t = 0 s of 1 s, 0 %"
    assert len(lines) == 11 and lines[5].startswith("stage 0 of 0-1 dark relax: t = 0.5 s of 1 s, 50 %, ETA 00:0")
    progress.stage_start(sim, 1, 1.0, 3.0)
    chunk(1.001, -300e-6, 1, 2.0)
    chunk(1.002, -300e-6, 1, 2.0 + 6.0)  # 0.05 % more, but 6 s later: a line
    assert file.getvalue().splitlines()[-1].startswith(
        "stage 1 of 0-1 aperture 300 µm at 45 mW/cm²: t = 1.002 s of 3 s, 0 %, ETA ")
    chunk(1.5, -1e-7, 1, 9.0)  # flat: no snap yet
    chunk(1.7, 200e-6, 1, 10.0)  # crossed at 1.5 + 0.2 * 1e-7 / (1e-7 + 2e-4)
    snap = [line for line in file.getvalue().splitlines() if "snapped" in line]
    t_cross = 1.5 + 0.2 * 1e-7 / (1e-7 + 200e-6)
    assert snap == [f"p: snapped down → up at t = {t_cross:.4g} s ({t_cross - 1.0:.4g} s after light on)"]
    assert progress.snaps == [("down", "up", pytest.approx(t_cross))]
    chunk(1.8, 210e-6, 1, 11.0)
    assert sum("snapped" in line for line in file.getvalue().splitlines()) == 1


def test_a_resumed_run_does_not_announce_an_earlier_snap():
    scene = _scene([{"duration": 1.0}, {"cis_fraction": 0.2, "duration": 1.0}])
    file = io.StringIO()
    progress = Progress(scene, file=file, clock=_Clock())
    sim, rec = _fake_run()
    h = sim.mesh.thickness
    # restored history: down, then up at t = 1.5; the first new sample is up too
    for t, d, k in ((0.5, -300e-6, 0), (1.0, -300e-6, 0), (1.5, 300e-6, 1), (1.6, 300e-6, 1)):
        rec.traj.time.append(t), rec.traj.mid_y.append(0.5 * h + d), rec.traj.stage.append(k)
    sim.time = 1.6
    progress.stage_start(sim, 1, 1.0, 2.0)
    progress.chunk(sim, rec)
    assert "snapped" not in file.getvalue() and progress.snaps == []


def test_terminal_bars_and_a_closed_stderr():
    scene = _scene([{"duration": "steady"}, {"cis_fraction": 0.2, "duration": 1.0}])
    file, clock = io.StringIO(), _Clock()
    progress = Progress(scene, file=file, tty=True, clock=clock)
    sim, rec = _fake_run()
    progress.stage_start(sim, 0, 0.0, 4.0)
    sim.time, clock.t = 0.5, 1.0
    progress.chunk(sim, rec)
    progress.stage_start(sim, 1, 0.5, 1.5)
    text = file.getvalue()
    assert "\r" in text and "stage 0 of 0-1 dark relax: t = 0.5 s, until steady (at most 4 s)" in text
    assert "stage 0 of 0-1 dark relax: steady at t = 0.5 s" in text and "100%" in text
    assert "stage 1 of 0-1 prescribed cis 0.2: t = 0.5 s of 1.5 s" in text
    file.close()  # a display that cannot be written does not stop the run (tqdm's or ours)
    sim.time, clock.t = 1.0, 2.0
    progress.chunk(sim, rec)
    progress.close(sim)
    plain = Progress(scene, file=file, tty=False, clock=clock)
    plain.compiling()
    plain.stage_start(sim, 1, 0.5, 1.5)
    plain.chunk(sim, rec)
    assert plain.off


def _summary(out, scene, status):
    out.mkdir(exist_ok=True)
    (out / "summary.json").write_text(json.dumps({"status": status, "scene": scene.raw}))


def test_which_folders_a_fresh_run_may_overwrite(tmp_path):
    scene = _scene([{"duration": 1.0}])
    other = _scene([{"duration": 2.0}])
    runner._check_out_dir(tmp_path / "empty", scene, force=False)
    for status in ("running", "interrupted", "failed"):  # not finished: rerun (or resume) it
        _summary(tmp_path / status, scene, status)
        runner._check_out_dir(tmp_path / status, scene, force=False)
    _summary(tmp_path / "done", scene, "completed")
    with pytest.raises(RunError, match="holds a finished run of this scene; use --force"):
        runner._check_out_dir(tmp_path / "done", scene, force=False)
    runner._check_out_dir(tmp_path / "done", scene, force=True)
    for status in ("completed", "interrupted"):
        _summary(tmp_path / status, other, status)
        with pytest.raises(RunError, match="results of a different run"):
            runner._check_out_dir(tmp_path / status, scene, force=False)


def test_clear_run_outputs_removes_only_the_packages_files(tmp_path):
    ours = ["summary.json", "trajectory.npz", "checkpoint.npz", "latest.png", "run.gif",
            "trajectory.csv", "energies.png", "energies.json", "shape.csv", ".summary.json.abc.tmp",
            "frames/frame_0000.png", "snapshots/snap_0012.png", "paraview/snap_0001.vtu",
            "paraview/run.pvd"]
    mine = ["notes.txt", "frames/keep.png", "paraview/other.vtu.bak", "extra/latest.png"]
    for name in ours + mine:
        (tmp_path / name).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / name).write_text("x")
    removed = runner.clear_run_outputs(tmp_path)
    assert sorted(str(p.relative_to(tmp_path)) for p in removed) == sorted(ours)
    left = sorted(str(p.relative_to(tmp_path)) for p in tmp_path.rglob("*") if p.is_file())
    assert left == sorted(mine)
    assert not (tmp_path / "snapshots").exists() and (tmp_path / "frames").is_dir()


def test_provenance_from_python(tmp_path):
    prov = runner.make_provenance()
    assert prov["preset"] is None and prov["command"] is None and prov["cwd"] is None
    assert set(prov) == {"preset", "command", "cwd", "lcetaichi", "git_commit", "git_dirty",
                         "started_utc", "resumed", "arch", "taichi_cpu_threads"}
    if (ROOT / ".git").exists():
        head = subprocess.run(["git", "rev-parse", "HEAD"], cwd=ROOT, capture_output=True, text=True)
        assert prov["git_commit"] == head.stdout.strip()
    summary = runner.run_scene(_scene([{"duration": 0.002}], output={"render": False}),
                               tmp_path, quiet=True, preset="fine")
    assert summary["provenance"]["preset"] == "fine" and summary["provenance"]["command"] is None
    assert list(summary).index("provenance") == list(summary).index("versions") + 1
