"""The command line reports expected errors as one line and exit code 2, never a traceback."""

import argparse
import os
import re
import subprocess
import sys
import types
from pathlib import Path

import pytest

from lcetaichi import __version__, cli
from lcetaichi.errors import RunError

REPO = Path(__file__).resolve().parents[1]

BAD_SCENES = {
    # id: (file text, the key the message must name)
    "unknown_key": ("[strip]\nthicknes_um = 30.0\n", "strip.thicknes_um"),
    "negative_thickness": ("[strip]\nthickness_um = -3.0\n", "strip.thickness_um"),
    "prestrain_one": ("[strip]\nprestrain = 1.0\n", "strip.prestrain"),
    "rows_float": ("[mesh]\nrows = 4.5\n", "mesh.rows"),
    "bool_as_number": ("[material]\ncoupling = true\n", "material.coupling"),
    "wrong_choice": ('[strip]\ninitial = "sideways"\n', "strip.initial"),
    "nan": ("[light]\ntime_scale = nan\n", "light.time_scale"),
    "missing_width": ('[[stages]]\nmask = "screen"\nintensity_mW_cm2 = 45.0\n', "stages.0.width_um"),
    "interval_reversed": ('[[stages]]\nmask = "intervals"\nintervals_um = [[5, 1]]\n', "stages.0.intervals_um.0"),
    "bad_name": ('name = "../../etc"\n', "name"),
    "malformed": ("[strip\n", "malformed TOML"),
}


def run_cli(*args, cwd=None):
    env = dict(os.environ, PYTHONPATH=str(REPO))
    return subprocess.run([sys.executable, "-m", "lcetaichi.cli", *map(str, args)], cwd=cwd, env=env,
                          capture_output=True, text=True, timeout=60)


def assert_one_line_error(result, *words):
    assert result.returncode == 2, result
    assert "Traceback" not in result.stderr
    lines = result.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith("lcetaichi: error: "), result.stderr
    for word in words:
        assert word in lines[0], lines[0]


@pytest.mark.parametrize("case", sorted(BAD_SCENES))
def test_bad_scene_exits_2_with_one_line(tmp_path, case):
    text, key = BAD_SCENES[case]
    path = tmp_path / f"{case}.toml"
    path.write_text(text)
    assert_one_line_error(run_cli("run", path, cwd=tmp_path), str(path), key)


def test_missing_scene_file(tmp_path):
    assert_one_line_error(run_cli("run", tmp_path / "nothere.toml"), "nothere.toml", "not found")


def test_bad_set_and_preset(tmp_path):
    path = tmp_path / "ok.toml"
    path.write_text("")
    assert_one_line_error(run_cli("run", path, "--set", "strip.prestrain=2"), "--set strip.prestrain")
    assert_one_line_error(run_cli("run", path, "--set", "nokey"), "--set nokey")
    assert_one_line_error(run_cli("run", path, "--preset", "huge"), "--preset", "draft")


def test_cli_and_scene_do_not_import_taichi():
    code = ("import sys, lcetaichi.cli as c, lcetaichi.scene.schema, lcetaichi.scene.presets; "
            "c.build_parser(); print('taichi' in sys.modules)")
    env = dict(os.environ, PYTHONPATH=str(REPO))
    result = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=60)
    assert result.stdout.strip() == "False", result.stderr


def test_python_m_lcetaichi_version():
    env = dict(os.environ, PYTHONPATH=str(REPO))
    result = subprocess.run([sys.executable, "-m", "lcetaichi", "--version"], env=env, capture_output=True,
                            text=True, timeout=60)
    assert result.returncode == 0 and result.stdout.strip() == f"lcetaichi {__version__}"


# ---------------------------------------------------------------------------- in process, fake runner


@pytest.fixture
def fake_runner(monkeypatch):
    """Stand in for lcetaichi.sim.runner (Taichi) and record what the CLI passes to it."""
    calls = []
    module = types.ModuleType("lcetaichi.sim.runner")

    def run_scene(scene, out_dir, arch="cpu", force=False, resume=False, **more):
        calls.append(dict(scene=scene, out_dir=out_dir, arch=arch, force=force, resume=resume, **more))
        if module.raise_ is not None:
            raise module.raise_

    module.run_scene, module.raise_ = run_scene, None
    monkeypatch.setitem(sys.modules, "lcetaichi.sim.runner", module)
    module.calls = calls
    return module


def test_a_stage_added_by_set_is_said(tmp_path, monkeypatch, fake_runner, capsys):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "two.toml").write_text('[[stages]]\nduration = 0.1\n[[stages]]\nlight = "off"\n'
                                       'duration = 0.1\n')
    assert cli.main(["run", "two.toml", "--set", "stages.1.duration=0.2"]) == 0
    assert "note" not in capsys.readouterr().err  # a stage the file has: nothing to say
    assert cli.main(["run", "two.toml", "--set", "stages.2.duration=0.2"]) == 0
    assert ("lcetaichi: note: --set added stages.2: two.toml has 2 stages, stages.0 to stages.1 "
            "(numbered from 0)") in capsys.readouterr().err
    assert len(fake_runner.calls[-1]["scene"].stages) == 3


def test_run_passes_scene_out_dir_and_options(tmp_path, monkeypatch, fake_runner):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "demo.toml").write_text("[strip]\nprestrain = 0.2\n")
    assert cli.main(["run", "demo.toml", "--preset", "fine", "--set", "mesh.rows=6",
                     "--set", "stages.0.duration=1.0"]) == 0
    call = fake_runner.calls[-1]
    assert call["out_dir"] == Path("runs") / "demo" and call["arch"] == "cpu" and call["force"] is False
    # the preset and the command line reach the summary's provenance; progress unless --quiet
    assert call["preset"] == "fine" and call["quiet"] is False
    assert call["command"] == ["lcetaichi", "run", "demo.toml", "--preset", "fine", "--set", "mesh.rows=6",
                               "--set", "stages.0.duration=1.0"]
    assert call["scene"].strip.prestrain == 0.2 and call["scene"].mesh.rows == 6
    assert call["scene"].stages[0].duration == 1.0
    assert cli.main(["run", "demo.toml", "--out", "elsewhere", "--arch", "gpu", "--force",
                     "--preset", "draft"]) == 0
    call = fake_runner.calls[-1]
    assert (call["out_dir"], call["arch"], call["force"], call["scene"].mesh.rows) == (Path("elsewhere"), "gpu", True, 2)
    assert call["preset"] == "draft"
    assert cli.main(["run", "demo.toml", "--quiet"]) == 0
    assert fake_runner.calls[-1]["quiet"] is True and fake_runner.calls[-1]["preset"] is None


def test_run_error_and_interrupt(tmp_path, capsys, fake_runner):
    path = tmp_path / "demo.toml"
    path.write_text("")
    fake_runner.raise_ = RunError("runs/demo exists:\n use --force")
    assert cli.main(["run", str(path)]) == 2
    assert capsys.readouterr().err == "lcetaichi: error: runs/demo exists: use --force\n"
    fake_runner.raise_ = KeyboardInterrupt()
    assert cli.main(["run", str(path)]) == 130
    assert capsys.readouterr().err == ""


def test_usage_errors_return_2(capsys):
    assert cli.main([]) == 2
    assert cli.main(["run", "x.toml", "--arch", "tpu"]) == 2


def test_extra_commands_registry(monkeypatch, capsys):
    module = types.ModuleType("lcetaichi_fake_extra")

    def hello(args):
        print("hello " * args.times)
        return 3

    def register(subparsers):
        p = subparsers.add_parser("hello")
        p.add_argument("--times", type=int, default=1)
        p.set_defaults(func=hello)

    module.register = register
    monkeypatch.setitem(sys.modules, "lcetaichi_fake_extra", module)
    commands = ["lcetaichi.no_such_module", "lcetaichi.no_such_pkg.cli", "lcetaichi_fake_extra"]
    assert cli.main(["hello", "--times", "2"], commands=commands) == 3
    assert capsys.readouterr().out.strip() == "hello hello"


# ---------------------------------------------------------------------------- analytic and sweep arguments


@pytest.mark.parametrize("args, words", [
    (["analytic", "phase", "--intensities", "0:150"], ["analytic phase: argument --intensities: '0:150'", "A:B:N"]),
    (["analytic", "phase", "--intensities", "0:150:abc"], ["--intensities", "N of A:B:N must be an integer >= 1"]),
    (["analytic", "shapes", "--width-um", "-3", "--intensity", "60"], ["--width-um: -3 is out of range: must be > 0 µm"]),
    (["analytic", "energies", "--intensities", "0:60:3", "--prestrain", "1"], ["--prestrain", "must be > 0 and < 1"]),
    (["analytic", "threshold", "--elements", "0"], ["--elements", "from 1 to 5000"]),
    (["analytic", "laminate", "--nope"], ["unrecognized arguments: --nope"]),
], ids=["range_without_n", "range_n_not_a_number", "negative_width", "prestrain_one", "no_elements",
        "unknown_option"])
def test_analytic_arguments_are_one_line(tmp_path, args, words):
    assert_one_line_error(run_cli(*args, "--out", tmp_path / "out", cwd=tmp_path), *words)
    assert not (tmp_path / "out").exists()


def test_a_mistyped_grid_key_starts_no_worker_and_no_taichi(tmp_path):
    """The grid is checked on the scene before the sweep folder, a worker or Taichi exists."""
    out = tmp_path / "sweep"
    code = ("import sys; from lcetaichi import cli; "
            f"code = cli.main(['sweep', {str(REPO / 'scenes' / 'aperture-300um-45mW.toml')!r}, "
            f"'--grid', 'stages.1.widht_um=100:700:7', '--out', {str(out)!r}]); "
            "print(code, 'taichi' in sys.modules)")
    env = dict(os.environ, PYTHONPATH=str(REPO))
    result = subprocess.run([sys.executable, "-c", code], env=env, cwd=tmp_path, capture_output=True,
                            text=True, timeout=60)
    assert result.stdout.split() == ["2", "False"], result
    assert_one_line_error(types.SimpleNamespace(returncode=2, stderr=result.stderr),
                          "--grid stages.1.widht_um", "did you mean stages.1.width_um?")
    assert not out.exists()


def _parsers(parser):
    """Every parser under ``parser`` (sub-commands and their sub-commands), with it."""
    yield parser
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for sub in action.choices.values():
                yield from _parsers(sub)


def test_help_texts_say_what_spec_meant_and_micrometres():
    """No "SPEC" (a file the user has never seen) in any help text; "µm", not "um", in the help
    of analytic, sweep and extract."""
    for parser in _parsers(cli.build_parser()):
        texts = [parser.description or "", parser.epilog or ""]
        texts += [f"{a.help or ''} {a.metavar or ''}" for a in parser._actions]
        assert not [t for t in texts if "SPEC" in t], parser.prog
        if parser.prog.split()[1:2] in (["analytic"], ["sweep"], ["extract"]):
            assert not [t for t in texts if re.search(r"\bum\b", t)], parser.prog
