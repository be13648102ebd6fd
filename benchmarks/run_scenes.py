"""Run shipped scenes at a preset and tabulate their outcomes and wall times:

    python3 benchmarks/run_scenes.py --preset draft [--only aperture-300um-45mW,...] [--out runs/scenes]

Each scene runs in its own process (`lcetaichi run`), one after another; a table
(`outcomes.csv`, `outcomes.json`) is rewritten after every scene, so a killed batch keeps what
it finished.
"""

import argparse
import csv
import io
import json
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from lcetaichi.io import output  # noqa: E402

FIELDS = ["scene", "preset", "status", "initial_state", "final_state", "snapped", "snap_time_s",
          "snap_time_after_light_s", "energy_release_mJ_cm3", "mid_deflection_um", "steps", "wall_s",
          "message"]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--preset", default="draft")
    ap.add_argument("--only", default="", help="comma-separated scene names (default: all)")
    ap.add_argument("--out", default="runs/scenes")
    ap.add_argument("--set", action="append", default=[], help="extra overrides for every scene")
    ap.add_argument("--markdown", action="store_true",
                    help="only print the finished table as markdown (from the run folders)")
    args = ap.parse_args(argv)
    out = Path(args.out)
    if args.markdown:
        print(markdown(out, args.preset))
        return
    names = [n for n in args.only.split(",") if n] or sorted(
        p.stem for p in (ROOT / "scenes").glob("*.toml") if not p.stem.startswith("sweep-"))
    rows = []
    table = out / f"outcomes_{args.preset}.json"
    if table.exists():
        rows = [r for r in json.loads(table.read_text()) if r["scene"] not in names]
    for name in names:
        run_dir = out / args.preset / name
        cmd = [sys.executable, "-m", "lcetaichi", "run", str(ROOT / "scenes" / f"{name}.toml"),
               "--preset", args.preset, "--out", str(run_dir), "--force"]
        for s in args.set:
            cmd += ["--set", s]
        t = time.perf_counter()
        proc = subprocess.run(cmd, capture_output=True, text=True)
        row = {"scene": name, "preset": args.preset, "wall_s": time.perf_counter() - t}
        try:
            summary = json.loads((run_dir / "summary.json").read_text())
            row.update({k: summary.get(k) for k in FIELDS if k in summary and k not in ("wall_s", "scene", "preset")})
        except (OSError, ValueError):
            row.update(status="failed", message=proc.stderr.strip().splitlines()[-1:] or None)
        rows.append(row)
        print(f"{name:36s} {row.get('status')}: {row.get('initial_state')} -> {row.get('final_state')}"
              f" snapped={row.get('snapped')} t_snap={row.get('snap_time_s')} "
              f"wall {row['wall_s']:.0f} s", flush=True)
        output.write_json(table, rows)
        buf = io.StringIO()
        w = csv.DictWriter(buf, fieldnames=FIELDS, extrasaction="ignore")
        w.writeheader()
        w.writerows(rows)
        output.write_text(out / f"outcomes_{args.preset}.csv", buf.getvalue())


def markdown(out: Path, preset: str) -> str:
    """The outcome table of docs/runs.md, read from the run folders' summaries."""
    rows = json.loads((out / f"outcomes_{preset}.json").read_text())
    lines = ["| scene | start → end | snapped | snap time after light on | energy released | "
             "mid-span at the end of each stage from the first lit one | steps (quasi-static: equilibria + snap steps) | wall |",
             "|---|---|---|---:|---:|---|---:|---:|"]
    for r in sorted(rows, key=lambda r: r["scene"]):
        path = out / preset / r["scene"] / "summary.json"
        if not path.exists():
            lines.append(f"| {r['scene']} | {r.get('status')} | | | | | | |")
            continue
        s = json.loads(path.read_text())
        stages = s["scene"]["stages"]
        first_lit = next((k for k, st in enumerate(stages) if (st["light"] == "on" and st["intensity_mW_cm2"] > 0)
                          or st.get("cis_fraction") is not None), 0)
        t_on = s["stages"][first_lit - 1]["end_time_s"] if first_lit > 0 else 0.0
        after = s["snap_time_s"] - t_on if s.get("snap_time_s") is not None else None
        mids = " / ".join(f"{st['mid_deflection_um']:+.1f}" for st in s["stages"][first_lit:])
        release = s.get("energy_release_mJ_cm3")
        work = (f"{s['newton_steps']} + {s['dynamic_steps']}" if s.get("solver") == "quasistatic"
                else s["steps"])
        lines.append(
            f"| {r['scene']} | {s['initial_state']} → {s['final_state']} | {'yes' if s['snapped'] else 'no'} | "
            f"{'' if after is None else f'{after:.3f} s'} | {'' if release is None else f'{release:.2f} mJ/cm³'} | "
            f"{mids} µm | {work} | {r['wall_s']:.0f} s |")
    return "\n".join(lines)


if __name__ == "__main__":
    main()
