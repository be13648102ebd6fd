"""``lcetaichi threshold``: the bisection against synthetic outcomes with known crossings, the
search record with synthetic runs (the worker path included), one real search through the CLI
on a tiny dark clamped strip, and bad input as one line with exit code 2."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from lcetaichi.sim.sweep import threshold
from lcetaichi.sim.sweep.definition import load_definition
from lcetaichi.sim.sweep.grid import Axis
from lcetaichi.sim.sweep.threshold import find_crossings, run_threshold

from test_cli_errors import assert_one_line_error  # noqa: E402  (one line, exit code 2)

REPO = Path(__file__).resolve().parents[1]

# A clamped 200 um strip relaxed in the dark from its buckled "down" shape: at a prestrain
# well below its critical strain (~0.02 at one element row) it ends flat, well above it stays
# buckled down (docs: about 1 um against 20 um of mid-span deflection at 0.002 and 0.05).
SCENE = """
name = "tiny-threshold"
[strip]
length_um = 200.0
prestrain = 0.1
[mesh]
rows = 1
[dynamics]
max_steady_s = 0.5
[output]
render = false
[[stages]]
duration = "steady"
"""


class Calls:
    """An ``evaluate`` of a synthetic outcome ``f``, recording every call's values."""

    def __init__(self, f):
        self.f, self.calls = f, []

    def __call__(self, values):
        self.calls.append(list(values))
        return [self.f(v) for v in values]

    @property
    def values(self):
        return [v for call in self.calls for v in call]


def _check(crossings, truths, tol):
    assert len(crossings) == len(truths), crossings
    for (lo, hi, below, above), c in zip(crossings, truths):
        assert lo <= c <= hi and hi - lo <= tol, (lo, hi, c)
        assert below != above


def test_one_crossing():
    c, tol = 0.3712, 0.01
    ev = Calls(lambda x: "a" if x < c else "b")
    found = find_crossings(ev, [0.0, 0.25, 0.5, 0.75, 1.0], tol)
    _check(found, [c], tol)
    assert found[0][2:] == ("a", "b")
    assert ev.calls[0] == [0.0, 0.25, 0.5, 0.75, 1.0]  # the coarse scan first, in one call
    assert all(len(call) == 1 for call in ev.calls[1:])  # then one bracket: one midpoint a round
    assert len(ev.calls) == 1 + 5  # 0.25 -> 0.0078 in 5 halvings
    assert len(set(ev.values)) == len(ev.values)  # no value runs twice


def test_island_gives_two_crossings_bisected_together():
    c1, c2, tol = 0.33, 0.61, 0.005
    ev = Calls(lambda x: (True, "up") if c1 <= x <= c2 else (False, "down"))
    found = find_crossings(ev, [0.0, 0.25, 0.5, 0.75, 1.0], tol)
    _check(found, [c1, c2], tol)
    assert found[0][2:] == ((False, "down"), (True, "up"))
    assert found[1][2:] == ((True, "up"), (False, "down"))
    assert all(len(call) == 2 for call in ev.calls[1:])  # both brackets' midpoints in each round


def test_no_crossing_runs_only_the_coarse_scan():
    ev = Calls(lambda x: "same")
    assert find_crossings(ev, [1.0, 2.0, 3.0], 0.1) == []
    assert ev.calls == [[1.0, 2.0, 3.0]]


@pytest.mark.parametrize("c", [0.0, 1.0])
def test_crossing_at_a_range_end(c):
    tol = 0.02
    # at A: only A itself is "a"; at B: only B itself is "b"
    f = (lambda x: "a" if x <= c else "b") if c == 0.0 else (lambda x: "b" if x >= c else "a")
    found = find_crossings(Calls(f), [0.0, 0.5, 1.0], tol)
    _check(found, [c], tol)
    assert (found[0][0] == c) if c == 0.0 else (found[0][1] == c)


def test_third_outcome_splits_a_bracket():
    tol = 0.01
    ev = Calls(lambda x: "a" if x < 0.4 else ("b" if x < 0.45 else "c"))
    found = find_crossings(ev, [0.0, 1.0], tol)  # the first midpoint lands in "c"...
    _check(found, [0.4, 0.45], tol)  # ...then one lands in "b": both crossings are found
    assert [f[2:] for f in found] == [("a", "b"), ("b", "c")]


def test_integer_key_and_wide_tol():
    ev = Calls(lambda n: n >= 7)
    found = find_crossings(ev, [1, 6, 11, 16, 20], 0.5, integer=True)
    assert found == [(6, 7, False, True)] and all(isinstance(v, int) for v in ev.values)
    ev = Calls(lambda x: x > 0.3)
    assert find_crossings(ev, [0.0, 0.5, 1.0], 10.0) == [(0.0, 0.5, False, True)]
    assert len(ev.calls) == 1  # the coarse bracket is already narrower than tol
    with pytest.raises(ValueError):
        find_crossings(ev, [0.0, 1.0], 0.0)


def _tiny_scene(tmp_path):
    path = tmp_path / "tiny.toml"
    path.write_text(SCENE)
    return path


def _fake_row(c):
    def run_point(scene_path, overrides, out_dir, preset=None, **kw):
        (value,) = overrides.values()
        Path(out_dir).mkdir(parents=True)
        snapped = value > c
        (Path(out_dir) / "summary.json").write_text(json.dumps(
            {"snap_time_after_light_s": 0.5 if snapped else None}))
        return {"status": "completed", "snapped": snapped, "final_state": "up" if snapped else "down",
                "initial_state": "down", "mid_deflection_um": 1.0, "steps": 10, "wall_s": 0.25,
                "error": None}
    return run_point


def test_search_record_with_synthetic_runs_and_workers(tmp_path, monkeypatch):
    """threshold.json holds every point and crossing; with --workers the rounds of several
    points go to the sweep's run_local (here a stand-in), single points run in this process."""
    fake = _fake_row(0.4)
    local_calls = []

    def run_local(groups, workers, threads, on_row):
        local_calls.append((len(groups), workers))
        for (task,) in groups:
            on_row(task, fake(**task.kwargs))

    monkeypatch.setattr(threshold, "run_point", fake)
    monkeypatch.setattr(threshold, "run_local", run_local)
    defn = load_definition(_tiny_scene(tmp_path), [Axis("strip.prestrain", (0.1, 0.9))],
                           sets=["mesh.rows=1"], option="--vary")
    out = tmp_path / "out"
    record = run_threshold(defn, 0.1, 0.9, out, coarse=5, tol=0.01, workers=2, progress=False)
    assert local_calls == [(5, 2)]  # the coarse scan; each bisection round has one point
    saved = json.loads((out / threshold.THRESHOLD_FILE).read_text())
    assert saved == json.loads(json.dumps(record)) and saved["status"] == "finished"
    assert saved["key"] == "strip.prestrain" and saved["range"] == [0.1, 0.9] and saved["tol"] == 0.01
    assert saved["overrides"] == ["mesh.rows=1"] and saved["failed"] == 0
    values = [p["value"] for p in saved["points"]]
    assert values == sorted(values) and len(values) == 5 + 5  # 0.2 -> 0.00625 in 5 halvings
    for p in saved["points"]:
        assert p["outcome"] == {"snapped": p["value"] > 0.4, "final_state": "up" if p["value"] > 0.4 else "down"}
        assert p["snap_time_after_light_s"] == (0.5 if p["value"] > 0.4 else None)
        assert p["wall_s"] == 0.25 and (out / p["folder"] / "summary.json").exists()
    (c,) = saved["crossings"]
    assert c["low"] <= 0.4 <= c["high"] and c["width"] <= 0.01
    assert c["below"] == {"snapped": False, "final_state": "down"} and c["above"]["snapped"]
    with pytest.raises(threshold.SweepError, match="already holds a threshold search"):
        run_threshold(defn, 0.1, 0.9, out, progress=False)


def _cli(*args, cwd, timeout=60):
    env = dict(os.environ, PYTHONPATH=str(REPO))
    return subprocess.run([sys.executable, "-m", "lcetaichi", "threshold", *map(str, args)],
                          cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout)


def test_cli_finds_the_buckling_threshold_of_a_dark_strip(tmp_path):
    """4 tiny runs (a few seconds each): flat at 0.002, down at 0.05, bisected to 0.015."""
    scene, out = _tiny_scene(tmp_path), tmp_path / "thr"
    res = _cli(scene, "--vary", "strip.prestrain", "--range", "0.002:0.05", "--coarse", "2",
               "--tol", "0.015", "--preset", "draft", "--set", "mesh.rows=1", "--out", out,
               cwd=tmp_path, timeout=300)
    assert res.returncode == 0, res.stderr[-3000:]
    rec = json.loads((out / "threshold.json").read_text())
    assert rec["status"] == "finished" and rec["preset"] == "draft" and rec["failed"] == 0
    assert rec["scene"] == str(scene.resolve())
    assert rec["overrides"] == [threshold.DEFAULT_SOLVER_OVERRIDE, "mesh.rows=1"]  # quasi-static by default
    ends = {p["value"]: p["outcome"] for p in rec["points"]}
    assert ends[0.002] == {"snapped": False, "final_state": "flat"}
    assert ends[0.05] == {"snapped": False, "final_state": "down"}
    crossings = rec["crossings"]
    assert crossings and all(0.002 <= c["low"] < c["high"] <= 0.05 and c["width"] <= 0.015
                             for c in crossings)
    assert crossings[0]["below"] == ends[0.002] and crossings[-1]["above"] == ends[0.05]
    for a, b in zip(crossings, crossings[1:]):  # a third outcome between: the crossings chain
        assert a["above"] == b["below"] and a["high"] <= b["low"]
    for p in rec["points"]:
        assert p["status"] == "completed" and p["wall_s"] > 0
        summary = json.loads((out / p["folder"] / "summary.json").read_text())
        assert summary["scene"]["strip"]["prestrain"] == p["value"]
        assert summary["scene"]["mesh"]["rows"] == 1 and summary["scene"]["output"]["render"] is False
    lines = [ln for ln in res.stdout.splitlines() if "< strip.prestrain <" in ln]
    assert len(lines) == len(crossings)
    c = crossings[0]
    assert lines[0].startswith(f"  {c['low']:.4g} < strip.prestrain < {c['high']:.4g}: ")


def test_help_says_the_default_tol(tmp_path):
    res = _cli("--help", cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    text = " ".join(res.stdout.split())
    assert "default: 1% of B - A" in text and "--vary KEY" in text and "--range A:B" in text


@pytest.mark.parametrize("args, words", [
    (["--vary", "strip.prestrian", "--range", "0:0.1"], ["--vary strip.prestrian", "did you mean"]),
    (["--vary", "strip.prestrain", "--range", "0:1.5"], ["strip.prestrain", ">= 0 and < 1"]),
    (["--vary", "stages.3.duration", "--range", "0.1:1"], ["stages.3.duration", "from 0 to 1"]),
    (["--vary", "strip.prestrain", "--range", "0.2:0.1"], ["--range", "A must be less than B"]),
    (["--vary", "strip.prestrain", "--range", "0.1"], ["--range", "A:B"]),
    (["--vary", "strip.prestrain", "--range", "0:x"], ["--range", "not a number"]),
    (["--vary", "strip.prestrain", "--range", "0:0.1", "--tol", "0"], ["--tol", "> 0"]),
    (["--vary", "strip.prestrain", "--range", "0:0.1", "--tol=-1e-3"], ["--tol", "> 0"]),
    (["--vary", "strip.prestrain", "--range", "0:0.1", "--coarse", "1"], ["--coarse", ">= 2"]),
    (["--vary", "strip.initial", "--range", "0:1"], ["strip.initial", "down"]),
    (["--range", "0:1"], ["--vary"]),
], ids=["unknown_key", "out_of_range", "bad_stage", "reversed", "one_number", "not_number",
        "tol_zero", "tol_negative", "coarse_one", "not_numeric_key", "no_vary"])
def test_bad_input_is_one_line_before_taichi(tmp_path, args, words):
    scene = _tiny_scene(tmp_path)
    res = _cli(scene, *args, cwd=tmp_path)
    assert_one_line_error(res, *words)
    assert "[Taichi]" not in res.stdout  # refused before Taichi was imported
    assert not (tmp_path / "runs").exists()
