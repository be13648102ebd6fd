"""``lcetaichi threshold ... --across``: a boundary traced with synthetic runs (no FE: the
threshold module's run_point replaced), its coarse-to-fine order, boundary.json, the reuse of
finished value folders after an interruption, the refusal of a folder with another search,
and ``lcetaichi sweep plot --boundary`` drawing the crossings as error bars."""

import json
from pathlib import Path

import pytest

from lcetaichi.cli import main
from lcetaichi.sim.sweep import boundary, threshold
from lcetaichi.sim.sweep.boundary import (BOUNDARY_FILE, across_values, coarse_to_fine,
                                          parse_across, trace_boundary, value_folder)
from lcetaichi.sim.sweep.definition import load_definition, write_definition
from lcetaichi.sim.sweep.grid import Axis, SweepError
from lcetaichi.sim.sweep.plot import plot_sweep
from lcetaichi.sim.sweep.table import ResultsTable

ROOT = Path(__file__).resolve().parents[1]
SCENE = ROOT / "scenes" / "aperture-300um-45mW.toml"
KEY, ACROSS = "stages.1.intensity_mW_cm2", "stages.1.width_um"
WIDTHS = [100.0, 150.0, 200.0, 250.0, 300.0, 350.0, 400.0, 450.0, 500.0]


def snaps(width, intensity):
    """The synthetic outcome: an island of widths 150-450 µm, its threshold lowest at 300."""
    return 150 <= width <= 450 and intensity > 20 + 0.2 * abs(width - 300)


class FakeRuns:
    """A stand-in for run_point: the outcome of `snaps`, every call recorded as (width,
    intensity); ``stop_at`` (a width): KeyboardInterrupt at that width's first run."""

    def __init__(self, stop_at=None):
        self.calls, self.stop_at = [], stop_at

    def __call__(self, scene_path, overrides, out_dir, preset=None, sets=(), **kw):
        (intensity,) = overrides.values()
        width = float([s for s in sets if s.startswith(ACROSS + "=")][-1].partition("=")[2])
        if width == self.stop_at:
            raise KeyboardInterrupt
        self.calls.append((width, intensity))
        Path(out_dir).mkdir(parents=True)
        s = snaps(width, intensity)
        return {"status": "completed", "snapped": s, "final_state": "up" if s else "down",
                "initial_state": "down", "wall_s": 0.01, "error": None}

    @property
    def widths(self):
        """The widths in the order they first ran."""
        return list(dict.fromkeys(w for w, _ in self.calls))


@pytest.fixture
def fake(monkeypatch):
    runs = FakeRuns()
    monkeypatch.setattr(threshold, "run_point", runs)
    return runs


def _defn():
    return load_definition(SCENE, [Axis(KEY, (10.0, 80.0))], sets=[threshold.DEFAULT_SOLVER_OVERRIDE],
                           render=False, option="--vary")


def _trace(out, **kw):
    kw = {"tol": 2.0, "progress": False, **kw}
    return trace_boundary(_defn(), ACROSS, WIDTHS, 10.0, 80.0, out, **kw)


def test_values_order_and_folder_names():
    assert coarse_to_fine(9) == [0, 4, 8, 2, 6, 1, 3, 5, 7]
    assert coarse_to_fine(6) == [0, 4, 2, 1, 3, 5]
    assert coarse_to_fine(1) == [0] and coarse_to_fine(0) == []
    for n in range(1, 30):
        assert sorted(coarse_to_fine(n)) == list(range(n))
    assert parse_across("stages.1.width_um=100:150:12.5") == (
        ACROSS, [100.0, 112.5, 125.0, 137.5, 150.0])
    assert parse_across("mesh.rows=1:4:1") == ("mesh.rows", [1, 2, 3, 4])
    assert parse_across("strip.prestrain=0.1:0.3:0.1") == ("strip.prestrain", [0.1, 0.2, 0.3])
    assert across_values(5.0, 5.0, 1.0) == [5.0]
    assert [value_folder(ACROSS, v) for v in (100.0, 112.5, 125)] == [
        "width_um=100", "width_um=112.5", "width_um=125"]
    for text, words in [("stages.1.width_um=100:150:20", "not a whole number of steps"),
                        ("stages.1.width_um=100:150", "KEY2=A2:B2:STEP"),
                        ("stages.1.width_um=150:100:10", "above"),
                        ("stages.1.width_um=100:150:0", "STEP must be > 0"),
                        ("stages.1.width_um=100:x:10", "not a number"),
                        ("width um=1:2:1", "not a dotted scene key")]:
        with pytest.raises(SweepError, match=words):
            parse_across(text)


def test_trace_runs_coarse_to_fine_and_writes_boundary_json(tmp_path, fake):
    out = tmp_path / "trace"
    seen = []
    record = _trace(out, on_value=lambda entry, rec: seen.append(entry["value"]))
    order = [WIDTHS[i] for i in coarse_to_fine(len(WIDTHS))]
    assert fake.widths == order == seen  # 100, 300, 500, then 200, 400, then the rest
    saved = json.loads((out / BOUNDARY_FILE).read_text())
    assert saved == json.loads(json.dumps(record))
    assert saved["format"] == "lcetaichi-boundary/1" and saved["status"] == "finished"
    assert saved["scene"] == str(SCENE) and saved["key"] == KEY and saved["across"] == ACROSS
    assert saved["values"] == WIDTHS and saved["order"] == order
    assert saved["range"] == [10.0, 80.0] and saved["tol"] == 2.0 and saved["coarse"] == 5
    assert saved["overrides"] == [threshold.DEFAULT_SOLVER_OVERRIDE]  # without the width
    assert saved["solver"] == "quasistatic"
    assert sorted(p.name for p in out.iterdir()) == sorted(
        [BOUNDARY_FILE] + [f"width_um={w:g}" for w in WIDTHS])
    for w, entry in zip(WIDTHS, saved["results"]):
        assert entry["value"] == w and entry["folder"] == f"width_um={w:g}"
        assert entry["status"] == "finished" and not entry["reused"] and entry["failed"] == 0
        rec = json.loads((out / entry["folder"] / "threshold.json").read_text())
        assert rec["status"] == "finished" and rec["key"] == KEY
        assert rec["overrides"] == [threshold.DEFAULT_SOLVER_OVERRIDE, f"{ACROSS}={w!r}"]
        assert entry["points"] == len(rec["points"]) > 0
        if not 150 <= w <= 450:
            assert entry["crossings"] == []
            continue
        (c,) = entry["crossings"]
        truth = 20 + 0.2 * abs(w - 300)
        assert c["low"] <= truth <= c["high"] and c["high"] - c["low"] <= 2.0
        assert c["below"] == {"snapped": False, "final_state": "down"}
        assert c["above"] == {"snapped": True, "final_state": "up"}


def test_an_interrupted_trace_resumes_reusing_finished_values(tmp_path, fake):
    out = tmp_path / "trace"
    fake.stop_at = 200.0  # the 4th value: 100, 300 and 500 finish first
    with pytest.raises(KeyboardInterrupt):
        _trace(out)
    saved = json.loads((out / BOUNDARY_FILE).read_text())
    assert saved["status"] == "interrupted"
    status = {e["value"]: e["status"] for e in saved["results"]}
    assert status == {**{w: "pending" for w in WIDTHS}, 100.0: "finished", 300.0: "finished",
                      500.0: "finished", 200.0: "interrupted"}
    done = len(fake.calls)
    fake.stop_at = None
    record = _trace(out)  # the same command again: the three finished values are not rerun
    assert 100.0 not in fake.widths[3:] and fake.widths[3:] == [200.0, 400.0, 150.0, 250.0,
                                                                350.0, 450.0]
    assert record["status"] == "finished"
    assert [e["value"] for e in record["results"] if e["reused"]] == [100.0, 300.0, 500.0]
    assert all(e["status"] == "finished" for e in record["results"])
    n = len(fake.calls)
    assert n > done
    record = _trace(out)  # and once more: nothing runs at all
    assert len(fake.calls) == n and all(e["reused"] for e in record["results"])
    assert json.loads((out / BOUNDARY_FILE).read_text())["status"] == "finished"


def test_a_folder_with_another_search_is_refused(tmp_path, fake):
    out = tmp_path / "trace"
    _trace(out)
    n = len(fake.calls)
    with pytest.raises(SweepError, match=r"width_um=100 holds a different threshold search "
                                         r"\(tol 2.0 there, 1.0 now\).*--force"):
        _trace(out, tol=1.0)
    assert len(fake.calls) == n  # refused before any run
    record = _trace(out, tol=1.0, force=True)  # --force: the values rerun with the new tol
    assert len(fake.calls) > n and not any(e["reused"] for e in record["results"])
    # a trace of another key in the same folder, or a folder that is not a trace
    with pytest.raises(SweepError, match="holds a boundary trace of stages.1.intensity_mW_cm2 "
                                         "across stages.1.width_um"):
        trace_boundary(_defn(), "strip.prestrain", [0.2, 0.3], 10.0, 80.0, out, progress=False)
    (tmp_path / "other").mkdir()
    (tmp_path / "other" / "notes.txt").write_text("mine")
    with pytest.raises(SweepError, match="not a boundary trace folder"):
        _trace(tmp_path / "other")
    with pytest.raises(SweepError, match="also given by --set"):
        trace_boundary(load_definition(SCENE, [Axis(KEY, (10.0, 80.0))], sets=[f"{ACROSS}=300"],
                                       option="--vary"), ACROSS, WIDTHS, 10.0, 80.0,
                       tmp_path / "x", progress=False)


def test_cli_across_prints_a_line_per_value(tmp_path, fake, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    def cli(across=f"{ACROSS}=100:500:50", *more):
        return main(["threshold", str(SCENE), "--vary", KEY, "--range", "10:80", "--tol", "2",
                     "--across", across, "--quiet", *more])

    assert cli() == 0
    out = Path("runs/thresholds") / f"{SCENE.stem}_{KEY}_across_width_um"  # the default --out
    record = json.loads((out / BOUNDARY_FILE).read_text())
    assert record["status"] == "finished" and record["values"] == WIDTHS
    assert record["overrides"] == [threshold.DEFAULT_SOLVER_OVERRIDE]
    rec = json.loads((out / "width_um=100" / "threshold.json").read_text())
    assert rec["overrides"][-1] == f"{ACROSS}=100.0"  # a float key: 100 read as 100.0
    lines = capsys.readouterr().out.splitlines()
    assert [ln.split(":")[0] for ln in lines] == [f"width_um={w:g}" for w in record["order"]]
    assert lines[0] == "width_um=100: 0 crossings"
    line = lines[1]  # 300 µm: the threshold at 20 mW/cm^2
    assert line.startswith("width_um=300: 1 crossing: ") and f" < {KEY} < " in line
    assert line.endswith(" mW/cm^2 (no snap, ends down -> snapped, ends up)")
    assert cli() == 0  # resumed: every value reused, nothing run
    n = len(fake.calls)
    assert all(ln.endswith("[reused]") for ln in capsys.readouterr().out.splitlines())
    assert len(fake.calls) == n
    assert cli(f"{ACROSS}=100:500:50", "--tol", "1") == 2  # another search in the value folders: one line
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "width_um=100 holds a different threshold search" in err[0]
    assert cli(f"{ACROSS}=100:500:30") == 2
    assert "not a whole number of steps" in capsys.readouterr().err
    assert cli(f"{KEY}=10:20:5") == 2
    assert "the key the search varies" in capsys.readouterr().err
    assert cli("stages.1.widht_um=100:200:50") == 2
    assert "widht_um" in capsys.readouterr().err
    assert len(fake.calls) == n


def _sweep_folder(tmp_path):
    """The shipped aperture sweep with a hand-written finished table (no FE)."""
    defn = load_definition(ROOT / "scenes" / "sweep-aperture.toml")
    out = tmp_path / "sweep"
    write_definition(out, defn)
    table = ResultsTable(out / "results.csv", defn.columns())
    table.rewrite([])
    for p in defn.points():
        i, w = p.values[KEY], p.values[ACROSS]
        table.append({**p.values, "index": p.index, "point": p.folder, "mask": "aperture",
                      "status": "completed", "intensity_mW_cm2": i, "width_um": w,
                      "snapped": snaps(w, i), "wall_s": 1.0})
    return out


def test_sweep_plot_draws_the_boundary(tmp_path, fake, capsys):
    trace = tmp_path / "trace"
    _trace(trace)
    sweep = _sweep_folder(tmp_path)
    res = plot_sweep(sweep, tmp_path / "plot", boundaries=[trace])
    assert (tmp_path / "plot" / "phase.png").stat().st_size > 1000
    (b,) = res["report"]["boundaries"]
    assert b["label"] == "FE boundary (quasi-static)" and b["orientation"] == "horizontal"
    assert [x["value"] for x in b["bars"]] == WIDTHS[1:-1]  # one crossing each, 150..450
    assert b["drawn"] == {"bars": 7, "lines": 1}  # 7 error bars; one line joins the 7 midpoints
    assert [p[1] for p in b["lines"][0]] == WIDTHS[1:-1]
    assert [p[0] for p in b["lines"][0]] == [x["mid"] for x in b["bars"]]
    # in the figure: an error-bar container of 7 horizontal bars at the widths, in the legend
    ax = res["figure"].axes[0]
    (container,) = ax.containers
    segments = container.lines[2][0].get_segments()
    assert len(segments) == 7
    for seg, bar in zip(segments, b["bars"]):
        (x0, y0), (x1, y1) = seg
        assert y0 == y1 == bar["value"] and (x0, x1) == pytest.approx((bar["low"], bar["high"]))
    assert "FE boundary (quasi-static)" in [t.get_text() for t in ax.get_legend().get_texts()]
    assert json.loads((tmp_path / "plot" / "phase.json").read_text())["boundaries"][0]["drawn"] == b["drawn"]
    # the command line, and a boundary whose keys are not the plot's axes
    assert main(["sweep", "plot", str(sweep), "--boundary", str(trace)]) == 0
    assert "7 crossings drawn" in capsys.readouterr().err
    other = json.loads((trace / BOUNDARY_FILE).read_text())
    other["across"] = "strip.prestrain"
    (tmp_path / "other").mkdir()
    (tmp_path / "other" / BOUNDARY_FILE).write_text(json.dumps(other))
    with pytest.raises(SweepError, match="traces stages.1.intensity_mW_cm2 across strip.prestrain"):
        plot_sweep(sweep, tmp_path / "plot", boundaries=[tmp_path / "other"])
    with pytest.raises(SweepError, match="not a boundary trace folder"):
        plot_sweep(sweep, tmp_path / "plot", boundaries=[tmp_path / "plot"])
    assert main(["sweep", str(SCENE), "--boundary", str(trace)]) == 2
    assert "--boundary belong to lcetaichi sweep plot" in capsys.readouterr().err


def test_plot_joins_only_neighbours_with_the_same_count_and_swaps_axes(tmp_path, fake):
    """A trace of the width across the intensity (vertical bars), one value with two crossings
    between values with one: lines join only the runs of equal counts."""
    trace = tmp_path / "trace"
    results = []
    for v, brackets in [(20.0, [(290.0, 310.0)]), (40.0, [(250.0, 260.0)]),
                        (60.0, [(200.0, 210.0), (400.0, 410.0)]), (80.0, [(150.0, 160.0)]),
                        (100.0, [(140.0, 150.0)]), (120.0, [])]:
        results.append({"value": v, "folder": f"intensity_mW_cm2={v:g}", "status": "finished",
                        "crossings": [{"low": lo, "high": hi} for lo, hi in brackets]})
    results.append({"value": 140.0, "folder": "intensity_mW_cm2=140", "status": "pending",
                    "crossings": []})
    (trace).mkdir()
    (trace / BOUNDARY_FILE).write_text(json.dumps({
        "format": boundary.FORMAT, "key": ACROSS, "across": KEY, "status": "running",
        "overrides": ["dynamics.solver=explicit"], "results": results}))
    res = plot_sweep(_sweep_folder(tmp_path), tmp_path / "plot", boundaries=[trace])
    (b,) = res["report"]["boundaries"]
    assert b["orientation"] == "vertical" and b["label"] == "FE boundary (explicit)"
    assert len(b["bars"]) == 6 and b["drawn"]["bars"] == 6
    assert [[p[0] for p in line] for line in b["lines"]] == [[20.0, 40.0], [80.0, 100.0]]
    (x0, y0), (x1, y1) = res["figure"].axes[0].containers[0].lines[2][0].get_segments()[0]
    assert x0 == x1 == 20.0 and (y0, y1) == (290.0, 310.0)
