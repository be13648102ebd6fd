"""What drives the cis field during a stage.  The engine does not care where the cis fraction
comes from; a stage picks one driver:

- `PrescribedCis`: the stage's `cis_fraction` (uniform, or linear through the reference
  thickness from the bottom face to the top face), ramped in over the stage's first
  `CIS_RAMP_RADIANS` of the first bending mode (switched on at once, a large cis fraction
  would deform the strip faster than the time step is re-measured);
- `LightDriver`: every other stage - light attenuated through the deformed mesh
  (`lcetaichi.light.model.LightModel`) and the isomerization ODE; a dark stage relaxes the cis
  field thermally.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from lcetaichi.fe.mesh import held_nodes
from lcetaichi.light import masks
from lcetaichi.scene.model import beam_angle, first_lit_stage

if TYPE_CHECKING:
    from lcetaichi.light.model import LightModel

# A cis field set by hand (a prescribed stage's, the held field of stages.relax_mechanics) is
# switched on over this many radians of the first mode: a sudden jump is an impulsive
# eigenstrain that rings the bulk modes, and a sudden 16 % thickness contraction (director
# across, n_c ~ 0.6) compresses the elements enough to break the time-step limit measured on
# the flat strip.
CIS_RAMP_RADIANS = 2.0


def ramped_cis(start, target, t: float, ramp: float):
    """(cis, fraction): the field a linear ramp from `start` to `target` over `ramp` mechanical
    seconds gives at `t` mechanical seconds into it (fraction 1 from t >= ramp, or ramp <= 0)."""
    f = min(1.0, t / ramp) if ramp > 0.0 else 1.0
    return start + f * (target - start), f


class CisDriver:
    """Base: nothing changes.  `before_chunk` runs before each chunk of mechanical steps.
    `state_keys` names the attributes a checkpoint must keep (scalars or arrays)."""

    state_keys: tuple[str, ...] = ()

    def __init__(self, sim, stage):
        self.sim = sim
        self.stage = stage

    def get_state(self) -> dict:
        return {k: getattr(self, k) for k in self.state_keys}

    def set_state(self, state: dict) -> None:
        for k in self.state_keys:
            value = np.asarray(state[k])
            setattr(self, k, value.item() if value.ndim == 0 else value)

    def before_chunk(self, t_stage: float, dt_chunk: float, forces: bool = True) -> None:
        """t_stage, dt_chunk: mechanical seconds since the stage start, and of the chunk.
        forces: leave node_f at the new cis field (what an explicit step needs; a quasi-static
        step evaluates the forces at its own positions)."""

    def steady(self) -> bool:
        return True

    def default_cap(self, mechanical_cap: float) -> float:
        """Longest a "steady" stage may run [mechanical s] when the scene sets no cap."""
        return mechanical_cap


class PrescribedCis(CisDriver):
    """The stage's cis_fraction, ramped in; the field of a chunk is the ramp's at its end."""

    state_keys = ("done",)

    def __init__(self, sim, stage):
        super().__init__(sim, stage)
        self.start = sim.engine.cis()
        self.target = prescribed_cis(sim.mesh, stage.cis_fraction)
        self.ramp = CIS_RAMP_RADIANS / sim.omega1  # mechanical seconds
        if stage.duration is not None:  # a short stage still reaches its prescribed value
            self.ramp = min(self.ramp, 0.5 * stage.duration * sim.mech_per_second)
        self.done = False
        if self.ramp <= sim.dt * sim.record_steps:  # shorter than a chunk: set it at once
            self.before_chunk(0.0, self.ramp)

    def before_chunk(self, t_stage: float, dt_chunk: float, forces: bool = True) -> None:
        if self.done:
            return
        cis, f = ramped_cis(self.start, self.target, t_stage + dt_chunk, self.ramp)
        self.sim.engine.set_cis(cis)
        if forces:
            self.sim.engine.compute_forces()
        self.done = f >= 1.0

    def steady(self) -> bool:
        return self.done


def prescribed_cis(mesh, cis_fraction) -> np.ndarray:
    """Per-node cis fraction: a uniform value, or (bottom, top) linear in the reference height."""
    if isinstance(cis_fraction, (tuple, list)):
        bottom, top = cis_fraction
        eta = mesh.node_X[:, 1] / mesh.thickness
        return bottom + (top - bottom) * eta
    return np.full(mesh.node_count, float(cis_fraction))


def make_driver(sim, stage) -> CisDriver:
    if stage.cis_fraction is not None:
        return PrescribedCis(sim, stage)
    return LightDriver(sim, stage)


# ---- the light ------------------------------------------------------------------------------
def light_model(sim) -> LightModel:
    """The simulation's LightModel, built on first use and kept on the Simulation."""
    model = getattr(sim, "light_model", None)
    if model is None:
        from lcetaichi.light.model import LightModel  # its kernels: not imported for a dark run
        light = sim.scene.light
        edge = {"node": 0.5 * sim.mesh.elem_size[0], "sharp": 0.0,
                "smooth": -light.edge_width}[light.mask_edge]  # masks.in_intervals' rules
        model = LightModel(sim.mesh, sim.scene.light.column_width, edge_width=edge)
        sim.light_model = model
    return model


def compile_light(sim) -> None:
    """Where some stage runs the time-resolved light (a LightDriver stage from the light's
    first stage on: lit, or relaxing cis in the dark), build the light model and translate its
    kernels before the stages, with the state put back exactly: a stop requested mid-run then
    never waits for a compile (`LightModel.compile_time_resolved`).  Nothing for a dark scene."""
    first = first_lit_stage(sim.scene.stages)
    if first is None or all(st.cis_fraction is not None for st in sim.scene.stages[first:]):
        return
    eng = sim.engine
    cis = eng.cis()
    model = light_model(sim)
    tilted = [a for st in sim.scene.stages[first:] if (a := beam_angle(sim.scene, st)) != 0.0]
    if tilted:  # a tilted beam's pass runs on the work fields (another instance of the Beer kernel)
        model.to_beam_frame(eng.pool.node_x, eng.pool.node_cis, tilted[0], eng.node_base)
        model.compile_time_resolved(model.x_work, model.node_cis_work)
    model.compile_time_resolved(eng.pool.node_x, eng.pool.node_cis, eng.node_base)
    eng.set_cis(cis)


def stage_illumination(sim, stage) -> masks.Illumination:
    """A stage's Illumination with its default centres resolved at the current positions (in
    the beam's frame: a mask centred on the strip is centred across the beam)."""
    stages = sim.scene.stages
    index = next((k for k, s in enumerate(stages) if s is stage), 0)
    x, angle = sim.engine.positions(), beam_angle(sim.scene, stage)
    if angle != 0.0:
        x = masks.beam_frame(x, angle)
    return masks.resolve_illumination(stages, index, x, sim.engine.mass,
                                      held_nodes(sim.mesh, sim.scene.strip.boundary),
                                      sim.scene.light.mask_offset, 0.5 * sim.mesh.length)


class LightDriver(CisDriver):
    """Time-resolved light: one Beer pass from the current positions and an exact isomerization
    update per chunk of mechanical steps (SPEC section 3).

    Clocks: chunks come in mechanical seconds; physical time = mechanical / sim.mech_per_second;
    tau = scene.light.cis_lifetime is physical.  The intensity and mask of a chunk are those at
    its midpoint.  Dark stages relax thermally (I = 0) and run no attenuation kernels; once the
    strip is all trans again they run nothing at all.
    """

    state_keys = ("t_end", "settled", "_dark_filled")  # what a checkpoint keeps

    def __init__(self, sim, stage):
        super().__init__(sim, stage)
        light = sim.scene.light
        self._model = None
        self.illumination = stage_illumination(sim, stage)
        self.angle = beam_angle(sim.scene, stage)
        self.tau = light.cis_lifetime
        self.saturation = light.saturation_intensity
        self.depth = light.penetration_depth
        self.tolerance = sim.scene.dynamics.steady_tolerance
        self.t_end = 0.0  # physical time since the stage start reached by the updates
        self._dark_filled = False
        self.settled = (not self.illumination.lit) and float(np.max(sim.engine.cis())) == 0.0

    @property
    def model(self) -> LightModel:
        """The light's fields and kernels, built at first use: a dark stage on an all-trans
        strip never needs them (nor their compilation and loading)."""
        if self._model is None:
            self._model = light_model(self.sim)
            self._model.set_illumination(self.illumination, 0.0)  # not steady before an update
        return self._model

    def before_chunk(self, t_stage: float, dt_chunk: float, forces: bool = True) -> None:
        mps = self.sim.mech_per_second
        t0, dt = t_stage / mps, dt_chunk / mps
        tm = t0 + 0.5 * dt
        self.t_end = t0 + dt
        ill, model, eng = self.illumination, self.model, self.sim.engine
        intensity = ill.intensity_at(tm)
        if ill.lit and intensity > 0.0:
            if ill.ramps_width:
                model.set_illumination(ill, tm)
            self._beer(intensity, blend=False)
            self._dark_filled = False
        else:
            if self.settled:
                return
            if not self._dark_filled:
                model.clear_intensity()
                self._dark_filled = True
        model.isomerize(eng.pool.node_cis, dt, self.tau, self.saturation, eng.node_base)
        if not ill.lit and float(model.cis_max[None]) < 1e-14:
            eng.set_cis(0.0)
            self.settled = True
        if forces:
            eng.compute_forces()

    def correct(self, cis_start, t_stage: float, dt_chunk: float) -> bool:
        """Second order in time (the quasi-static solver's corrector): redo the last update from
        `cis_start` with the mean of the intensity it used and the intensity through the state
        the engine holds now (the geometry and cis field at the step's end).  False, changing
        nothing, where the light is off.  node_f is left as it was (Newton evaluates next)."""
        mps = self.sim.mech_per_second
        tm = (t_stage + 0.5 * dt_chunk) / mps
        ill, model, eng = self.illumination, self.model, self.sim.engine
        intensity = ill.intensity_at(tm)
        if not (ill.lit and intensity > 0.0):
            return False
        self._beer(intensity, blend=True)
        eng.set_cis(cis_start)
        model.isomerize(eng.pool.node_cis, dt_chunk / mps, self.tau, self.saturation, eng.node_base)
        return True

    def _beer(self, intensity: float, blend: bool) -> None:
        """The Beer pass through the strip as the engine holds it, in the beam's frame when
        the beam is tilted (at 0 the engine's own fields, as before the angle existed)."""
        model, eng = self.model, self.sim.engine
        if self.angle == 0.0:
            model.compute_beer(eng.pool.node_x, eng.pool.node_cis, intensity, self.depth,
                               eng.node_base, blend=blend)
            return
        model.to_beam_frame(eng.pool.node_x, eng.pool.node_cis, self.angle, eng.node_base)
        model.compute_beer(model.x_work, model.node_cis_work, intensity, self.depth, 0, blend=blend)

    def steady(self) -> bool:
        """Isomerization steady: max |dn_t/dt| tau below the scene's steady_tolerance (and any
        ramp over)."""
        if not self.illumination.ramp_done(self.t_end):
            return False
        if self.settled:
            return True
        return float(self.model.residual[None]) < self.tolerance

    def default_cap(self, mechanical_cap: float) -> float:
        """Cap of a "steady" stage [mechanical s]: the ramp plus (ln(1/tol) + 3) cis lifetimes.

        The slowest node sets it: a node in the dark back of the strip (I -> 0) relaxes at
        1/tau, not (1 + I/I_s)/tau, so after ln(1/tol) lifetimes its residual is below the
        tolerance; three more lifetimes leave room for the mechanics to follow."""
        if self.settled:
            return mechanical_cap
        mps = self.sim.mech_per_second
        n = math.log(1.0 / self.tolerance) + 3.0
        return max(mechanical_cap, (self.illumination.ramp + n * self.tau) * mps)
