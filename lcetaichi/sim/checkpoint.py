"""Checkpoints: everything a run needs to continue exactly where it was.

A checkpoint (`checkpoint.npz` in the run folder, written atomically) holds the engine state
(positions, velocities, forces, cis fraction, dissipated energy), the clocks and step count,
the time step, the stage in progress with its start time and the reports of finished stages,
the cis driver's and the solver's own state (a quasi-static path, a snap in progress), and the
recorder (trajectory and snapshots so far).  Resuming restores all of it, so on the CPU backend a resumed run continues bit for bit as the
uninterrupted run would have (forces are summed in a fixed order there).
"""

from __future__ import annotations

import json
from dataclasses import fields
from pathlib import Path

import numpy as np

from lcetaichi.errors import RunError
from lcetaichi.io import output
from lcetaichi.io.results import CHECKPOINT_FILE
from lcetaichi.sim.recorder import Trajectory

# every series of the trajectory (its fields are the one list of them)
_SERIES = tuple(f.name for f in fields(Trajectory))


def save(out_dir: Path, sim, recorder, run, reports: list, solver) -> None:
    """Write the checkpoint of the state now: `run` the stage in progress (`solver.StageRun`;
    not started: the loop stands just before it), `reports` those of the stages before it,
    `solver` the solver's own state."""
    eng, tr = sim.engine, recorder.traj
    arrays = {
        "node_x": eng.positions(), "node_v": eng.velocities(),
        "node_f": eng.nodal_forces(), "node_cis": eng.cis(),
        "dissipated": np.array(eng.dissipated),
        **sim.get_state(),  # the clocks and the time step (time_mech, steps, dt, ...)
        "stage_index": np.array(run.index), "stage_t0": np.array(run.t0),
        "stage_steps0": np.array(run.steps0), "stage_started": np.array(run.started),
        "recorder_every": np.array(recorder.every), "recorder_count": np.array(recorder.count),
    }
    for name in _SERIES:
        arrays["traj_" + name] = np.array(getattr(tr, name))
    for key, value in (run.driver.get_state() if run.driver is not None else {}).items():
        arrays["driver_" + key] = np.asarray(value)
    for key, value in solver.get_state().items():
        arrays["solver_" + key] = np.asarray(value)
    for key, value in recorder.snap_state().items():
        arrays["snapwatch_" + key] = value
    meta = {"scene": sim.scene.raw, "reports": reports, "stability": sim.stability}
    arrays["meta"] = np.array(json.dumps(output.json_safe(meta)))
    output.write_npz(out_dir / CHECKPOINT_FILE, **arrays)


def load(out_dir: Path, scene) -> dict:
    path = Path(out_dir) / CHECKPOINT_FILE
    if not path.exists():
        raise RunError(f"nothing to resume in {out_dir}: no {CHECKPOINT_FILE} (the run finished, or "
                       f"never wrote a checkpoint: see output.checkpoint_steps)")
    with np.load(path, allow_pickle=False) as data:
        state = {k: data[k] for k in data.files}
    meta = json.loads(str(state.pop("meta")))
    if meta["scene"] != scene.raw:
        raise RunError(f"{path} belongs to a different scene than the one given; resume with the "
                       f"same scene file and --set options")
    state["meta"] = meta
    return state


def restore(sim, recorder, state: dict) -> None:
    """Put the engine, clocks and recorder back as they were when the checkpoint was taken."""
    eng, tr = sim.engine, recorder.traj
    eng.set_state(state["node_x"], state["node_v"], state["node_cis"], state["node_f"],
                  float(state["dissipated"]))
    sim.set_state(state, state["meta"]["stability"])
    recorder.every = int(state["recorder_every"])
    recorder.count = int(state["recorder_count"])
    for name in _SERIES:
        setattr(tr, name, list(state["traj_" + name]))
    recorder.set_snap_state({k[len("snapwatch_"):]: v for k, v in state.items()
                             if k.startswith("snapwatch_")})


def driver_state(state: dict) -> dict:
    return {k[len("driver_"):]: v for k, v in state.items() if k.startswith("driver_")}


def solver_state(state: dict) -> dict:
    return {k[len("solver_"):]: v for k, v in state.items() if k.startswith("solver_")}


def remove(out_dir: Path) -> None:
    path = Path(out_dir) / CHECKPOINT_FILE
    if path.exists():
        path.unlink()
