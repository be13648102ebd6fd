"""The FE engine: Taichi fields and kernels for the strip's explicit dynamics.

Model (fixed during a run): reference mesh, lumped masses, quadrature data, material.
State (advanced by `advance`): node positions, velocities, forces, cis fraction.
Control (set by a stage): which nodes are prescribed, and where; what drives the cis field.

One step, kick-drift-kick leapfrog:
    kick half -> drift -> clear forces -> element forces -> kick half -> damping
Prescribed nodes have zero inverse mass, so kicks and drifts leave them where the boundary
condition put them (the Warp pattern).

The constitutive law (Gent + strain-nematic + mean-dilatation bulk + Kelvin-Voigt) is in
fe/material.py; the per-strip host API (positions, chunk_report, ...) in fe/strips.py.
"""

import enum
import math

import numpy as np
import taichi as ti

from lcetaichi import backend
from lcetaichi.fe.material import (MaterialParams, bulk_energy_pressure, bulk_stress, gent_nematic,
                                   kelvin_voigt_stress)
from lcetaichi.fe.mesh import StripMesh
from lcetaichi.fe.report import REPORT_KEYS, STATUS_NONFINITE
from lcetaichi.fe.strips import StripAccess, StripView
from lcetaichi.fe.transfer import (FIELD_BITS, GET_SHIFT, OUT_SIZE, PUT_SHIFT, NodeField, Transfer,
                                   force_pass_mode, transfer_mode)

# What Engine.report holds after a chunk (SI, per unit depth): the energies, the largest force
# on a free node, the mid-span node, the shortest grid-neighbour spacing, and the status flags,
# column k being fe/report.py's REPORT_KEYS[k] (the one table of the report's names).
REPORT_SLOT = {key: slot for slot, key in enumerate(REPORT_KEYS)}  # column of Engine.report


class Assembly(enum.IntEnum):
    """Where Engine.element_forces puts an element's nodal forces: a Taichi-time choice (each
    value compiles a body of its own), made by the loop that calls it."""
    SERIAL = 0  # node_f by a plain read-add-write: loops run serially, in a fixed order
    ATOMIC = 1  # node_f by atomic adds: parallel loops
    GATHER = 2  # elem_f, element-local: each node sums its entries afterwards (no atomics)


# Boundary of a Q9 element, counter-clockwise, as (start, mid-side, end) local nodes (a = p + 3 q).
Q9_EDGES = ((0, 1, 2), (2, 5, 8), (8, 7, 6), (6, 3, 0))


@ti.data_oriented
class Engine(StripAccess):
    """Fields and kernels of one strip, or of a batch of identical strips (`strips` > 1) that
    the same launches advance (each with its own time step and step count).  Build after
    `backend.init`.  Node i of strip b is entry b N + i of the node fields, element e entry
    b E + e; the Engine's own host API is strip 0's, `strip(b)` gives the others.

    Fields (all SI; real = f32 or f64 as chosen at init; N, E per strip; S strips):
      node_X     (N,) vec2 real, reference positions [m] (the node fields are S N long)
      node_x     (N,) vec2 real, current positions [m]
      node_v     (N,) vec2 real, velocities [m/s]
      node_f     (N,) vec2 real, forces per unit depth [N/m]
      node_mass  (N,) real, lumped mass per unit depth [kg/m]
      node_inv_mass (N,) real, 0 for prescribed nodes [m/kg]
      node_cis   (N,) real, cis fraction n_c = 1 - n_t in [0, 1]
      elem_nodes (E, 9) i32, Q9 connectivity
      qp_shape   (9,) 9-vector real, shape functions at each quadrature point
      qp_grad_x, qp_grad_y (9,) 9-vector real, reference gradients dN/dX, dN/dY at each point [1/m]
      qp_weight  (9,) real, quadrature weights [m^2]
      status     (S,) i32, status word per strip (fe/report.py bits)
      report     (S, len(REPORT_KEYS)) real, the end-of-chunk report (column k: REPORT_KEYS[k])
    """

    def __init__(self, mesh: StripMesh, material: MaterialParams, mass_scaling: float = 1.0,
                 strips: int = 1):
        if strips < 1:
            raise ValueError(f"strips must be >= 1, got {strips}")
        self.strips = S = int(strips)
        self.pool, self.strip_index, self.node_base = self, 0, 0
        self.mesh = mesh
        self.material = material
        self.mass_scaling = float(mass_scaling)
        self.viscous = material.viscosity > 0.0
        # On a CPU, force and energy sums run in a fixed order, so runs (and resumed runs) are
        # bit-reproducible whatever the thread count; a GPU keeps its parallel atomics.
        self.deterministic = backend.current_arch() == "cpu"
        self.real = backend.real()
        N, E = mesh.node_count, mesh.elem_count
        self.node_count, self.elem_count = N, E
        # allocated in this order, then filled (the order fixes the memory layout)
        self._allocate_mesh_fields(S * N, S * E)
        self._allocate_control_fields()
        self._allocate_strip_fields(S, S * N)
        pairs = mesh.neighbour_pairs()
        self.pair_count = len(pairs)
        self.spacing_pairs = ti.field(ti.i32, shape=(max(1, len(pairs)), 2))
        self.midspan = int(mesh.midspan_node)
        elem_nodes = np.concatenate([mesh.elem_nodes.astype(np.int64) + b * N for b in range(S)])
        gather = self._allocate_gather(elem_nodes)
        self.mass = mesh.node_volume * material.density * self.mass_scaling
        self._load(elem_nodes, pairs, gather)
        self.prescribed = np.zeros(0, dtype=np.int64)
        self.damping_rate = 0.0  # gamma [1/s] of the mass-proportional damping
        self.set_material(material)

    def _allocate_mesh_fields(self, SN: int, SE: int) -> None:
        """The node fields of every strip, the connectivity and the quadrature data."""
        real = self.real
        self.node_X = ti.Vector.field(2, real, shape=SN)
        self.node_x = ti.Vector.field(2, real, shape=SN)
        self.node_v = ti.Vector.field(2, real, shape=SN)
        self.node_f = ti.Vector.field(2, real, shape=SN)
        self.node_mass = ti.field(real, shape=SN)
        self.node_inv_mass = ti.field(real, shape=SN)
        self.node_cis = ti.field(real, shape=SN)
        self.elem_nodes = ti.field(ti.i32, shape=(SE, 9))
        self.qp_shape = ti.Vector.field(9, real, shape=9)
        self.qp_grad_x = ti.Vector.field(9, real, shape=9)
        self.qp_grad_y = ti.Vector.field(9, real, shape=9)
        self.qp_weight = ti.field(real, shape=9)

    def _allocate_control_fields(self) -> None:
        """Material and damping, read by kernels (0-D fields: changeable without recompiling)."""
        real = self.real
        self.mu = ti.field(real, shape=())
        self.bulk = ti.field(real, shape=())
        self.jm = ti.field(real, shape=())
        self.coupling = ti.field(real, shape=())
        self.eta = ti.field(real, shape=())
        self.director = ti.Vector.field(2, real, shape=())
        self.mass_damping = ti.field(real, shape=())  # gamma [1/s]

    def _allocate_strip_fields(self, S: int, SN: int) -> None:
        """Bookkeeping per strip: status, energies, the next advance's work, the report, and
        the last good state."""
        real = self.real
        self.status = ti.field(ti.i32, shape=S)
        self.energy_elastic = ti.field(real, shape=S)
        self.energy_nematic = ti.field(real, shape=S)
        self.energy_kinetic = ti.field(real, shape=S)
        self.energy_dissipated = ti.field(real, shape=S)
        # what the next advance does to each strip: steps and time step [s]
        self.strip_steps = ti.field(ti.i32, shape=S)
        self.strip_dt = ti.field(real, shape=S)
        self.strip_decay = ti.field(real, shape=S)  # exp(-gamma dt): the parallel path's damping
        self.elem_area = ti.field(real, shape=())  # reference element area [m^2] (uniform mesh)
        # End-of-chunk report (REPORT_KEYS), filled by the launch that ran the chunk, so the
        # runner reads one small array per chunk instead of launching a kernel per quantity.
        self.report = ti.field(real, shape=(S, len(REPORT_KEYS)))
        # The state at the start of the last chunk: a blow-up restores it without a host copy.
        self.good_x = ti.Vector.field(2, real, shape=SN)
        self.good_v = ti.Vector.field(2, real, shape=SN)
        self.good_cis = ti.field(real, shape=SN)

    def _allocate_gather(self, elem_nodes: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Gather assembly for the parallel step: elements write their nine nodal forces to
        elem_f, each node sums its (at most four) entries in a fixed order.  No atomics,
        deterministic whatever the thread count, portable to GPUs.  Returns the slot table
        (start of each node's entries, the entries) for `_load`."""
        SN, SE = self.strips * self.node_count, self.strips * self.elem_count
        slots = elem_nodes.ravel()  # slot e * 9 + a -> node
        order = np.argsort(slots, kind="stable")
        counts = np.bincount(slots, minlength=SN)
        self.elem_f = ti.Vector.field(2, self.real, shape=SE * 9)  # (SE*9,) vec2, element-local forces [N/m]
        self.node_slot_start = ti.field(ti.i32, shape=SN + 1)
        self.node_slot = ti.field(ti.i32, shape=SE * 9)
        return (np.concatenate([[0], np.cumsum(counts)]).astype(np.int32), order.astype(np.int32))

    def _load(self, elem_nodes: np.ndarray, pairs: np.ndarray, gather) -> None:
        """Fill the model fields (S copies of the strip, at rest) in one launch: a field's
        from_numpy is a kernel of its own, compiled and loaded in every process.
        Fresh fields are zero: velocities, forces, cis, status and energies start so."""
        mesh, S = self.mesh, self.strips
        X = np.tile(mesh.node_X.astype(np.float64), (S, 1))
        mass = np.tile(self.mass, S)
        self.load_kernel(X, mass, 1.0 / mass, elem_nodes.astype(np.int32),
                         pairs.astype(np.int32) if len(pairs) else np.zeros((1, 2), np.int32),
                         np.ascontiguousarray(mesh.qp_shape, dtype=np.float64),
                         np.ascontiguousarray(np.transpose(mesh.qp_grad, (0, 2, 1)), dtype=np.float64),
                         np.ascontiguousarray(mesh.qp_weight, dtype=np.float64), *gather,
                         float(mesh.qp_weight.sum()))

    @ti.kernel
    def load_kernel(self, X: ti.types.ndarray(dtype=ti.f64, ndim=2),
                    mass: ti.types.ndarray(dtype=ti.f64, ndim=1),
                    inv_mass: ti.types.ndarray(dtype=ti.f64, ndim=1),
                    elem: ti.types.ndarray(dtype=ti.i32, ndim=2),
                    pairs: ti.types.ndarray(dtype=ti.i32, ndim=2),
                    shape: ti.types.ndarray(dtype=ti.f64, ndim=2),
                    grad: ti.types.ndarray(dtype=ti.f64, ndim=3),
                    weight: ti.types.ndarray(dtype=ti.f64, ndim=1),
                    slot_start: ti.types.ndarray(dtype=ti.i32, ndim=1),
                    slot: ti.types.ndarray(dtype=ti.i32, ndim=1), area: ti.f64):
        self.elem_area[None] = ti.cast(area, self.real)  # reference element area [m^2] (uniform mesh)
        for i in range(X.shape[0]):
            p = ti.Vector([ti.cast(X[i, 0], self.real), ti.cast(X[i, 1], self.real)])
            self.node_X[i] = p
            self.node_x[i] = p
            self.node_mass[i] = ti.cast(mass[i], self.real)
            self.node_inv_mass[i] = ti.cast(inv_mass[i], self.real)
        for e, a in ti.ndrange(elem.shape[0], 9):
            self.elem_nodes[e, a] = elem[e, a]
        for k, c in ti.ndrange(pairs.shape[0], 2):
            self.spacing_pairs[k, c] = pairs[k, c]
        for q, a in ti.ndrange(9, 9):
            self.qp_shape[q][a] = ti.cast(shape[q, a], self.real)
            self.qp_grad_x[q][a] = ti.cast(grad[q, 0, a], self.real)
            self.qp_grad_y[q][a] = ti.cast(grad[q, 1, a], self.real)
        for q in range(9):
            self.qp_weight[q] = ti.cast(weight[q], self.real)
        for i in range(slot_start.shape[0]):
            self.node_slot_start[i] = slot_start[i]
        for k in range(slot.shape[0]):
            self.node_slot[k] = slot[k]
        for b in range(self.strips):
            self.strip_decay[b] = 1.0

    @ti.func
    def put_nodes(self, b, which, io: ti.template()):
        """Strip b's node field `which` (a NodeField code) = io, node i's values at io[w i + c]
        (w its width)."""
        N = self.node_count
        for i in range(N):
            k = b * N + i
            if which == NodeField.CIS:
                self.node_cis[k] = ti.cast(io[i], self.real)
            elif which == NodeField.INV_MASS:
                self.node_inv_mass[k] = ti.cast(io[i], self.real)
            else:  # a vector field: two entries a node
                v = ti.Vector([ti.cast(io[2 * i], self.real), ti.cast(io[2 * i + 1], self.real)])
                if which == NodeField.POSITION:
                    self.node_x[k] = v
                elif which == NodeField.VELOCITY:
                    self.node_v[k] = v
                else:
                    self.node_f[k] = v

    @ti.func
    def get_nodes(self, b, which, io: ti.template()):
        """io = strip b's node field `which` (a NodeField code), laid out as in put_nodes."""
        N = self.node_count
        for i in range(N):
            k = b * N + i
            if which == NodeField.CIS:
                io[i] = ti.cast(self.node_cis[k], ti.f64)
            elif which == NodeField.INV_MASS:
                io[i] = ti.cast(self.node_inv_mass[k], ti.f64)
            else:
                v = self.node_f[k]
                if which == NodeField.POSITION:
                    v = self.node_x[k]
                elif which == NodeField.VELOCITY:
                    v = self.node_v[k]
                io[2 * i] = ti.cast(v[0], ti.f64)
                io[2 * i + 1] = ti.cast(v[1], ti.f64)

    def write_nodes(self, b: int, which: NodeField, a: np.ndarray) -> None:
        """Strip b's node field `which` = a, (N, which.width)."""
        self.evaluate_kernel(b, np.ascontiguousarray(a, dtype=np.float64).reshape(-1),
                             transfer_mode(put=which))

    def read_nodes(self, b: int, which: NodeField, a: np.ndarray) -> None:
        """a, (N, which.width) C-contiguous float64 = strip b's node field `which`."""
        self.evaluate_kernel(b, a.reshape(-1), transfer_mode(get=which))

    def strip(self, b: int) -> StripAccess:
        """Strip b (0 is the Engine itself)."""
        return self if b == 0 else StripView(self, b)

    # ---- control ---------------------------------------------------------------------
    def set_material(self, material: MaterialParams) -> None:
        if (material.viscosity > 0.0) != self.viscous:
            raise ValueError("switching Kelvin-Voigt viscosity on or off needs a new Engine")
        self.material = material
        self._write_controls()

    def set_mass_damping(self, gamma: float) -> None:
        """The mass-proportional damping rate gamma [1/s] (f_damp = -gamma m v)."""
        self.damping_rate = float(gamma)
        self._write_controls()

    def _write_controls(self) -> None:
        """Every 0-D control field in one launch of the evaluate kernel: a field's first write
        from Python compiles an accessor kernel of its own, in every process."""
        m = self.material
        values = np.array([m.shear_modulus, m.bulk_modulus, m.gent_jm, m.coupling, m.viscosity,
                           np.cos(m.director_rad), np.sin(m.director_rad), self.damping_rate],
                          dtype=np.float64)
        self.evaluate_kernel(0, values, transfer_mode(Transfer.CONTROLS))

    @ti.func
    def put_controls(self, io: ti.template()):
        """The control fields from io, in _write_controls' order."""
        self.mu[None] = ti.cast(io[0], self.real)
        self.bulk[None] = ti.cast(io[1], self.real)
        self.jm[None] = ti.cast(io[2], self.real)
        self.coupling[None] = ti.cast(io[3], self.real)
        self.eta[None] = ti.cast(io[4], self.real)
        self.director[None] = ti.Vector([ti.cast(io[5], self.real), ti.cast(io[6], self.real)])
        self.mass_damping[None] = ti.cast(io[7], self.real)

    # ---- element assembly -----------------------------------------------------------
    # The element's vectors are 9-vectors over its nodes (x components, y components), and its
    # products are written with them: a matrix product is a Taichi function whose unrolled
    # body the Python front end translates anew at every use (in every process), elementwise
    # 9-vector arithmetic is one expression (benchmarks/kernel_costs.py --ast).
    @ti.func
    def dot9(self, u, v):
        """u . v of two 9-vectors, summed in index order (Taichi's .sum() is a function whose
        unrolled body costs the front end three times as much)."""
        s = u[0] * v[0]
        for a in ti.static(range(1, 9)):
            s += u[a] * v[a]
        return s

    @ti.func
    def element_gather(self, e, field: ti.template()):
        """The x and the y components of a vector field at element e's nine nodes."""
        xs = ti.Vector.zero(self.real, 9)
        ys = ti.Vector.zero(self.real, 9)
        for a in ti.static(range(9)):
            p = field[self.elem_nodes[e, a]]
            xs[a] = p[0]
            ys[a] = p[1]
        return xs, ys

    @ti.func
    def deformed_area(self, xs, ys):
        """Area of the deformed element = int J dA (exact: J is bicubic, 3x3 Gauss is exact to
        degree 5), from its boundary: each edge is a quadratic curve and Simpson's rule on
        x y' - y x' (a cubic) is exact, giving (1/6) sum_edges [4 s x m + 4 m x e - s x e].
        Positions are taken relative to the centre node so float32 keeps its digits."""
        u = xs - xs[4]
        w = ys - ys[4]
        area = 0.0
        for k in ti.static(range(4)):
            s, m, t = Q9_EDGES[k]
            area += (4.0 * (u[s] * w[m] - w[s] * u[m]) + 4.0 * (u[m] * w[t] - w[m] * u[t])
                     - (u[s] * w[t] - w[s] * u[t]))
        return area / 6.0

    @ti.func
    def element_forces(self, e, assembly: ti.template()):
        """Add element e's forces -dU/dx where `assembly` (an Assembly) says; return its
        elastic, nematic energies and viscous power.  SERIAL is a plain read-add-write for
        serialised loops (a float64 atomic add is a compare-and-swap loop on a CPU).  The
        quadrature loops stay runtime loops: unrolled they run faster but multiply the work of
        Taichi's Python front end, paid per Engine and process (the offline cache does not skip
        it; benchmarks/kernel_costs.py --ast counts it)."""
        b = e // self.elem_count  # the strip
        xs, ys = self.element_gather(e, self.node_x)
        cis = ti.Vector.zero(self.real, 9)
        for a in ti.static(range(9)):
            cis[a] = self.node_cis[self.elem_nodes[e, a]]
        area = self.elem_area[None]
        Jbar = self.deformed_area(xs, ys) / area
        w_el, p_bulk = bulk_energy_pressure(Jbar, area, self.bulk[None], self.status, b)
        fx = ti.Vector.zero(self.real, 9)
        fy = ti.Vector.zero(self.real, 9)
        w_nem = 0.0
        w_visc = 0.0
        vxs = ti.Vector.zero(self.real, 9)
        vys = ti.Vector.zero(self.real, 9)
        if ti.static(self.viscous):
            vxs, vys = self.element_gather(e, self.node_v)
        for g in range(9):
            gx, gy = self.qp_grad_x[g], self.qp_grad_y[g]
            F = ti.Matrix([[self.dot9(xs, gx), self.dot9(xs, gy)], [self.dot9(ys, gx), self.dot9(ys, gy)]])
            c = self.dot9(self.qp_shape[g], cis)
            # read at each point: hoisted out of the loop, they change the parallel step's last
            # bits (fast math)
            mu, jm, coupling, director = self.mu[None], self.jm[None], self.coupling[None], self.director[None]
            W_gent, W_nem, P, J, Finv_T = gent_nematic(F, c, director, mu, jm, coupling, self.status, b)
            P += bulk_stress(p_bulk, J, Finv_T)
            if ti.static(self.viscous):
                Fdot = ti.Matrix([[self.dot9(vxs, gx), self.dot9(vxs, gy)],
                                  [self.dot9(vys, gx), self.dot9(vys, gy)]])
                Pv = kelvin_voigt_stress(Fdot, Finv_T, J, self.eta[None])
                P += Pv
                w_visc += self.qp_weight[g] * (Pv * Fdot).sum()
            wg = self.qp_weight[g]
            fx -= wg * (P[0, 0] * gx + P[0, 1] * gy)
            fy -= wg * (P[1, 0] * gx + P[1, 1] * gy)
            w_el += wg * W_gent
            w_nem += wg * W_nem
        gather, atomic = ti.static(assembly == Assembly.GATHER, assembly == Assembly.ATOMIC)
        for a in ti.static(range(9)):
            n = self.elem_nodes[e, a]
            fa = ti.Vector([fx[a], fy[a]])
            if ti.static(gather):  # the parallel step gathers them
                self.elem_f[e * 9 + a] = fa
            elif ti.static(atomic):
                self.node_f[n] += fa
            else:
                self.node_f[n] = self.node_f[n] + fa
        return w_el, w_nem, w_visc

    # ---- kernels ---------------------------------------------------------------------
    # Per-strip kernels take the strip b; node i of it is entry b N + i.
    @ti.func
    def force_pass(self, b, on):
        """node_f = -dU/dx and the energies of strip b when on = 1; on = 0 (a runtime value)
        makes every loop empty: a switch that keeps the loops outermost, so parallel."""
        N, E = self.node_count * on, self.elem_count * on
        for i in range(b * N, b * N + N):
            self.node_f[i] = ti.Vector([0.0, 0.0])
        if ti.static(self.deterministic):  # inside one serial task: sum in locals, in order
            elastic = 0.0
            nematic = 0.0
            for e in range(b * E, b * E + E):
                w_el, w_nem, w_visc = self.element_forces(e, Assembly.SERIAL)
                elastic += w_el
                nematic += w_nem
            if on:
                self.energy_elastic[b] = elastic
                self.energy_nematic[b] = nematic
        else:
            if on:
                self.energy_elastic[b] = 0.0
                self.energy_nematic[b] = 0.0
            for e in range(b * E, b * E + E):
                w_el, w_nem, w_visc = self.element_forces(e, Assembly.ATOMIC)
                self.energy_elastic[b] += w_el
                self.energy_nematic[b] += w_nem

    @ti.func
    def forces_in_order(self, b, on):
        if ti.static(self.deterministic):
            # one serial block: a fixed sum order, and no task dispatch per loop (each
            # top-level loop or statement is a task of its own, dispatched apart)
            ti.loop_config(serialize=True)
            for _ in range(1):
                self.force_pass(b, on)
        else:
            self.force_pass(b, on)

    @ti.kernel
    def evaluate_kernel(self, b: ti.i32, io: ti.types.ndarray(dtype=ti.f64, ndim=1), mode: ti.i32):
        """Every host transfer and force pass of strip b, in one kernel and one array: what the
        launch does is the mode word (fe/transfer.py: `transfer_mode`, the layout of io)."""
        N = self.node_count
        put = (mode >> PUT_SHIFT) & FIELD_BITS
        get = (mode >> GET_SHIFT) & FIELD_BITS
        ti.loop_config(serialize=True)
        for _ in range(1):
            if mode & Transfer.CONTROLS:
                self.put_controls(io)
            if mode & Transfer.PUT:
                self.put_nodes(b, put, io)
                if mode & Transfer.REST:
                    for i in range(N):
                        self.node_v[b * N + i] = ti.Vector([0.0, 0.0])
        self.forces_in_order(b, 1 if mode & Transfer.FORCES else 0)
        ti.loop_config(serialize=True)
        for _ in range(1):
            if mode & Transfer.FORCES:
                io[2 * N] = ti.cast(self.energy_elastic[b], ti.f64)
                io[2 * N + 1] = ti.cast(self.energy_nematic[b], ti.f64)
                io[2 * N + 2] = ti.cast(self.status[b], ti.f64)
                if mode & Transfer.REPORT:
                    self.fill_report(b)
                    for k in ti.static(range(len(REPORT_KEYS))):
                        io[2 * N + 3 + k] = ti.cast(self.report[b, k], ti.f64)
                elif mode & Transfer.TAKE_FLAGS:
                    self.status[b] = 0
            if mode & Transfer.GET:
                self.get_nodes(b, get, io)

    def evaluate_strip(self, b: int, x: np.ndarray | None = None, rest: bool = False,
                       report: bool = False, take_flags: bool = False,
                       forces: bool = False) -> tuple[np.ndarray, np.ndarray]:
        """The force pass on strip b (x: positions to place first, or None): (its forces
        (N, 2) [N/m] if `forces` (else empty), out = [elastic, nematic, status, report...])."""
        mode = force_pass_mode(rest, report, take_flags, x is not None, forces)
        n2 = 2 * self.node_count
        io = np.empty(n2 + OUT_SIZE)
        if x is not None:
            io[:n2] = np.asarray(x, dtype=np.float64).reshape(-1)
        self.evaluate_kernel(b, io, mode)
        return io[:n2].reshape(-1, 2) if forces else io[:0], io[n2:]

    def compute_strip_forces(self, b: int) -> None:
        """Fill strip b's node_f with -dU/dx and its elastic/nematic energies."""
        self.evaluate_strip(b)

    def finish_chunk(self, b: int) -> dict:
        """Forces and energies at the current state (what advance left, recomputed in the same
        order), then the report, keyed by REPORT_KEYS (status an int; the flags cleared)."""
        out = self.evaluate_strip(b, report=True)[1]
        report = dict(zip(REPORT_KEYS, (float(v) for v in out[3:])))
        report["status"] = int(round(report["status"]))
        return report

    @ti.func
    def kick_drift(self, i, dt):
        v = self.node_v[i] + 0.5 * dt * self.node_inv_mass[i] * self.node_f[i]
        self.node_v[i] = v
        self.node_x[i] += dt * v
        self.node_f[i] = ti.Vector([0.0, 0.0])

    @ti.func
    def kick_damp(self, i, dt, decay):
        """Second half kick, then mass-proportional damping integrated exactly; returns the
        kinetic energy the damping removed (dissipated)."""
        v = self.node_v[i] + 0.5 * dt * self.node_inv_mass[i] * self.node_f[i]
        self.node_v[i] = v * decay
        return 0.5 * self.node_mass[i] * v.norm_sqr() * (1.0 - decay * decay)

    @ti.func
    def flag_if_nonfinite(self, i, b):
        s = self.node_x[i].sum() + self.node_v[i].sum()
        if not (ti.abs(s) <= 1e30):  # also true for NaN; `s == s` folds away under fast math
            ti.atomic_or(self.status[b], STATUS_NONFINITE)

    @ti.func
    def fill_report(self, b):
        """Kinetic energy, the finite check, the largest free-node force, the mid-span node and
        the shortest spacing into `report` (after force_pass: the energies are current)."""
        N = self.node_count
        base = b * N
        kinetic = 0.0
        fmax = 0.0
        for i in range(base, base + N):
            v = self.node_v[i]
            kinetic += 0.5 * self.node_mass[i] * v.norm_sqr()
            self.flag_if_nonfinite(i, b)
            if self.node_inv_mass[i] > 0.0:
                fmax = ti.max(fmax, self.node_f[i].norm())
        smin = 1e30
        for k in range(self.pair_count):
            d = self.node_x[base + self.spacing_pairs[k, 1]] - self.node_x[base + self.spacing_pairs[k, 0]]
            smin = ti.min(smin, d.norm())
        self.energy_kinetic[b] = kinetic
        self.report[b, ti.static(REPORT_SLOT["energy_elastic"])] = self.energy_elastic[b]
        self.report[b, ti.static(REPORT_SLOT["energy_nematic"])] = self.energy_nematic[b]
        self.report[b, ti.static(REPORT_SLOT["energy_kinetic"])] = kinetic
        self.report[b, ti.static(REPORT_SLOT["energy_dissipated"])] = self.energy_dissipated[b]
        self.report[b, ti.static(REPORT_SLOT["max_free_force"])] = fmax
        self.report[b, ti.static(REPORT_SLOT["mid_x"])] = self.node_x[base + self.midspan][0]
        self.report[b, ti.static(REPORT_SLOT["mid_y"])] = self.node_x[base + self.midspan][1]
        self.report[b, ti.static(REPORT_SLOT["min_spacing"])] = smin
        self.report[b, ti.static(REPORT_SLOT["status"])] = ti.cast(self.status[b], self.real)
        self.status[b] = 0

    @ti.kernel
    def advance_serial(self):
        """strip_steps[b] leapfrog steps of strip_dt[b] for every strip b, in one launch with
        the loops serialised (fastest on one CPU core).  No energies: summing them would add
        to every step; chunk_report computes them once."""
        N, E = self.node_count, self.elem_count
        ti.loop_config(serialize=True)
        for _ in range(1):  # one serial block (one task)
            for b in range(self.strips):
                dt = self.strip_dt[b]
                decay = ti.exp(-self.mass_damping[None] * dt)
                dissipated = 0.0
                for step in range(self.strip_steps[b]):
                    for i in range(b * N, b * N + N):
                        self.kick_drift(i, dt)
                    for e in range(b * E, b * E + E):
                        w_el, w_nem, w_visc = self.element_forces(e, Assembly.SERIAL)
                        if ti.static(self.viscous):
                            dissipated += dt * w_visc
                    for i in range(b * N, b * N + N):
                        dissipated += self.kick_damp(i, dt, decay)
                self.energy_dissipated[b] += dissipated

    @ti.kernel
    def keep_good(self, b: ti.i32):
        """Keep strip b's current state (good_*): `rewind` returns to it after a blow-up."""
        N = self.node_count
        ti.loop_config(serialize=True)
        for _ in range(1):
            for i in range(b * N, b * N + N):
                self.good_x[i] = self.node_x[i]
                self.good_v[i] = self.node_v[i]
                self.good_cis[i] = self.node_cis[i]

    @ti.kernel
    def restore_good(self, b: ti.i32):
        N = self.node_count
        for i in range(b * N, b * N + N):
            self.node_x[i] = self.good_x[i]
            self.node_v[i] = self.good_v[i]
            self.node_cis[i] = self.good_cis[i]

    @ti.kernel
    def step_parallel(self, step: ti.i32):
        """Step `step` of the strips with strip_steps[b] > step, all in one launch: three
        parallel loops over every strip's nodes and elements, forces gathered (no atomics).
        This is the path that fills a GPU: a batch puts S times the work in each loop."""
        N, E = self.node_count, self.elem_count
        for i in range(self.strips * N):
            b = i // N
            if step < self.strip_steps[b]:
                self.kick_drift(i, self.strip_dt[b])
        for e in range(self.strips * E):
            b = e // E
            if step < self.strip_steps[b]:
                w_el, w_nem, w_visc = self.element_forces(e, Assembly.GATHER)
                if ti.static(self.viscous):
                    self.energy_dissipated[b] += self.strip_dt[b] * w_visc
        for i in range(self.strips * N):
            b = i // N
            if step < self.strip_steps[b]:
                dt = self.strip_dt[b]
                f = ti.Vector([0.0, 0.0])
                for k in range(self.node_slot_start[i], self.node_slot_start[i + 1]):
                    f += self.elem_f[self.node_slot[k]]
                self.node_f[i] = f
                self.energy_dissipated[b] += self.kick_damp(i, dt, self.strip_decay[b])

    @ti.kernel
    def check_finite(self, b: ti.i32):
        N = self.node_count
        for i in range(b * N, b * N + N):
            self.flag_if_nonfinite(i, b)

    # ---- Python-side driver helpers ----------------------------------------------------
    def advance_strips(self, work: dict, serial=None) -> None:
        """Advance each strip b in `work` {b: (nsteps, dt)} by its steps, all in the same
        launches; strips not in `work` stay.  Requires node_f to hold the forces of the
        current positions."""
        if serial is None:
            serial = backend.current_arch() == "cpu"
        most = 0
        for b in range(self.strips):
            n, dt = work.get(b, (0, 0.0))
            self.strip_steps[b] = int(n)
            self.strip_dt[b] = float(dt)
            most = max(most, int(n))
        if serial:
            self.advance_serial()
        else:
            gamma = self.damping_rate
            for b, (n, dt) in work.items():  # once per advance, not per node and step
                self.strip_decay[b] = math.exp(-gamma * float(dt))
            for step in range(most):
                self.step_parallel(step)
