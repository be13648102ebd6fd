"""A scene made runnable: the strip's mesh and engine, the clocks and the initial state.

Clocks.  Stage durations and reported times are physical seconds of the isomerization clock.
The mechanics runs on a compressed clock: the cis lifetime tau (physical) is simulated as
R / omega_1 mechanical seconds (R = light.time_scale), so one physical second is
`mech_per_second = R / (omega_1 tau)` simulated seconds.  This keeps isomerization slow against
mechanical relaxation (quasi-static) without wasting steps (SPEC section 3).

The Taichi backend is the caller's: start it (`backend.ensure(arch, scene.mesh.float_bits)`)
before building a Simulation; a Simulation never restarts it (a restart destroys every field).
"""

from __future__ import annotations

import warnings

import numpy as np
import taichi as ti

from lcetaichi import backend
from lcetaichi.errors import RunError
from lcetaichi.fe.engine import Engine
from lcetaichi.fe.material import MaterialParams, first_bending_frequency
from lcetaichi.fe.mesh import build_strip_mesh, held_nodes
from lcetaichi.fe.shapes import buckled_positions
from lcetaichi.fe.stability import stable_time_step
from lcetaichi.fe.report import STATUS_INVERTED, STATUS_LOCKUP, STATUS_NONFINITE
from lcetaichi.sim.solver import clock_of

# The stability limit is measured again every this many radians of the first mode (it moves as
# the strip deforms; see also stages.RESTEP_SHRINK).
RESTEP_RADIANS = 25.0
# Chunks are at least this many steps (short strips' record interval is a handful of steps,
# and per-chunk work would dominate).
MIN_RECORD_STEPS = 32


def strip_model(scene):
    """(mesh, material) of a scene's strip: what its Engine is built from."""
    st, mat = scene.strip, scene.material
    mesh = build_strip_mesh(st.length, st.thickness, scene.mesh.rows, aspect=scene.mesh.aspect)
    material = MaterialParams(
        shear_modulus=mat.shear_modulus, bulk_modulus=mat.bulk_modulus * scene.dynamics.bulk_scaling,
        gent_jm=mat.gent_jm,
        coupling=mat.coupling, density=mat.density, viscosity=mat.viscosity,
        director_rad=np.deg2rad(st.director_deg))
    return mesh, material


def check_backend(float_bits: int, arch: str | None = None) -> None:
    """Raise RunError unless Taichi runs (on `arch`, if given) with this precision."""
    current = backend.current_arch()
    wanted = ti.f64 if float_bits == 64 else ti.f32
    if current is None or backend.real() != wanted or (arch is not None and arch != current):
        running = ("not started" if current is None
                   else f"{current}, float{64 if backend.real() == ti.f64 else 32}")
        needs = f"float{float_bits}" + (f" on {arch}" if arch is not None else "")
        raise RunError(f"the Taichi backend is {running} but the scene needs {needs}: call "
                       f"lcetaichi.backend.ensure({arch or 'cpu'!r}, {float_bits}) before building "
                       f"the Simulation (ensure may restart Taichi, destroying every field)")


class Simulation:
    """A scene made runnable: mesh, engine, clocks and initial state.  `engine`: a strip of a
    batched Engine to run on (see `batch`); by default the Simulation builds its own.  `arch`:
    the backend the caller started (checked, never started here: see the module docstring)."""

    def __init__(self, scene, arch: str | None = None, engine=None):
        self.scene = scene
        check_backend(scene.mesh.float_bits, arch)
        st, mat = scene.strip, scene.material
        self.mesh, self.material = strip_model(scene)
        if engine is None:
            engine = Engine(self.mesh, self.material, mass_scaling=scene.dynamics.mass_scaling)
        self.engine = engine
        self.omega1 = first_bending_frequency(st.length, st.thickness, self.material,
                                              scene.dynamics.mass_scaling)
        self.engine.set_mass_damping(2.0 * scene.dynamics.mass_damping_ratio * self.omega1)
        # a solver on the physical clock (R = omega_1 tau): no scaling at all
        clock = clock_of(scene.dynamics)
        self.mech_per_second = (1.0 if clock.physical else
                                scene.light.time_scale / (self.omega1 * scene.light.cis_lifetime))
        self.time_mech = 0.0
        self.steps = 0
        self.chunks = 0
        self.dt_scale = 1.0  # halved after each blow-up that a smaller step fixes
        self.top_mode = None  # the fastest mode at the last stability measurement
        self.stress_scale = mat.shear_modulus * self.mesh.node_spacing
        self._lay_initial_state()
        self.warnings = []
        if not clock.explicit_steps:
            self._no_explicit_clock()
        else:
            self.update_time_step()
        if scene.mesh.dt_factor > 1.0 and self.stability["dt_limit"] is not None:
            msg = (f"mesh.dt_factor = {scene.mesh.dt_factor:g} puts the time step above the "
                   f"stability limit ({self.stability['dt_limit']:.3g} s); the run will likely "
                   f"blow up: use mesh.dt_factor <= 1")
            self.warnings.append(msg)
            warnings.warn(msg, RuntimeWarning, stacklevel=2)

    def update_time_step(self) -> None:
        """Measure the stability limit at the current state and set dt from it.  Done at every
        stage start: a stage's cis field and the shape it leaves change the fastest frequency
        (a fully isomerized strip is 25 % shorter, so its elements are too)."""
        self.stability = stable_time_step(self.engine, start=self.top_mode)
        self.top_mode = self.stability.pop("top_mode")  # the next measurement's start
        self.dt = self.scene.mesh.dt_factor * self.dt_scale * self.stability["dt_limit"]
        # a chunk: one light pass, one trajectory sample, one steady check
        radians = self.scene.light.pass_interval_rad
        self.record_steps = max(MIN_RECORD_STEPS, int(round(radians / self.omega1 / self.dt)))
        self.restep_chunks = max(1, int(round(RESTEP_RADIANS / radians)))
        self.spacing_at_measure = self.min_spacing(self.engine.positions())

    def _no_explicit_clock(self) -> None:
        """A solver that takes no explicit step (quasi-static, implicit snaps): no stability limit
        to measure (a Lanczos iteration of force passes), dt undefined (NaN; the summary says
        null)."""
        self.stability = {"dt_limit": None}
        self.dt = float("nan")
        self.record_steps = self.restep_chunks = 1
        self.spacing_at_measure = self.min_spacing(self.engine.positions())

    def min_spacing(self, x: np.ndarray) -> float:
        """Shortest distance between grid-neighbour nodes: the fastest mode follows it."""
        gx, gy = self.mesh.grid_shape
        g = x.reshape(gy, gx, 2)
        along = np.hypot(*np.diff(g, axis=1).reshape(-1, 2).T).min()
        across = np.hypot(*np.diff(g, axis=0).reshape(-1, 2).T).min()
        return float(min(along, across))

    # ---- checkpoints -------------------------------------------------------------------
    def get_state(self) -> dict:
        """The clocks, step counts and time step as arrays (a checkpoint's): top_mode is the
        Lanczos start of the next time-step measurement (the same dt after a resume)."""
        return {"time_mech": np.array(self.time_mech), "steps": np.array(self.steps),
                "chunks": np.array(self.chunks), "dt_scale": np.array(self.dt_scale),
                "spacing_at_measure": np.array(self.spacing_at_measure), "dt": np.array(self.dt),
                "record_steps": np.array(self.record_steps),
                "top_mode": np.zeros(0) if self.top_mode is None else self.top_mode}

    def set_state(self, state: dict, stability: dict) -> None:
        """Back to get_state's state; `stability`: the last measurement's figures."""
        self.time_mech = float(state["time_mech"])
        self.steps = int(state["steps"])
        self.chunks = int(state["chunks"])
        self.dt_scale = float(state["dt_scale"])
        self.spacing_at_measure = float(state["spacing_at_measure"])
        self.dt = float(state["dt"])
        self.stability = stability
        self.record_steps = int(state["record_steps"])
        self.top_mode = state["top_mode"].copy() if state["top_mode"].size else None

    @property
    def time(self) -> float:
        """Physical time [s]."""
        return self.time_mech / self.mech_per_second

    def _lay_initial_state(self) -> None:
        st, mesh = self.scene.strip, self.mesh
        x = buckled_positions(mesh, st.boundary, st.prestrain, st.initial,
                              asymmetry=st.imperfection or 0.0,
                              poisson=self.material.lame_lambda / (self.material.lame_lambda
                                                                   + 2.0 * self.material.shear_modulus))
        self.engine.set_positions(x)
        nodes = np.concatenate(held_nodes(mesh, st.boundary))
        self.engine.set_prescribed(nodes, x[nodes])
        self.engine.compute_forces()

    # ---- observables ------------------------------------------------------------------
    def residual(self) -> float:
        """Largest force on a free node over mu * node spacing (a dimensionless stress imbalance)."""
        f = self.engine.nodal_forces()
        f[self.engine.prescribed] = 0.0
        return float(np.max(np.hypot(f[:, 0], f[:, 1])) / self.stress_scale)

    def kinetic_ratio(self, kinetic: float) -> float:
        """Kinetic energy over mu times the strip's area (per unit depth)."""
        return kinetic / (self.scene.material.shear_modulus * self.mesh.length * self.mesh.thickness)

    def mechanically_steady(self, kinetic: float, residual: float | None = None) -> bool:
        tol = self.scene.dynamics.steady_tolerance
        if residual is None:
            residual = self.residual()
        return residual < tol and self.kinetic_ratio(kinetic) < tol * tol


def diagnose(status: int, sim: Simulation) -> str:
    """What went wrong, and what to change."""
    dtf = sim.scene.mesh.dt_factor
    if dtf > 1.0 and status & (STATUS_NONFINITE | STATUS_INVERTED | STATUS_LOCKUP):
        return (f"time step {dtf:.2g}x the stability limit: lower mesh.dt_factor to 1 or below "
                f"(numerical blow-up at t = {sim.time:.4g} s)")
    if status & STATUS_LOCKUP:
        return (f"Gent lock-up at t = {sim.time:.4g} s: the stretch reached the limit set by "
                f"material.gent_Jm = {sim.scene.material.gent_jm:g}; raise material.gent_Jm or lower "
                f"the coupling, intensity or prestrain")
    if status & STATUS_INVERTED:
        return (f"an element inverted (J <= 0) at t = {sim.time:.4g} s: the deformation is too "
                f"large for the mesh; raise mesh.rows or lower mesh.dt_factor")
    return (f"positions or velocities became NaN/inf at t = {sim.time:.4g} s: lower "
            f"mesh.dt_factor or raise dynamics.mass_damping_ratio")
