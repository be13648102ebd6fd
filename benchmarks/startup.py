"""Where a run's start-up goes: each stage below in a fresh process, timed as a whole process
(interpreter start included), medians of N runs, the stages cumulative:

    python        the interpreter and numpy
    taichi        + import taichi
    init          + ti.init on the CPU (what `backend.ensure` does)
    engine        + the package's run modules, an Engine at rows 4 (its load kernel, and since
                  session 8 the element kernel too: the material goes in through it, so its
                  front end and the loading of its compiled code are in this line)
    force pass    + one force pass (before session 8 the element kernel's front end and
                  loading; now one launch)
    dark run      `lcetaichi run clamped-dark-down.toml` at rows 4, quasi-static, render off

The floor of any run of the engine is the "force pass" line: the dark strip's Newton
relaxation, the summary and the files add the difference to the last line.

    python benchmarks/startup.py [N]
"""

import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DARK = ROOT / "scenes" / "clamped-dark-down.toml"

STAGES = [
    ("python", "import numpy"),
    ("taichi", "import numpy, taichi"),
    ("init", "from lcetaichi import backend; backend.ensure('cpu', 64)"),
    ("engine", "from lcetaichi import backend; backend.ensure('cpu', 64)\n"
               "import lcetaichi.sim.runner\n"
               "from lcetaichi.scene.schema import load_scene\n"
               "from lcetaichi.sim.simulation import strip_model\n"
               "from lcetaichi.fe.engine import Engine\n"
               f"mesh, mat = strip_model(load_scene({str(DARK)!r}, ['mesh.rows=4']))\n"
               "eng = Engine(mesh, mat)"),
]
STAGES.append(("force pass", STAGES[-1][1] + "\neng.compute_forces()"))


def timed(cmd: list[str]) -> float:
    t = time.perf_counter()
    subprocess.run(cmd, check=True, capture_output=True)
    return time.perf_counter() - t


def main() -> None:
    n = int(sys.argv[1]) if len(sys.argv) > 1 else 5
    cases = [(name, [sys.executable, "-c", code]) for name, code in STAGES]
    cases.append(("dark run", [sys.executable, "-m", "lcetaichi", "run", str(DARK), "--set", "mesh.rows=4",
                               "--set", "dynamics.solver=quasistatic", "--set", "output.render=false",
                               "--quiet", "--force", "--out", str(ROOT / "runs" / "startup-dark")]))
    for _, cmd in cases:  # warm-up: the offline cache, the file cache
        timed(cmd)
    times = {name: [] for name, _ in cases}
    for _ in range(n):  # interleaved, so a slow spell of the machine hits every stage alike
        for name, cmd in cases:
            times[name].append(timed(cmd))
    print(f"| stage | median [s] | min-max [s] |  ({n} runs each)\n|---|---|---|")
    for name, ts in times.items():
        print(f"| {name} | {statistics.median(ts):.2f} | {min(ts):.2f}-{max(ts):.2f} |")


if __name__ == "__main__":
    main()
