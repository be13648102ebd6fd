"""Ctrl-C and SIGTERM on a running `lcetaichi run`, as a user (or a cluster scheduler) sends them.

At a random moment of the lit stage of a quasi-static and of an explicit run, the signal must:
stop the process within STOP_LIMIT_S, with exit status 130 (SIGINT) or 143 (SIGTERM); leave
summary.json with status "interrupted", `interrupted_at_s` and `checkpoint_time_s` (the same:
the checkpoint is of the state at the stop) and no frames drawn; and `--resume` from there must
repeat the uninterrupted run bit for bit.  LCETAICHI_INTERRUPT_TRIES sets the tries per solver
and signal (1 by default; 20 in development: docs/tests.md).

The moments are drawn from the lit stage's start (its first progress line, at 0 %), its first
step included: the light's Taichi kernels are translated before the stages (`drivers.compile_light`),
since a kernel's first launch is one call that no signal can cut short."""

import json
import os
import random
import re
import shlex
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

TRIES = int(os.environ.get("LCETAICHI_INTERRUPT_TRIES", "1"))
STEPPING = re.compile(r"stage 1 of 0-2 .*, [0-9]+ %")  # the lit stage's progress, from 0 %
STOP_LIMIT_S = 1.0

# The headline strip at one row: a dark relaxation, 1.1 s of light (it folds and snaps at
# about 1.0 s) and the light off; quasi-static, or explicit at a compressed clock.
SCENE = """
name = "interrupt-{solver}"
[mesh]
rows = 1
[dynamics]
solver = "{solver}"
[output]
render = true
frames = 4
snapshots = 8
[[stages]]
duration = "steady"
[[stages]]
mask = "aperture"
width_um = 300.0
intensity_mW_cm2 = 45.0
duration = 1.1
[[stages]]
light = "off"
duration = 0.2
"""
# (the frames are checked on the quasi-static runs: the explicit ones draw none, to save time)
EXPLICIT_SETS = ["light.time_scale=60", "light.pass_interval_rad=0.2", "mesh.dt_factor=0.8",
                 "dynamics.bulk_scaling=0.2", "output.render=false"]


def _sets(solver: str) -> list[str]:
    return [w for s in (EXPLICIT_SETS if solver == "explicit" else []) for w in ("--set", s)]


def _command(scene: Path, out: Path, solver: str, *extra: str) -> list[str]:
    return [sys.executable, "-m", "lcetaichi", "run", str(scene), *_sets(solver), "--out", str(out),
            *extra]


@pytest.fixture(scope="module", params=["quasistatic", "explicit"])
def solver_run(request, tmp_path_factory):
    """(solver, scene file, the uninterrupted run's trajectory, its wall time of the stages)."""
    solver = request.param
    work = tmp_path_factory.mktemp(solver)
    scene = work / "scene.toml"
    scene.write_text(SCENE.format(solver=solver))
    out = work / "full"
    t0 = time.perf_counter()
    subprocess.run(_command(scene, out, solver, "--quiet", "--set", "output.render=false"),
                   check=True, capture_output=True)
    wall = time.perf_counter() - t0
    with np.load(out / "trajectory.npz") as tr:
        full = {k: tr[k] for k in tr.files if k != "units"}
    return solver, scene, full, wall


def _interrupt(scene: Path, out: Path, solver: str, signum: int, delay: float):
    """Start the run, wait until its lit stage starts, then `delay` seconds, send the
    signal; returns (exit status, seconds from the signal to the exit) or None when the run
    ended before the signal."""
    # a shell's background job inherits SIGINT ignored (and the run keeps it so); a terminal's not
    proc = subprocess.Popen(_command(scene, out, solver, "--force"), stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, text=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    for line in proc.stderr:  # piped: plain progress lines, every tenth of a stage
        if STEPPING.search(line):
            break
    time.sleep(delay)
    if proc.poll() is not None:
        return None
    sent = time.perf_counter()
    proc.send_signal(signum)
    err = proc.communicate(timeout=60)[1]  # the rest of its stderr, to the end
    return proc.returncode, time.perf_counter() - sent, err


@pytest.mark.slow
@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_a_signal_stops_the_run_at_once_with_a_checkpoint_that_resumes_bit_for_bit(
        solver_run, signum, tmp_path):
    solver, scene, full, wall = solver_run
    rng = random.Random(f"{solver}-{signum}")
    done = 0
    for k in range(TRIES):
        out = tmp_path / f"try{k}"
        got = _interrupt(scene, out, solver, signum, rng.uniform(0.0, 0.2 * wall))
        if got is None:
            continue  # it finished first: no stop to check
        code, stopped_in, err = got
        assert code == 128 + signum, (k, code, err[-2000:])
        assert stopped_in < STOP_LIMIT_S, (k, stopped_in)
        assert "Traceback" not in err and " steps in " not in err  # no result line
        summary = json.loads((out / "summary.json").read_text())
        assert summary["status"] == "interrupted"
        assert summary["message"] == f"interrupted by {signal.Signals(signum).name}"
        # the checkpoint is of the state at the stop, and the last line says how to go on
        assert summary["interrupted_at_s"] == summary["checkpoint_time_s"] is not None
        hint = re.fullmatch(r"interrupt-\w+: interrupted at t = (\S+) s; continue with `(.+?)` "
                            r"\(from its checkpoint at t = (\S+) s\)(; draw its frames .*)?",
                            err.splitlines()[-1])
        assert hint and hint.group(1) == hint.group(3), err.splitlines()[-1]
        assert shlex.split(hint.group(2)) == ["lcetaichi", "run", str(scene), *_sets(solver),
                                              "--resume", str(out)]
        assert not (out / "run.gif").exists() and not (out / "frames").exists()  # no rendering
        subprocess.run(_command(scene, out, solver, "--resume", str(out), "--quiet"),
                       check=True, capture_output=True)
        with np.load(out / "trajectory.npz") as tr:
            for key, value in full.items():
                assert np.array_equal(tr[key], value), (k, key)
        done += 1
    assert done >= 1, "no try stopped the run in its stages"
