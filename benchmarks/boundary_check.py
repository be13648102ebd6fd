"""A sweep grid against a traced boundary (docs/quasistatic.md, "the traced FE boundaries").

    python benchmarks/boundary_check.py GRID_DIR TRACE_DIR

GRID_DIR: a `lcetaichi sweep` folder over stages.K.intensity_mW_cm2 x stages.K.width_um;
TRACE_DIR: a `lcetaichi threshold --vary ...intensity... --across ...width...` folder.  For
every finished grid point between two traced widths whose searches predict the same outcome at
its intensity (the outcome below a search's first crossing, flipped at each crossing), the grid
point's own outcome is compared with that prediction; points where the two widths predict
different outcomes (the boundary passes between them across width) are counted apart.
"""

from __future__ import annotations

import json
import sys
from bisect import bisect_right
from pathlib import Path

from lcetaichi.sim.sweep.boundary import read_boundary
from lcetaichi.sim.sweep.table import read_results
from lcetaichi.sim.sweep.threshold import outcome_of


def predicted(result: dict, points: list[dict], intensity: float):
    """The outcome a width's threshold search implies at `intensity` (None if unknown)."""
    crossings = sorted(result["crossings"], key=lambda c: c["low"])
    done = [p for p in points if p.get("outcome")]
    if not done:
        return None
    if not crossings:  # one outcome over the whole range
        outs = {(p["outcome"]["snapped"], p["outcome"]["final_state"]) for p in done}
        return outs.pop() if len(outs) == 1 else None
    for c in crossings:
        if intensity < c["low"]:
            b = c["below"]
            return (b["snapped"], b["final_state"]) if b else None
        if intensity <= c["high"]:
            return None  # inside a bracket
    a = crossings[-1]["above"]
    return (a["snapped"], a["final_state"]) if a else None


def main(grid_dir: Path, trace_dir: Path) -> None:
    trace = read_boundary(trace_dir)
    widths, by_width = [], {}
    for r in trace["results"]:
        if r["status"] != "finished":
            continue
        search = json.loads((trace_dir / r["folder"] / "threshold.json").read_text())
        widths.append(float(r["value"]))
        by_width[float(r["value"])] = (r, search["points"])
    widths.sort()
    rows = read_results(grid_dir)
    agree, disagree, between, outside = 0, [], 0, 0
    for row in rows:
        if row["status"] != "completed":
            continue
        w, i = float(row["width_um"]), float(row["intensity_mW_cm2"])
        k = bisect_right(widths, w)
        if k == 0 or k == len(widths) and w > widths[-1]:
            outside += 1
            continue
        lo, hi = widths[k - 1], widths[min(k, len(widths) - 1)]
        p_lo, p_hi = (predicted(*by_width[x], i) for x in (lo, hi))
        if p_lo is None or p_hi is None or p_lo != p_hi:
            between += 1
            continue
        if outcome_of(row) == p_lo:
            agree += 1
        else:
            disagree.append((i, w, outcome_of(row), p_lo, lo, hi))
    print(f"{len(rows)} grid points; the trace predicts {agree + len(disagree)} of them: "
          f"{agree} agree, {len(disagree)} disagree; {between} lie where the boundary passes "
          f"between two traced widths; {outside} outside the traced widths")
    for i, w, got, want, lo, hi in disagree:
        print(f"  {i:.1f} mW/cm^2, {w:.1f} um: grid {got}, trace {want} (widths {lo:g}, {hi:g})")


if __name__ == "__main__":
    main(Path(sys.argv[1]), Path(sys.argv[2]))
