"""The host-side API of one strip of an Engine: numpy in and out, SI units.

An Engine is strip 0 of itself (it inherits StripAccess); `Engine.strip(b)` gives a StripView
of strip b of a batched Engine, which a Simulation drives as it would a whole Engine.
"""

import numpy as np

from lcetaichi.fe.report import ENERGY_KEYS, REPORT_KEYS
from lcetaichi.fe.transfer import NodeField


class StripAccess:
    """The host-side API of one strip of an Engine (numpy in and out, SI units), a mixin.

    Needs: pool (the Engine that holds the fields), strip_index, node_base, node_count, mesh,
    material, mass, prescribed."""

    # ---- reading and writing this strip's slice of a node field -----------------------
    def _read(self, which: NodeField) -> np.ndarray:
        """Node field `which` of this strip (through the Engine's one evaluate kernel), (N, 2)
        or (N,), a fresh array."""
        a = np.empty((self.node_count, which.width))
        self.pool.read_nodes(self.strip_index, which, a)
        return a if which.width > 1 else a.reshape(-1)

    def _write(self, which: NodeField, values) -> None:
        a = np.ascontiguousarray(np.broadcast_to(np.asarray(values, dtype=np.float64).reshape(
            self.node_count, -1), (self.node_count, which.width)))
        self.pool.write_nodes(self.strip_index, which, a)

    def positions(self) -> np.ndarray:
        return self._read(NodeField.POSITION)

    def velocities(self) -> np.ndarray:
        return self._read(NodeField.VELOCITY)

    def cis(self) -> np.ndarray:
        return self._read(NodeField.CIS)

    def nodal_forces(self) -> np.ndarray:
        """node_f as it stands (no recompute)."""
        return self._read(NodeField.FORCE)

    def forces(self) -> np.ndarray:
        self.compute_forces()
        return self.nodal_forces()

    def place(self, x) -> None:
        """Positions x, nothing else (velocities and forces stay as they were)."""
        self._write(NodeField.POSITION, x)

    def set_positions(self, x, v=None) -> None:
        """Positions x and velocities v (default zero), and the forces there."""
        if v is None:  # one launch
            self.pool.evaluate_strip(self.strip_index, x, rest=True)
            return
        self._write(NodeField.POSITION, x)
        self._write(NodeField.VELOCITY, v)
        self.compute_forces()

    def evaluate(self, x) -> tuple[np.ndarray, float, int]:
        """Positions x (N, 2) placed (velocities zeroed with Kelvin-Voigt viscosity, whose
        forces see them), the forces there: (forces (N, 2), elastic + nematic energy [J/m],
        the status flags raised, taken), in one launch."""
        f, out = self.pool.evaluate_strip(self.strip_index, x, rest=self.pool.viscous,
                                          take_flags=True, forces=True)
        return f, float(out[0] + out[1]), int(round(out[2]))

    def set_cis(self, cis) -> None:
        self._write(NodeField.CIS, np.broadcast_to(np.asarray(cis, dtype=np.float64),
                                              (self.node_count,)))

    def set_state(self, x, v, cis, f, dissipated: float) -> None:
        """Put back a saved state exactly (a checkpoint): forces as saved, not recomputed."""
        self._write(NodeField.POSITION, x)
        self._write(NodeField.VELOCITY, v)
        self._write(NodeField.CIS, cis)
        self._write(NodeField.FORCE, f)
        self.dissipated = dissipated

    @property
    def dissipated(self) -> float:
        return float(self.pool.energy_dissipated[self.strip_index])

    @dissipated.setter
    def dissipated(self, value: float) -> None:
        self.pool.energy_dissipated[self.strip_index] = float(value)

    def set_prescribed(self, nodes, targets=None) -> None:
        """Hold `nodes` at `targets` (default: where they are): zero inverse mass and velocity."""
        nodes = np.asarray(nodes, dtype=np.int64)
        inv = 1.0 / self.mass
        inv[nodes] = 0.0
        self.prescribed = nodes
        self._write(NodeField.INV_MASS, inv)
        if len(nodes):
            x = self.positions()
            v = self.velocities()
            if targets is not None:
                x[nodes] = targets
            v[nodes] = 0.0
            self._write(NodeField.POSITION, x)
            self._write(NodeField.VELOCITY, v)

    # ---- kernels on this strip ------------------------------------------------------
    def compute_forces(self) -> None:
        """Fill node_f with -dU/dx and the elastic/nematic energies (no dissipation)."""
        self.pool.compute_strip_forces(self.strip_index)

    def mark_good(self) -> None:
        """Keep the current state: `rewind` returns to it after a blow-up."""
        self.pool.keep_good(self.strip_index)

    def rewind(self) -> None:
        """Back to the state of the last mark_good (after a blow-up)."""
        self.pool.restore_good(self.strip_index)
        self.pool.status[self.strip_index] = 0
        self.compute_forces()

    def advance(self, nsteps: int, dt: float, serial=None) -> None:
        """Advance this strip nsteps (the others of a batch stay).  Requires node_f to hold
        the forces of the current positions (call compute_forces once after changing
        positions or cis by hand)."""
        self.pool.advance_strips({self.strip_index: (nsteps, dt)}, serial=serial)

    def chunk_report(self) -> dict:
        """The state after an advance (a dict keyed by fe/report.py's REPORT_KEYS; status as an int),
        in one kernel and scalar reads.  Clears the status flags."""
        return self.pool.finish_chunk(self.strip_index)

    def raise_status(self, flags: int) -> None:
        """Set status flags for the next chunk report to act on."""
        self.pool.status[self.strip_index] = int(flags)

    def take_status(self) -> int:
        b = self.strip_index
        self.pool.check_finite(b)
        s = int(self.pool.status[b])
        self.pool.status[b] = 0
        return s

    def energies(self) -> dict:
        """Elastic (Gent + bulk), nematic, kinetic and dissipated energy per unit depth [J/m].

        Recomputes node_f at the current positions (harmless: it is what advance expects);
        the status flags stay as they were."""
        out = self.pool.evaluate_strip(self.strip_index, report=True)[1]
        report = dict(zip(REPORT_KEYS, (float(v) for v in out[3:])))
        if report["status"]:  # the report takes the flags: put them back
            self.raise_status(int(round(report["status"])))
        return {k: report[k] for k in ENERGY_KEYS}


class StripView(StripAccess):
    """Strip b of a batched Engine, with the single-strip API (positions, chunk_report, ...).
    A Simulation drives it as it would a whole Engine."""

    def __init__(self, pool, b: int):
        if not 0 <= b < pool.strips:
            raise IndexError(f"strip {b} of a batch of {pool.strips}")
        self.pool, self.strip_index = pool, int(b)
        self.node_count, self.elem_count = pool.node_count, pool.elem_count
        self.node_base = b * pool.node_count
        self.mesh, self.material, self.mass = pool.mesh, pool.material, pool.mass
        self.mass_scaling = pool.mass_scaling
        self.real = pool.real
        self.prescribed = np.zeros(0, dtype=np.int64)

    @property
    def damping_rate(self) -> float:
        return self.pool.damping_rate

    def set_mass_damping(self, gamma: float) -> None:
        """The batch's one damping rate (every strip of a batch shares it)."""
        self.pool.set_mass_damping(gamma)
