"""The quasi-static solver against the explicit one (docs/quasistatic.md has the tables).

    python benchmarks/quasistatic.py equivalence OUT   # every shipped scene in both modes, explicit-draft knobs
    python benchmarks/quasistatic.py rlimit OUT        # explicit R = 150, 300, 600 vs quasi-static
    python benchmarks/quasistatic.py mesh OUT          # quasi-static rows 2, 3, 4, 6
    python benchmarks/quasistatic.py mesh-offset OUT   # the same, node mask edges, 8 um offset
    python benchmarks/quasistatic.py timing OUT        # time to answer, end to end, render off
    python benchmarks/quasistatic.py table OUT         # print the markdown tables of OUT/*.json
    ... --explicit-from DIR    # equivalence / rlimit: the explicit rows of an earlier OUT (the
                               # explicit solver unchanged since), only the quasi-static ones run

Every run goes through the CLI (`python -m lcetaichi run ... --quiet`), one at a time, and is
timed as a whole process (Taichi start and kernel compilation included).  Results go to
OUT/<part>.json, rewritten after each run, so a long part can be read while it runs.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
SCENES = sorted(p for p in (ROOT / "scenes").glob("*.toml") if not p.name.startswith("sweep-"))
HEADLINE = ROOT / "scenes" / "aperture-300um-45mW.toml"
QS = ["--set", "dynamics.solver=quasistatic"]
FIELDS = ("status", "final_state", "initial_state", "snapped", "snap_time_after_light_s",
          "fold_time_after_light_s", "mid_deflection_um", "curvature_rad_per_um", "length_ratio",
          "thickness_ratio", "newton_steps", "dynamic_steps", "steps", "message")


def run(scene: Path, out: Path, *args: str) -> dict:
    """One run through the CLI; its summary's FIELDS, the wall time of the whole process and
    the lateral drift of the mid-span before the snap (or over the run)."""
    cmd = [sys.executable, "-m", "lcetaichi", "run", str(scene), "--out", str(out), "--force",
           "--quiet", "--set", "output.render=false", *args]
    t = time.perf_counter()
    proc = subprocess.run(cmd, capture_output=True, text=True)
    wall = time.perf_counter() - t
    row = {"scene": scene.stem, "args": list(args), "wall_s": wall, "rc": proc.returncode,
           "folder": str(out)}
    try:
        summary = json.loads((out / "summary.json").read_text())
        row.update({k: summary.get(k) for k in FIELDS})
        row.update(drift(out, summary))
    except (OSError, ValueError, KeyError) as err:
        row["error"] = f"{err}; {proc.stderr[-400:]}"
    return row


def drift(out: Path, summary: dict) -> dict:
    """The mid-span's sideways drift from light-on to the start of the transit (io.transit: the
    last sample before the crossing with |deflection| still half the final state's), the same
    window for both solvers; without a snap, to the end of the lit stage."""
    from lcetaichi.io.transit import transit_interval
    with np.load(out / "trajectory.npz") as tr:
        time_s, mid_x, defl = tr["time"], tr["mid_x"], tr["mid_deflection"]
    t_on = summary.get("light_on_s") or 0.0
    span = transit_interval(time_s, defl, summary.get("snap_time_s"))
    t_end = span[0] if span else time_s[-1]
    before = (time_s >= t_on) & (time_s <= t_end)
    if not before.any():
        return {}
    return {"drift_before_snap_um": float((mid_x[before][-1] - mid_x[before][0]) * 1e6),
            "transit_start_after_light_s": float(t_end - t_on) if span else None}


def redo_drift(out: Path) -> None:
    """Recompute the drift of every saved row from its run folder (after a change of its
    definition)."""
    for path in out.glob("*.json"):
        rows = json.loads(path.read_text())
        for i, r in enumerate(rows):
            folder = r.get("folder") or str(out / "runs" / {
                "rlimit": f"rlimit-R{r.get('R')}" if isinstance(r.get("R"), int) else f"rlimit-qs-{i}",
                "timing": f"timing-{i}", "mesh": f"mesh-{r['scene']}-{r.get('rows')}",
                "equivalence": f"{r['scene']}-{r.get('mode')}"}[path.stem])
            if folder and (Path(folder) / "summary.json").exists():
                r.update(drift(Path(folder), json.loads((Path(folder) / "summary.json").read_text())))
        path.write_text(json.dumps(rows, indent=1))


def save(out: Path, part: str, rows: list) -> None:
    (out / f"{part}.json").write_text(json.dumps(rows, indent=1))


def earlier(explicit_from: Path | None, part: str, keep) -> list:
    """The rows of an earlier OUT's part that `keep` selects (none without explicit_from)."""
    if explicit_from is None:
        return []
    return [r for r in json.loads((explicit_from / f"{part}.json").read_text()) if keep(r)]


def part_equivalence(out: Path, explicit_from: Path | None = None) -> None:
    old = {r["scene"]: r for r in earlier(explicit_from, "equivalence", lambda r: r["mode"] == "explicit")}
    rows = []
    for scene in SCENES:
        for mode, args in (("explicit", []), ("quasistatic", QS)):
            if mode == "explicit" and scene.stem in old:
                row = old[scene.stem]
            else:
                row = run(scene, out / "runs" / f"{scene.stem}-{mode}", "--preset", "explicit-draft", *args)
            row["mode"] = mode
            rows.append(row)
            save(out, "equivalence", rows)


def part_rlimit(out: Path, explicit_from: Path | None = None) -> None:
    rows = earlier(explicit_from, "rlimit", lambda r: isinstance(r["R"], int))
    base = ["--preset", "explicit-draft"]
    for R in (150, 300, 600):
        if any(r["R"] == R for r in rows):
            continue
        row = run(HEADLINE, out / "runs" / f"rlimit-R{R}", *base, "--set", f"light.time_scale={R}")
        row["R"] = R
        rows.append(row)
        save(out, "rlimit", rows)
    for label, extra in (("quasistatic, draft knobs (K x 0.2)", []),
                         ("quasistatic, K x 1", ["--set", "dynamics.bulk_scaling=1"])):
        row = run(HEADLINE, out / "runs" / f"rlimit-qs-{len(rows)}", *base, *QS, *extra)
        row["R"] = label
        rows.append(row)
        save(out, "rlimit", rows)


def part_mesh(out: Path) -> None:
    rows = []
    for rows_ in (2, 3, 4, 6):
        for scene in (HEADLINE, ROOT / "scenes" / "clamped-dark-down.toml"):
            row = run(scene, out / "runs" / f"mesh-{scene.stem}-{rows_}", *QS, "--set", f"mesh.rows={rows_}")
            row["rows"] = rows_
            rows.append(row)
            save(out, "mesh", rows)


def part_mesh_offset(out: Path) -> None:
    """The snap time's mesh convergence once the imperfection dominates the mesh's own
    asymmetries: node mask edges and an 8 um mask offset (the default 2 um leaves the fold
    time steeply dependent on the asymmetry; docs/quasistatic.md, mesh convergence)."""
    rows = []
    for rows_ in (2, 3, 4, 6):
        row = run(HEADLINE, out / "runs" / f"mesh-offset-{rows_}", *QS, "--set", f"mesh.rows={rows_}",
                  "--set", 'light.mask_edge="node"', "--set", "light.mask_offset_um=8")
        row["rows"] = rows_
        rows.append(row)
        save(out, "mesh-offset", rows)


def part_timing(out: Path) -> None:
    rows = []
    cases = [("headline, rows 4", HEADLINE, ["--set", "mesh.rows=4"]),
             ("headline, rows 2", HEADLINE, ["--set", "mesh.rows=2"]),
             ("dark clamped, rows 4", ROOT / "scenes" / "clamped-dark-down.toml", ["--set", "mesh.rows=4"]),
             ("headline 500 um, rows 4", ROOT / "scenes" / "aperture-500um-45mW.toml", ["--set", "mesh.rows=4"])]
    for label, scene, args in cases:
        row = run(scene, out / "runs" / f"timing-{len(rows)}", *QS, *args)
        row["case"] = label
        rows.append(row)
        save(out, "timing", rows)


def fmt(v, digits=4):
    if v is None:
        return "-"
    if isinstance(v, float):
        return f"{v:.{digits}g}"
    return str(v)


def print_tables(out: Path) -> None:
    eq = out / "equivalence.json"
    if eq.exists():
        rows = json.loads(eq.read_text())
        by = {}
        for r in rows:
            by.setdefault(r["scene"], {})[r["mode"]] = r
        print("| scene | explicit (explicit-draft) | quasi-static (explicit-draft knobs) | snap after light-on, s (expl. / q-s) | wall s (expl. / q-s) |")
        print("|---|---|---|---|---|")
        for scene, modes in by.items():
            e, q = modes.get("explicit", {}), modes.get("quasistatic", {})

            def outcome(r):
                if r.get("status") != "completed":
                    return f"{r.get('status')}: {(r.get('message') or r.get('error') or '')[:60]}"
                return f"{r['initial_state']} -> {r['final_state']}" + (" (snap)" if r["snapped"] else "")
            print(f"| {scene} | {outcome(e)} | {outcome(q)} | {fmt(e.get('snap_time_after_light_s'))} / "
                  f"{fmt(q.get('snap_time_after_light_s'))} | {fmt(e.get('wall_s'), 3)} / {fmt(q.get('wall_s'), 3)} |")
    for part, key in (("rlimit", "R"), ("mesh", "rows"), ("mesh-offset", "rows"), ("timing", "case")):
        path = out / f"{part}.json"
        if not path.exists():
            continue
        print(f"\n{part}:\n| {key} | scene | snap after light-on s | fold after light-on s | mid-span um | "
              f"drift before snap um | Newton steps | dynamic steps | wall s |")
        print("|---|---|---|---|---|---|---|---|---|")
        for r in json.loads(path.read_text()):
            print(f"| {r[key]} | {r['scene']} | {fmt(r.get('snap_time_after_light_s'), 6)} | "
                  f"{fmt(r.get('fold_time_after_light_s'), 6)} | {fmt(r.get('mid_deflection_um'), 5)} | "
                  f"{fmt(r.get('drift_before_snap_um'), 3)} | {fmt(r.get('newton_steps'))} | "
                  f"{fmt(r.get('dynamic_steps'))} | {fmt(r.get('wall_s'), 3)} |")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("part", choices=["equivalence", "rlimit", "mesh", "mesh-offset", "timing", "table", "all",
                                         "redo-drift"])
    parser.add_argument("out", type=Path)
    parser.add_argument("--explicit-from", type=Path, metavar="DIR",
                        help="equivalence / rlimit: reuse the explicit rows of an earlier OUT")
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    parts = {"equivalence": part_equivalence, "rlimit": part_rlimit, "mesh": part_mesh,
             "mesh-offset": part_mesh_offset, "timing": part_timing}
    if args.part == "table":
        print_tables(args.out)
    elif args.part == "redo-drift":
        redo_drift(args.out)
        print_tables(args.out)
    elif args.part == "all":
        for name in ("timing", "rlimit", "mesh", "equivalence"):
            parts[name](args.out)
        print_tables(args.out)
    else:
        if args.part in ("equivalence", "rlimit"):
            parts[args.part](args.out, args.explicit_from)
        else:
            parts[args.part](args.out)
        print_tables(args.out)


if __name__ == "__main__":
    main()
