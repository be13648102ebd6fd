"""The validated scene: frozen dataclasses in SI units, and the error for a bad scene.

The dataclasses hold SI values under the names of the scene file's keys without their unit suffix
(``strip.thickness`` in m for ``thickness_um``, ``stage.intensity`` in W/m² for
``intensity_mW_cm2``); lcetaichi.scene.schema builds them.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from lcetaichi.errors import LceError
from lcetaichi.scene.text import printable


class SceneError(LceError, ValueError):
    """An invalid scene file, scene dict or ``--set`` override.

    The message is always one printable line: any control or unprintable character that reaches
    it (from a key name, a ``--set`` argument or the file name) is shown escaped.
    """

    def __init__(self, message: str):
        super().__init__(printable(str(message)))


# --------------------------------------------------------------------------------------------
# Dataclasses (SI units)


@dataclass(frozen=True)
class Strip:
    length: float  # relaxed length L0, m
    thickness: float  # relaxed thickness h0, m
    director_deg: float  # director angle from the strip axis, degrees (0 along, 90 across)
    boundary: str  # "clamped" | "pinned" | "free"
    prestrain: float  # end compression eps, clamp distance L0 (1 - eps)
    initial: str  # "down" | "up" | "flat"
    imperfection: float | None  # initial shape perturbation amplitude, m; None = engine default


@dataclass(frozen=True)
class Material:
    shear_modulus: float  # mu, Pa
    bulk_modulus: float  # K, Pa
    gent_jm: float  # Gent locking parameter Jm, dimensionless
    density: float  # rho, kg/m^3
    coupling: float  # a in alpha dS = -a mu n_c (SPEC section 2), dimensionless
    viscosity: float  # Kelvin-Voigt eta, Pa s


@dataclass(frozen=True)
class Dynamics:
    mass_damping_ratio: float  # mass-proportional damping, fraction of critical for mode 1
    mass_scaling: float  # factor on the lumped masses
    bulk_scaling: float  # factor on the bulk modulus (a speed knob: the bulk wave sets the step)
    steady_tolerance: float  # relative criterion that ends a "steady" stage
    max_steady: float | None  # cap on a "steady" stage, s; None = no cap
    solver: str = "explicit"  # "explicit" | "quasistatic"
    snap_integrator: str = "implicit"  # quasi-static snaps: "implicit" (generalized-alpha) | "explicit"
    snap_step_rad: float = 1.0  # implicit snap step (the longest), radians of the first mode
    cis_step: float = 0.02  # quasi-static step: largest change of a node's cis fraction


@dataclass(frozen=True)
class Mesh:
    rows: int  # element rows through the thickness
    dt_factor: float  # safety factor C on the stable time step
    float_bits: int  # 32 | 64
    aspect: float  # element length along the strip over element thickness


@dataclass(frozen=True)
class Light:
    saturation_intensity: float  # I_s, W/m^2
    penetration_depth: float  # d of an all-trans material, m
    time_scale: float  # R = tau * omega_1, dimensionless
    cis_lifetime: float  # physical cis lifetime tau, s
    column_width: float | None  # attenuation column width, m; None = engine default
    mask_offset: float  # default lab-mask centre sits this far right of mid-span, m
    pass_interval_rad: float  # light pass (and trajectory sample) every this many rad of mode 1
    mask_edge: str = "node"  # lab-mask edges at the nodes: "node" (lit fraction) | "sharp" (0 or 1) | "smooth"
    edge_width: float = 30e-6  # the "smooth" edge's ramp, m
    angle: float = 0.0  # the beam's tilt from +y towards +x, rad


@dataclass(frozen=True)
class Output:
    snapshots: int  # snapshots written over the run
    frames: int  # GIF frames (0 = no GIF)
    render: bool  # draw frames and snapshots at all
    checkpoint_steps: int  # a checkpoint every this many solver steps (0 = no checkpoints)
    checkpoint_wall_s: float = 30.0  # ... or every this many seconds of wall time (0: steps only)


@dataclass(frozen=True)
class Stage:
    duration: float | None  # s; None = run until steady
    light: str  # "on" | "off"
    intensity: float  # W/m^2 (read only when the light is on)
    mask: str  # "uniform" | "aperture" | "screen" | "intervals" | "material"
    width: float | None  # aperture/screen/material width, m
    center: float | None  # mask centre, m; None = mid-span (the engine resolves it)
    intervals: tuple[tuple[float, float], ...] | None  # lit (or isomerizable) intervals, m
    ramp: float  # s, linear ramp of intensity (or of width, with start_width) from the stage start
    start_width: float | None  # width at the start of the ramp, m
    # Prescribed cis fraction (no light model): uniform value, or (bottom, top) linear through
    # the reference thickness with bottom = lit face y = 0.
    cis_fraction: float | tuple[float, float] | None
    angle: float | None = None  # this stage's beam tilt, rad; None = light.angle
    @property
    def steady(self) -> bool:
        """True when the stage runs until steady rather than for a fixed time."""
        return self.duration is None

    @property
    def lit(self) -> bool:
        return self.light == "on"


def beam_angle(scene, stage) -> float:
    """A stage's beam tilt [rad]: its own angle_deg, else light.angle_deg."""
    return scene.light.angle if stage.angle is None else stage.angle


def first_lit_stage(stages) -> int | None:
    """The index of the first stage with light (or a prescribed cis field): the light comes on
    at its start.  None: the light never comes on.  (Stages may be Stage objects or anything
    with their `lit` and `cis_fraction`.)"""
    return next((k for k, st in enumerate(stages) if st.lit or st.cis_fraction is not None), None)


@dataclass(frozen=True)
class Scene:
    name: str
    path: Path | None  # scene file, None for a scene built from a dict
    strip: Strip
    material: Material
    dynamics: Dynamics
    mesh: Mesh
    light: Light
    output: Output
    stages: tuple[Stage, ...]
    # The fully defaulted scene in the file's units, JSON-serialisable (None = absent); feeding
    # it back to scene_from_dict gives the same scene.
    raw: dict
