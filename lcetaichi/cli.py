"""Command line: ``lcetaichi run SCENE ...`` and the subcommands other modules register.

Expected failures (bad scene, run refused) are one line on stderr and exit code 2; anything
else is a bug and keeps its traceback. Nothing here imports Taichi: the engine is imported
inside the command, so scene errors are reported without starting a backend.
"""

from __future__ import annotations

import argparse
import importlib
import shlex
import signal
import sys
from pathlib import Path
from typing import Sequence

from lcetaichi.version import __version__
from lcetaichi.args import PRESET_HELP, OneLineParser, one_line
from lcetaichi.errors import LceError

# Modules that add subcommands: each exposes ``register(subparsers)``, which adds its parser and
# ``set_defaults(func=...)``; ``func(args)`` returns an exit code (None = 0). They are imported
# at every start, so they must import heavy dependencies (Taichi) inside their commands. A module
# that does not exist (yet) is skipped.
EXTRA_COMMANDS: list[str] = ["lcetaichi.sim.freestrip", "lcetaichi.analytic.cli", "lcetaichi.io.extract",
                             "lcetaichi.io.render", "lcetaichi.sim.sweep.cli", "lcetaichi.sim.sweep.boundary",
                             "lcetaichi.sim.drift",
                             "lcetaichi.tools.bench"]

EXIT_ERROR = 2
EXIT_INTERRUPTED = 130  # 128 + SIGINT; a run stopped by SIGTERM exits 143


def _exit_code(stop: KeyboardInterrupt) -> int:
    """128 + the signal that stopped the command (SIGINT for a plain KeyboardInterrupt)."""
    return 128 + int(getattr(stop, "signum", signal.SIGINT))


def _resume_command(args: argparse.Namespace, out_dir: Path, resume: bool) -> str:
    """The command line that continues (resume) or restarts this run."""
    words = ["lcetaichi", "run", args.scene]
    if args.preset:
        words += ["--preset", args.preset]
    for item in args.set:
        words += ["--set", item]
    if args.arch != "cpu":
        words += ["--arch", args.arch]
    words += ["--resume" if resume else "--out", str(out_dir)]
    return shlex.join(words)


def _interrupted(args: argparse.Namespace, scene, out_dir: Path, stop: KeyboardInterrupt) -> None:
    """The line an interrupted run ends with (if stderr can still take it)."""
    try:
        _interrupted_line(args, scene, out_dir, stop)
    except OSError:  # stderr closed (a pipe into `head`): the exit status still says it
        pass


def _interrupted_line(args: argparse.Namespace, scene, out_dir: Path, stop: KeyboardInterrupt) -> None:
    """Where the run stopped and how to go on."""
    t = getattr(stop, "time_s", None)
    if t is None:  # stopped before the stages began (or while the results were being written)
        return
    ckpt = getattr(stop, "checkpoint_s", None)
    frames = "" if not scene.output.render else f"; draw its frames with `lcetaichi render {out_dir}`"
    if ckpt is None:
        print(f"{scene.name}: interrupted at t = {t:.4g} s with no checkpoint "
              f"(output.checkpoint_steps = 0); start it again with "
              f"`{_resume_command(args, out_dir, False)}`{frames}", file=sys.stderr)
        return
    print(f"{scene.name}: interrupted at t = {t:.4g} s; continue with "
          f"`{_resume_command(args, out_dir, True)}` (from its checkpoint at t = {ckpt:.4g} s)"
          f"{frames}", file=sys.stderr)


def _note_added_stages(path, overrides) -> None:
    """Say so when --set appends stages (stages.K with K the file's count of [[stages]]): a
    user who counts stages from 1 may not have meant to (keys, the progress line and the plots
    all count from 0)."""
    import re
    import tomllib

    in_file = len(tomllib.loads(Path(path).read_text(encoding="utf-8")).get("stages", []))
    touched = {int(m.group(1)) for o in overrides
               if (m := re.match(r"\s*stages\.(\d{1,9})\.", o))}
    added = sorted(k for k in touched if k >= in_file)
    if added and in_file:
        print(f"lcetaichi: note: --set added {', '.join(f'stages.{k}' for k in added)}: "
              f"{Path(path).name} has {in_file} stage{'s' * (in_file > 1)}, stages.0 to "
              f"stages.{in_file - 1} (numbered from 0)", file=sys.stderr)


def _cmd_run(args: argparse.Namespace) -> int:
    from lcetaichi.scene.presets import apply_preset
    from lcetaichi.scene.schema import load_scene

    overrides = (apply_preset(args.preset) if args.preset else []) + list(args.set)
    scene = load_scene(args.scene, overrides)
    if not args.quiet:
        _note_added_stages(args.scene, overrides)
    if args.resume and args.out and Path(args.out) != Path(args.resume):
        raise LceError(f"--resume {args.resume} and --out {args.out} disagree: a resumed run "
                         f"continues in its own folder")
    out_dir = Path(args.resume or args.out or Path("runs") / scene.name)

    # SIGTERM (kill, a scheduler's time limit) ends the run as Ctrl-C does: run_scene turns
    # both into a stop at the solver's next safe point (summary, trajectory and a checkpoint
    # of that state written); before it starts, SIGTERM stops the command at once.
    try:
        old_term = signal.signal(signal.SIGTERM, _terminated)
    except ValueError:  # not the main thread
        old_term = None
    try:
        from lcetaichi.sim.runner import run_scene
        run_scene(scene, out_dir, arch=args.arch, force=args.force, resume=bool(args.resume),
                  quiet=args.quiet, preset=args.preset, command=getattr(args, "command_line", None),
                  render_interrupted=args.render_interrupted)
    except KeyboardInterrupt as stop:
        _interrupted(args, scene, out_dir, stop)
        return _exit_code(stop)
    finally:
        if old_term is not None:
            signal.signal(signal.SIGTERM, old_term)
    return 0


class _Terminated(KeyboardInterrupt):
    signum = signal.SIGTERM


def _terminated(signum, frame):
    raise _Terminated("terminated by SIGTERM")


def _register_run(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("run", help="simulate one scene file",
                              description="Simulate one scene file and write its outputs.")
    p.add_argument("scene", help="scene file (TOML)")
    p.add_argument("--out", metavar="DIR", help="output folder (default: runs/<scene name>)")
    p.add_argument("--preset", metavar="NAME", help=PRESET_HELP)
    p.add_argument("--arch", choices=("cpu", "gpu"), default="cpu", help="Taichi backend (default: cpu)")
    p.add_argument("--set", metavar="KEY=VALUE", action="append", default=[],
                   help="override a scene value, e.g. strip.prestrain=0.1 or stages.0.duration=2.0 "
                        "(VALUE is TOML; repeatable; applied after the preset)")
    p.add_argument("--force", action="store_true",
                   help="overwrite an output folder holding a finished run (or another scene's); "
                        "the files an earlier run wrote there are removed first")
    p.add_argument("--resume", metavar="DIR",
                   help="continue the killed run in DIR from its checkpoint (same scene and --set)")
    p.add_argument("--render-interrupted", action="store_true",
                   help="draw the frames and the GIF of a run stopped by Ctrl-C or SIGTERM too "
                        "(by default an interrupted run stops within a second, frames undrawn: "
                        "`lcetaichi render DIR` draws them later)")
    p.add_argument("--quiet", action="store_true",
                   help="print nothing while the run goes and no result line (errors, and the "
                        "line of an interrupted run, are still printed)")
    p.set_defaults(func=_cmd_run)


def _import_optional(name: str):
    """Import a command module, or None when it (or a package above it) does not exist."""
    try:
        return importlib.import_module(name)
    except ModuleNotFoundError as e:
        # Only the module itself may be missing; a missing dependency inside it is a real error.
        if e.name is not None and (name == e.name or name.startswith(e.name + ".")):
            return None
        raise


def build_parser(only_run: bool = False, commands: Sequence[str] | None = None) -> argparse.ArgumentParser:
    """Every command's parser; only_run: the run command's alone (what `lcetaichi run ...`
    needs: importing the other commands' modules costs ~0.1 s of every run's start);
    commands: the modules that register the other commands (default EXTRA_COMMANDS)."""
    # one-line usage errors for every command (sub-parsers inherit the class)
    parser = OneLineParser(
        prog="lcetaichi", description="Light-driven snap-through of pre-strained LCE strips.")
    parser.add_argument("--version", action="version", version=f"lcetaichi {__version__}")
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND")
    subparsers.required = True
    _register_run(subparsers)
    for name in ([] if only_run else (EXTRA_COMMANDS if commands is None else commands)):
        module = _import_optional(name)
        if module is not None:
            module.register(subparsers)
    return parser


def main(argv: Sequence[str] | None = None, commands: Sequence[str] | None = None,
         parser: argparse.ArgumentParser | None = None) -> int:
    """`lcetaichi ARGV...`; commands: as build_parser's; parser: one build_parser gave, to
    reuse (argparse parsers can be reused, and building one is a fuzz case's main cost)."""
    argv = list(sys.argv[1:] if argv is None else argv)
    if parser is None:
        parser = build_parser(only_run=argv[:1] == ["run"], commands=commands)
    try:
        args = parser.parse_args(argv)
    except SystemExit as e:  # --help, --version and usage errors: argparse has printed them
        return e.code if isinstance(e.code, int) else EXIT_ERROR
    args.command_line = ["lcetaichi", *argv]
    try:
        code = args.func(args)
    except KeyboardInterrupt as stop:
        return _exit_code(stop)
    except (LceError, FileNotFoundError) as e:
        print(f"lcetaichi: error: {one_line(e)}", file=sys.stderr)
        return EXIT_ERROR
    return 0 if code is None else int(code)


if __name__ == "__main__":
    sys.exit(main())
