"""Light: column-wise attenuation through the deformed mesh, and the isomerization ODE.

Attenuation (SPEC section 3, Corbett-Warner with non-absorbing cis isomers).  Light travels
upward (+y).  Along a vertical ray  dI/ds = -I n_t / d,  d the penetration depth of all-trans
material, n_t the trans fraction.

Geometry.  Each Q9 element is cut into 8 linear sub-triangles through its 9 nodes (2 x 2
sub-quads, each split along one diagonal), and n_t (like any nodal field) is interpolated
linearly inside each sub-triangle.  The lab frame is cut into vertical columns of width w
(default: half an element's width along the strip, about one node spacing; scene key
light.column_width_um overrides it).  Sub-triangles are binned into every column their
x-extent overlaps (count, prefix sum, fill, sort within each bin: cost proportional to the
number of elements, no columns x elements loop, and sums in a fixed order, so a run is
bit-reproducible).

Each node reads the ray through its own x (its column's bin holds every sub-triangle that ray
can meet): it sums every crossing of that ray below it, bottom to top, so a strip that overhangs
itself attenuates twice.  Reading the ray through the node itself (not the column centre
line) keeps a tilted strip's lit face exact: with a centre-line ray a node half a column away
from the centre would sit at the wrong depth by (w/2) tan(slope), about one penetration depth at
65 degrees.  The column width therefore sets only the bin sizes (speed), not the accuracy.
A ray that runs exactly along a vertical triangle edge (every grid line of a flat strip) is
taken once, from the triangles to its right (half-open rule); a node on the strip's right end
has no triangle to its right, so the left-hand limit is computed too and the larger optical depth
kept.

Two ways to get the intensity at the nodes from a configuration:
  `compute_beer`   given n_t at the nodes, exp(-int n_t ds / d) with n_t linear in each
                   sub-triangle (exact integral).  The time-resolved path
                   (sim/drivers.py, LightDriver).
  `compute_steady` the exact steady Corbett-Warner march: n_t = 1 / (1 + I/I_s) is taken from
                   the local intensity, not from the nodes, and each crossing segment is
                   integrated in closed form,  ln I + I/I_s  drops by ds / d  (all-trans
                   material that may not isomerize: Beer's law; a segment that straddles the
                   material-mask edge uses its mean activity g, see
                   `rays.steady_segment`).  Along a ray through material of one kind the result
                   depends only on the total path length below the node, so no sorting is
                   needed; a ray through both kinds is marched in height order.  The quasi-static steady solver
                   (sim/steady.py, solve_steady).

Isomerization (eq. 3):  dn_t/dt = -Gamma I n_t + (1 - n_t)/tau,  I_s = 1 / (Gamma tau).
For a step of constant I it is solved exactly,
    n_t(t + dt) = n_inf + (n_t - n_inf) exp(-(1 + I/I_s) dt / tau),  n_inf = 1 / (1 + I/I_s),
unconditionally stable, and n_t stays in [0, 1] for any dt and I.  Nodes that the material
mask excludes have Gamma = 0 (they relax towards trans and absorb as trans).  The engine's
coupling reads node_cis = 1 - n_t, so the fields here operate on node_cis directly.
"""

import math

import numpy as np
import taichi as ti

from lcetaichi import backend
from lcetaichi.fe.mesh import sub_triangles
from lcetaichi.light import masks
from lcetaichi.light.rays import ray_hits, segment_below, steady_segment
from lcetaichi.errors import RunError

FAR = masks.FAR


@ti.func
def smooth_step(s):
    """masks.smooth_step: 0 below -1, 1 above 1, (1 + s)^2 / 2 and 1 - (1 - s)^2 / 2 between."""
    t = ti.min(1.0, ti.max(-1.0, s))
    return 0.5 * (1.0 + t) * (1.0 + t) if t < 0.0 else 1.0 - 0.5 * (1.0 - t) * (1.0 - t)
# Interval slots for lab and material masks (a scene's intervals list is shorter than this).
MAX_INTERVALS = 64
# What a launch of LightModel.transfer_kernel moves (bits of its mode); io's layout is theirs:
# LOAD: the sub-triangles, X_ref, the mask edge width; LAB: lab intervals and their count,
# then (MATERIAL) the material's and the node activity; DARK: node_intensity = 0; PUT_WORK:
# x_work, node_cis_work; GET: io = node_intensity, node_cis_work.  UNSTEADY: residual = FAR.
LIGHT_LOAD, LIGHT_LAB, LIGHT_MATERIAL, LIGHT_DARK, LIGHT_PUT_WORK, LIGHT_GET, LIGHT_UNSTEADY = (
    1, 2, 4, 8, 16, 32, 64)


def default_column_width(mesh) -> float:
    """Half the smallest element width along the strip (about one node spacing)."""
    return 0.5 * mesh.elem_size[0]


@ti.data_oriented
class LightModel:
    """Fields and kernels of the light for one mesh (positions and cis come in as fields).

    Fields:
      tri_nodes      (8E, 3) i32, sub-triangle node indices
      node_intensity (N,) real, intensity reaching each node [W/m^2]
      node_active    (N,) real, 1 where the material may isomerize (material mask), else 0
      node_cis_work  (N,) real, steady cis fraction from `compute_steady`
      x_work         (N,) vec2 real, scratch positions [m] (straightened strip, tests)
      lab_iv, mat_iv (MAX_INTERVALS,) vec2 real, lit lab / isomerizable reference intervals [m]
      col_count, col_start, col_cursor (C,) i32, column bins;  bin_tri (B,) i32
    """

    def __init__(self, mesh, column_width: float | None = None, edge_width: float = 0.0):
        real = backend.real()
        self.real = real
        self.mesh = mesh
        self.eps = 1e-13 if backend.real() == ti.f64 else 2e-6
        tri = sub_triangles(mesh.elem_nodes)
        self.tri_count = int(tri.shape[0])
        self.node_count = int(mesh.node_count)
        self.column_width = float(column_width) if column_width else default_column_width(mesh)
        if not self.column_width > 0.0:
            raise ValueError(f"column width must be positive, got {self.column_width}")
        N = self.node_count
        self.tri_nodes = ti.field(ti.i32, shape=(self.tri_count, 3))
        self.node_intensity = ti.field(real, shape=N)
        self.node_active = ti.field(real, shape=N)
        self.node_cis_work = ti.field(real, shape=N)
        self.x_work = ti.Vector.field(2, real, shape=N)
        self.X_ref = ti.Vector.field(2, real, shape=N)
        self.lab_iv = ti.Vector.field(2, real, shape=MAX_INTERVALS)
        self.lab_iv_count = ti.field(ti.i32, shape=())
        # lab masks' edges: lit fraction of a segment this wide about each node (0: sharp)
        self.edge_width = float(edge_width)
        self.lab_edge = ti.field(real, shape=())
        self.mat_iv = ti.Vector.field(2, real, shape=MAX_INTERVALS)
        self.mat_iv_count = ti.field(ti.i32, shape=())
        self.extent = ti.field(real, shape=2)
        self.bin_total = ti.field(ti.i32, shape=())
        self.residual = ti.field(real, shape=())
        self.cis_max = ti.field(real, shape=())
        self.mixed_rays = ti.field(ti.i32, shape=())
        # the serial CPU pass (beer_serial): its outcome flag and the columns it needed
        self.serial = backend.current_arch() == "cpu"
        self.pass_flag = ti.field(ti.i32, shape=())
        self.pass_cols = ti.field(ti.i32, shape=())
        # bins: sized for three times the strip's length and twice the flat strip's fill;
        # grown (new fields, passed to the kernels as arguments) if a configuration needs more
        self._alloc_columns(int(math.ceil(3.0 * max(mesh.length, mesh.thickness) / self.column_width)) + 8)
        self._alloc_bins(4 * self.tri_count + 64)
        # every host transfer goes through transfer_kernel: a field's from_numpy / fill and a
        # 0-D field's first write from Python are kernels of their own, each compiled and
        # loaded in every process (benchmarks/kernel_costs.py lists the kernels of a run)
        load = np.concatenate([tri.reshape(-1), mesh.node_X.reshape(-1), [self.edge_width]])
        self.transfer_kernel(np.asarray(load, dtype=np.float64), LIGHT_LOAD)
        self._set_masks(None, None, LIGHT_LAB | LIGHT_MATERIAL)  # fresh fields: intensity 0
        self.x0 = 0.0
        self.ncols = 0

    # ---- allocation and masks --------------------------------------------------------
    def _alloc_columns(self, n: int) -> None:
        self.col_capacity = int(n)
        self.col_count = ti.field(ti.i32, shape=self.col_capacity)
        self.col_start = ti.field(ti.i32, shape=self.col_capacity)
        self.col_cursor = ti.field(ti.i32, shape=self.col_capacity)

    def _alloc_bins(self, n: int) -> None:
        self.bin_capacity = int(n)
        self.bin_tri = ti.field(ti.i32, shape=self.bin_capacity)

    @staticmethod
    def _intervals_array(intervals) -> np.ndarray:
        iv = np.array([(-FAR, FAR)] if intervals is None else intervals, dtype=np.float64).reshape(-1, 2)
        if len(iv) > MAX_INTERVALS:
            raise ValueError(f"at most {MAX_INTERVALS} mask intervals are supported, got {len(iv)}")
        out = np.zeros((MAX_INTERVALS, 2))
        out[:len(iv)] = iv
        return out, len(iv)

    def set_lab_intervals(self, intervals) -> None:
        """Lit lab-frame intervals [m] (None: the whole lab)."""
        self._set_masks(intervals, None, LIGHT_LAB)

    def set_material_intervals(self, intervals) -> None:
        """Reference-X intervals [m] where the material may isomerize (None: everywhere)."""
        self._set_masks(None, intervals, LIGHT_MATERIAL)

    def set_illumination(self, illumination: masks.Illumination, t: float) -> None:
        """Both masks at time t, in one launch; the light is not steady before its next update."""
        self._set_masks(illumination.lab_intervals(t), illumination.material_intervals(t),
                        LIGHT_LAB | LIGHT_MATERIAL | LIGHT_UNSTEADY)

    def _set_masks(self, lab, material, mode: int) -> None:
        lab_iv, n_lab = self._intervals_array(lab)
        mat_iv, n_mat = self._intervals_array(material)
        active = (masks.in_intervals(self.mesh.node_X[:, 0], material) if mode & LIGHT_MATERIAL
                  else np.zeros(self.node_count))
        self.transfer_kernel(np.concatenate([lab_iv.reshape(-1), [n_lab], mat_iv.reshape(-1), [n_mat],
                                             np.asarray(active, dtype=np.float64)]), mode)

    def clear_intensity(self) -> None:
        """node_intensity = 0 (a dark update)."""
        self.transfer_kernel(np.zeros(1), LIGHT_DARK)

    def put_work(self, positions, cis=None) -> None:
        """x_work (and node_cis_work) from numpy: positions (N, 2) [m], cis (N,) or a number."""
        N = self.node_count
        cis = np.zeros(N) if cis is None else np.broadcast_to(np.asarray(cis, dtype=np.float64), (N,))
        self.transfer_kernel(np.concatenate([np.asarray(positions, dtype=np.float64).reshape(-1), cis]),
                             LIGHT_PUT_WORK)

    def read(self) -> tuple[np.ndarray, np.ndarray]:
        """(node_intensity [W/m^2], node_cis_work) as numpy arrays."""
        io = np.empty(2 * self.node_count)
        self.transfer_kernel(io, LIGHT_GET)
        return io[:self.node_count], io[self.node_count:]

    @ti.kernel
    def transfer_kernel(self, io: ti.types.ndarray(dtype=ti.f64, ndim=1), mode: ti.i32):
        """Every host transfer of the light's fields, by the bits of mode (LIGHT_*; the layout
        of io is theirs, see there)."""
        N, T, M = ti.static(self.node_count, self.tri_count, MAX_INTERVALS)
        ti.loop_config(serialize=True)
        for _ in range(1):
            if mode & LIGHT_LOAD:
                for t in range(T):
                    for c in range(3):
                        self.tri_nodes[t, c] = ti.cast(io[3 * t + c], ti.i32)
                for i in range(N):
                    self.X_ref[i] = ti.Vector([ti.cast(io[3 * T + 2 * i], self.real),
                                               ti.cast(io[3 * T + 2 * i + 1], self.real)])
                self.lab_edge[None] = ti.cast(io[3 * T + 2 * N], self.real)
            if mode & LIGHT_LAB:
                for k in range(M):
                    self.lab_iv[k] = ti.Vector([ti.cast(io[2 * k], self.real), ti.cast(io[2 * k + 1], self.real)])
                self.lab_iv_count[None] = ti.cast(io[2 * M], ti.i32)
            if mode & LIGHT_MATERIAL:
                for k in range(M):
                    self.mat_iv[k] = ti.Vector([ti.cast(io[2 * M + 1 + 2 * k], self.real),
                                                ti.cast(io[2 * M + 2 + 2 * k], self.real)])
                self.mat_iv_count[None] = ti.cast(io[4 * M + 1], ti.i32)
                for i in range(N):
                    self.node_active[i] = ti.cast(io[4 * M + 2 + i], self.real)
            if mode & LIGHT_UNSTEADY:
                self.residual[None] = FAR
            if mode & LIGHT_DARK:
                for i in range(N):
                    self.node_intensity[i] = 0.0
            if mode & LIGHT_PUT_WORK:
                for i in range(N):
                    self.x_work[i] = ti.Vector([ti.cast(io[2 * i], self.real), ti.cast(io[2 * i + 1], self.real)])
                    self.node_cis_work[i] = ti.cast(io[2 * N + i], self.real)
            if mode & LIGHT_GET:
                for i in range(N):
                    io[i] = ti.cast(self.node_intensity[i], ti.f64)
                    io[N + i] = ti.cast(self.node_cis_work[i], ti.f64)

    # ---- binning ---------------------------------------------------------------------
    @ti.kernel
    def compute_extent(self, x: ti.template(), base: ti.i32):
        self.extent[0] = FAR
        self.extent[1] = -FAR
        for i in range(base, base + self.node_count):
            ti.atomic_min(self.extent[0], x[i][0])
            ti.atomic_max(self.extent[1], x[i][0])

    @ti.func
    def tri_column_range(self, x: ti.template(), t, x0, w, ncols, base):
        a = x[base + self.tri_nodes[t, 0]][0]
        b = x[base + self.tri_nodes[t, 1]][0]
        c = x[base + self.tri_nodes[t, 2]][0]
        lo = ti.min(a, ti.min(b, c))
        hi = ti.max(a, ti.max(b, c))
        k0 = ti.max(0, ti.cast(ti.floor((lo - x0) / w), ti.i32))
        k1 = ti.min(ncols - 1, ti.cast(ti.floor((hi - x0) / w), ti.i32))
        return k0, k1

    # Binning bodies, shared by the multi-kernel path (count_bins, prefix_bins, fill_bins: the
    # loops run in parallel) and by beer_serial (the same loops inside one serial task).
    @ti.func
    def count_into(self, x: ti.template(), col_count: ti.template(), x0, w, ncols, base):
        for k in range(ncols):
            col_count[k] = 0
        for t in range(self.tri_count):
            k0, k1 = self.tri_column_range(x, t, x0, w, ncols, base)
            for k in range(k0, k1 + 1):
                ti.atomic_add(col_count[k], 1)

    @ti.func
    def prefix_into(self, col_count: ti.template(), col_start: ti.template(),
                    col_cursor: ti.template(), ncols):
        """Exclusive prefix sum (must run serially); the total goes to bin_total."""
        total = 0
        for k in range(ncols):
            col_start[k] = total
            col_cursor[k] = total
            total += col_count[k]
        self.bin_total[None] = total

    @ti.func
    def fill_into(self, x: ti.template(), col_cursor: ti.template(), bin_tri: ti.template(),
                  x0, w, ncols, base):
        for t in range(self.tri_count):
            k0, k1 = self.tri_column_range(x, t, x0, w, ncols, base)
            for k in range(k0, k1 + 1):
                s = ti.atomic_add(col_cursor[k], 1)
                bin_tri[s] = t

    @ti.kernel
    def count_bins(self, x: ti.template(), col_count: ti.template(), x0: float, w: float, ncols: ti.i32,
                   base: ti.i32):
        self.count_into(x, col_count, x0, w, ncols, base)

    @ti.kernel
    def prefix_bins(self, col_count: ti.template(), col_start: ti.template(),
                    col_cursor: ti.template(), ncols: ti.i32):
        ti.loop_config(serialize=True)
        for _ in range(1):
            self.prefix_into(col_count, col_start, col_cursor, ncols)

    @ti.kernel
    def fill_bins(self, x: ti.template(), col_cursor: ti.template(), bin_tri: ti.template(),
                  x0: float, w: float, ncols: ti.i32, base: ti.i32):
        self.fill_into(x, col_cursor, bin_tri, x0, w, ncols, base)

    @ti.kernel
    def sort_bins(self, col_start: ti.template(), col_count: ti.template(), bin_tri: ti.template(),
                  ncols: ti.i32):
        """Sort each column's triangles by index (insertion sort; bins are short): the fill
        order depends on thread timing, and sums in a fixed order make runs bit-reproducible."""
        for k in range(ncols):
            s0 = col_start[k]
            for a in range(s0 + 1, s0 + col_count[k]):
                t = bin_tri[a]
                b = a - 1
                while b >= s0 and bin_tri[b] > t:
                    bin_tri[b + 1] = bin_tri[b]
                    b -= 1
                bin_tri[b + 1] = t

    def bin(self, x, base: int = 0) -> None:
        """Bin the sub-triangles of configuration `x` (a vec2 field; this mesh's node i is
        entry base + i) into lab columns."""
        w = self.column_width
        self.compute_extent(x, base)
        lo, hi = float(self.extent[0]), float(self.extent[1])
        if not (math.isfinite(lo) and math.isfinite(hi)):
            raise RunError("light: node positions are not finite")
        x0 = lo - 0.5 * w
        ncols = int(math.floor((hi - x0) / w)) + 2
        if ncols > self.col_capacity:
            self._alloc_columns(int(1.5 * ncols) + 8)
        self.count_bins(x, self.col_count, x0, w, ncols, base)
        self.prefix_bins(self.col_count, self.col_start, self.col_cursor, ncols)
        total = int(self.bin_total[None])
        if total > self.bin_capacity:
            self._alloc_bins(int(1.5 * total) + 64)
        self.fill_bins(x, self.col_cursor, self.bin_tri, x0, w, ncols, base)
        self.sort_bins(self.col_start, self.col_count, self.bin_tri, ncols)
        self.x0, self.ncols = x0, ncols

    # ---- geometry helpers --------------------------------------------------------------
    @ti.func
    def lit_at(self, xv):
        """1 where lab x lies in a lit interval, else 0; with an edge width w > 0, the lit fraction
        of [x - w/2, x + w/2]; w < 0, each edge a C1 ramp |w| wide (the rules of
        masks.in_intervals)."""
        f = 0.0
        w = self.lab_edge[None]
        for m in range(self.lab_iv_count[None]):
            iv = self.lab_iv[m]
            if w > 0.0:
                f += ti.max(ti.min(iv[1], xv + 0.5 * w) - ti.max(iv[0], xv - 0.5 * w), 0.0) / w
            elif w < 0.0:  # "smooth": the C1 step of width -w at each edge
                f += smooth_step((xv - iv[0]) / (-0.5 * w)) - smooth_step((xv - iv[1]) / (-0.5 * w))
            elif xv >= iv[0] and xv <= iv[1]:
                f = 1.0
        return ti.min(f, 1.0)

    @ti.func
    def node_column(self, xv, x0, w, ncols):
        return ti.min(ncols - 1, ti.max(0, ti.cast(ti.floor((xv - x0) / w), ti.i32)))

    # ---- Beer pass: given n_t at the nodes ---------------------------------------------
    @ti.func
    def node_beer(self, n, x: ti.template(), cis: ti.template(), col_start: ti.template(),
                  col_count: ti.template(), bin_tri: ti.template(), x0, w, ncols, I0, inv_d, base,
                  blend):
        """Node n's intensity (x and cis hold this mesh's node i at entry base + i); blend:
        the mean of it and the intensity node_intensity holds."""
        p = x[base + n]
        k = self.node_column(p[0], x0, w, ncols)
        tau_r = 0.0
        tau_l = 0.0
        for s in range(col_start[k], col_start[k] + col_count[k]):
            t = bin_tri[s]
            i0 = base + self.tri_nodes[t, 0]
            i1 = base + self.tri_nodes[t, 1]
            i2 = base + self.tri_nodes[t, 2]
            nt = ti.Vector([1.0 - cis[i0], 1.0 - cis[i1], 1.0 - cis[i2]])
            for side in ti.static(range(2)):
                c, y, W = ray_hits(x[i0], x[i1], x[i2], p[0], side)
                if c == 2:
                    length, vlo, vtop, ylo = segment_below(y, W @ nt, p[1])
                    if ti.static(side == 1):
                        tau_r += 0.5 * length * (vlo + vtop)
                    else:
                        tau_l += 0.5 * length * (vlo + vtop)
        I = I0 * self.lit_at(p[0]) * ti.exp(-ti.max(tau_r, tau_l) * inv_d)
        if blend:
            I = 0.5 * (self.node_intensity[n] + I)
        self.node_intensity[n] = I

    @ti.kernel
    def compute_intensity_beer(self, x: ti.template(), cis: ti.template(), col_start: ti.template(),
                    col_count: ti.template(), bin_tri: ti.template(), x0: float, w: float,
                    ncols: ti.i32, I0: float, inv_d: float, base: ti.i32, blend: ti.i32):
        for n in range(self.node_count):
            self.node_beer(n, x, cis, col_start, col_count, bin_tri, x0, w, ncols, I0, inv_d, base,
                           blend)

    @ti.kernel
    def beer_serial(self, x: ti.template(), cis: ti.template(), col_count: ti.template(),
                    col_start: ti.template(), col_cursor: ti.template(), bin_tri: ti.template(),
                    w: float, I0: float, inv_d: float, col_cap: ti.i32, bin_cap: ti.i32, base: ti.i32,
                    blend: ti.i32):
        """The whole Beer pass (extent, binning, rays) as one serial task, for a CPU: the
        multi-kernel path pays a launch and a task dispatch per loop, which at draft meshes
        costs more than the pass.  Triangles enter their bins in index order, so the sums run
        in the same order as the sorted bins of `bin`.  pass_flag: 0 done, 1 columns or 2 bins
        over capacity (needed: pass_cols, bin_total), 3 positions not finite."""
        ti.loop_config(serialize=True)
        for _ in range(1):
            self.pass_flag[None] = 0
            lo = FAR
            hi = -FAR
            for i in range(base, base + self.node_count):
                lo = ti.min(lo, x[i][0])
                hi = ti.max(hi, x[i][0])
            if not (ti.abs(lo) < FAR and ti.abs(hi) < FAR):  # NaN-safe under fast math
                self.pass_flag[None] = 3
            else:
                x0 = lo - 0.5 * w
                ncols = ti.cast(ti.floor((hi - x0) / w), ti.i32) + 2
                self.pass_cols[None] = ncols
                if ncols > col_cap:
                    self.pass_flag[None] = 1
                else:
                    self.count_into(x, col_count, x0, w, ncols, base)
                    self.prefix_into(col_count, col_start, col_cursor, ncols)
                    if self.bin_total[None] > bin_cap:
                        self.pass_flag[None] = 2
                    else:
                        self.fill_into(x, col_cursor, bin_tri, x0, w, ncols, base)
                        for n in range(self.node_count):
                            self.node_beer(n, x, cis, col_start, col_count, bin_tri, x0, w, ncols,
                                           I0, inv_d, base, blend)

    def compute_beer(self, x, cis, intensity: float, depth: float, base: int = 0,
                     blend: bool = False) -> None:
        """node_intensity from configuration x (vec2 field) and cis fraction field cis (this
        mesh's node i at entry base + i of both); blend: the mean of that and the intensity
        node_intensity holds (a second-order update's mean of two passes)."""
        if self.serial:
            for _ in range(4):
                self.beer_serial(x, cis, self.col_count, self.col_start, self.col_cursor, self.bin_tri,
                                 self.column_width, float(intensity), 1.0 / float(depth),
                                 self.col_capacity, self.bin_capacity, base, int(blend))
                flag = int(self.pass_flag[None])
                if flag == 0:
                    return
                if flag == 3:
                    raise RunError("light: node positions are not finite")
                if flag == 1:
                    self._alloc_columns(int(1.5 * int(self.pass_cols[None])) + 8)
                else:
                    self._alloc_bins(int(1.5 * int(self.bin_total[None])) + 64)
            raise RunError("light: could not size the column bins")  # unreachable in practice
        self.bin(x, base)
        self.compute_intensity_beer(x, cis, self.col_start, self.col_count, self.bin_tri, self.x0,
                         self.column_width, self.ncols, float(intensity), 1.0 / float(depth), base,
                         int(blend))

    # ---- steady Corbett-Warner march -------------------------------------------------
    @ti.kernel
    def compute_intensity_steady(self, x: ti.template(), col_start: ti.template(), col_count: ti.template(),
                      bin_tri: ti.template(), x0: float, w: float, ncols: ti.i32, u0: float,
                      inv_d: float, I_s: float, base: ti.i32):
        self.mixed_rays[None] = 0
        for n in range(self.node_count):
            p = x[base + n]
            k = self.node_column(p[0], x0, w, ncols)
            # path lengths below the node: all-active, all-inactive, mixed; per side
            s_act = ti.Vector([0.0, 0.0])
            s_in = ti.Vector([0.0, 0.0])
            s_mix = ti.Vector([0.0, 0.0])
            for s in range(col_start[k], col_start[k] + col_count[k]):
                t = bin_tri[s]
                i0, i1, i2 = self.tri_nodes[t, 0], self.tri_nodes[t, 1], self.tri_nodes[t, 2]
                g3 = ti.Vector([self.node_active[i0], self.node_active[i1], self.node_active[i2]])
                for side in ti.static(range(2)):
                    c, y, W = ray_hits(x[base + i0], x[base + i1], x[base + i2], p[0], side)
                    if c == 2:
                        length, glo, gtop, ylo = segment_below(y, W @ g3, p[1])
                        if length > 0.0:
                            if glo >= 1.0 and gtop >= 1.0:
                                s_act[side] += length
                            elif glo <= 0.0 and gtop <= 0.0:
                                s_in[side] += length
                            else:
                                s_mix[side] += length
            # the side (right- or left-hand limit) with the longer path: see the module doc
            side = 1
            act, inact, mix = s_act[1], s_in[1], s_mix[1]
            if s_act[0] + s_in[0] + s_mix[0] > s_act[1] + s_in[1] + s_mix[1]:
                side = 0
                act, inact, mix = s_act[0], s_in[0], s_mix[0]
            u0n = u0 * self.lit_at(p[0])
            u = 0.0
            if u0n > 0.0:
                v0 = ti.log(u0n)
                v = v0
                if mix == 0.0 and (act == 0.0 or inact == 0.0):
                    if act > 0.0:
                        v = steady_segment(v0, 1.0, act * inv_d, self.eps)
                    else:
                        v = v0 - inact * inv_d
                else:
                    ti.atomic_add(self.mixed_rays[None], 1)
                    v = self.march_ordered(x, col_start, col_count, bin_tri, k, p, side, v0, inv_d, base)
                u = ti.exp(v)
            self.node_intensity[n] = u * I_s
            self.node_cis_work[n] = self.node_active[n] * u / (1.0 + u)

    @ti.func
    def march_ordered(self, x: ti.template(), col_start: ti.template(), col_count: ti.template(),
                      bin_tri: ti.template(), k, p, side, v0, inv_d, base):
        """Steady march through the crossings below node position p in height order (ties
        broken by triangle index), for rays through material of both kinds."""
        v = v0
        cur_y = -FAR
        cur_t = -1
        while True:
            best_y = FAR
            best_t = -1
            best_len = 0.0
            best_g = 0.0
            for s in range(col_start[k], col_start[k] + col_count[k]):
                t = bin_tri[s]
                i0, i1, i2 = self.tri_nodes[t, 0], self.tri_nodes[t, 1], self.tri_nodes[t, 2]
                g3 = ti.Vector([self.node_active[i0], self.node_active[i1], self.node_active[i2]])
                c = 0
                y = ti.Vector.zero(self.real, 2)
                W = ti.Matrix.zero(self.real, 2, 3)
                if side == 1:
                    c, y, W = ray_hits(x[base + i0], x[base + i1], x[base + i2], p[0], 1)
                else:
                    c, y, W = ray_hits(x[base + i0], x[base + i1], x[base + i2], p[0], 0)
                if c == 2:
                    length, glo, gtop, ylo = segment_below(y, W @ g3, p[1])
                    later = ylo > cur_y or (ylo == cur_y and t > cur_t)
                    first = ylo < best_y or (ylo == best_y and t < best_t)
                    if length > 0.0 and later and first:
                        best_y, best_t, best_len, best_g = ylo, t, length, 0.5 * (glo + gtop)
            if best_t < 0:
                break
            v = steady_segment(v, best_g, best_len * inv_d, self.eps)
            cur_y, cur_t = best_y, best_t
        return v

    def compute_steady(self, x, intensity: float, saturation: float, depth: float,
                       base: int = 0) -> None:
        """Exact steady intensities (node_intensity) and cis fractions (node_cis_work) of
        configuration x (this mesh's node i at entry base + i)."""
        self.bin(x, base)
        self.compute_intensity_steady(x, self.col_start, self.col_count, self.bin_tri, self.x0,
                           self.column_width, self.ncols, float(intensity) / float(saturation),
                           1.0 / float(depth), float(saturation), base)

    # ---- isomerization ---------------------------------------------------------------
    @ti.func
    def isomerization_body(self, cis: ti.template(), dt, to_steady, tau, inv_Is, base):
        self.residual[None] = 0.0
        self.cis_max[None] = 0.0
        for n in range(self.node_count):
            nt = 1.0 - cis[base + n]
            u = self.node_intensity[n] * inv_Is * self.node_active[n]  # Gamma I tau
            n_inf = 1.0 / (1.0 + u)
            decay = 0.0
            if to_steady == 0:
                decay = ti.exp(-(1.0 + u) * dt / tau)
            nn = ti.min(1.0, ti.max(0.0, n_inf + (nt - n_inf) * decay))
            cis[base + n] = 1.0 - nn
            # |dn_t/dt| tau, the steadiness measure
            ti.atomic_max(self.residual[None], ti.abs((1.0 - nn) - u * nn))
            ti.atomic_max(self.cis_max[None], 1.0 - nn)

    @ti.kernel
    def step_isomerization(self, cis: ti.template(), dt: float, to_steady: ti.i32, tau: float,
                         inv_Is: float, base: ti.i32):
        if ti.static(self.serial):  # one task on a CPU (see beer_serial)
            ti.loop_config(serialize=True)
            for _ in range(1):
                self.isomerization_body(cis, dt, to_steady, tau, inv_Is, base)
        else:
            self.isomerization_body(cis, dt, to_steady, tau, inv_Is, base)

    def compile_time_resolved(self, x, cis, base: int = 0) -> None:
        """Launch the time-resolved pass's kernels once (Beer, isomerization, dark fill), so
        that Taichi translates them now rather than at a lit stage's first step (about 0.7 s on
        2 cores: one call that no signal can cut short).  They write node_intensity and cis:
        the caller puts its cis back, and every update recomputes the intensity first."""
        self.compute_beer(x, cis, 0.0, 1.0, base)
        self.isomerize(cis, 0.0, 1.0, 1.0, base)
        self.clear_intensity()

    def isomerize(self, cis, dt: float | None, tau: float, saturation: float, base: int = 0) -> None:
        """Advance the cis field (this mesh's node i at entry base + i) by dt physical seconds
        at the current node_intensity (dt = None: jump to the steady state of that intensity)."""
        self.step_isomerization(cis, 0.0 if dt is None else float(dt), 1 if dt is None else 0,
                              float(tau), 1.0 / float(saturation), base)

    # ---- normal incidence ------------------------------------------------------------
    @ti.kernel
    def compute_straightened(self, x: ti.template(), out: ti.template(), gx: ti.i32, gy: ti.i32,
                             base: ti.i32):
        for i in range(gx):
            out[i] = ti.Vector([self.X_ref[i][0], 0.0])
            for j in range(1, gy):
                a = i + gx * j
                out[a] = out[a - gx] + ti.Vector([0.0, (x[base + a] - x[base + a - gx]).norm()])

    def straighten(self, x, base: int = 0) -> None:
        """x_work = the strip unbent: each grid column stood upright at its reference X with
        its current node-to-node lengths (light at normal incidence through the current
        thickness)."""
        gx, gy = self.mesh.grid_shape
        self.compute_straightened(x, self.x_work, gx, gy, base)

    # ---- a beam at an angle -----------------------------------------------------------
    @ti.kernel
    def beam_frame_kernel(self, x: ti.template(), cis: ti.template(), base: ti.i32, c: float,
                          s: float):
        for i in range(self.node_count):
            p = x[base + i]
            self.x_work[i] = ti.Vector([c * p[0] - s * p[1], s * p[0] + c * p[1]])
            self.node_cis_work[i] = cis[base + i]

    def to_beam_frame(self, x, cis, angle: float, base: int = 0) -> None:
        """x_work, node_cis_work = x, cis (node i at base + i) in the frame of a beam tilted by
        `angle` towards +x (masks.beam_frame): the march up y' is the beam, masks lie along x'."""
        self.beam_frame_kernel(x, cis, base, math.cos(angle), math.sin(angle))

    # ---- numpy conveniences (tests, tools) ---------------------------------------------
    def beer_at(self, positions, cis, intensity: float, depth: float) -> np.ndarray:
        """Node intensities [W/m^2] for numpy positions (N, 2) and cis (N,)."""
        self.put_work(positions, cis)
        self.compute_beer(self.x_work, self.node_cis_work, intensity, depth)
        return self.read()[0]

    def steady_at(self, positions, intensity: float, saturation: float, depth: float):
        """(node intensities [W/m^2], steady cis fractions) for numpy positions (N, 2)."""
        self.put_work(positions)
        self.compute_steady(self.x_work, intensity, saturation, depth)
        return self.read()
