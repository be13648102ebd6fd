"""Points per hour of a sweep row, three ways, side by side in one run:

    python3 benchmarks/batch_throughput.py [--preset explicit-draft] [--widths 100:700:7] [--intensity 52.9]
                                           [--repeats 2] [--out runs/batch]

  process per point  one `lcetaichi run` process per point (start, Taichi init, compile, run);
  one worker         `lcetaichi sweep --workers 1`: one process runs the points one by one;
  two workers        `lcetaichi sweep --workers 2`: two processes, one thread each;
  batch              `lcetaichi sweep --workers 1 --batch N`: one process, all N strips in one
                     Engine, advanced by the same launches;
  two batches        `lcetaichi sweep --workers 2 --threads 1 --batch ceil(N/2)`: one batch per
                     vCPU.
`--modes` picks some (comma-separated, by these names).

The row is the aperture diagram's (scenes/sweep-aperture.toml) at one intensity: the widths
vary, so the strips snap or not and finish at different times.  Modes take turns within each
repeat; the table gives the median wall time per mode and checks that every mode gives the
same outcome and snap time per point.  Writes DIR/batch.json.
"""

import argparse
import json
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SCENE = ROOT / "scenes" / "aperture-300um-45mW.toml"


def _values(spec: str) -> list[float]:
    a, b, n = spec.split(":")
    n = int(n)
    return [float(a) + (float(b) - float(a)) * k / (n - 1) for k in range(n)]


def _lcetaichi(*args) -> None:
    subprocess.run([sys.executable, "-m", "lcetaichi", *args], check=True, cwd=ROOT,
                   stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)


def per_process(out: Path, preset: str, intensity: float, widths: list[float]) -> list[dict]:
    rows = []
    for k, w in enumerate(widths):
        d = out / f"{k:02d}"
        _lcetaichi("run", str(SCENE), "--preset", preset, "--out", str(d), "--force",
                   "--set", "output.render=false", "--set", f"stages.1.intensity_mW_cm2={intensity}",
                   "--set", f"stages.1.width_um={w}")
        rows.append(json.loads((d / "summary.json").read_text()))
    return rows


def sweep(out: Path, preset: str, intensity: float, widths: list[float], batch: int,
          workers: int = 1, threads: int | None = None) -> list[dict]:
    _lcetaichi("sweep", str(SCENE), "--preset", preset, "--out", str(out), "--force", "--quiet",
               "--workers", str(workers), "--batch", str(batch),
               *(["--threads", str(threads)] if threads else []),
               "--set", f"stages.1.intensity_mW_cm2={intensity}",
               "--grid", "stages.1.width_um=" + ",".join(f"{w:g}" for w in widths))
    table = json.loads((out / "results.json").read_text())
    return [json.loads((out / r["point"] / "summary.json").read_text()) for r in table["rows"]]


def outcome(summary: dict) -> tuple:
    return (summary["status"], summary["final_state"], summary["snapped"],
            summary["snap_time_after_light_s"], summary["steps"])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--preset", default="explicit-draft")
    ap.add_argument("--widths", default="100:700:7", help="A:B:N aperture widths [um]")
    ap.add_argument("--intensity", type=float, default=52.9, help="mW/cm^2")
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--out", default="runs/batch")
    ap.add_argument("--modes", default="", help="comma-separated mode names (default: all)")
    args = ap.parse_args(argv)
    widths = _values(args.widths)
    out = Path(args.out)
    B = len(widths)
    modes = {
        "process per point": lambda d: per_process(d, args.preset, args.intensity, widths),
        "one worker": lambda d: sweep(d, args.preset, args.intensity, widths, 1),
        "two workers": lambda d: sweep(d, args.preset, args.intensity, widths, 1, workers=2, threads=1),
        "batch": lambda d: sweep(d, args.preset, args.intensity, widths, B),
        "two batches": lambda d: sweep(d, args.preset, args.intensity, widths, (B + 1) // 2,
                                       workers=2, threads=1),
    }
    if args.modes:
        wanted = [m.strip() for m in args.modes.split(",")]
        unknown = [m for m in wanted if m not in modes]
        if unknown:
            ap.error(f"unknown mode(s) {unknown}; modes: {', '.join(modes)}")
        modes = {m: modes[m] for m in wanted}
    walls = {m: [] for m in modes}
    outcomes = {}
    for r in range(args.repeats):
        for m, fn in modes.items():
            t0 = time.perf_counter()
            summaries = fn(out / f"{m.replace(' ', '-')}-{r}")
            walls[m].append(time.perf_counter() - t0)
            outcomes.setdefault(m, [outcome(s) for s in summaries])
            print(f"repeat {r}: {m}: {walls[m][-1]:.1f} s", file=sys.stderr, flush=True)
    first = next(iter(outcomes.values()))
    same = all(o == first for o in outcomes.values())
    base = statistics.median(walls[next(iter(modes))])
    table = []
    for m in modes:
        med = statistics.median(walls[m])
        table.append({"mode": m, "wall_s": walls[m], "median_wall_s": med,
                      "points_per_hour": 3600.0 * len(widths) / med, "vs_first_mode": base / med})
    result = {"preset": args.preset, "intensity_mW_cm2": args.intensity, "widths_um": widths,
              "repeats": args.repeats, "same_outcomes": same, "outcomes": first, "modes": table}
    out.mkdir(parents=True, exist_ok=True)
    (out / "batch.json").write_text(json.dumps(result, indent=2))
    print(f"| mode | median wall s | points/hour | vs {next(iter(modes))} |")
    print("|---|---:|---:|---:|")
    for row in table:
        print(f"| {row['mode']} | {row['median_wall_s']:.1f} | {row['points_per_hour']:.0f} | "
              f"{row['vs_first_mode']:.2f}x |")
    print(f"same outcome, snap time and steps per point in every mode: {same}")
    return 0 if same else 1


if __name__ == "__main__":
    sys.exit(main())
