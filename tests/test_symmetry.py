"""The imperfection is the only asymmetry: a symmetric scene (a centred aperture with
light.mask_offset_um = 0 on the symmetric strip) runs as its own mirror image to round-off,
with either solver and every mask edge.  Mesh, sub-triangle diagonals, the light's columns and
rays, the masks and every loop's order are mirror-symmetric, so only round-off (about 1e-16,
grown by the slow sideways drift over the lit stage) tells the two halves apart; the same
measure on the default 2 µm offset is many orders larger (the check can fail)."""

import numpy as np
import pytest

from lcetaichi.scene.schema import scene_from_dict
from lcetaichi.sim import runner

ROUND_OFF = 1e-11  # of the largest coordinate (measured 3e-13); the 2 µm run's is 0.42


def _scene(solver: str, edge: str, offset_um: float):
    dynamics = {"solver": solver}
    light = {"mask_offset_um": offset_um, "mask_edge": edge}
    if solver == "explicit":  # a compressed clock and a soft bulk: a short explicit run
        dynamics["bulk_scaling"] = 0.2
        light.update(time_scale=60.0, pass_interval_rad=0.2)
    return scene_from_dict({
        "name": "mirror", "mesh": {"rows": 1}, "dynamics": dynamics, "light": light,
        "output": {"render": False, "snapshots": 12},
        "stages": [{"duration": "steady"},
                   {"mask": "aperture", "width_um": 300.0, "intensity_mW_cm2": 45.0,
                    "duration": 0.7}]})


def _partner(X) -> np.ndarray:
    """partner[i]: the node at node i's mirror image about the strip's middle (reference X)."""
    span = X[:, 0].min() + X[:, 0].max()
    index = {(round(a * 1e12), round(b * 1e12)): i for i, (a, b) in enumerate(X)}
    return np.array([index[(round((span - a) * 1e12), round(b * 1e12))] for a, b in X])


def mirror_asymmetry(out) -> float:
    """The largest distance, over every snapshot, between the strip and its mirror image about
    the vertical line through its ends' middle, relative to the largest coordinate."""
    with np.load(out / "trajectory.npz") as tr:
        X, snaps = tr["node_X"], tr["snap_x"]
    partner = _partner(X)
    ends = 0.5 * (snaps[:, :, 0].min(axis=1) + snaps[:, :, 0].max(axis=1))  # the mirror line
    dx = snaps[:, :, 0] + snaps[:, partner, 0] - 2.0 * ends[:, None]
    dy = snaps[:, :, 1] - snaps[:, partner, 1]
    return float(np.max(np.hypot(dx, dy)) / np.abs(snaps).max())


@pytest.mark.parametrize("solver,edge", [("quasistatic", "node"), ("quasistatic", "sharp"),
                                         ("quasistatic", "smooth"), ("explicit", "node")])
def test_a_symmetric_scene_is_its_own_mirror_image(tmp_path, solver, edge):
    summary = runner.run_scene(_scene(solver, edge, 0.0), tmp_path / "run", quiet=True)
    assert summary["status"] == "completed" and not summary["snapped"]  # held at the saddle side
    assert mirror_asymmetry(tmp_path / "run") < ROUND_OFF


def test_the_offset_is_what_breaks_the_mirror(tmp_path):
    runner.run_scene(_scene("quasistatic", "node", 2.0), tmp_path / "run", quiet=True)
    assert mirror_asymmetry(tmp_path / "run") > 1e4 * ROUND_OFF


def _tilted(angle_deg: float, offset_um: float):
    return scene_from_dict({
        "name": "tilted", "mesh": {"rows": 1}, "dynamics": {"solver": "quasistatic"},
        "light": {"mask_offset_um": offset_um, "angle_deg": angle_deg},
        "output": {"render": False, "snapshots": 12},
        "stages": [{"duration": "steady"},
                   {"mask": "aperture", "width_um": 300.0, "intensity_mW_cm2": 45.0,
                    "duration": 0.7}]})


def test_a_tilted_beam_and_its_mirror_image_give_mirror_image_runs(tmp_path):
    # light.angle_deg: a beam at +theta through a mask offset by +delta is the mirror image of
    # one at -theta through -delta (the beam's frame, the masks across it, every loop's order)
    runs = {}
    for sign in (1, -1):
        out = tmp_path / f"run{sign}"
        runner.run_scene(_tilted(20.0 * sign, 2.0 * sign), out, quiet=True)
        with np.load(out / "trajectory.npz") as tr:
            runs[sign] = (tr["node_X"], tr["snap_x"], tr["snap_time"])
    X, a, ta = runs[1]
    _, b, tb = runs[-1]
    np.testing.assert_allclose(ta, tb, rtol=1e-9)  # the same steps, to round-off
    partner = _partner(X)
    mid = 0.5 * (a[:, :, 0].min(axis=1) + a[:, :, 0].max(axis=1))
    dx = a[:, :, 0] + b[:, partner, 0] - 2.0 * mid[:, None]
    dy = a[:, :, 1] - b[:, partner, 1]
    # (two runs, not one: their sums run in mirrored orders, so they agree to round-off grown by
    # the drift, measured 2e-10, not bit for bit)
    assert np.max(np.hypot(dx, dy)) / np.abs(a).max() < 1e-8
    # and the tilt matters: the +theta run is not its own mirror image
    self_dx = a[:, :, 0] + a[:, partner, 0] - 2.0 * mid[:, None]
    assert np.max(np.abs(self_dx)) / np.abs(a).max() > 1e-4
