"""The host-side API of one strip of an Engine: numpy in and out, SI units.

An Engine is strip 0 of itself (it inherits StripAccess); `Engine.strip(b)` gives a StripView
of strip b of a batched Engine, which a Simulation drives as it would a whole Engine.
"""

import numpy as np


class StripAccess:
    """The host-side API of one strip of an Engine (numpy in and out, SI units), a mixin.

    Needs: pool (the Engine that holds the fields), strip_index, node_base, node_count, mesh,
    material, mass, prescribed."""

    # ---- reading and writing this strip's slice of a field -----------------------------
    def _read(self, field) -> np.ndarray:
        a = field.to_numpy()
        if self.pool.strips == 1:
            return a
        return a[self.node_base:self.node_base + self.node_count].copy()

    def _write(self, field, values) -> None:
        if self.pool.strips == 1:
            field.from_numpy(np.ascontiguousarray(values, dtype=np.float64))
            return
        a = field.to_numpy()
        a[self.node_base:self.node_base + self.node_count] = values
        field.from_numpy(a)

    def positions(self) -> np.ndarray:
        return self._read(self.pool.node_x)

    def velocities(self) -> np.ndarray:
        return self._read(self.pool.node_v)

    def cis(self) -> np.ndarray:
        return self._read(self.pool.node_cis)

    def nodal_forces(self) -> np.ndarray:
        """node_f as it stands (no recompute)."""
        return self._read(self.pool.node_f)

    def forces(self) -> np.ndarray:
        self.compute_forces()
        return self.nodal_forces()

    def set_positions(self, x, v=None) -> None:
        self._write(self.pool.node_x, np.asarray(x, dtype=np.float64))
        self._write(self.pool.node_v, np.zeros((self.node_count, 2)) if v is None
                    else np.asarray(v, dtype=np.float64))
        self.compute_forces()

    def evaluate(self, x) -> tuple[np.ndarray, float, int]:
        """Positions x (N, 2) placed (velocities zeroed with Kelvin-Voigt viscosity, whose
        forces see them), the forces there: (forces (N, 2), elastic + nematic energy [J/m],
        the status flags raised, taken), in one launch."""
        f, out = self.pool.evaluate_strip(self.strip_index, x, rest=self.pool.viscous,
                                          take_flags=True, forces=True)
        return f, float(out[0] + out[1]), int(round(out[2]))

    def set_cis(self, cis) -> None:
        self._write(self.pool.node_cis, np.broadcast_to(np.asarray(cis, dtype=np.float64),
                                                        (self.node_count,)).copy())

    def set_state(self, x, v, cis, f, dissipated: float) -> None:
        """Put back a saved state exactly (a checkpoint): forces as saved, not recomputed."""
        self._write(self.pool.node_x, x)
        self._write(self.pool.node_v, v)
        self._write(self.pool.node_cis, cis)
        self._write(self.pool.node_f, f)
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
        self._write(self.pool.node_inv_mass, inv)
        if len(nodes):
            x = self.positions()
            v = self.velocities()
            if targets is not None:
                x[nodes] = targets
            v[nodes] = 0.0
            self._write(self.pool.node_x, x)
            self._write(self.pool.node_v, v)

    # ---- kernels on this strip ------------------------------------------------------
    def compute_forces(self) -> None:
        """Fill node_f with -dU/dx and the elastic/nematic energies (no dissipation)."""
        self.pool.forces_kernel(self.strip_index)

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

        Recomputes node_f at the current positions (harmless: it is what advance expects)."""
        b = self.strip_index
        self.compute_forces()
        self.pool.compute_kinetic(b)
        return {
            "energy_elastic": float(self.pool.energy_elastic[b]),
            "energy_nematic": float(self.pool.energy_nematic[b]),
            "energy_kinetic": float(self.pool.energy_kinetic[b]),
            "energy_dissipated": float(self.pool.energy_dissipated[b]),
        }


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
        self.mass_scaling, self.mass_damping = pool.mass_scaling, pool.mass_damping
        self.real = pool.real
        self.prescribed = np.zeros(0, dtype=np.int64)
