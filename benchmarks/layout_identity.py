"""Bit-identity of runs across a change that must not change behaviour (a move, a refactor).

Runs, through the CLI only (so the same script drives any layout of the package):
  - every shipped scene at the explicit-draft preset, each stage cut to --stage-s seconds (render off);
  - the headline scene at the full explicit-draft preset (it snaps);
  - a batched sweep: three aperture widths as one batch (--batch 3);
  - a run killed with SIGKILL mid-way through its second stage and resumed;
and the same for the quasi-static solver (the draft preset): every shipped scene cut short
("qs-scenes"), the headline in full with implicit and with explicit snaps ("qs-headline",
"qs-headline-explicit-snap"), a batch ("qs-batch"), and the headline killed with SIGKILL after
its first checkpoint in the lit stage and resumed ("qs-resume").
and writes OUT/manifest.json: a SHA-256 of every array of every trajectory.npz, and each
summary.json without its wall-clock and version fields.

    python benchmarks/layout_identity.py runs/identity-before      # on the old commit
    python benchmarks/layout_identity.py runs/identity-after       # on the new one
    python benchmarks/layout_identity.py --compare runs/identity-before runs/identity-after

To run the old commit without installing it: ``git worktree add /tmp/base OLD`` and
``PYTHONPATH=/tmp/base python benchmarks/layout_identity.py ...`` (the subprocesses inherit it).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import signal
import subprocess
import sys
import time
import tomllib
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
SCENES = sorted(p for p in (ROOT / "scenes").glob("*.toml") if not p.name.startswith("sweep-"))
HEADLINE = ROOT / "scenes" / "aperture-300um-45mW.toml"
# what differs between two identical runs: clocks and the software that ran them
VOLATILE = ("wall_s", "versions", "render_ms_per_frame", "batch", "provenance")

RESUME_SCENE = """
name = "identity-resume"
[strip]
length_um = 300.0
prestrain = 0.1
[mesh]
rows = 2
[output]
checkpoint_steps = 20000
render = false
[[stages]]
duration = 0.5
[[stages]]
duration = 1.0
cis_fraction = {bottom = 0.05, top = 0.0}
"""


def lcetaichi(*args: str, wait: bool = True):
    cmd = [sys.executable, "-m", "lcetaichi", *args]
    if not wait:
        return subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    proc = subprocess.run(cmd, capture_output=True, text=True)
    if proc.returncode != 0:
        raise SystemExit(f"{' '.join(cmd)} failed:\n{proc.stderr[-2000:]}")
    return proc


def short_sets(path: Path, stage_s: float) -> list[str]:
    """--set arguments that cut every stage of a scene to stage_s seconds (steady stages too)."""
    stages = tomllib.loads(path.read_text()).get("stages", [])
    sets = ["output.render=false", f"dynamics.max_steady_s={stage_s}"]
    for k, stage in enumerate(stages):
        duration = stage.get("duration", "steady")
        if duration == "steady" or float(duration) > stage_s:
            sets.append(f"stages.{k}.duration={stage_s}")
        if "ramp_s" in stage and float(stage["ramp_s"]) > 0.5 * stage_s:
            sets.append(f"stages.{k}.ramp_s={0.5 * stage_s}")
    return sets


def fingerprint(run_dir: Path) -> dict:
    with np.load(run_dir / "trajectory.npz") as traj:
        arrays = {k: hashlib.sha256(np.ascontiguousarray(traj[k]).tobytes()).hexdigest()[:16]
                  + f" {traj[k].dtype} {traj[k].shape}" for k in sorted(traj.files)}
    summary = json.loads((run_dir / "summary.json").read_text())
    return {"arrays": arrays, "summary": strip_volatile(summary)}


def strip_volatile(value):
    if isinstance(value, dict):
        return {k: strip_volatile(v) for k, v in value.items() if k not in VOLATILE}
    if isinstance(value, list):
        return [strip_volatile(v) for v in value]
    return value


def run_with_sets(path: Path, out: Path, sets: list[str], extra: tuple[str, ...] = ()) -> dict:
    args = ["run", str(path), "--out", str(out), "--force", *extra]
    for s in sets:
        args += ["--set", s]
    t = time.perf_counter()
    lcetaichi(*args)
    print(f"  {path.stem}: {time.perf_counter() - t:.1f} s", file=sys.stderr)
    return fingerprint(out)


def resumed_run(work: Path, scene: Path | None = None, extra: tuple[str, ...] = (),
                name: str = "resume-killed") -> dict:
    if scene is None:
        scene = work / "identity-resume.toml"
        scene.write_text(RESUME_SCENE)
    killed = work / name
    proc = lcetaichi("run", str(scene), "--out", str(killed), "--force", *extra, wait=False)
    ckpt = killed / "checkpoint.npz"
    deadline = time.time() + 600
    while time.time() < deadline and proc.poll() is None:
        if ckpt.exists():
            try:
                with np.load(ckpt) as c:
                    if int(c["stage_index"]) == 1:  # mid-way through the second stage
                        break
            except (OSError, ValueError, KeyError):  # being written: atomic, but check again
                pass
        time.sleep(0.05)
    if proc.poll() is not None:
        raise SystemExit("the resume run finished before it could be killed")
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    lcetaichi("run", str(scene), "--resume", str(killed), *extra)
    return fingerprint(killed)


def batched_sweep(work: Path, stage_s: float, name: str = "batch", extra: tuple[str, ...] = ()) -> dict:
    out = work / name
    args = ["sweep", str(ROOT / "scenes" / "sweep-aperture.toml"), "--out", str(out), "--force",
            "--grid", "stages.1.intensity_mW_cm2=45", "--grid", "stages.1.width_um=200,300,500",
            "--batch", "3", "--workers", "1", "--quiet", *extra]
    for s in short_sets(HEADLINE, stage_s):
        args += ["--set", s]
    lcetaichi(*args)
    return {p.name: fingerprint(p) for p in sorted((out / "points").iterdir())}


def record(out: Path, stage_s: float, only: set[str] | None = None) -> None:
    """only: scene stems and/or "headline", "batch", "resume" (default: everything)."""
    out.mkdir(parents=True, exist_ok=True)
    manifest = {"stage_s": stage_s, "scenes": {}}
    wanted = (lambda name: only is None or name in only)
    for path in SCENES:
        if wanted(path.stem):
            manifest["scenes"][path.stem] = run_with_sets(path, out / "scenes" / path.stem,
                                                          short_sets(path, stage_s), ("--preset", "explicit-draft"))
    if wanted("headline"):
        manifest["headline"] = run_with_sets(HEADLINE, out / "headline", ["output.render=false"],
                                             ("--preset", "explicit-draft"))
    if wanted("batch"):
        manifest["batch"] = batched_sweep(out, stage_s)
    if wanted("resume"):
        manifest["resume"] = resumed_run(out)
    qs = ("--preset", "draft")
    if wanted("qs-scenes"):
        manifest["qs-scenes"] = {path.stem: run_with_sets(path, out / "qs-scenes" / path.stem,
                                                          short_sets(path, stage_s), qs)
                                 for path in SCENES}
    if wanted("qs-headline"):
        manifest["qs-headline"] = run_with_sets(HEADLINE, out / "qs-headline", ["output.render=false"], qs)
    if wanted("qs-headline-explicit-snap"):
        manifest["qs-headline-explicit-snap"] = run_with_sets(
            HEADLINE, out / "qs-headline-explicit-snap",
            ["output.render=false", "dynamics.snap_integrator=explicit"], qs)
    if wanted("qs-batch"):
        manifest["qs-batch"] = batched_sweep(out, stage_s, "qs-batch",
                                             ("--set", "dynamics.solver=quasistatic",
                                              "--set", "dynamics.bulk_scaling=1"))
    if wanted("qs-resume"):
        manifest["qs-resume"] = resumed_run(out, HEADLINE, (*qs, "--set", "output.render=false",
                                                            "--set", "output.checkpoint_steps=25"),
                                            "qs-resume-killed")
    (out / "manifest.json").write_text(json.dumps(manifest, indent=1, sort_keys=True))
    print(f"wrote {out / 'manifest.json'}", file=sys.stderr)


def differences(a, b, where: str = "") -> list[str]:
    if isinstance(a, dict) and isinstance(b, dict):
        out = []
        for k in sorted(set(a) | set(b)):
            if k not in a or k not in b:
                out.append(f"{where}/{k}: only in {'after' if k not in a else 'before'}")
            else:
                out += differences(a[k], b[k], f"{where}/{k}")
        return out
    if isinstance(a, list) and isinstance(b, list) and len(a) == len(b):
        return [d for i, (x, y) in enumerate(zip(a, b)) for d in differences(x, y, f"{where}[{i}]")]
    return [] if a == b else [f"{where}: {a!r} != {b!r}"]


def common(a: dict, b: dict) -> tuple[dict, dict]:
    """The parts of two manifests that both recorded (one may come from a run with --only)."""
    keys = set(a) & set(b)
    a, b = {k: a[k] for k in keys}, {k: b[k] for k in keys}
    scenes = set(a.get("scenes", {})) & set(b.get("scenes", {}))
    a["scenes"] = {k: a["scenes"][k] for k in scenes}
    b["scenes"] = {k: b["scenes"][k] for k in scenes}
    return a, b


def dropped(value, ignore: set[str]):
    """The manifest without the keys in `ignore` (array names or summary fields, at any depth)."""
    if isinstance(value, dict):
        return {k: dropped(v, ignore) for k, v in value.items() if k not in ignore}
    if isinstance(value, list):
        return [dropped(v, ignore) for v in value]
    return value


def compare(before: Path, after: Path, ignore: set[str] = frozenset()) -> int:
    a, b = common(json.loads((before / "manifest.json").read_text()),
                  json.loads((after / "manifest.json").read_text()))
    a, b = dropped(a, ignore), dropped(b, ignore)
    diff = differences(a, b)
    runs = (len(a["scenes"]) + len(a.get("qs-scenes", {})) + len(a.get("batch", {}))
            + len(a.get("qs-batch", {})) + sum(k in a for k in ("headline", "resume", "qs-headline",
                                                                "qs-headline-explicit-snap", "qs-resume")))
    if diff:
        print(f"{len(diff)} differences over {runs} runs:\n" + "\n".join(diff[:60]))
        return 1
    but = f" and {', '.join(sorted(ignore))}" if ignore else ""
    print(f"identical: {runs} runs (every trajectory.npz array and summary field but clocks, versions{but})")
    return 0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("out", nargs="?", type=Path, help="folder for the runs and manifest.json")
    ap.add_argument("--compare", nargs=2, type=Path, metavar=("BEFORE", "AFTER"))
    ap.add_argument("--stage-s", type=float, default=0.3, help="cut every stage to this [s] (0.3)")
    ap.add_argument("--ignore", default="",
                    help="--compare: comma-separated array names or summary fields a change was "
                         "meant to alter (e.g. snap_x,snap_time for a new snapshot rule)")
    ap.add_argument("--only", help="comma-separated scene stems and/or headline, batch, resume, "
                                   "qs-scenes, qs-headline, qs-headline-explicit-snap, qs-batch, qs-resume "
                                   "(default: all; --compare then checks what both recorded)")
    args = ap.parse_args()
    if args.compare:
        return compare(*args.compare, set(filter(None, args.ignore.split(","))))
    if args.out is None:
        ap.error("give OUT, or --compare BEFORE AFTER")
    record(args.out, args.stage_s, set(args.only.split(",")) if args.only else None)
    return 0


if __name__ == "__main__":
    sys.exit(main())
