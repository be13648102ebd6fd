"""Kill a run mid-stage with SIGKILL, resume it, and compare with the uninterrupted run."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
# a short clamped strip, two stages (a prescribed cis stage and a dark stage), checkpoints often
SCENE = """
name = "resume"
[strip]
length_um = 300.0
prestrain = 0.1
[mesh]
rows = 2
[output]
checkpoint_steps = 20000
render = false
[[stages]]
duration = 0.5
[[stages]]
duration = 1.0
cis_fraction = {bottom = 0.05, top = 0.0}
"""


def lcetaichi(*args, **kw):
    return subprocess.Popen([sys.executable, "-m", "lcetaichi", *args], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, **kw)


def test_kill_and_resume_reproduces_the_uninterrupted_run(tmp_path):
    scene = tmp_path / "resume.toml"
    scene.write_text(SCENE)
    full, killed = tmp_path / "full", tmp_path / "killed"
    # the uninterrupted run goes on beside the one that is killed and resumed (two cores)
    ref = lcetaichi("run", str(scene), "--out", str(full))
    proc = lcetaichi("run", str(scene), "--out", str(killed))
    ckpt = killed / "checkpoint.npz"
    deadline = time.time() + 300
    while time.time() < deadline and proc.poll() is None:
        if ckpt.exists():
            with np.load(ckpt) as c:
                if int(c["stage_index"]) == 1:  # mid-way through the second stage
                    break
        time.sleep(0.05)
    assert proc.poll() is None, "the run finished before it could be killed"
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    assert not (killed / "summary.json").exists() or json.loads(
        (killed / "summary.json").read_text())["status"] == "running"

    res = lcetaichi("run", str(scene), "--resume", str(killed))
    assert res.wait(timeout=600) == 0, res.stderr.read()
    assert ref.wait(timeout=600) == 0, ref.stderr.read()
    a, b = np.load(full / "trajectory.npz"), np.load(killed / "trajectory.npz")
    for key in ("time", "mid_x", "mid_y", "energy_elastic", "energy_dissipated", "snap_x", "snap_cis"):
        np.testing.assert_array_equal(a[key], b[key], err_msg=key)  # bit-identical on the CPU
    sa, sb = (json.loads((d / "summary.json").read_text()) for d in (full, killed))
    assert sa["mid_deflection_um"] == sb["mid_deflection_um"] and sa["steps"] == sb["steps"]
    # a resumed stage's report counts its steps from the stage start, not from the resume
    assert [st["steps"] for st in sa["stages"]] == [st["steps"] for st in sb["stages"]]
    assert not (killed / "checkpoint.npz").exists()


def test_resume_without_checkpoint_is_a_clean_error(tmp_path):
    scene = tmp_path / "resume.toml"
    scene.write_text(SCENE)
    proc = lcetaichi("run", str(scene), "--resume", str(tmp_path / "nothing"))
    assert proc.wait(timeout=120) == 2
    err = proc.stderr.read()
    assert "nothing to resume" in err and "Traceback" not in err


def test_ctrl_c_ends_the_run_cleanly(tmp_path):
    scene = tmp_path / "resume.toml"
    scene.write_text(SCENE)
    out = tmp_path / "run"
    # a long second stage, so the run is surely still going when the signal comes
    proc = lcetaichi("run", str(scene), "--out", str(out), "--set", "stages.1.duration=20.0",
                     # a shell's background job inherits SIGINT ignored; a user's terminal does not
                     preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    deadline = time.time() + 300
    while time.time() < deadline and not (out / "checkpoint.npz").exists():
        time.sleep(0.05)
    proc.send_signal(signal.SIGINT)
    assert proc.wait(timeout=120) == 130
    assert "Traceback" not in proc.stderr.read()
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "interrupted"
    traj = np.load(out / "trajectory.npz")
    assert len(traj["time"]) > 1 and np.all(np.isfinite(traj["snap_x"]))
