"""Command-line values shared by every command: numbers in a range, ``A:B:N`` ranges, and
errors as one line.

``parse_number`` and ``parse_range`` read a value and check it against bounds (``above``,
``at_least``, ``below``, ``at_most``), raising `ArgumentError` with the allowed range in its
text; ``number_type`` and ``range_type`` are the same as argparse ``type=`` converters, and
`OneLineParser` is an argparse parser whose usage errors are one ``lcetaichi: error: ...`` line.

Infrastructure: imports lcetaichi.errors only (no numpy), so every CLI module can use it.
"""

from __future__ import annotations

import argparse
import math
import re

from lcetaichi.errors import LceError

__all__ = ["ArgumentError", "MAX_RANGE_VALUES", "PRESET_HELP", "parse_number", "parse_range",
           "number_type", "range_type", "bounds_text", "OneLineParser", "one_line"]

# --preset's help in every command (the presets themselves: lcetaichi.scene.presets)
PRESET_HELP = ("speed/accuracy preset: draft, standard or fine (quasi-static, rows 2 / 4 / 6); "
               "explicit-draft, explicit-standard or explicit-fine (the explicit solver)")

# More values than this on one range is a typo (a grid of 1e5 FE runs is already days).
MAX_RANGE_VALUES = 100000

_INT_TEXT = re.compile(r"[+-]?\d+")
_SHOWN = 40  # longest user text quoted in a message, in characters


class ArgumentError(LceError, ValueError):
    """A command-line value that cannot be read (reported as one line, exit code 2)."""


def _shown(text: str) -> str:
    """User text as quoted in a message: repr (escapes control characters), at most _SHOWN."""
    text = str(text)
    if len(text) > _SHOWN:
        return repr(text[:_SHOWN]) + f"... ({len(text)} characters)"
    return repr(text)


def bounds_text(above: float | None = None, at_least: float | None = None,
                below: float | None = None, at_most: float | None = None, unit: str = "") -> str:
    """The allowed range as a message says it: ``"> 0 µm"``, ``"> 0 and < 1"``, ``"from 1 to
    10"``, ``""`` (no bound)."""
    if at_least is not None and at_most is not None and above is None and below is None:
        return f"from {at_least:g} to {at_most:g}" + (f" {unit}" if unit else "")
    parts = [f"{op} {v:g}" for op, v in ((">", above), (">=", at_least), ("<", below),
                                         ("<=", at_most)) if v is not None]
    return " and ".join(parts) + (f" {unit}" if unit and parts else "")


def _check_bounds(value: float, where: str, above, at_least, below, at_most, unit: str) -> None:
    if ((above is not None and not value > above) or (at_least is not None and not value >= at_least)
            or (below is not None and not value < below) or (at_most is not None and not value <= at_most)):
        raise ArgumentError(f"{where}{value:g} is out of range: must be "
                            f"{bounds_text(above, at_least, below, at_most, unit)}")


def _lead(where: str | None) -> str:
    return f"{where}: " if where else ""


def parse_number(text: str, where: str | None = None, *, integer: bool = False,
                 above: float | None = None, at_least: float | None = None,
                 below: float | None = None, at_most: float | None = None,
                 unit: str = "") -> float:
    """``text`` as a finite float (``integer``: an int) within the bounds (``above`` < value,
    ``at_least`` <= value, value < ``below``, value <= ``at_most``; None: no bound).  Raises
    ArgumentError naming ``where`` (e.g. ``--width-um``) and the allowed range in ``unit``."""
    lead = _lead(where)
    kind = "an integer" if integer else "a number"
    rule = bounds_text(above, at_least, below, at_most, unit)
    expected = f" (expected {kind} {rule})" if rule else ""
    stripped = str(text).strip()
    if not stripped:
        raise ArgumentError(f"{lead}an empty value{expected or f' (expected {kind})'}")
    try:
        if integer:
            if not _INT_TEXT.fullmatch(stripped):
                raise ValueError
            if len(stripped) > 18:
                raise ArgumentError(f"{lead}{_shown(text)} is too large{expected}")
            value: float = int(stripped)
        else:
            value = float(stripped)
    except ValueError:
        raise ArgumentError(f"{lead}{_shown(text)} is not {kind}{expected}") from None
    if not math.isfinite(value):
        raise ArgumentError(f"{lead}{_shown(text)} is not finite{expected}")
    _check_bounds(value, lead, above, at_least, below, at_most, unit)
    return value


def parse_range(text: str, where: str | None = None, *, above: float | None = None,
                at_least: float | None = None, below: float | None = None,
                at_most: float | None = None, unit: str = "") -> tuple[float, ...]:
    """``"A:B:N"`` -> N evenly spaced floats from A to B, both included (B exactly); ``"A"`` ->
    (A,).  A and B must be finite numbers within the bounds (as for `parse_number`), N an
    integer from 1 to MAX_RANGE_VALUES (N = 1 only with A = B).  Raises ArgumentError, its
    message starting with ``where`` (default: ``range 'TEXT'``)."""
    where = where or f"range {_shown(text)}"
    bounds = dict(above=above, at_least=at_least, below=below, at_most=at_most, unit=unit)
    rule = bounds_text(**bounds)
    form = "A:B:N, N evenly spaced values from A to B, or one number" + (
        f", each {rule}" if rule else "")
    if not str(text).strip():
        raise ArgumentError(f"{where}: an empty value (expected {form})")
    parts = text.split(":")
    if len(parts) == 1:
        try:
            a = float(text)
        except ValueError:
            raise ArgumentError(f"{where}: expected {form}") from None
        if not math.isfinite(a):
            raise ArgumentError(f"{where}: the value must be finite")
        _check_bounds(a, f"{where}: ", above, at_least, below, at_most, unit)
        return (a,)
    if len(parts) != 3:
        raise ArgumentError(f"{where}: expected {form}")
    a_text, b_text, n_text = parts
    try:
        a, b = float(a_text), float(b_text)
    except ValueError:
        raise ArgumentError(f"{where}: A and B of A:B:N must be numbers") from None
    if not (_INT_TEXT.fullmatch(n_text.strip()) and int(n_text) >= 1):
        raise ArgumentError(f"{where}: N of A:B:N must be an integer >= 1")
    n = int(n_text)
    if n > MAX_RANGE_VALUES:
        raise ArgumentError(f"{where}: N = {n} values on one axis is too many "
                            f"(at most {MAX_RANGE_VALUES})")
    if not (math.isfinite(a) and math.isfinite(b)):
        raise ArgumentError(f"{where}: A and B must be finite")
    for end in (a, b):  # evenly spaced: the ends are the extremes
        _check_bounds(end, f"{where}: ", above, at_least, below, at_most, unit)
    if n == 1:
        if a != b:
            raise ArgumentError(f"{where}: N = 1 gives one value, so A and B must be equal")
        return (a,)
    values = [a + (b - a) * i / (n - 1) for i in range(n)]
    values[-1] = b
    return tuple(values)


def number_type(*, integer: bool = False, unit: str = "", **bounds):
    """`parse_number` as an argparse ``type=``: argparse names the option in its error."""
    def convert(text: str) -> float:
        try:
            return parse_number(text, integer=integer, unit=unit, **bounds)
        except ArgumentError as e:
            raise argparse.ArgumentTypeError(str(e)) from None
    convert.__name__ = "integer" if integer else "number"
    return convert


def range_type(*, unit: str = "", **bounds):
    """`parse_range` as an argparse ``type=`` (the value is the tuple of floats)."""
    def convert(text: str) -> tuple[float, ...]:
        try:
            return parse_range(text, _shown(text), unit=unit, **bounds)
        except ArgumentError as e:
            raise argparse.ArgumentTypeError(str(e)) from None
    convert.__name__ = "range"
    return convert


class OneLineParser(argparse.ArgumentParser):
    """An argparse parser whose usage errors are one line, ``lcetaichi: error: COMMAND:
    MESSAGE``, exit code 2 (no usage block: ``--help`` shows it).  Sub-commands' parsers get it
    with ``add_subparsers(parser_class=OneLineParser)``."""

    def parse_known_args(self, args=None, namespace=None):
        # A sub-command's parser owns every argument after its name: report one it does not
        # know here (in one line), not in the top-level parser.
        namespace, extras = super().parse_known_args(args, namespace)
        if extras:
            self.error(f"unrecognized arguments: {' '.join(extras)}")
        for action in self._actions:
            # Python < 3.12 reads "--opt --" as opt = [] without calling its type
            if (isinstance(action, argparse._StoreAction) and action.nargs is None
                    and getattr(namespace, action.dest, None) == []):
                self.error(f"argument {'/'.join(action.option_strings)}: expected one argument")
        return namespace, extras

    def error(self, message: str):
        command = f"{self.prog.split(None, 1)[1]}: " if " " in self.prog else ""  # none at the top
        text = "".join(c if c.isprintable() else repr(c)[1:-1] for c in " ".join(message.split()))
        self.exit(2, f"lcetaichi: error: {command}{text} (see {self.prog} --help)\n")


def one_line(error: BaseException, *, typed: bool = False) -> str:
    """``error`` as one line for ``lcetaichi: error: ...`` or a table cell.  A FileNotFoundError
    reads "PATH: reason".  ``typed``: name the type of an error that is not an LceError (a
    failure recorded in a table, where the type may be all that says what went wrong); it
    keeps such an error's own text, FileNotFoundError's included."""
    if isinstance(error, FileNotFoundError) and error.filename is not None and not typed:
        text = f"{error.filename}: {error.strerror or 'not found'}"
    else:
        text = str(error) or type(error).__name__
        if typed and not isinstance(error, LceError):
            text = f"{type(error).__name__}: {text}"
    return " ".join(text.split())
