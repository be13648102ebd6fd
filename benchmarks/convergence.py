"""Mesh convergence of every number a headline run reports (docs/performance.md, "Numbers to
quote").

    python benchmarks/convergence.py run OUT [--rows 2,3,4,6,8] [--case node-2um ...]
    python benchmarks/convergence.py table OUT     # the markdown tables, errors against the finest

The headline scene (scenes/aperture-300um-45mW.toml) at `--preset fine --set mesh.rows=R`
(the quasi-static solver at its default tuning), for each case (a mask edge and offset).  Every
run goes through the CLI, one at a time; rows go to OUT/<case>.json as they finish.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
HEADLINE = ROOT / "scenes" / "aperture-300um-45mW.toml"
CASES = {  # name: the scene keys it sets
    "node-2um": ['light.mask_edge="node"', "light.mask_offset_um=2"],
    "sharp-2um": ['light.mask_edge="sharp"', "light.mask_offset_um=2"],
    "node-8um": ['light.mask_edge="node"', "light.mask_offset_um=8"],
    # elements twice as long along the strip (mesh.aspect 4, default 2): half the elements
    "node-8um-aspect4": ['light.mask_edge="node"', "light.mask_offset_um=8", "mesh.aspect=4"],
    "node-2um-aspect4": ['light.mask_edge="node"', "light.mask_offset_um=2", "mesh.aspect=4"],
    # a 30 um penumbra at each edge, resolved from rows 3 (docs/quasistatic.md, the drift)
    "smooth-2um": ['light.mask_edge="smooth"', "light.mask_offset_um=2", "mesh.aspect=2"],
}
# (summary field, column title, the error the `fine` preset must meet: 1 % for times, 3 % else)
FIGURES = [("snap_time_after_light_s", "snap after light-on [s]", 0.01),
           ("fold_time_after_light_s", "fold after light-on [s]", 0.01),
           ("energy_release_mJ_cm3", "energy release [mJ/cm³]", 0.03),
           ("swing_at_fold_um", "swing at the fold [µm]", 0.03),
           ("largest_swing_um", "largest swing [µm]", 0.03),
           ("transit_ms", "transit [ms]", 0.01),
           ("peak_speed_mm_s", "peak speed [mm/s]", 0.03),
           ("mid_deflection_um", "final mid-span [µm]", 0.03)]


def run_case(out: Path, case: str, rows: list[int]) -> None:
    path = out / f"{case}.json"
    done = json.loads(path.read_text()) if path.exists() else []
    for r in rows:
        if any(d["rows"] == r for d in done):
            continue
        folder = out / "runs" / f"{case}-{r}"
        cmd = [sys.executable, "-m", "lcetaichi", "run", str(HEADLINE), "--preset", "fine",
               "--set", f"mesh.rows={r}", "--set", "output.render=false", "--quiet", "--force",
               "--out", str(folder)]
        for key in CASES[case]:
            cmd += ["--set", key]
        t = time.perf_counter()
        proc = subprocess.run(cmd, capture_output=True, text=True)
        row = {"rows": r, "wall_s": time.perf_counter() - t, "rc": proc.returncode}
        try:
            summary = json.loads((folder / "summary.json").read_text())
            row.update({k: summary.get(k) for k, _, _ in FIGURES})
            row["status"] = summary["status"]
        except (OSError, ValueError) as err:
            row["error"] = f"{err}: {proc.stderr[-300:]}"
        done.append(row)
        done.sort(key=lambda d: d["rows"])
        path.write_text(json.dumps(done, indent=1))
        print(case, r, f"{row['wall_s']:.1f} s", row.get("snap_time_after_light_s"), flush=True)


def table(out: Path) -> None:
    for path in sorted(out.glob("*.json")):
        rows = json.loads(path.read_text())
        ref = rows[-1]
        print(f"\n{path.stem} (errors against rows {ref['rows']}; **bold**: outside the `fine` target)\n")
        print("| rows | " + " | ".join(t for _, t, _ in FIGURES) + " | wall [s] |")
        print("|---" * (len(FIGURES) + 2) + "|")
        for r in rows:
            cells = []
            for key, _, target in FIGURES:
                v, v0 = r.get(key), ref.get(key)
                if v is None:
                    cells.append("-")
                    continue
                if r is ref or not v0:
                    cells.append(f"{v:.4g}")
                    continue
                err = (v - v0) / abs(v0)
                mark = "**" if abs(err) > target else ""
                cells.append(f"{v:.4g} ({mark}{err:+.1%}{mark})")
            print(f"| {r['rows']} | " + " | ".join(cells) + f" | {r['wall_s']:.1f} |")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("what", choices=["run", "table"])
    p.add_argument("out", type=Path)
    p.add_argument("--rows", default="2,3,4,6,8")
    p.add_argument("--case", action="append", choices=sorted(CASES))
    a = p.parse_args()
    a.out.mkdir(parents=True, exist_ok=True)
    if a.what == "run":
        for case in a.case or list(CASES):
            run_case(a.out, case, [int(r) for r in a.rows.split(",")])
    table(a.out)


if __name__ == "__main__":
    main()
