"""Bad input, part 3: malformed command-line arguments for ``lcetaichi analytic ...`` and
``lcetaichi sweep``.

Every case is a valid command (cheap settings, ``--out`` in a scratch folder) with one or two
of its arguments corrupted: a value of the wrong kind (not a number, empty, NaN/inf, a unit
glued on), out of its range (a negative width, a prestrain of 1, 0 elements, an intensity
beyond the free-strip table), a malformed ``A:B:N`` range, a bad choice, a missing value, an
unknown option; for ``sweep``, an unknown (mistyped) grid key, a grid value the scene refuses,
a bad grid syntax, a bad integer option, ``--set`` or ``--preset``.  The corrupted argument
is named in ``Case.names``.  ``make_case(seed, index)`` always gives the same case.

``check_case`` runs one in process through ``lcetaichi.cli.main`` and returns what is wrong
with its outcome (None when clean): it must exit 2 with exactly one printable line
``lcetaichi: error: ...`` on stderr naming the corrupted option (or grid / key), no traceback,
within a time limit; the sweep's runner is replaced by a tripwire, so a grid that gets past
the checks is a failure, not a sweep.  ``cli_check`` runs a case through the real command line
(``python -m lcetaichi``).  tests/test_fuzz.py runs a few hundred cases.
"""

from __future__ import annotations

import contextlib
import dataclasses
import io
import os
import random
import signal
import subprocess
import sys
import traceback
from collections import Counter
from pathlib import Path

from lcetaichi.tools.fuzz_mutants import KEYS, REPO, near_miss

__all__ = ["Case", "make_case", "check_case", "cli_check", "fuzz", "SCENE", "DEFINITION"]

SCENE = REPO / "scenes" / "aperture-300um-45mW.toml"  # stages 0, 1, 2
DEFINITION = REPO / "scenes" / "sweep-aperture.toml"
OUT = "{out}"  # replaced by the case's scratch folder

# --------------------------------------------------------------------------------------------
# Bad values by kind (every one is refused wherever that kind is read)

NOT_A_NUMBER = ["abc", "", " ", "nan", "NaN", "inf", "-inf", "1e400", "3um", "60mW", "1,5", "0x10",
                "--", "-abc", "one", "1e", "\x1b[31m", "é", "1 2"]
POSITIVE = NOT_A_NUMBER + ["-3", "0", "-0", "0.0", "1e-400", "-1e-9"]
NON_NEGATIVE = NOT_A_NUMBER + ["-5", "-1e-9", "-1e300"]
BAD = {
    "positive": POSITIVE,
    "non_negative": NON_NEGATIVE,
    "prestrain": NOT_A_NUMBER + ["0", "1", "1.5", "-0.1", "1e9"],
    "elements": NOT_A_NUMBER + ["0", "-1", "2.5", "1e3", "99999", "5001", "9" * 30],
    "exponent": NOT_A_NUMBER + ["0", "-2", "11", "1e300"],
    "finite": NOT_A_NUMBER,
    "intensities": ["0:150", "0:150:abc", "0:150:0", "0:150:-3", "a:b:3", "", " ", "1:2:3:4",
                    "150:0:1", "-10:100:5", "0:nan:3", "0:inf:3", "0:150:100001", ":", "::",
                    "0:150:3.5", "0:300:3", "abc", "-1", "0:150:3:", "0;150;3"],
    "widths": ["0:100:3", "-100:200:3", "100:200", "abc", "", "100:200:x", "100:200:0", "::",
               "0", "100:-1:3", "nan:1:2"],
    "mask": ["sideways", "", "Aperture", "aperture ", "dark"],
    "ends": ["fixed", "", "CLAMPED"],
    "parameter": ["height", "", "intensities"],
}

COMMON = {"--length-um": "positive", "--thickness-um": "positive", "--prestrain": "prestrain",
          "--stiffness-exponent": "exponent", "--elements": "elements", "--offset-um": "finite",
          "--mask": "mask", "--ends": "ends"}
OPTIONS = {  # sub-command: (valid base arguments, {option: kind of bad value})
    "energies": (["--intensities", "0:60:3", "--elements", "20"],
                 {**COMMON, "--width-um": "positive", "--intensities": "intensities",
                  "--intensity": "non_negative", "--widths": "widths"}),
    "shapes": (["--width-um", "300", "--intensity", "60", "--elements", "20"],
               {**COMMON, "--width-um": "positive", "--intensity": "non_negative"}),
    "phase": (["--intensities", "0:60:2", "--widths", "200:400:2", "--elements", "20"],
              {**COMMON, "--intensities": "intensities", "--widths": "widths"}),
    "threshold": (["--elements", "20", "--end", "30"],
                  {**COMMON, "--width-um": "positive", "--intensity": "non_negative",
                   "--start": "finite", "--end": "finite", "--parameter": "parameter"}),
    "laminate": (["--max", "20", "--step", "5"],
                 {"--thickness-um": "positive", "--penetration-um": "positive",
                  "--saturation-mW-cm2": "positive", "--max": "positive", "--step": "positive"}),
}
# whole corruptions: (arguments appended, the option the message must name)
SPECIAL = {
    "energies": [(["--intensities", "0:300:3"], "--intensities"), (["--thickness-um", "1000"], "--thickness-um")],
    "shapes": [(["--intensity", "250"], "--intensity"), (["--thickness-um", "2000"], "--thickness-um")],
    "phase": [(["--intensities", "0:201:3"], "--intensities"), (["--length-um", "30"], "--length-um")],
    "threshold": [(["--start", "30"], "--start"), (["--parameter", "width"], "--intensity"),
                  (["--parameter", "width", "--intensity", "60", "--start", "-5"], "--start"),
                  (["--parameter", "width", "--intensity", "60", "--end", "0"], "--end"),
                  (["--start", "-1"], "--start"), (["--intensity", "250"], "--intensity")],
    "laminate": [(["--max", "1e9", "--step", "1e-3"], "--max"), (["--max", "200", "--step", "1e-300"], "--step")],
}

SWEEP_KEYS = {  # real keys of SCENE and the grid values it refuses for each
    "strip.prestrain": ["0.5:1.5:3", "-0.1,0.1", "1", "abc", "0.1,true", "inf", "1e400:1:2"],
    "stages.1.width_um": ["-100:200:3", "0,100", "100,-1", "wide", "1e400"],
    "stages.1.intensity_mW_cm2": ["-5,5", "-1:10:3", "x"],
    "mesh.rows": ["0,1", "1.5", "-2", "two", "1:2:3"],
    "stages.1.mask": ["aperture,scren", "APERTURE", "uniform,", "1", "dark"],
    "stages.9.duration": ["1,2"],
    "stages.-1.duration": ["1"],
}
BAD_SPECS = ["0.1:0.3", "0.1:0.3:abc", "0.1:0.3:0", "0.1:0.3:-2", "a:b:3", "", " ", ",", "0.1,,0.2",
             "0.1,0.1", "[0.1", "[]", "0.1:0.3:3.5", "0.1:0.3:100001", "nan:1:3", "0.1:inf:2", ":",
             "::", "0.1:0.2:3:"]
BAD_GRIDS = ["strip.prestrain", "=0.1,0.2", "=", "", "strip..prestrain=0.1", ".strip.prestrain=1",
             "strip prestrain=0.1", "strip.prestrain =", "nokey=1,2", "stages=1,2", "strip=1",
             "stages.x.duration=1", "stages.1=1,2"]
COUNT_OPTIONS = {"--workers": ["abc", "0", "", "-1", "1.5", "1e3"], "--batch": ["0", "x", ""],
                 "--threads": ["-1", "many", ""]}


@dataclasses.dataclass
class Case:
    index: int
    argv: list[str]  # after "lcetaichi"; OUT stands for the scratch folder
    names: str  # what the error line must name
    what: str  # the corruption, for the report


def _bad(rng: random.Random, kind: str) -> str:
    return rng.choice(BAD[kind])


def _analytic_case(rng: random.Random, index: int) -> Case:
    command = rng.choice(sorted(OPTIONS))
    base, options = OPTIONS[command]
    argv = ["analytic", command, *base, "--out", OUT]
    r = rng.random()
    if r < 0.15:
        extra, names = rng.choice(SPECIAL[command])
        return Case(index, argv + extra, names, f"{command} {' '.join(extra)}")
    if r < 0.25:
        option = rng.choice(sorted(options))
        structural = rng.choice([([option], option), (["--bogus", "1"], "--bogus"),
                                 (["stray"], "stray"), ([option + "x", "1"], option + "x")])
        return Case(index, argv + structural[0], structural[1], f"{command} {' '.join(structural[0])}")
    option = rng.choice(sorted(options))
    value = _bad(rng, options[option])
    glued = rng.random() < 0.3  # --option=value: argparse reads "-..." values too
    argv += [f"{option}={value}"] if glued else [option, value]
    return Case(index, argv, option, f"{command} {option} {value!r}")


def _sweep_key(rng: random.Random) -> str:
    """A mistyped scene key (not a real one)."""
    real = {f"{s}.{k}" for s, ks in KEYS.items() if s != "stages" for k in ks}
    real |= {f"stages.1.{k}" for k in KEYS["stages"]}
    while True:
        section = rng.choice(["strip", "mesh", "material", "light", "stages"])
        name = rng.choice(KEYS[section])
        key = f"{section}.{near_miss(rng, name)}" if section != "stages" else f"stages.1.{near_miss(rng, name)}"
        if rng.random() < 0.2:
            key = f"{near_miss(rng, section)}.{name}"
        if key.strip() not in real:  # (the key is read stripped)
            return key


def _sweep_case(rng: random.Random, index: int) -> Case:
    target = str(DEFINITION if rng.random() < 0.2 else SCENE)
    argv = ["sweep", target, "--out", OUT, "--quiet"]
    grid = ["--grid", "stages.1.width_um=200,300"]
    r = rng.random()
    if r < 0.3:
        key = _sweep_key(rng)
        return Case(index, argv + ["--grid", f"{key}=0.1:0.3:3"], "grid", f"unknown key {key!r}")
    if r < 0.5:
        key = rng.choice(sorted(SWEEP_KEYS))
        spec = rng.choice(SWEEP_KEYS[key])
        return Case(index, argv + grid + ["--grid", f"{key}={spec}"], "grid", f"{key}={spec!r}")
    if r < 0.65:
        spec = rng.choice(BAD_SPECS)
        return Case(index, argv + ["--grid", f"strip.prestrain={spec}"], "grid", f"spec {spec!r}")
    if r < 0.75:
        bad = rng.choice(BAD_GRIDS)
        return Case(index, argv + ["--grid", bad], "grid", f"--grid {bad!r}")
    if r < 0.88:
        option = rng.choice(sorted(COUNT_OPTIONS))
        value = rng.choice(COUNT_OPTIONS[option])
        return Case(index, argv + grid + [option, value], option, f"{option} {value!r}")
    extra, names = rng.choice([
        (["--set", "strip.lenght_um=3"], "--set"), (["--set", ""], "--set"),
        (["--set", "strip.prestrain=2"], "--set"), (["--preset", "drat"], "--preset"),
        (["--set", "stages.1.width_um=1"], "--set"),  # also a grid axis
    ])
    return Case(index, argv + grid + extra, names, " ".join(extra))


def make_case(seed: int, index: int) -> Case:
    """Case ``index`` of the seeded sequence: about two in three analytic, one in three sweep."""
    rng = random.Random(f"{seed}:{index}")
    return (_analytic_case if rng.random() < 0.65 else _sweep_case)(rng, index)


# --------------------------------------------------------------------------------------------
# Checks


class _Hang(Exception):
    pass


class _Started(Exception):
    pass


def _alarm(signum, frame):
    raise _Hang()


def _tripwire(*args, **kwargs):
    raise _Started()


def line_problem(stderr: str, names: str) -> str | None:
    """What is wrong with a command's stderr for a refused argument, or None."""
    if "Traceback" in stderr:
        return f"traceback: {stderr[-800:]!r}"
    lines = stderr.splitlines()
    if len(lines) != 1 or not lines[0].startswith("lcetaichi: error: "):
        return f"not one 'lcetaichi: error:' line: {stderr[:500]!r}"
    line = lines[0]
    if not line.isprintable() or len(line) > 2000:
        return f"unprintable or {len(line)} characters long: {line[:300]!r}"
    if names not in line:
        return f"does not name {names!r}: {line[:300]!r}"
    return None


def _argv(case: Case, folder: Path) -> list[str]:
    return [str(folder) if a == OUT else a for a in case.argv]


def check_case(case: Case, folder: Path, limit: float = 20.0, parser=None) -> str | None:
    """Run ``case`` in process (``lcetaichi.cli.main``) under a time limit; None when it is
    refused cleanly, else what went wrong.  ``parser``: the one `cli.build_parser` gives
    (argparse parsers can be reused; building one is most of a case's time)."""
    from lcetaichi import cli
    import lcetaichi.sim.sweep.cli as sweep_cli

    err, out = io.StringIO(), io.StringIO()
    old_handler = signal.signal(signal.SIGALRM, _alarm)
    old_run, sweep_cli.run_sweep = sweep_cli.run_sweep, _tripwire
    signal.setitimer(signal.ITIMER_REAL, limit)
    try:
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(out):
            code = cli.main(_argv(case, folder), parser=parser)
    except _Hang:
        return f"took more than {limit} s"
    except _Started:
        return "the sweep started: the grid got past the checks"
    except BaseException as e:  # noqa: BLE001 - any exception is what we are looking for
        tb = "".join(traceback.format_exception(type(e), e, e.__traceback__)[-6:])
        return f"raised {type(e).__name__}: {str(e)[:300]}\n{tb}"
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, old_handler)
        sweep_cli.run_sweep = old_run
    if code != 2:
        return f"exit code {code}; stdout {out.getvalue()[-300:]!r}; stderr {err.getvalue()[-300:]!r}"
    return line_problem(err.getvalue(), case.names)


def cli_check(case: Case, folder: Path, timeout: float = 60.0) -> str | None:
    """Run ``case`` through ``python -m lcetaichi``; None when it is refused cleanly.  For
    cases whose refusal the in-process check has seen (a real sweep has no tripwire)."""
    env = dict(os.environ, PYTHONPATH=str(REPO) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    try:
        result = subprocess.run([sys.executable, "-m", "lcetaichi", *_argv(case, folder)], cwd=folder,
                                env=env, capture_output=True, timeout=timeout)
    except subprocess.TimeoutExpired:
        return f"timed out after {timeout} s"
    stderr = result.stderr.decode("utf-8", errors="replace")
    if result.returncode != 2:
        return f"exit code {result.returncode}, stderr {stderr[-500:]!r}"
    return line_problem(stderr, case.names)


def fuzz(cases: int, seed: int, folder: Path, *, limit: float = 20.0) -> dict:
    """Run ``cases`` cases in process; the report (counts, failures with their arguments)."""
    from lcetaichi import cli

    counts, failures = Counter(), []
    parser = cli.build_parser()
    for index in range(cases):
        case = make_case(seed, index)
        counts[case.argv[0] if case.argv[0] == "sweep" else f"analytic {case.argv[1]}"] += 1
        problem = check_case(case, folder, limit, parser)
        if problem is not None:
            failures.append(dict(index=index, what=case.what, argv=case.argv, problem=problem))
    return dict(seed=seed, cases=cases, commands=dict(counts), failed=len(failures),
                failures=failures[:50])
