"""What Taichi's kernels cost one run: each kernel compiled (its front end), its first launch
(the compiled code loaded from the offline cache) and all its launches, and, with --ast, where
the element kernel's front end goes (the AST nodes Taichi's front end translates, by the
function they belong to).  The run goes through the CLI in this process, Taichi's Kernel
wrapped for the measurement only.

    python benchmarks/kernel_costs.py run SCENE [--set KEY=VALUE ...] [--quiet ...]
    python benchmarks/kernel_costs.py --ast [ROWS]

Run it twice: the first run of a changed kernel compiles it into the offline cache.
"""

import collections
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def kernels(argv: list[str]) -> None:
    import taichi.lang.kernel_impl as ki
    compiled = collections.defaultdict(lambda: [0, 0.0])
    launched = collections.defaultdict(lambda: [0, 0.0, 0.0])  # count, first, all [s]
    materialize, launch = ki.Kernel.materialize, ki.Kernel.launch_kernel

    def timed_materialize(self, key=None, args=None, arg_features=None):
        new = (key if key is not None else (self.func, 0, self.autodiff_mode)) not in self.compiled_kernels
        t = time.perf_counter()
        out = materialize(self, key=key, args=args, arg_features=arg_features)
        if new:
            entry = compiled[self.func.__qualname__]
            entry[0] += 1
            entry[1] += time.perf_counter() - t
        return out

    def timed_launch(self, t_kernel, *args):
        t = time.perf_counter()
        out = launch(self, t_kernel, *args)
        dt = time.perf_counter() - t
        entry = launched[self.func.__qualname__]
        entry[1] = dt if entry[0] == 0 else entry[1]
        entry[0] += 1
        entry[2] += dt
        return out

    ki.Kernel.materialize, ki.Kernel.launch_kernel = timed_materialize, timed_launch
    from lcetaichi.cli import main
    t0 = time.perf_counter()
    main(argv)
    total = time.perf_counter() - t0
    print("| kernel | compiled | front end [s] | launches | first launch [s] | all launches [s] |")
    print("|---|---|---|---|---|---|")
    for name in sorted(set(compiled) | set(launched), key=lambda n: -(compiled[n][1] + launched[n][1])):
        c, l = compiled[name], launched[name]
        print(f"| {name} | {c[0]} | {c[1]:.3f} | {l[0]} | {l[1]:.3f} | {l[2]:.3f} |")
    print(f"\n{sum(c[0] for c in compiled.values())} kernels compiled, "
          f"{sum(l[0] for l in launched.values())} launches; the run took {total:.2f} s in this process")


def ast_shares(rows: int) -> None:
    import taichi.lang.ast.ast_transformer_utils as utils
    count = collections.Counter()
    build = utils.Builder.__call__

    def counted(self, ctx, node):
        count[getattr(getattr(getattr(ctx, "func", None), "func", None), "__qualname__", "?")] += 1
        return build(self, ctx, node)

    utils.Builder.__call__ = counted
    from lcetaichi import backend
    from lcetaichi.fe.engine import Engine
    from lcetaichi.scene.schema import load_scene
    from lcetaichi.sim.simulation import strip_model
    backend.ensure("cpu", 64)
    mesh, material = strip_model(load_scene(ROOT / "scenes" / "clamped-dark-down.toml", [f"mesh.rows={rows}"]))
    count.clear()
    t = time.perf_counter()
    Engine(mesh, material)  # compiles its load kernel and the element (evaluate) kernel
    elapsed = time.perf_counter() - t
    count.pop("Engine.load_kernel", None)  # the load kernel calls no Taichi function
    total = sum(count.values())
    print(f"element kernel: {total} AST nodes; an Engine built (both kernels compiled and "
          f"launched) in {elapsed:.2f} s")
    print("| function | AST nodes | share |\n|---|---|---|")
    for name, n in count.most_common(12):
        print(f"| {name} | {n} | {100 * n / total:.1f} % |")


if __name__ == "__main__":
    if sys.argv[1:2] == ["--ast"]:
        ast_shares(int(sys.argv[2]) if len(sys.argv) > 2 else 4)
    else:
        kernels(sys.argv[1:])
