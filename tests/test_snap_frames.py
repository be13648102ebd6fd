"""The snap is visible: the recorder keeps every chunk around a crossing (outside the thinning,
the regular snapshots unchanged), the GIF of a run that snaps has >= 12 frames in transit,
`render` options are validated, fewer snapshots/frames than asked are said on stderr, and the
energies plot is in mJ/cm³ with the kinetic energy on its own axis."""

import json
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

import imageio.v3 as iio
import matplotlib.colors
import numpy as np
import pytest

from lcetaichi.io import plots, render
from lcetaichi.io.transit import (MIN_TRANSIT_FRAMES, TRANSIT_FRACTION, in_transit,
                                  pick_frames, transit_interval)
from lcetaichi.sim.recorder import SNAP_POST_RADIANS, SNAP_PRE_RADIANS, Recorder

ROOT = Path(__file__).resolve().parents[1]
from test_render import make_run  # noqa: E402  (a synthetic run folder; pytest puts tests/ on the path)


# ---- the recorder -------------------------------------------------------------------------
class FakeSim:
    """What the recorder reads of a Simulation: clocks, mesh thickness, engine state."""

    def __init__(self, stages=2):
        self.time_mech = 0.0
        self.omega1 = 1.0
        self.stress_scale = 1.0
        self.mesh = SimpleNamespace(thickness=30e-6, node_X=np.zeros((3, 2)), elem_nodes=None,
                                    grid_shape=(3, 1), mid_surface=np.arange(3), midspan_node=1,
                                    node_count=3)
        self.scene = SimpleNamespace(stages=[None] * stages)
        self.y = 0.0
        self.engine = SimpleNamespace(positions=lambda: np.full((3, 2), self.time_mech),
                                      cis=lambda: np.full(3, self.time_mech))

    @property
    def time(self):
        return self.time_mech


def drive(recorder, sim, deflection, max_snapshots=8):
    """One sample per 0.5 rad of the first mode, at mid-span deflections `deflection(t)`."""
    for n in range(400):
        sim.time_mech = 0.5 * n
        d = deflection(sim.time_mech)
        rep = {"mid_x": 0.0, "mid_y": d + 15e-6, "energy_elastic": 0.0, "energy_nematic": 0.0,
               "energy_kinetic": 0.0, "energy_dissipated": 0.0, "max_free_force": 0.0}
        recorder.sample(0 if n < 100 else 1, rep, force_snapshot=n == 0)
    recorder.snapshot(1)
    return recorder


def test_a_recorder_resumed_inside_a_snap_keeps_the_same_snapshots():
    """The snap watch is checkpoint state: a recorder stopped mid-snap and rebuilt from
    snap_state (as checkpoint.restore does) records what an uninterrupted one records."""
    deflection = snap_at(123.2)

    def step(recorder, sim, n):
        sim.time_mech = 0.5 * n
        d = deflection(sim.time_mech)
        recorder.sample(0 if n < 100 else 1, {"mid_x": 0.0, "mid_y": d + 15e-6, "energy_elastic": 0.0,
                                              "energy_nematic": 0.0, "energy_kinetic": 0.0,
                                              "energy_dissipated": 0.0, "max_free_force": 0.0},
                        force_snapshot=n == 0)

    sim_a, sim_b = FakeSim(), FakeSim()
    whole, first = Recorder(sim_a, 8), Recorder(sim_b, 8)
    for n in range(400):
        step(whole, sim_a, n)
    for n in range(248):  # stop 1 rad after the crossing, inside the dense window
        step(first, sim_b, n)
    resumed = Recorder(sim_b, 8)
    resumed.every, resumed.count = first.every, first.count
    for name in ("snap_time", "snap_x", "snap_cis", "snap_stage", "time"):
        setattr(resumed.traj, name, list(getattr(first.traj, name)))
    resumed.set_snap_state({k: np.array(v) for k, v in first.snap_state().items()})
    for n in range(248, 400):
        step(resumed, sim_b, n)
    assert resumed.traj.snap_time == whole.traj.snap_time
    assert resumed.snapshot_note() == whole.snapshot_note()
    bare = Recorder(sim_b, 8)  # without the snap watch the window is lost: the test can fail
    bare.every, bare.count = first.every, first.count
    for name in ("snap_time", "snap_x", "snap_cis", "snap_stage", "time"):
        setattr(bare.traj, name, list(getattr(first.traj, name)))
    for n in range(248, 400):
        step(bare, sim_b, n)
    assert bare.traj.snap_time != whole.traj.snap_time


def snap_at(t_cross):
    return lambda t: -200e-6 if t < t_cross - 2 else 200e-6 if t > t_cross + 2 else \
        100e-6 * (t - t_cross)


def test_recorder_keeps_every_chunk_around_a_snap_and_the_regular_snapshots_as_before():
    sim_a, sim_b = FakeSim(), FakeSim()
    stays = drive(Recorder(sim_a, 8), sim_a, lambda t: -200e-6)
    snaps = drive(Recorder(sim_b, 8), sim_b, snap_at(123.2))
    a, b = stays.traj.snap_time, snaps.traj.snap_time
    assert len(a) <= 8 and set(a) <= set(b), "the regular snapshots are those of a run without a snap"
    assert b == sorted(b)
    dense = sorted(set(b) - set(a))
    # every chunk (0.5 rad apart) from SNAP_PRE_RADIANS before the crossing is detected to
    # SNAP_POST_RADIANS after it
    chunks = np.arange(dense[0], dense[-1] + 0.25, 0.5)
    assert set(chunks) <= set(b)  # every chunk in the window, regular or snap snapshot
    assert dense[0] <= 123.2 - 2 and dense[-1] >= 123.2 + 2
    assert len(dense) >= (SNAP_PRE_RADIANS + SNAP_POST_RADIANS) / 0.5 - 2
    for name in ("snap_x", "snap_cis", "snap_stage"):
        assert len(getattr(snaps.traj, name)) == len(b)
    i = b.index(dense[3])
    assert np.all(snaps.traj.snap_x[i] == dense[3])  # the state of that chunk, not a later one
    # the trajectory itself does not depend on it
    assert stays.traj.time == snaps.traj.time
    kept = len(a)
    assert snaps.snapshot_note() == (f"output.snapshots = 8: kept {kept}"
                                     + (" evenly spaced" if kept < 8 else "")
                                     + (f" (thinned to every {snaps.every} chunks as the run went)" if kept < 8 else "")
                                     + f", plus {len(dense)} around the snap (every chunk)")
    assert (stays.snapshot_note() is None) == (kept >= 8)  # without a snap: only when fewer kept
    # room for every sample (never thinned): nothing to say, however few were kept
    sim_c = FakeSim()
    roomy = drive(Recorder(sim_c, 1000), sim_c, lambda t: -200e-6)
    assert roomy.every == 1 and roomy.regular_count() < 1000 and roomy.snapshot_note() is None


# ---- in transit and the frames --------------------------------------------------------------
def test_transit_interval_is_where_the_deflection_is_below_the_fraction():
    t = np.linspace(0, 1, 101)
    d = np.where(t < 0.4, -1.0, np.where(t > 0.6, 1.0, (t - 0.5) * 10))
    lo, hi = transit_interval(t, d, 0.5)
    assert TRANSIT_FRACTION == 0.5
    assert 0.44 <= lo <= 0.45 and 0.55 <= hi <= 0.56  # the samples at |d| >= 0.5 either side
    assert list(in_transit([0.43, 0.46, 0.5, 0.54, 0.57], (lo, hi))) == [False, True, True, True, False]
    assert transit_interval(t, d, None) is None and not in_transit([0.5], None).any()
    # exact: where |d| passes 0.5, between the samples (a summary's transit_ms)
    assert transit_interval(t, d, 0.5, exact=True) == pytest.approx((0.45, 0.55), abs=1e-12)


def test_the_slow_motion_factor_is_the_frame_interval_over_the_time_between_frames():
    # frames 20 us apart in the snap, shown at 10 frames a second: 0.1 s / 20 us
    assert render.slow_motion_factor([1.0, 1.00002, 1.00004, 1.00006], fps=10) == pytest.approx(5000)
    assert render.slow_motion_factor([1.0], fps=10) is None


def test_frames_put_at_least_twelve_in_transit_and_stay_in_the_window():
    snaps = np.sort(np.concatenate([np.linspace(0, 10, 30), np.linspace(4.9, 5.1, 40)]))
    picked = pick_frames(snaps, 40, (4.95, 5.05))
    assert len(picked) <= 40 and picked == sorted(set(picked))
    assert in_transit(snaps[picked], (4.95, 5.05)).sum() >= MIN_TRANSIT_FRAMES
    assert snaps[picked[0]] == 0 and picked[-1] == len(snaps) - 1
    window = pick_frames(snaps, 10, None, t_from=2.0, t_to=6.0)
    assert all(2.0 <= snaps[i] <= 6.0 for i in window)


# ---- a run that snaps -----------------------------------------------------------------------
def test_snap_gif_has_twelve_frames_in_transit(tmp_path):
    """aperture-200um-150mW snaps ~0.47 s after light-on; its dark stages shortened."""
    out = tmp_path / "run"
    proc = subprocess.run(
        [sys.executable, "-m", "lcetaichi", "run", str(ROOT / "scenes/aperture-200um-150mW.toml"),
         "--preset", "draft", "--out", str(out), "--set", "stages.1.duration=0.6",
         "--set", "stages.2.duration=0.02", "--set", "output.frames=0"],  # drawn below, once
        capture_output=True, text=True, timeout=900)
    assert proc.returncode == 0, proc.stderr
    assert "lcetaichi: note: output.snapshots = 40: kept" in proc.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["snapped"], "the test scene must snap"
    with np.load(out / "trajectory.npz") as a:
        interval = transit_interval(a["time"], a["mid_deflection"], summary["snap_time_s"])
        snap_time = a["snap_time"]
    written = render.render_run(out, frames=20)
    gif = iio.imread(out / "run.gif", index=None)
    assert len(gif) == len(written["indices"]) <= 20
    moving = in_transit(snap_time[written["indices"]], interval)
    assert moving.sum() >= 12, f"{moving.sum()} frames in transit {interval}"
    assert gif.shape[2] == 800  # readable on a laptop
    assert (out / "run.gif").stat().st_size < 3e6


# ---- render options and notices ----------------------------------------------------------------
def lcetaichi_render(folder, *args):
    return subprocess.run([sys.executable, "-m", "lcetaichi", "render", str(folder), *args],
                          capture_output=True, text=True, timeout=300)


@pytest.mark.parametrize("args, names", [
    (["--from", "99"], "--from"), (["--to", "-1"], "--to"), (["--from", "abc"], "--from"),
    (["--from", "0.8", "--to", "0.2"], "--from"), (["--dpi", "5"], "--dpi"),
    (["--dpi", "1.5"], "--dpi"), (["--size", "800"], "--size"), (["--size", "10x10"], "--size"),
    (["--frames", "-3"], "--frames"), (["--from", "nan"], "--from"),
])
def test_render_options_are_validated_in_one_line(tmp_path, args, names):
    make_run(tmp_path, snapshots=4)
    proc = lcetaichi_render(tmp_path, *args)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("lcetaichi: error: ") and names in lines[0], lines
    assert "Traceback" not in proc.stderr


def test_render_size_dpi_and_window(tmp_path):
    make_run(tmp_path, snapshots=9)
    proc = lcetaichi_render(tmp_path, "--size", "640x400", "--dpi", "80", "--from", "0.2",
                            "--to", "0.7", "--frames", "3")
    assert proc.returncode == 0, proc.stderr
    frames = sorted((tmp_path / "frames").iterdir())
    assert len(frames) == 3 and iio.imread(frames[0]).shape[:2] == (400, 640)
    default = render.render_run(tmp_path, frames=2)
    assert iio.imread(default["frames"][0]).shape[1] == 800
    times = np.linspace(0.0, 1.0, 9)[render.render_run(tmp_path, frames=3, t_from=0.2,
                                                       t_to=0.7)["indices"]]
    assert times.min() >= 0.2 and times.max() <= 0.7


def test_render_out_leaves_the_runs_own_frames(tmp_path):
    run = tmp_path / "run"
    make_run(run, snapshots=9)
    own = render.render_run(run, frames=2)
    before = {f: f.read_bytes() for f in [*own["frames"], run / "run.gif", run / "latest.png"]}
    proc = lcetaichi_render(run, "--frames", "3", "--size", "640x400", "--out", str(tmp_path / "again"))
    assert proc.returncode == 0, proc.stderr
    assert len(list((tmp_path / "again" / "frames").iterdir())) == 3
    assert (tmp_path / "again" / "run.gif").exists() and (tmp_path / "again" / "latest.png").exists()
    assert {f: f.read_bytes() for f in before} == before  # the run's own, untouched


def test_fewer_frames_than_asked_is_said_on_stderr(tmp_path):
    make_run(tmp_path, snapshots=9)
    proc = lcetaichi_render(tmp_path, "--frames", "60")
    assert proc.returncode == 0, proc.stderr
    notes = [line for line in proc.stderr.splitlines() if line.startswith("lcetaichi: note:")]
    assert notes == ["lcetaichi: note: 60 frames asked, 9 drawn: the run kept 9 snapshots; "
                     "raise output.snapshots for more"]
    quiet = lcetaichi_render(tmp_path, "--frames", "5")
    assert "note" not in quiet.stderr
    # 9 kept of output.snapshots = 40: never thinned (it thins at 40, keeping 20), so more
    # snapshots would not give more frames
    summary = json.loads((tmp_path / "summary.json").read_text())
    summary["scene"].setdefault("output", {})["snapshots"] = 40
    (tmp_path / "summary.json").write_text(json.dumps(summary))
    proc = lcetaichi_render(tmp_path, "--frames", "60")
    assert [line for line in proc.stderr.splitlines() if line.startswith("lcetaichi: note:")] == [
        "lcetaichi: note: 60 frames asked, 9 drawn: the run kept 9 snapshots; every one the run took"]
    # nothing asked: the count is the scene's, and the note says so
    summary["scene"]["output"]["frames"] = 40
    (tmp_path / "summary.json").write_text(json.dumps(summary))
    proc = lcetaichi_render(tmp_path)
    assert [line for line in proc.stderr.splitlines() if line.startswith("lcetaichi: note:")] == [
        "lcetaichi: note: output.frames = 40, 9 drawn: the run kept 9 snapshots; every one the run took"]


def test_frame_labels_time_since_light_on():
    assert render._frame_time_text(0.1, 0.5).startswith("before light")
    assert render._frame_time_text(1.73, 0.5).startswith("t = 1.230 s after light on")
    # an explicit run's light clock, compressed against the mechanics, says so; a quasi-static's not
    assert render._frame_time_text(1.73, 0.5, compression=70.7).endswith("light clock ×71")
    assert "clock" not in render._frame_time_text(1.73, 0.5, compression=1.0)


# ---- plots ------------------------------------------------------------------------------------
def test_energies_plot_in_mJ_per_cm3_with_the_kinetic_energy_on_its_own_axis():
    t = np.linspace(0, 1, 50)
    data = {"time": t, "stage": (t > 0.5).astype(int), "energy_elastic": 0 * t + 2e-3,
            "energy_nematic": 0 * t, "energy_kinetic": 1e-7 * t, "energy_dissipated": 0 * t}
    summary = {"scene": {"strip": {"length_um": 1000.0, "thickness_um": 30.0}}}
    fig = plots._figure((7, 4))
    plots._plot_energies(fig, data, summary, {0: "stage 0: dark", 1: "stage 1: light"}, "x")
    ax, ax_k = fig.axes
    assert "mJ/cm³" in ax.get_ylabel() and "kinetic" in ax_k.get_ylabel()
    elastic = next(l for l in ax.get_lines() if l.get_label() == "elastic")
    # 2e-3 J/m over 1000 µm x 30 µm = 66.7 J/m³ = 0.0667 mJ/cm³
    assert elastic.get_ydata()[0] == pytest.approx(2e-3 / 3e-8 * 1e-3)
    assert ax_k.get_lines()[0].get_ydata()[-1] == pytest.approx(1e-7 / 3e-8 * 1e-3)
    texts = [x.get_text() for x in ax.texts]
    assert "stage 0: dark" in texts and "stage 1: light" in texts
    assert ax.get_xlabel() == "time (s)"


def test_energies_plot_marks_the_snap_apart_from_the_kinetic_energy_and_names_its_clock():
    t = np.linspace(0, 1, 50)
    data = {"time": t, "stage": 0 * t.astype(int), "energy_elastic": 0 * t + 2e-3,
            "energy_nematic": 0 * t, "energy_kinetic": 1e-7 * t, "energy_dissipated": 0 * t}
    summary = {"scene": {"strip": {"length_um": 1000.0, "thickness_um": 30.0}},
               "snap_time_s": 0.6, "snap_time_after_light_s": 0.4, "light_clock_compression": 70.7}
    fig = plots._figure((7, 4))
    plots._plot_energies(fig, data, summary, {0: "stage 0: light"}, "x")
    ax, ax_k = fig.axes
    snap = next(l for l in ax.get_lines() if l.get_label() == "snap")
    kinetic = ax_k.get_lines()[0]
    assert matplotlib.colors.to_rgb(snap.get_color()) != matplotlib.colors.to_rgb(kinetic.get_color())
    assert "light's clock" in ax.get_xlabel() and "70.7" in ax.get_xlabel()
    assert "0.4 s after light-on (at 0.6 s)" in ax.get_title()


def test_one_dimensional_sweep_plots_outcome_and_snap_time(tmp_path):

    from lcetaichi.sim.sweep import plot as sweep_plot
    from lcetaichi.sim.sweep.definition import load_definition, write_definition
    from lcetaichi.sim.sweep.table import ResultsTable

    defn = load_definition(ROOT / "scenes" / "aperture-300um-45mW.toml",
                           ["stages.1.intensity_mW_cm2=20,40,60"])
    out = tmp_path / "sweep"
    write_definition(out, defn)
    table = ResultsTable(out / "results.csv", defn.columns())
    table.rewrite([])
    for p in defn.points():
        i = p.values["stages.1.intensity_mW_cm2"]
        table.append({**p.values, "index": p.index, "point": p.folder, "mask": "aperture",
                      "status": "completed", "intensity_mW_cm2": i, "width_um": 300.0,
                      "snapped": i > 30, "snap_time_s": 3.0 - i / 30 if i > 30 else None,
                      "wall_s": 1.0})
    res = sweep_plot.plot_sweep(out)
    assert res["counts"] == {"stayed": 1, "snapped": 2} and (out / "phase.png").exists()
    ax, ax_t = res["figure"].axes
    assert ax.get_ylabel() == "outcome" and "snap time (s" in ax_t.get_ylabel()
    assert "intensity" in ax_t.get_xlabel()
    xs, ts = ax_t.get_lines()[0].get_data()
    assert list(xs) == [40.0, 60.0] and list(ts) == pytest.approx([3 - 40 / 30, 1.0])
