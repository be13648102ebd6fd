"""What a run keeps: the trajectory sampled every chunk and a bounded set of snapshots.

`Recorder.arrays` is the layout of a run folder's trajectory.npz (io.extract and io.export read it).

Snapshots are of two kinds.  The regular ones are taken every `every` chunks and thinned evenly
(every other one dropped, `every` doubled) whenever there are more than output.snapshots of
them.  A snap lasts a few milliseconds, far less than the regular spacing, so the recorder also
keeps the states of the last SNAP_PRE_RADIANS of the first mode in a ring buffer; when the
mid-span deflection crosses from one buckled state to the other (`fe.measure.classify_state`:
past the flat band, as `measure.snap_outcome` defines a snap), it keeps the buffered states and
then every chunk for SNAP_POST_RADIANS more.  These are outside the thinning: they add to the
output.snapshots regular ones.  The trajectory arrays themselves are the same either way.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field, fields

import numpy as np

from lcetaichi.fe.measure import classify_state
from lcetaichi.fe.report import ENERGY_KEYS
from lcetaichi.sim.simulation import Simulation


@dataclass
class Trajectory:
    """Samples taken every record interval (SI, time in physical seconds): the one list of the
    trajectory's series (trajectory.npz and the checkpoint store each of them)."""

    time: list = field(default_factory=list)
    mid_x: list = field(default_factory=list)
    mid_y: list = field(default_factory=list)
    stage: list = field(default_factory=list)
    energy_elastic: list = field(default_factory=list)  # the names of fe/report.py's ENERGY_KEYS
    energy_nematic: list = field(default_factory=list)
    energy_kinetic: list = field(default_factory=list)
    energy_dissipated: list = field(default_factory=list)
    residual: list = field(default_factory=list)
    snap_time: list = field(default_factory=list)
    snap_x: list = field(default_factory=list)
    snap_cis: list = field(default_factory=list)
    snap_stage: list = field(default_factory=list)
    # quasi-static runs: each accepted equilibrium's time, lowest eigenvalue [1/s^2], stage
    stability_time: list = field(default_factory=list)
    lowest_eigenvalue: list = field(default_factory=list)
    stability_stage: list = field(default_factory=list)


# The series that hold stage indices (int32 in trajectory.npz; the others are float).
INDEX_SERIES = ("stage", "snap_stage", "stability_stage")


# Around a snap every chunk is a snapshot, from this many radians of the first mode before the
# crossing (the ring buffer) to this many after it (the strip swings into the new state).
SNAP_PRE_RADIANS = 8.0
SNAP_POST_RADIANS = 8.0
# At most this many snap snapshots in a run (a strip that keeps crossing, say a free one
# flapping, would otherwise keep every chunk).
SNAP_MAX = 600


class Recorder:
    """Samples the trajectory and keeps a bounded, evenly thinned set of snapshots, plus every
    chunk around a snap (see the module docstring)."""

    def __init__(self, sim: Simulation, max_snapshots: int):
        self.sim = sim
        self.traj = Trajectory()
        self.max_snapshots = max(2, int(max_snapshots))
        self.every = 1
        self.count = 0
        self._ring: deque = deque()  # (time_mech, time, x, cis, stage) of the recent chunks
        self._dense: list[bool] = []  # per snapshot: taken around a snap (never thinned)
        self._dense_until = -np.inf  # mechanical time up to which every chunk is kept
        self._state: str | None = None  # the last buckled state seen ("up" / "down")

    def sample(self, stage: int, report: dict, force_snapshot: bool = False) -> None:
        """report: the engine's chunk report (Engine.chunk_report) at the current state."""
        sim, tr = self.sim, self.traj
        tr.time.append(sim.time)
        tr.mid_x.append(report["mid_x"])
        tr.mid_y.append(report["mid_y"])
        tr.stage.append(stage)
        for key in ENERGY_KEYS:
            getattr(tr, key).append(report[key])
        tr.residual.append(report["max_free_force"] / sim.stress_scale)
        regular = force_snapshot or self.count % self.every == 0
        self._watch_snap(stage, report, regular)
        if regular:
            self._snapshot(stage)
        self.count += 1

    def stability(self, stage: int, eigenvalue: float) -> None:
        """A quasi-static equilibrium's lowest eigenvalue [1/s^2], at the current time."""
        self.traj.stability_time.append(self.sim.time)
        self.traj.lowest_eigenvalue.append(float(eigenvalue))
        self.traj.stability_stage.append(stage)

    def _watch_snap(self, stage: int, report: dict, regular: bool) -> None:
        """Keep the chunk's state in the ring buffer (or as a snap snapshot inside a snap's
        window); on a crossing between the buckled states, keep the buffer as snapshots."""
        sim = self.sim
        now = sim.time_mech
        state = classify_state(report["mid_y"] - 0.5 * sim.mesh.thickness, sim.mesh.thickness)
        crossed = state != "flat" and self._state not in (None, state)
        if state != "flat":
            self._state = state
        if crossed:
            for _, t, x, cis, k in self._ring:
                self._add_dense(t, x, cis, k)
            self._ring.clear()
            self._dense_until = now + SNAP_POST_RADIANS / sim.omega1
        if now <= self._dense_until:
            if not regular:
                self._add_dense(sim.time, sim.engine.positions(), sim.engine.cis(), stage)
            return
        self._ring.append((now, sim.time, sim.engine.positions(), sim.engine.cis(), stage))
        while self._ring and self._ring[0][0] < now - SNAP_PRE_RADIANS / sim.omega1:
            self._ring.popleft()

    def _add_dense(self, t: float, x: np.ndarray, cis: np.ndarray, stage: int) -> None:
        """A snap snapshot, in time order among the others (skipped if one exists at t)."""
        tr = self.traj
        flags = self._flags()
        if t in tr.snap_time or flags.count(True) >= SNAP_MAX:
            return
        i = int(np.searchsorted(np.array(tr.snap_time), t, side="right"))
        tr.snap_time.insert(i, t)
        tr.snap_x.insert(i, np.array(x, copy=True))
        tr.snap_cis.insert(i, np.array(cis, copy=True))
        tr.snap_stage.insert(i, stage)
        flags.insert(i, True)

    def _flags(self) -> list[bool]:
        """The per-snapshot snap flags; after a checkpoint restored the lists without them,
        every snapshot counts as regular."""
        if len(self._dense) != len(self.traj.snap_time):
            self._dense = [False] * len(self.traj.snap_time)
        return self._dense

    def snapshot(self, stage: int, x: np.ndarray | None = None) -> None:
        """A regular snapshot now (the end of a stage, a failure)."""
        self._snapshot(stage, x)

    def _snapshot(self, stage: int, x: np.ndarray | None = None) -> None:
        tr = self.traj
        flags = self._flags()
        if x is None:
            x = self.sim.engine.positions()
        tr.snap_time.append(self.sim.time)
        tr.snap_x.append(x.copy())
        tr.snap_cis.append(self.sim.engine.cis())
        tr.snap_stage.append(stage)
        flags.append(False)
        regular = [i for i, dense in enumerate(flags) if not dense]
        if len(regular) > self.max_snapshots:
            # thin: keep every other regular snapshot (always the newest) and every snap
            # snapshot, sample half as often
            drop = set(regular[1:-1:2])
            for name in ("snap_time", "snap_x", "snap_cis", "snap_stage"):
                arr = getattr(tr, name)
                setattr(tr, name, [v for i, v in enumerate(arr) if i not in drop])
            self._dense = [v for i, v in enumerate(flags) if i not in drop]
            self.every *= 2

    def regular_count(self) -> int:
        """How many regular (evenly spaced, thinned) snapshots are kept."""
        return self._flags().count(False)

    def snapshot_note(self) -> str | None:
        """What to tell the user when the snapshots kept are not the output.snapshots asked
        (fewer after thinning, or more around a snap); None when they are."""
        kept, dense = self.regular_count(), len(self.traj.snap_time) - self.regular_count()
        # fewer kept, but never thinned: the run took no more (a short or quasi-static run)
        if (kept >= self.max_snapshots or self.every == 1) and not dense:
            return None
        extra = f", plus {dense} around the snap (every chunk)" if dense else ""
        if kept < self.max_snapshots and self.every > 1:
            text = (f"output.snapshots = {self.max_snapshots}: kept {kept} evenly spaced "
                    f"(thinned to every {self.every} chunks as the run went){extra}")
        else:
            text = f"output.snapshots = {self.max_snapshots}: kept {kept}{extra}"
        return text

    # ---- checkpoints: the snap watch is state too (a resumed run keeps the same snapshots)
    def snap_state(self) -> dict:
        """The snap watch as arrays: per-snapshot snap flags, the dense window's end, the last
        buckled state and the ring buffer of recent chunks."""
        ring = list(self._ring)
        n = self.sim.mesh.node_count
        return {
            "dense": np.array(self._flags(), dtype=bool),
            "dense_until": np.array(self._dense_until),
            "last_state": np.array(self._state or ""),
            "ring_time_mech": np.array([r[0] for r in ring], dtype=float),
            "ring_time": np.array([r[1] for r in ring], dtype=float),
            "ring_x": np.array([r[2] for r in ring]).reshape(len(ring), n, 2),
            "ring_cis": np.array([r[3] for r in ring]).reshape(len(ring), n),
            "ring_stage": np.array([r[4] for r in ring], dtype=np.int64),
        }

    def set_snap_state(self, state: dict) -> None:
        """Restore what snap_state saved (a checkpoint without it: no snap seen yet)."""
        if "dense" not in state:
            return
        self._dense = [bool(v) for v in state["dense"]]
        self._dense_until = float(state["dense_until"])
        self._state = str(state["last_state"]) or None
        self._ring = deque(zip(state["ring_time_mech"].tolist(), state["ring_time"].tolist(),
                               list(state["ring_x"]), list(state["ring_cis"]),
                               state["ring_stage"].tolist()))

    def arrays(self) -> dict:
        """trajectory.npz: every series of the Trajectory (its stage indices as int32), the
        mid-span deflection and the mesh (io.results documents each array)."""
        tr, mesh = self.traj, self.sim.mesh
        out = {}
        for f in fields(Trajectory):  # in the file's order (the `units` entry lists them so)
            if f.name == "stability_time":
                out.update(node_X=mesh.node_X, elem_nodes=mesh.elem_nodes,
                           grid_shape=np.array(mesh.grid_shape), mid_surface=mesh.mid_surface,
                           midspan_node=np.array(mesh.midspan_node))
            out[f.name] = np.array(getattr(tr, f.name), dtype=np.int32 if f.name in INDEX_SERIES else None)
            if f.name == "mid_y":
                out["mid_deflection"] = out["mid_y"] - 0.5 * mesh.thickness
        return out
