"""The sideways drift: how fast a mirror-symmetric strip leaves its symmetric path under light.

A centred aperture holds a buckled strip on a mirror-symmetric quasi-static path; a small
imperfection (the mask offset O) seeds an antisymmetric deviation that the light feedback may
amplify.  With the mechanics at equilibrium (the quasi-static solver's slaving), the state is the
node cis field c and its law is

    dc/dt = G(c) = [a (I / I_s) (1 - c) - c] / tau,     I = I(x(c), c)

(light.model: the isomerization ODE; a the material mask's activity; I the Beer pass through the
equilibrium x(c) at that cis field).  Its Jacobian J = dG/dc at a symmetric state splits into a
mirror-symmetric and an antisymmetric block; sigma(t), the rightmost eigenvalue of the
antisymmetric block, is the growth rate of the drift (frozen in time).  The drift sets in where
sigma crosses zero (`drift_onset_after_light_s`) and grows at `drift_rate_per_s` after it, so a
run with offset O snaps near

    t_snap(O) = onset + ln(A / O) / rate,      exactly:  integral_onset^t_snap sigma dt = ln(A / O),

A a constant of the scene (the offset at which the drift would reach the fold at once), fitted
from one run.  Only sigma's crossing of zero is independent of tau: at sigma = 0 the condition is
that of the steady fixed point itself, which is what the beam model's paper criterion tests
(`analytic threshold`, criterion "symmetric state loses stability").

J v by finite differences through the solver's own pieces, at the equilibrium (x, c):
forces at c +- h v (fe engine), the displacement dx = K^-1 df (the tangent factorised there),
the Beer pass at (x +- h dx, c +- h v) (light.model); the eigenvalue by ARPACK on the
antisymmetric subspace (the mirror image of the mesh's nodes is itself a node).
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import sys

from pathlib import Path

import numpy as np

from lcetaichi.errors import RunError
from lcetaichi.scene.model import beam_angle, first_lit_stage

# the runs' modules (Taichi) are imported inside the functions: `lcetaichi` imports this module
# at every start to register the command

# finite-difference steps: the largest cis change and the largest nodal move of h v, h dx
CIS_STEP = 1e-7
MOVE_STEP = 1e-9  # m
# the symmetric block is pushed this many cis rates 1/tau to the left (ARPACK then sees only
# the antisymmetric block at the right of the spectrum)
SYMMETRIC_SHIFT = 1e3


def mirror_partner(node_X: np.ndarray) -> np.ndarray:
    """partner[i]: the node at the mirror image of node i (reference coordinates, about the
    vertical line through the strip's middle).  Raises if the mesh is not mirror-symmetric."""
    span = node_X[:, 0].min() + node_X[:, 0].max()
    scale = 1e-9 * float(np.ptp(node_X[:, 0]))
    key = lambda a, b: (round(a / scale), round(b / scale))  # noqa: E731
    index = {key(a, b): i for i, (a, b) in enumerate(node_X)}
    try:
        return np.array([index[key(span - a, b)] for a, b in node_X])
    except KeyError:
        raise RunError("drift: the mesh is not mirror-symmetric (no node at some node's mirror "
                       "image)") from None


class FeedbackJacobian:
    """J = dG/dc at one equilibrium (x, c) under a stage's illumination at time t_stage into
    it, as a matvec.  The engine is left at (x, c) after every product."""

    def __init__(self, sim, eq, x: np.ndarray, cis: np.ndarray, illumination, t_stage: float):
        self.sim, self.eq = sim, eq
        self.x, self.cis = np.array(x), np.array(cis)
        light = sim.scene.light
        self.tau, self.Is, self.depth = light.cis_lifetime, light.saturation_intensity, light.penetration_depth
        from lcetaichi.sim.drivers import light_model
        self.intensity = float(illumination.intensity_at(t_stage))
        self.model = light_model(sim)
        self.model.set_illumination(illumination, t_stage)  # (as the stage's driver has it)
        self.active = self.model.node_active.to_numpy()
        self.factor = eq.factor(self.x, self.cis)
        if self.factor.negative:
            raise RunError("drift: the equilibrium is unstable at frozen cis (a fold, not a drift)")
        self.I = self._beer(self.x, self.cis)

    def _beer(self, x, cis) -> np.ndarray:
        if self.intensity <= 0.0:
            return np.zeros(len(cis))
        return self.model.beer_at(x, cis, self.intensity, self.depth)

    def _forces(self, cis) -> np.ndarray:
        self.sim.engine.set_cis(cis)
        return self.eq.evaluate(self.x)[0]

    def rate(self, cis, intensity) -> np.ndarray:
        """G: dc/dt [1/s] at a cis field and its node intensities."""
        return (self.active * intensity / self.Is * (1.0 - cis) - cis) / self.tau

    def matvec(self, v: np.ndarray) -> np.ndarray:
        v = np.asarray(v, dtype=np.float64).reshape(-1)
        big = float(np.max(np.abs(v)))
        if big == 0.0:
            return np.zeros_like(v)
        h = CIS_STEP / big
        df = (self._forces(self.cis + h * v) - self._forces(self.cis - h * v)) / (2.0 * h)
        self._forces(self.cis)  # the engine back at (x, c)
        free = self.eq.free
        dx = np.zeros(2 * len(self.x))
        dx[free] = self.factor.solve(df)
        dx = dx.reshape(self.x.shape)
        move = float(np.max(np.abs(dx)))
        g = h if move == 0.0 else min(h, MOVE_STEP / move)
        dI = (self._beer(self.x + g * dx, self.cis + g * v)
              - self._beer(self.x - g * dx, self.cis - g * v)) / (2.0 * g)
        return (self.active / self.Is * (dI * (1.0 - self.cis) - self.I * v) - v) / self.tau


def antisymmetric_growth(jac: FeedbackJacobian, partner: np.ndarray, v0: np.ndarray | None = None):
    """(sigma [1/s], its mode over the nodes): the rightmost eigenvalue of J on the
    antisymmetric cis fields (v[partner] = -v)."""
    from scipy.sparse.linalg import ArpackNoConvergence, LinearOperator, eigs

    n = len(partner)
    shift = SYMMETRIC_SHIFT / jac.tau

    def op(v):
        v = np.real(v).reshape(-1)
        a = 0.5 * (v - v[partner])
        Ja = jac.matvec(a)
        return 0.5 * (Ja - Ja[partner]) - shift * (v - a)

    start = np.linspace(-1.0, 1.0, n) if v0 is None else v0  # fixed: the same digits every run
    start = 0.5 * (start - start[partner])
    try:
        vals, vecs = eigs(LinearOperator((n, n), matvec=op, dtype=np.float64), k=1, which="LR",
                          v0=start, ncv=min(n - 1, 24), tol=1e-7, maxiter=400)
    except ArpackNoConvergence as err:
        if not len(err.eigenvalues):
            raise RunError("drift: the antisymmetric growth rate did not converge") from None
        vals, vecs = err.eigenvalues, err.eigenvectors
    k = int(np.argmax(vals.real))
    return float(vals[k].real), np.real(vecs[:, k])


class DriftMonitor:
    """Called after every trajectory sample of a quasi-static run (StageLoop's on_chunk): at
    equilibria of lit stages, at most one every `every_s` physical seconds (at_end: only at
    each lit stage's last), the drift's growth rate.  Puts the engine back as it found it."""

    def __init__(self, sim, loop, every_s: float, log=None, at_end: bool = False):
        self.sim, self.loop, self.every_s, self.log, self.at_end = sim, loop, float(every_s), log, at_end
        self.partner = mirror_partner(sim.mesh.node_X)
        self.stage, self.illumination, self.t0_s = None, None, 0.0
        self.last = -math.inf
        self.rows: list[dict] = []
        self.mode = None

    def stage_start(self, sim, k: int, t0_s: float, end_s: float) -> None:
        self.finish()  # the stage before, at its end (the next stage's settled start, same cis)
        self.stage, self.t0_s = k, t0_s
        from lcetaichi.sim.drivers import stage_illumination
        st = sim.scene.stages[k]
        self.illumination = stage_illumination(sim, st) if st.cis_fraction is None else None

    def finish(self) -> None:
        """At a lit stage's end (at_end): its last equilibrium."""
        if self.at_end and self.illumination is not None and self.illumination.lit:
            self.measure(self.sim)

    def __call__(self, sim, recorder) -> None:
        solver = self.loop.solver
        if (self.at_end or self.illumination is None or not self.illumination.lit
                or solver.snap is not None or solver.x is None):
            return
        if sim.time - self.last >= self.every_s * (1.0 - 1e-9):
            self.measure(sim)

    def measure(self, sim) -> None:
        solver, ill = self.loop.solver, self.illumination
        t = self.last = sim.time
        x, cis = np.array(solver.x), sim.engine.cis()
        ts = t - self.t0_s
        jac = FeedbackJacobian(sim, solver.eq, x, cis, ill, ts)
        sigma, self.mode = antisymmetric_growth(jac, self.partner, self.mode)  # engine left at (x, c)
        self.rows.append({"time_s": t, "stage": self.stage, "intensity_mW_cm2": jac.intensity / 10.0,
                          "growth_per_s": sigma})
        if self.log is not None:
            self.log(f"  t = {t:.4f} s: drift growth {sigma:+.4f} /s")


def symmetric_twin(scene):
    """The scene with its lab masks exactly centred (light.mask_offset_um = 0), quasi-static."""
    if scene.dynamics.solver != "quasistatic":
        raise RunError("drift: needs dynamics.solver = \"quasistatic\" (equilibria between "
                       "snaps; the explicit solver has none)")
    if any(beam_angle(scene, st) != 0.0 for st in scene.stages):
        raise RunError("drift: a tilted beam (angle_deg) has no mirror-symmetric path to follow")
    return dataclasses.replace(scene, light=dataclasses.replace(scene.light, mask_offset=0.0))


def growth_path(scene, every_s: float = 0.02, arch: str = "cpu", log=None,
                at_end: bool = False) -> dict:
    """Run the symmetric twin of `scene` and the drift's growth rate along its lit stages (every
    `every_s` s; at_end: at each lit stage's end only).  Returns {"light_on_s", "rows":
    [{time_s, stage, intensity_mW_cm2, growth_per_s}]}."""
    from lcetaichi import backend
    from lcetaichi.sim.chunks import drive
    from lcetaichi.sim.recorder import Recorder
    from lcetaichi.sim.runner import light_on_time
    from lcetaichi.sim.simulation import Simulation
    from lcetaichi.sim.stages import StageLoop

    twin = symmetric_twin(scene)
    backend.fresh(arch, twin.mesh.float_bits)
    sim = Simulation(twin, arch=arch)
    recorder = Recorder(sim, twin.output.snapshots)
    loop = StageLoop(sim, recorder)
    monitor = DriftMonitor(sim, loop, every_s, log, at_end)
    loop.on_chunk = monitor
    reports = drive(sim, loop.chunks())
    monitor.finish()
    return {"light_on_s": light_on_time(twin, reports), "rows": monitor.rows}


def onset_and_rate(times_after_light, growth) -> tuple:
    """(onset, rate, peak time): the rate is the growth's largest value, the onset the last
    upward crossing of zero before it (linear between samples; the first sample if the growth
    is positive throughout) - all None if the growth never turns positive.  (Right after
    light-on the growth may flicker about zero while the cis field is still thin; the drift
    that leads to the snap starts at the last crossing.)"""
    t, s = np.asarray(times_after_light, float), np.asarray(growth, float)
    if not len(t) or not np.any(s > 0):
        return None, None, None
    peak = int(np.argmax(s))
    below = np.flatnonzero(s[:peak] <= 0.0)
    if not len(below):
        onset = float(t[0])
    else:
        k = int(below[-1])
        onset = float(t[k] + (t[k + 1] - t[k]) * (-s[k]) / (s[k + 1] - s[k]))
    return onset, float(s[peak]), float(t[peak])


def snap_law(onset: float, rate: float, reference_offset: float, reference_time: float):
    """t(O) = onset + ln(A / O) / rate [s after light-on], A from one run (its offset [any
    unit] and snap time): returns (A, t)."""
    A = reference_offset * math.exp(rate * (reference_time - onset))
    return A, lambda O: onset + math.log(A / abs(O)) / rate


# ---- the study and its command ---------------------------------------------------------------
DRIFT_FILE = "drift.json"


def _load(path, overrides):
    from lcetaichi.scene.schema import load_scene
    return load_scene(path, overrides)


def _first_lit(scene) -> int:
    k = first_lit_stage(scene.stages)
    if k is None:
        raise RunError("drift: the scene has no lit stage")
    return k


def drift_study(path, overrides=(), every_s: float = 0.02, offsets_um=(), steady_mW_cm2=(),
                out=None, arch: str = "cpu", log=None) -> dict:
    """The drift of a scene file's strip (with `overrides`): the growth rate along the symmetric
    twin's path, onset and rate, the scene's own run (whose snap fixes A), runs at `offsets_um`
    against the law, and at `steady_mW_cm2` the growth at the symmetric steady state (the first
    lit stage held until steady at each intensity), with the intensity where it crosses zero.
    Runs go into out/runs/ when `out` is given."""
    overrides = list(overrides)
    scene = _load(path, overrides)
    symmetric_twin(scene)  # the solver check, before any run
    lit = _first_lit(scene)
    say = log or (lambda msg: None)
    say(f"drift: the symmetric path of {scene.name} (light.mask_offset_um = 0)")
    path_rows = growth_path(scene, every_s, arch, log)
    light_on = path_rows["light_on_s"] or 0.0
    t = np.array([r["time_s"] - light_on for r in path_rows["rows"]])
    s = np.array([r["growth_per_s"] for r in path_rows["rows"]])
    onset, rate, peak_t = onset_and_rate(t, s)
    record = {"scene": str(path), "overrides": overrides, "every_s": every_s,
              "drift_onset_after_light_s": onset, "drift_rate_per_s": rate,
              "peak_growth_after_light_s": peak_t,
              "growth": [{"time_after_light_s": float(a), "growth_per_s": float(b),
                          "intensity_mW_cm2": r["intensity_mW_cm2"]}
                         for a, b, r in zip(t, s, path_rows["rows"])]}
    own_um = scene.light.mask_offset * 1e6
    runs = sorted({float(o) for o in offsets_um} | ({own_um} if own_um != 0 else set()))
    checked = []
    for O in runs:
        say(f"drift: a run at light.mask_offset_um = {O:g}")
        checked.append({"offset_um": O, "snap_after_light_s": _snap_time(
            path, overrides + [f"light.mask_offset_um={O!r}", "output.render=false"],
            None if out is None else Path(out) / "runs" / f"offset-{O:g}um", arch)})
    reference = next((c for c in checked if c["offset_um"] == own_um), None)
    if rate is not None and reference is not None and reference["snap_after_light_s"] is not None:
        A, law = snap_law(onset, rate, own_um, reference["snap_after_light_s"])
        record["law"] = {"A_um": A, "reference_offset_um": own_um,
                         "text": f"t = {onset:.4g} s + ln({A:.4g} um / O) / ({rate:.4g} /s)"}
        for c in checked:
            c["predicted_s"] = law(c["offset_um"]) if c["offset_um"] != 0 else None
    record["runs"] = checked
    if len(steady_mW_cm2):
        record["steady"] = steady_growth(path, overrides, lit, steady_mW_cm2, arch, say)
    return record


def _snap_time(path, overrides, out_dir, arch):
    from lcetaichi.sim.runner import run_scene
    import tempfile
    scene = _load(path, overrides)
    if out_dir is None:
        with tempfile.TemporaryDirectory() as tmp:
            return run_scene(scene, Path(tmp) / "run", arch=arch, quiet=True)["snap_time_after_light_s"]
    return run_scene(scene, out_dir, arch=arch, quiet=True, force=True)["snap_time_after_light_s"]


def steady_growth(path, overrides, lit: int, intensities, arch, say) -> dict:
    """The growth at the symmetric steady state of stage `lit` held until steady, per intensity,
    and where it crosses zero (linear between the values): where the symmetric state under
    steady light loses stability to the drift (independent of tau: at zero growth the
    linearised fixed point itself is singular)."""
    rows = []
    for I in intensities:
        say(f"drift: the steady symmetric state at {I:g} mW/cm^2")
        scene = _load(path, list(overrides) + [f'stages.{lit}.duration="steady"',
                                               f"stages.{lit}.intensity_mW_cm2={float(I)!r}"])
        scene = dataclasses.replace(scene, stages=scene.stages[:lit + 1])  # nothing after it
        end = growth_path(scene, arch=arch, at_end=True)["rows"]
        rows.append({"intensity_mW_cm2": float(I), "growth_per_s": end[-1]["growth_per_s"]})
    loss = None
    for a, b in zip(rows, rows[1:]):
        if a["growth_per_s"] <= 0.0 < b["growth_per_s"]:
            f = -a["growth_per_s"] / (b["growth_per_s"] - a["growth_per_s"])
            loss = a["intensity_mW_cm2"] + f * (b["intensity_mW_cm2"] - a["intensity_mW_cm2"])
            break
    return {"rows": rows, "symmetric_state_loses_stability_mW_cm2": loss}


def report_text(record: dict) -> str:
    onset, rate = record["drift_onset_after_light_s"], record["drift_rate_per_s"]
    if rate is None:
        lines = ["drift: the symmetric path stays stable (no sideways drift grows)"]
    else:
        lines = [f"drift: onset {onset:.4g} s after light-on, rate {rate:.4g} /s (peak at "
                 f"{record['peak_growth_after_light_s']:.4g} s)"]
    if "law" in record:
        lines.append(f"  snap-time law: {record['law']['text']}")
    for c in record["runs"]:
        run, pred = c["snap_after_light_s"], c.get("predicted_s")
        lines.append(f"  offset {c['offset_um']:g} um: snap {'-' if run is None else f'{run:.4f} s'}"
                     + ("" if pred is None or run is None else
                        f", law {pred:.4f} s ({1e3 * (pred - run):+.0f} ms)"))
    if "steady" in record:
        loss = record["steady"]["symmetric_state_loses_stability_mW_cm2"]
        lines.append("  steady symmetric state: " + ", ".join(
            f"{r['intensity_mW_cm2']:g}: {r['growth_per_s']:+.3g}" for r in record["steady"]["rows"])
            + " /s; " + ("stable throughout" if loss is None else
                         f"loses stability at {loss:.4g} mW/cm^2"))
    return "\n".join(lines)


def _cmd_drift(args) -> int:
    from lcetaichi.io.output import write_json
    from lcetaichi.io.plots import plot_drift
    from lcetaichi.scene.presets import apply_preset
    from lcetaichi.sim.runner import versions

    overrides = (apply_preset(args.preset) if args.preset else []) + list(args.set)
    out = Path(args.out)
    log = None if args.quiet else (lambda msg: print(msg, file=sys.stderr, flush=True))
    record = drift_study(args.scene, overrides, args.every, args.offsets or (), args.steady or (),
                         out, args.arch, log)
    record["preset"], record["versions"] = args.preset, versions()
    write_json(out / DRIFT_FILE, record)
    paths = [out / DRIFT_FILE, plot_drift(record, out / "drift.png")]
    print(report_text(record))
    if not args.quiet:
        print("drift: -> " + ", ".join(str(p) for p in paths), file=sys.stderr)
    return 0


def _offsets(text: str):
    from lcetaichi.args import ArgumentError, parse_number
    try:
        values = [parse_number(v, above=0, unit="um") for v in text.split(",") if v.strip()]
    except ArgumentError as e:
        raise argparse.ArgumentTypeError(str(e)) from None
    if not values:
        raise argparse.ArgumentTypeError("expected a comma-separated list of offsets in um")
    return values


def register(subparsers) -> None:
    from lcetaichi.args import PRESET_HELP, number_type, range_type
    p = subparsers.add_parser(
        "drift", help="when and how fast the strip drifts sideways off its symmetric path",
        description="The sideways drift that an imperfection (light.mask_offset_um) seeds: the "
                    "growth rate of the antisymmetric mode along the symmetric twin's "
                    "quasi-static path (mask centred), its onset after light-on and its rate "
                    "(drift_onset_after_light_s, drift_rate_per_s), the snap-time law "
                    "t = onset + ln(A/O)/rate with A from the scene's own run, and optionally "
                    "runs at other offsets against it and the growth at the steady symmetric "
                    "state against intensity. Writes DIR/drift.json and DIR/drift.png.")
    p.add_argument("scene", metavar="SCENE", help="scene file (TOML), quasi-static")
    p.add_argument("--preset", metavar="NAME", help=PRESET_HELP)
    p.add_argument("--set", metavar="KEY=VALUE", action="append", default=[],
                   help="override a scene value (after the preset; repeatable)")
    p.add_argument("--every", metavar="S", type=number_type(above=0, unit="s"), default=0.02,
                   help="physical seconds between two growth rates on the path (default: 0.02)")
    p.add_argument("--offsets", metavar="LIST", type=_offsets,
                   help="also run at these mask offsets (um, comma-separated) against the law")
    p.add_argument("--steady", metavar="A:B:N", type=range_type(above=0, unit="mW/cm^2"),
                   help="the growth at the symmetric steady state of the first lit stage held "
                        "until steady, at N intensities from A to B (mW/cm^2)")
    p.add_argument("--out", metavar="DIR", default="runs/drift", help="output folder (default: runs/drift)")
    p.add_argument("--arch", choices=("cpu", "gpu"), default="cpu", help="Taichi backend (default: cpu)")
    p.add_argument("--quiet", action="store_true", help="no progress messages")
    p.set_defaults(func=_cmd_drift)
