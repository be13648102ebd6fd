"""Frames follow the cis field and the light; GIFs, run renders and live snapshots are written
atomically.  Synthetic meshes and run folders only (numpy; no FE run)."""

import json
import math
import subprocess
import sys
import textwrap
from pathlib import Path
from types import SimpleNamespace

import imageio.v3 as iio
import numpy as np
import pytest
from matplotlib import colormaps

from lcetaichi.io import render
from lcetaichi.io.bands import Bands, SceneLight
from lcetaichi.fe.mesh import build_strip_mesh, sub_triangles
from lcetaichi.io.output import write_json, write_npz

L, H = 1000e-6, 200e-6  # a thick strip, so it covers many pixels
VIEW = (-100e-6, 1100e-6, -450e-6, 350e-6)


@pytest.fixture(scope="module")
def strip():
    return build_strip_mesh(L, H, rows=2)


def frame(mesh, cis, **kw):
    kw.setdefault("view", VIEW)
    return render.render_frame(mesh.node_X, mesh.elem_nodes, mesh.node_X, cis, 0.5, **kw)


def cmap_rgb(value):
    return 255.0 * np.array(colormaps[render.CMAP](value)[:3])


@pytest.fixture(scope="module")
def strip_box(strip):
    """Pixel bounding box (r0, r1, c0, c1) of the flat strip: where cis 0 and 1 differ."""
    n = strip.node_count
    diff = np.abs(frame(strip, np.zeros(n)).astype(int) - frame(strip, np.ones(n)).astype(int))
    rows, cols = np.nonzero(diff.sum(axis=2) > 60)
    return rows.min(), rows.max(), cols.min(), cols.max()


def interior(image, box, margin=3):
    r0, r1, c0, c1 = box
    return image[r0 + margin:r1 - margin + 1, c0 + margin:c1 - margin + 1].astype(float)


def test_frame_is_an_rgb_image_of_the_requested_size(strip):
    image = frame(strip, np.zeros(strip.node_count), size=(6, 2.5), dpi=80)
    assert image.shape == (200, 480, 3) and image.dtype == np.uint8


def test_strip_box_is_the_strip(strip, strip_box):
    r0, r1, c0, c1 = strip_box
    width, height = c1 - c0 + 1, r1 - r0 + 1
    assert width > 100 and height > 15
    assert width / height == pytest.approx(L / H, rel=0.1)  # equal aspect


def test_uniform_field_gives_one_colour_inside_the_strip(strip, strip_box):
    inside = interior(frame(strip, np.full(strip.node_count, 0.5)), strip_box)
    spread = inside.reshape(-1, 3).std(axis=0)
    assert np.all(spread < 2.0), f"colour spread {spread} inside a uniform strip"
    mean = inside.reshape(-1, 3).mean(axis=0)
    assert np.allclose(mean, cmap_rgb(0.5), atol=6), (mean, cmap_rgb(0.5))


def test_half_lit_strip_gives_two_colours_split_near_the_middle(strip, strip_box):
    cis = (strip.node_X[:, 0] < 0.5 * L).astype(float)
    inside = interior(frame(strip, cis), strip_box)
    columns = inside.mean(axis=0)  # (W, 3) mean colour of each pixel column
    yellow, blue = cmap_rgb(1.0), cmap_rgb(0.0)
    near_yellow = np.linalg.norm(columns - yellow, axis=1) < np.linalg.norm(columns - blue, axis=1)
    w = len(columns)
    assert np.allclose(columns[: w // 4], yellow, atol=8)
    assert np.allclose(columns[-w // 4:], blue, atol=8)
    switch = np.nonzero(near_yellow[:-1] != near_yellow[1:])[0]
    assert len(switch) == 1, "one boundary between the two colours"
    assert abs(switch[0] / w - 0.5) < 0.05, f"boundary at {switch[0] / w:.3f} of the strip's width"


def test_light_is_drawn_below_the_strip_where_lit_only(strip, strip_box):
    r0, r1, c0, c1 = strip_box
    per_px = L / (c1 - c0 + 1)
    lit, screens = [(0.0, 0.5 * L)], [(0.5 * L, math.inf), (-math.inf, 0.0)]
    image = frame(strip, np.zeros(strip.node_count), lit=lit, screens=screens).astype(float)
    row = r1 + int(100e-6 / per_px)  # 100 um below the strip
    left = image[row, c0 + (c1 - c0) // 4]
    right = image[row, c0 + 3 * (c1 - c0) // 4]
    assert np.all(right > 250), "no light where the mask is opaque"
    assert left.mean() < 245 and left[2] > left[1], f"violet beam expected, got {left}"
    # the screen: dark bar near the bottom under the opaque half only
    bottom = image[r1 + 4:, c0 + 3 * (c1 - c0) // 4].mean(axis=1)
    assert bottom.min() < 60
    assert image[r1 + 4:, c0 + (c1 - c0) // 4].mean(axis=1).min() > 100


def test_frame_never_uses_pyplot():
    # a fresh interpreter: in this one another module may have imported pyplot already
    code = textwrap.dedent("""
        import sys
        import numpy as np
        from lcetaichi.io import render
        from lcetaichi.fe.mesh import build_strip_mesh
        m = build_strip_mesh(1e-3, 2e-4, rows=2)
        render.render_frame(m.node_X, m.elem_nodes, m.node_X, np.zeros(m.node_count), 0.5,
                            lit=[(0.0, 5e-4)], screens=[(5e-4, 1.0)], material=[(2e-4, 4e-4)],
                            clamps=[(0.0, 1e-4), (1e-3, 1e-4)], title="x")
        assert "matplotlib.pyplot" not in sys.modules, "render_frame imported pyplot"
        print("ok")
    """)
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=300, cwd=Path(__file__).resolve().parent.parent)
    assert done.returncode == 0 and done.stdout.strip() == "ok", done.stderr


def test_sub_triangles_cover_each_element_once(strip):
    tris = sub_triangles(strip.elem_nodes)
    assert tris.shape == (8 * strip.elem_count, 3)
    p = strip.node_X[tris]
    area = 0.5 * ((p[:, 1, 0] - p[:, 0, 0]) * (p[:, 2, 1] - p[:, 0, 1])
                  - (p[:, 2, 0] - p[:, 0, 0]) * (p[:, 1, 1] - p[:, 0, 1]))
    assert np.all(area > 0), "counter-clockwise"
    assert area.sum() == pytest.approx(L * H)
    edges = render.boundary_edges(tris)
    gx, gy = strip.grid_shape
    assert len(edges) == 2 * (gx - 1) + 2 * (gy - 1)


# --------------------------------------------------------------------------------------------
# Masks from the scene echo

def scene_raw(**stage):
    base = {"light": "on", "intensity_mW_cm2": 45.0, "mask": "uniform", "width_um": None,
            "center_um": None, "intervals_um": None, "ramp_s": 0.0, "start_width_um": None,
            "cis_fraction": None}
    return {"name": "synthetic",
            "strip": {"length_um": 1000.0, "thickness_um": 30.0, "boundary": "clamped",
                      "prestrain": 0.3},
            "output": {"frames": 4},
            "stages": [{**base, "light": "off", "intensity_mW_cm2": 0.0}, {**base, **stage}]}


def bands_of(raw, stage, t_stage=0.0):
    """The renderer's light for a stage of a synthetic clamped scene, on its flat strip."""
    mesh = build_strip_mesh(1000e-6, 30e-6, rows=1)
    x = mesh.node_X * [1.0 - raw["strip"]["prestrain"], 1.0]
    return SceneLight(raw, mesh.node_X).bands(stage, x, t_stage)


def test_bands_of_each_mask():
    um = 1e-6
    inf = math.inf

    def raw(**stage):
        r = scene_raw(**stage)
        r["light"] = {"mask_offset_um": 0.0}
        return r

    assert bands_of(raw(), 0) == Bands([], [], None)  # dark stage
    assert bands_of(raw(), 1) == Bands([(-inf, inf)], [], None)
    b = bands_of(raw(mask="aperture", width_um=300.0), 1)
    assert b.lit == [(pytest.approx(200 * um), pytest.approx(500 * um))]  # between the clamps
    assert b.screens == [(-inf, b.lit[0][0]), (b.lit[0][1], inf)]
    shifted = bands_of(scene_raw(mask="aperture", width_um=300.0), 1)  # default mask offset 2 um
    assert shifted.lit == [(pytest.approx(202 * um), pytest.approx(502 * um))]
    b = bands_of(raw(mask="screen", width_um=100.0, center_um=300.0), 1)
    assert b.screens == [(pytest.approx(250 * um), pytest.approx(350 * um))]
    assert b.lit == [(-inf, b.screens[0][0]), (b.screens[0][1], inf)]
    b = bands_of(raw(mask="intervals",
                     intervals_um=[[400.0, 500.0], [0.0, 100.0], [90.0, 150.0]]), 1)
    assert b.lit == [(0.0, pytest.approx(150 * um)),
                     (pytest.approx(400 * um), pytest.approx(500 * um))]
    assert len(b.screens) == 3 and b.screens[0][0] == -inf and b.screens[-1][1] == inf
    b = bands_of(raw(mask="material", width_um=200.0), 1)
    assert b.lit == [(-inf, inf)] and b.screens == []
    assert b.material == [(pytest.approx(400 * um), pytest.approx(600 * um))]
    ramp = raw(mask="aperture", width_um=300.0, start_width_um=100.0, ramp_s=2.0)
    lit = bands_of(ramp, 1, t_stage=1.0).lit
    assert lit[0][1] - lit[0][0] == pytest.approx(200 * um)
    lit = bands_of(ramp, 1, t_stage=5.0).lit
    assert lit[0][1] - lit[0][0] == pytest.approx(300 * um)
    assert bands_of(raw(intensity_mW_cm2=0.0), 1) == Bands([], [], None)


def test_stage_start_times():
    starts = render.stage_start_times([0.0, 1.0, 2.0, 3.0, 4.0], [0, 0, 1, 1, 2])
    assert starts == {0: 0.0, 1: 1.0, 2: 3.0}


# --------------------------------------------------------------------------------------------
# Files: GIF, whole runs, live snapshots

def no_temp_files(folder):
    return [p.name for p in folder.rglob("*") if p.name.endswith(".tmp")]


def test_gif_has_the_requested_frames_and_is_written_atomically(tmp_path):
    images = [np.full((40, 60, 3), 40 * k, dtype=np.uint8) for k in range(5)]
    path = render.write_gif(tmp_path / "movie.gif", images, fps=5)
    frames = iio.imread(path, index=None)
    assert frames.shape[:3] == (5, 40, 60)
    assert [p.name for p in tmp_path.iterdir()] == ["movie.gif"]


def test_png_round_trip(tmp_path):
    image = np.random.default_rng(0).integers(0, 255, (30, 50, 3), dtype=np.uint8)
    render.save_png(tmp_path / "a.png", image)
    assert np.array_equal(iio.imread(tmp_path / "a.png")[..., :3], image)
    assert no_temp_files(tmp_path) == []


def make_run(folder, snapshots=6, stage=None):
    """A synthetic run folder in the layout of recorder.Recorder.arrays (clamped, 0 prestrain)."""
    mesh = build_strip_mesh(300e-6, 30e-6, rows=1)
    X = mesh.node_X
    t = np.linspace(0.0, 1.0, snapshots)
    bow = np.sin(np.pi * X[:, 0] / 300e-6)
    snap_x = np.stack([X + np.column_stack([0 * bow, -40e-6 * k * bow]) for k in t])
    snap_cis = np.stack([np.full(mesh.node_count, k) for k in t])
    samples = np.linspace(0.0, 1.0, 4 * snapshots)
    stage_of_sample = (samples > 0.3).astype(np.int32)
    write_npz(folder / "trajectory.npz", time=samples, mid_x=np.full_like(samples, 150e-6),
              mid_y=15e-6 - 40e-6 * samples, mid_deflection=-40e-6 * samples,
              stage=stage_of_sample, energy_elastic=samples, energy_nematic=0 * samples,
              energy_kinetic=0 * samples, energy_dissipated=0 * samples, residual=0 * samples,
              snap_time=t, snap_x=snap_x, snap_cis=snap_cis,
              snap_stage=(t > 0.3).astype(np.int32), node_X=X, elem_nodes=mesh.elem_nodes,
              grid_shape=np.array(mesh.grid_shape), mid_surface=mesh.mid_surface,
              midspan_node=np.array(mesh.midspan_node))
    raw = scene_raw(**(stage or {"mask": "aperture", "width_um": 100.0}))
    raw["strip"].update(length_um=300.0, prestrain=0.0)
    write_json(folder / "summary.json", {"name": "synthetic", "scene": raw})
    return mesh, raw


def test_render_run_writes_frames_gif_and_latest(tmp_path):
    make_run(tmp_path, snapshots=6)
    (tmp_path / "frames").mkdir()
    (tmp_path / "frames" / "frame_0009.png").write_bytes(b"stale")
    written = render.render_run(tmp_path, frames=3)
    names = sorted(p.name for p in (tmp_path / "frames").iterdir())
    assert names == ["frame_0000.png", "frame_0001.png", "frame_0002.png"]
    assert len(iio.imread(tmp_path / "run.gif", index=None)) == 3
    assert (tmp_path / "latest.png").exists()
    assert no_temp_files(tmp_path) == []
    assert written["ms_per_frame"] > 0
    # frames share one size (fixed view box)
    shapes = {iio.imread(p).shape for p in (tmp_path / "frames").iterdir()}
    assert len(shapes) == 1


def test_frames_from_run_picks_snapshots_evenly_in_time(tmp_path):
    make_run(tmp_path, snapshots=9)
    run = render._RunFrames(tmp_path)
    assert run.indices(3) == [0, 4, 8]
    assert run.indices(20) == list(range(9))  # never more than the distinct snapshots
    assert len(render.frames_from_run(tmp_path, 2)) == 2


class FakeRecorder:
    def __init__(self, mesh):
        self.mesh = mesh
        self.traj = SimpleNamespace(time=[], stage=[], snap_time=[], snap_x=[], snap_cis=[],
                                    snap_stage=[])

    def add(self, t, stage, snapshot=True):
        tr = self.traj
        tr.time.append(t)
        tr.stage.append(stage)
        if snapshot:
            tr.snap_time.append(t)
            tr.snap_x.append(self.mesh.node_X - [0.0, 10e-6 * t])
            tr.snap_cis.append(np.full(self.mesh.node_count, min(t, 1.0)))
            tr.snap_stage.append(stage)


def test_live_renderer_throttles_and_numbers_snapshots(tmp_path):
    mesh, raw = make_run(tmp_path)
    clock = [0.0]
    live = render.LiveRenderer(tmp_path, raw, every_wall_s=2.0, clock=lambda: clock[0])
    sim, rec = SimpleNamespace(mesh=mesh, mech_per_second=1.0), FakeRecorder(mesh)
    rec.add(0.0, 0)
    live(sim, rec)  # first call draws
    assert (tmp_path / "latest.png").exists()
    assert (tmp_path / "snapshots" / "snap_0000.png").exists()
    rec.add(0.1, 0)
    clock[0] = 1.0
    live(sim, rec)  # too soon
    assert not (tmp_path / "snapshots" / "snap_0001.png").exists()
    clock[0] = 2.5
    live(sim, rec)  # new snapshot, time is up
    assert (tmp_path / "snapshots" / "snap_0001.png").exists()
    rec.add(0.2, 1, snapshot=False)
    clock[0] = 5.0
    live(sim, rec)  # no new snapshot: nothing to draw
    assert not (tmp_path / "snapshots" / "snap_0002.png").exists()
    rec.add(0.3, 1)
    live.finish(sim, rec)  # regardless of the clock
    assert sorted(p.name for p in (tmp_path / "snapshots").iterdir()) == [
        "snap_0000.png", "snap_0001.png", "snap_0002.png"]
    assert len(live.ms_per_frame) == 3 and live.error is None
    assert no_temp_files(tmp_path) == []
    latest = iio.imread(tmp_path / "latest.png")
    assert np.array_equal(latest, iio.imread(tmp_path / "snapshots" / "snap_0002.png"))


def test_live_renderer_error_switches_it_off_with_a_warning(tmp_path):
    mesh, raw = make_run(tmp_path)
    live = render.LiveRenderer(tmp_path, raw)
    rec = FakeRecorder(mesh)
    rec.add(0.0, 5)  # a stage the scene does not have
    with pytest.warns(RuntimeWarning, match="live rendering switched off"):
        live(SimpleNamespace(mesh=mesh, mech_per_second=1.0), rec)
    assert live.error is not None
    rec.add(0.1, 0)
    live(SimpleNamespace(mesh=mesh, mech_per_second=1.0), rec)  # stays off
    assert not (tmp_path / "latest.png").exists()


def test_render_command(tmp_path, capsys):
    from lcetaichi import cli
    make_run(tmp_path, snapshots=3)
    assert cli.main(["render", str(tmp_path), "--frames", "2"], commands=["lcetaichi.io.render"]) == 0
    assert len(iio.imread(tmp_path / "run.gif", index=None)) == 2
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["name"] == "synthetic"
