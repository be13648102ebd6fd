"""The speed-accuracy table (issue 7, SPEC section 7): wall time against error for each knob.

    python3 benchmarks/speed_accuracy.py [--only LABELS] [--problems snap,dark,free] [--out runs/knobs]
    python3 benchmarks/speed_accuracy.py --report runs/knobs      # table + Pareto plot only

Three problems, each run as a separate `lcetaichi` process per variant (one at a time, so the
wall times are comparable; the machine's load is recorded beside them):

- snap: the headline scene (aperture 300 um, 45 mW/cm^2, start down; pre-strain, light, dark):
  outcome and snap time counted from when the light comes on, against the reference variant
  `ref` (rows 4, every knob at its most accurate default);
- dark: the dark clamped strip's mid-span deflection (clamped-dark-down), against `ref`;
- free: the free strip's steady curvature at 40 mW/cm^2 (the calibration point, `free-strip`
  command, light normal to the strip), against `ref`.

Every variant is a list of --set overrides on top of the scene; the table is rewritten after
every finished run (`knobs.json`), so a killed study keeps what it finished and a rerun skips
it (delete the entry or use --force to redo).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from lcetaichi.io import output  # noqa: E402

# label -> (knob, overrides).  `ref` is the converged reference of every problem.
K10 = "material.bulk_modulus_MPa=5.7"   # K = 10 mu (mu = 570 kPa)
K20 = "material.bulk_modulus_MPa=11.4"  # K = 20 mu
VARIANTS: dict[str, tuple[str, list[str]]] = {
    "ref": ("reference", ["mesh.rows=4"]),
    "rows2": ("rows", ["mesh.rows=2"]),
    "rows3": ("rows", ["mesh.rows=3"]),
    "rows8": ("rows", ["mesh.rows=8"]),
    "pass0.2": ("light-pass interval", ["mesh.rows=2", "light.pass_interval_rad=0.2"]),
    "pass0.5": ("light-pass interval", ["mesh.rows=2", "light.pass_interval_rad=0.5"]),
    "dt0.8": ("time-step factor", ["mesh.rows=2", "mesh.dt_factor=0.8"]),
    "K20": ("bulk modulus", ["mesh.rows=2", K20]),
    "K10": ("bulk modulus", ["mesh.rows=2", K10]),
    "R150": ("time-scale ratio", ["mesh.rows=2", "light.time_scale=150"]),
    "R100": ("time-scale ratio", ["mesh.rows=2", "light.time_scale=100"]),
    "R600": ("time-scale ratio", ["mesh.rows=2", "light.time_scale=600"]),
    "zeta0.5": ("damping", ["mesh.rows=2", "dynamics.mass_damping_ratio=0.5"]),
    "zeta2": ("damping", ["mesh.rows=2", "dynamics.mass_damping_ratio=2"]),
    "mass100": ("mass scaling", ["mesh.rows=2", "dynamics.mass_scaling=100"]),
    "col2x": ("column width", ["mesh.rows=2", "light.column_width_um=30"]),
    "f32": ("float32", ["mesh.rows=2", "mesh.float_bits=32"]),
    # combinations: the candidates for the presets
    "fast2": ("combined", ["mesh.rows=2", "light.pass_interval_rad=0.2", "mesh.dt_factor=0.8", K10,
                           "light.time_scale=150"]),
    "fast2-R300": ("combined", ["mesh.rows=2", "light.pass_interval_rad=0.2", "mesh.dt_factor=0.8",
                                K10]),
    "fast2-K49": ("combined", ["mesh.rows=2", "light.pass_interval_rad=0.2", "mesh.dt_factor=0.8",
                               "light.time_scale=150"]),
    "fast3": ("combined", ["mesh.rows=3", "light.pass_interval_rad=0.2", "mesh.dt_factor=0.8", K10,
                           "light.time_scale=150"]),
    "fast4": ("combined", ["mesh.rows=4", "light.pass_interval_rad=0.2", "mesh.dt_factor=0.8", K10,
                           "light.time_scale=150"]),
    "draft": ("preset", ["--preset", "explicit-draft"]),
    # single knobs moved away from the explicit-draft preset
    "draft+f32": ("float32", ["--preset", "explicit-draft", "mesh.float_bits=32"]),
    "draft+zeta2": ("damping", ["--preset", "explicit-draft", "dynamics.mass_damping_ratio=2"]),
    "draft+zeta0.5": ("damping", ["--preset", "explicit-draft", "dynamics.mass_damping_ratio=0.5"]),
    "draft+mass100": ("mass scaling", ["--preset", "explicit-draft", "dynamics.mass_scaling=100"]),
    "draft+col2x": ("column width", ["--preset", "explicit-draft", "light.column_width_um=30"]),
    "draft+col0.5x": ("column width", ["--preset", "explicit-draft", "light.column_width_um=7.5"]),
    "draft+pass0.5": ("light-pass interval", ["--preset", "explicit-draft", "light.pass_interval_rad=0.5"]),
    "draft+pass1": ("light-pass interval", ["--preset", "explicit-draft", "light.pass_interval_rad=1.0"]),
    "standard": ("preset", ["--preset", "explicit-standard"]),
    "fine": ("preset", ["--preset", "explicit-fine"]),
}
PROBLEMS = ("snap", "dark", "free")


def _args(overrides: list[str]) -> list[str]:
    out, it = [], iter(overrides)
    for o in it:
        if o == "--preset":
            out += ["--preset", next(it)]
        else:
            out += ["--set", o]
    return out


def snap_after_light(summary: dict) -> float | None:
    """The snap time counted from when the light came on (stage 0 of the headline scene is the
    dark relax; summaries written before `snap_time_after_light_s` existed lack that field)."""
    if summary["snap_time_s"] is None:
        return None
    return summary["snap_time_s"] - summary["stages"][0]["end_time_s"]


def run_variant(label: str, problem: str, out: Path) -> dict:
    knob, overrides = VARIANTS[label]
    run_dir = out / problem / label
    py = [sys.executable, "-m", "lcetaichi"]
    if problem == "free":
        # free-strip takes no --preset: spell the preset out (its rows last, so a later
        # mesh.rows override still wins); R and the light-pass interval do not enter the
        # quasi-static light solver
        from lcetaichi.scene.presets import PRESETS
        expanded = []
        it = iter(overrides)
        for o in it:
            expanded += list(PRESETS[next(it)]) if o == "--preset" else [o]
        free = [o for o in expanded if not o.startswith(("light.time_scale", "light.pass_interval"))]
        rows = [o.split("=")[1] for o in free if o.startswith("mesh.rows")]
        cmd = py + ["free-strip", "--intensities", "40", "--out", str(run_dir), "--no-figure",
                    "--quiet", "--rows", rows[-1] if rows else "4"]
        cmd += _args([o for o in free if not o.startswith("mesh.rows")])
    else:
        scene = "aperture-300um-45mW" if problem == "snap" else "clamped-dark-down"
        cmd = py + ["run", str(ROOT / "scenes" / f"{scene}.toml"), "--out", str(run_dir), "--force",
                    "--set", "output.render=false"] + _args(overrides)
    load = os.getloadavg()[0]
    t = time.perf_counter()
    proc = subprocess.run(cmd, capture_output=True, text=True)
    wall = time.perf_counter() - t
    row = {"label": label, "knob": knob, "problem": problem, "overrides": overrides,
           "wall_s": wall, "load_before": load, "load_after": os.getloadavg()[0], "rc": proc.returncode}
    if proc.returncode != 0:
        row["error"] = (proc.stderr.strip().splitlines() or ["?"])[-1]
        return row
    if problem == "free":
        data = json.loads(next(run_dir.glob("*.json")).read_text())
        row["value"] = data["rows"][0]["curvature_rad_per_um"]
        row["steps"] = data["rows"][0]["steps"]
    else:
        s = json.loads((run_dir / "summary.json").read_text())
        row.update(steps=s["steps"], run_wall_s=s["wall_s"], final_state=s["final_state"],
                   snapped=s["snapped"], snap_time_s=s["snap_time_s"],
                   value=snap_after_light(s) if problem == "snap" else s["mid_deflection_um"])
    return row


def report(out: Path) -> str:
    rows = json.loads((out / "knobs.json").read_text())
    ref = {r["problem"]: r for r in rows if r["label"] == "ref" and "value" in r}
    lines = ["| variant | knob | overrides | problem | wall s | value | error vs ref | outcome |",
             "|---|---|---|---|---:|---:|---:|---|"]
    for r in sorted(rows, key=lambda r: (PROBLEMS.index(r["problem"]), list(VARIANTS).index(r["label"])
                                         if r["label"] in VARIANTS else 99)):
        value, err = r.get("value"), ""
        if value is not None and r["problem"] in ref and ref[r["problem"]].get("value"):
            rv = ref[r["problem"]]["value"]
            err = f"{100.0 * (value - rv) / abs(rv):+.2f} %"
            r["error_pct"] = 100.0 * (value - rv) / abs(rv)
        outcome = ""
        if r["problem"] == "snap" and "final_state" in r:
            outcome = f"{'snaps' if r['snapped'] else 'stays'} ({r['final_state']})"
        shown = "n/a" if value is None else f"{value:.5g}"
        lines.append(f"| {r['label']} | {r['knob']} | `{' '.join(r['overrides'])}` | {r['problem']} | "
                     f"{r['wall_s']:.0f} | {shown} | {err} | {outcome or r.get('error', '')} |")
    text = "\n".join(lines)
    (out / "knobs.md").write_text(text + "\n")
    _pareto(rows, out / "pareto.png")
    return text


def _pareto(rows: list[dict], path: Path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(1, 3, figsize=(13, 4))
    for ax, problem in zip(axes, PROBLEMS):
        pts = [(r["wall_s"], abs(r["error_pct"]), r["label"]) for r in rows
               if r["problem"] == problem and "error_pct" in r and r["label"] not in ("ref", "fine")]
        if not pts:
            continue
        for w, e, lab in pts:
            ax.scatter(w, max(e, 1e-3), color="C0")
            ax.annotate(lab, (w, max(e, 1e-3)), fontsize=7, xytext=(3, 3), textcoords="offset points")
        front, best = [], float("inf")
        for w, e, lab in sorted(pts):
            if e < best:
                front.append((w, max(e, 1e-3)))
                best = e
        ax.step(*zip(*front), where="post", color="C1", label="Pareto front")
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("wall time [s]")
        ax.set_ylabel("|error| vs reference [%]")
        ax.set_title({"snap": "headline snap time", "dark": "dark clamped deflection",
                      "free": "free-strip curvature, 40 mW/cm$^2$"}[problem])
        ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", default="", help="comma-separated variant labels (default: all)")
    ap.add_argument("--problems", default=",".join(PROBLEMS))
    ap.add_argument("--out", default="runs/knobs")
    ap.add_argument("--force", action="store_true", help="redo variants already in the table")
    ap.add_argument("--report", action="store_true", help="only rebuild the table and plot")
    ap.add_argument("--revalue", action="store_true",
                    help="re-read every finished run's value from its summary (after a change of "
                         "definition)")
    ap.add_argument("--merge", action="append", default=[], metavar="DIR",
                    help="first fold DIR/knobs.json (a study run in parallel) into --out's table")
    args = ap.parse_args(argv)
    out = Path(args.out)
    table = out / "knobs.json"
    for other in args.merge:
        rows = json.loads(table.read_text()) if table.exists() else []
        for r in json.loads((Path(other) / "knobs.json").read_text()):
            rows = [q for q in rows if not (q["label"] == r["label"] and q["problem"] == r["problem"])] + [r]
        output.write_json(table, rows)
    if args.revalue and table.exists():
        rows = json.loads(table.read_text())
        for r in rows:
            path = out / r["problem"] / r["label"] / "summary.json"
            if r["problem"] == "snap" and path.exists():
                r["value"] = snap_after_light(json.loads(path.read_text()))
        output.write_json(table, rows)
    if not args.report:
        labels = [x for x in args.only.split(",") if x] or list(VARIANTS)
        problems = [p for p in args.problems.split(",") if p]
        for problem in problems:
            for label in labels:
                rows = json.loads(table.read_text()) if table.exists() else []
                if not args.force and any(r["label"] == label and r["problem"] == problem for r in rows):
                    continue
                row = run_variant(label, problem, out)
                rows = [r for r in rows if not (r["label"] == label and r["problem"] == problem)] + [row]
                output.write_json(table, rows)
                print(f"{problem:5s} {label:10s} {row['wall_s']:7.1f} s  value={row.get('value')} "
                      f"{row.get('final_state', '')} {row.get('error', '')}", flush=True)
    print(report(out))


if __name__ == "__main__":
    main()
