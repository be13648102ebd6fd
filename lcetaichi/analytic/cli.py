"""The semi-analytical beam model on the command line: seconds per diagram, no FE run.

``register(subparsers)`` adds the ``analytic`` command with the sub-commands ``energies``,
``shapes``, ``phase``, ``threshold`` and ``laminate``; each sets ``func(args) -> int``.  Every
command writes, in ``--out DIR`` (default ``runs/analytic``), a JSON file with every input and
result, a CSV of its curves and a PNG plot.  Heavy modules are imported inside the commands.

Every value is checked as argparse reads it (`lcetaichi.args`: a number in its range, a
well-formed ``A:B:N``); the sub-commands' parsers are `OneLineParser`s, so a bad value is one
``lcetaichi: error: ...`` line naming the option and the allowed range, exit code 2.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from lcetaichi.args import (MAX_RANGE_VALUES, ArgumentError, OneLineParser, number_type,
                            parse_number, range_type)
from lcetaichi.errors import LceError

__all__ = ["register"]

DEFAULT_OUT = "runs/analytic"
MAX_ELEMENTS = 5000  # more is a typo (the commands use 48 to 80)

UNITS = {"intensity": "mW/cm²", "width": "µm"}

# argparse type= converters: each checks the value and its range as it is read
_POSITIVE_UM = number_type(above=0, unit="µm")
_INTENSITY = number_type(at_least=0, unit="mW/cm²")
_INTENSITIES = range_type(at_least=0, unit="mW/cm²")
_WIDTHS = range_type(above=0, unit="µm")
_RUN_TIME = number_type(at_least=0, unit="s")


def _setup_from(args: argparse.Namespace, **fixed):
    from lcetaichi.analytic.problem import BeamSetup

    values = dict(
        length_um=args.length_um, thickness_um=args.thickness_um, prestrain=args.prestrain,
        ends=args.ends, mask=args.mask, offset_um=args.offset_um,
        stiffness_exponent=args.stiffness_exponent, table=args.table or "",
        width_um=getattr(args, "width_um", None) or 300.0,
        intensity_mW_cm2=getattr(args, "intensity", None) or 0.0,
    )
    values.update(fixed)
    if not values["thickness_um"] < values["length_um"]:
        raise ArgumentError(f"--thickness-um {values['thickness_um']:g} is out of range: must be "
                            f"< --length-um {values['length_um']:g} µm")
    return BeamSetup(**values)


def _common(p: argparse.ArgumentParser, mask: bool = True) -> None:
    if mask:
        p.add_argument("--mask", choices=("aperture", "screen", "uniform"), default="aperture",
                       help="lab-frame illumination: lit |x-xc|<=w/2 (aperture) or its complement")
        p.add_argument("--offset-um", type=number_type(unit="µm"), default=0.0,
                       help="mask centre minus mid-span, µm (imperfection; default 0)")
    p.add_argument("--length-um", type=_POSITIVE_UM, default=1000.0,
                   help="relaxed length L0 (µm, > 0; default 1000)")
    p.add_argument("--thickness-um", type=_POSITIVE_UM, default=30.0,
                   help="thickness h0 (µm, > 0; default 30)")
    p.add_argument("--prestrain", type=number_type(above=0, below=1), default=0.3,
                   help="end compression eps, > 0 and < 1 (default 0.3)")
    p.add_argument("--ends", choices=("clamped", "pinned"), default="clamped")
    p.add_argument("--stiffness-exponent", type=number_type(above=0, at_most=10), default=2.0,
                   help="bending stiffness ~ h^p / l: p = 2 is the paper's plane-strain beam "
                        "(default), p = 3 plate theory")
    p.add_argument("--table", metavar="fe|laminate|CSV",
                   help="free-strip table: fe (default, shipped FE table), laminate, or a CSV path")
    p.add_argument("--elements", type=number_type(integer=True, at_least=1, at_most=MAX_ELEMENTS),
                   default=None, help=f"elements of the discrete model (1 to {MAX_ELEMENTS})")
    p.add_argument("--out", metavar="DIR", default=DEFAULT_OUT, help=f"output folder ({DEFAULT_OUT})")


def _cmd_energies(args: argparse.Namespace) -> int:
    from lcetaichi.io.output import write_columns_csv, write_json
    from lcetaichi.analytic.plots import plot_energies
    from lcetaichi.analytic.reports import energies_report

    if (args.intensities is None) == (args.widths is None):
        raise LceError("analytic energies: give --intensities with --width-um, "
                         "or --widths with --intensity")
    n = args.elements or 80
    if args.intensities is not None:
        setup = _setup_from(args, width_um=args.width_um)
        table = _table_for(setup, "--intensities", args.intensities)
        rep = energies_report(setup, intensities=args.intensities, table=table, n_elements=n)
    else:
        setup = _setup_from(args, intensity_mW_cm2=args.intensity)
        table = _table_for(setup, "--intensity", [args.intensity])
        rep = energies_report(setup, widths=args.widths, table=table, n_elements=n)
    out = Path(args.out)
    stem = f"energies_{setup.mask}_{rep['inputs']['sweep']}"
    write_columns_csv(out / f"{stem}.csv", rep["columns"], [f"see {stem}.json for every input"])
    write_json(out / f"{stem}.json", rep)
    plot_energies(rep, out / f"{stem}.png")
    print(f"wrote {out / stem}.{{csv,json,png}} ({rep['wall_time_s']:.1f} s)")
    return 0


def _cmd_shapes(args: argparse.Namespace) -> int:
    from lcetaichi.analytic.fe_overlay import read_fe_shape
    from lcetaichi.io.output import write_columns_csv, write_json
    from lcetaichi.analytic.plots import plot_shapes
    from lcetaichi.analytic.reports import shapes_report

    setup = _setup_from(args, width_um=args.width_um, intensity_mW_cm2=args.intensity)
    table = _table_for(setup, "--intensity", [args.intensity])
    rep = shapes_report(setup, table=table, n_elements=args.elements or 80)
    if not any(rep["curves"].values()):
        raise LceError(f"analytic shapes: the beam model finds neither an up nor a down state at "
                       f"prestrain {setup.prestrain:g}, {setup.mask} {setup.width_um:g} µm, "
                       f"{setup.intensity_mW_cm2:g} mW/cm²; nothing written")
    fe, fe_time = None, None
    if args.run:
        fx, fy, fe_time = read_fe_shape(args.run, args.at)
        fe = (fx, fy)
    out = Path(args.out)
    stem = f"shapes_{setup.mask}_{setup.width_um:g}um_{setup.intensity_mW_cm2:g}mWcm2"
    curves = {}
    for br, c in rep["curves"].items():
        for kind, arrays in c.items():
            for key, arr in arrays.items():
                curves[f"{br}_{kind}_{key}"] = arr
    write_json(out / f"{stem}.json", {k: v for k, v in rep.items() if k != "curves"}
               | {"curves": curves, "fe_run": args.run, "fe_time_s": fe_time})
    length = max(len(v) for v in curves.values())
    padded = {k: list(v) + [float("nan")] * (length - len(v)) for k, v in curves.items()}
    write_columns_csv(out / f"{stem}.csv", padded,
                      ["shapes: x, y in um; theta in rad; alpha in [0, 1]"])
    plot_shapes(rep, out / f"{stem}.png", fe)
    for br, st in rep["states"].items():
        big = st["large_angle"]
        if big:
            print(f"{br:>4}: energy {big['energy']:.4g} B0/L0, lowest eigenvalue "
                  f"{big['lowest_eigenvalue']:.4g} ({'stable' if big['stable'] else 'UNSTABLE'})")
    scale = rep["inputs"]["energy_scale"]
    print(f"(B0/L0: the dark strip's bending stiffness B0 = E' h0³/12 over its length; "
          f"1 B0/L0 = {scale['energy_unit_uJ_per_m_width']:.3g} µJ per metre of width "
          f"= {scale['energy_unit_mJ_cm3']:.3g} mJ/cm³ of strip)")
    if args.run:
        print(f"FE shape: {args.run} at t = "
              + ("(the last snapshot)" if fe_time is None else f"{fe_time:.4g} s")
              + ("" if args.at is not None else " (the end of its lit stage; --at T for another)"))
    print(f"wrote {out / stem}.{{csv,json,png}}")
    return 0


def _cmd_phase(args: argparse.Namespace) -> int:
    from lcetaichi.analytic.fe_overlay import read_fe_sweep
    from lcetaichi.io.output import write_columns_csv, write_json
    from lcetaichi.analytic.plots import plot_phase
    from lcetaichi.analytic.reports import phase_report

    setup = _setup_from(args)
    table = _table_for(setup, "--intensities", args.intensities)
    rep = phase_report(setup, args.intensities, args.widths, table=table,
                       n_elements=args.elements or 48)
    fe = read_fe_sweep(args.fe, setup.mask) if args.fe else None
    out = Path(args.out)
    stem = f"phase_{setup.mask}"
    write_columns_csv(out / f"{stem}.csv", rep["columns"], [f"see {stem}.json for every input"])
    write_json(out / f"{stem}.json", {k: v for k, v in rep.items() if k not in ("diagram", "columns")}
               | {"fe_results": args.fe})
    plot_phase(rep, out / f"{stem}.png", fe)
    print(f"island (grid extent of snap): {_island_text(rep['island'])}")
    print(f"wrote {out / stem}.{{csv,json,png}} ({rep['wall_time_s']:.1f} s)")
    return 0


def cmd_threshold(args: argparse.Namespace) -> int:
    from lcetaichi.io.output import write_columns_csv, write_json
    from lcetaichi.analytic.plots import plot_branch
    from lcetaichi.analytic.reports import threshold_report

    if args.parameter == "intensity":
        setup = _setup_from(args, width_um=args.width_um)
    else:
        if args.intensity is None:
            raise LceError("analytic threshold --parameter width needs --intensity")
        setup = _setup_from(args, intensity_mW_cm2=args.intensity)
    table = _table_for(setup, "--intensity", [] if args.intensity is None else [args.intensity])
    start, end = _threshold_span(args)
    _note_threshold_domain(args, setup, table, start, end)
    rep = threshold_report(setup, args.parameter, start, end, table=table,
                           n_elements=args.elements or 80)
    out = Path(args.out)
    stem = f"threshold_{setup.mask}_{args.parameter}"
    write_columns_csv(out / f"{stem}.csv", rep["columns"], [f"see {stem}.json for every input"])
    write_json(out / f"{stem}.json", rep)
    plot_branch(rep, out / f"{stem}.png")
    unit = UNITS[args.parameter]
    print(f"threshold: {_quantity(rep['threshold'], unit)}"
          + (f": {rep['criterion']}" if rep["criterion"] else "")
          + f"\nfold: {_quantity(rep['fold'], unit)}  eigenvalue crossing: "
          f"{_quantity(rep['instability'], unit)}  ({rep['stop_reason']})")
    print(f"wrote {out / stem}.{{csv,json,png}}")
    return 0


def _cmd_laminate(args: argparse.Namespace) -> int:
    import numpy as np

    from lcetaichi.analytic.laminate import (LaminateParams, free_strip_table,
                                             write_free_strip_table)
    from lcetaichi.io.output import write_columns_csv, write_json
    from lcetaichi.analytic.plots import plot_laminate

    params = LaminateParams(thickness_um=args.thickness_um,
                            penetration_depth_um=args.penetration_um,
                            saturation_intensity_mW_cm2=args.saturation_mW_cm2)
    if args.max / args.step >= MAX_RANGE_VALUES:
        raise ArgumentError(f"--max {args.max:g} --step {args.step:g}: {args.max / args.step:.3g} "
                            f"steps is too many (at most {MAX_RANGE_VALUES})")
    intensities = np.arange(0.0, args.max + 1e-9, args.step)
    table = free_strip_table(intensities, params)
    out = Path(args.out)
    write_columns_csv(out / "laminate.csv", table,
                      [f"{k} = {v}" for k, v in params.__dict__.items()])
    peak = int(np.argmax(table["curvature_rad_per_um"]))
    write_json(out / "laminate.json", {"inputs": params.__dict__, "columns": table,
                                       "peak_curvature_rad_per_um": table["curvature_rad_per_um"][peak],
                                       "peak_intensity_mW_cm2": intensities[peak]})
    plot_laminate(table, out / "laminate.png")
    if args.write_table:
        write_free_strip_table(args.write_table, intensities, params)
        print(f"wrote free-strip table {args.write_table}")
    print(f"peak curvature {table['curvature_rad_per_um'][peak]:.3e} rad/µm at "
          f"{intensities[peak]:g} mW/cm²; wrote {out}/laminate.{{csv,json,png}}")
    return 0


def _quantity(value: float | None, unit: str) -> str:
    """A threshold as printed: 4 significant figures and its unit, or "none found"."""
    return "none found" if value is None else f"{value:.4g} {unit}"


def _island_text(island: dict) -> str:
    if island["intensity_min"] is None:
        return "no snap on the grid"
    return (f"intensity {island['intensity_min']:.4g} to {island['intensity_max']:.4g} mW/cm², "
            f"width {island['width_min']:.4g} to {island['width_max']:.4g} µm")


def _table_for(setup, option: str, intensities):
    """The setup's free-strip table, once ``intensities`` (from ``option``) are checked to lie
    within it (before any work: the model would stop at the first one outside)."""
    from lcetaichi.analytic.free_strip import load_free_strip_table

    table = load_free_strip_table(setup.table or None)
    lo, hi = table.intensity_range
    outside = [v for v in intensities if not lo - 1e-9 <= v <= hi + 1e-9]
    if outside:
        raise ArgumentError(f"{option}: {outside[0]:g} mW/cm² is outside the free-strip table "
                            f"{table.source} (from {lo:g} to {hi:g} mW/cm²); extend it with "
                            f"lcetaichi analytic laminate --max ... --write-table CSV")
    return table


def _note_threshold_domain(args, setup, table, start: float, end: float) -> None:
    """Say so on stderr when a --start or --end the user gave lies outside what the
    continuation can reach (it stops at the edge of its domain)."""
    if args.parameter == "intensity":
        lo, hi = table.intensity_range
        what = f"the free-strip table's intensities ({lo:g} to {hi:g} mW/cm²)"
    else:
        lo, hi = 0.0, (1.0 - setup.prestrain) * setup.length_um - 2.0 * abs(setup.offset_um)
        what = f"the widths that fit between the clamps (up to {hi:.4g} µm)"
    for name, given, value in (("start", args.start, start), ("end", args.end, end)):
        if given is not None and not lo <= value <= hi:
            print(f"note: --{name} {value:g} {UNITS[args.parameter]} is outside {what}; the "
                  f"continuation goes no further than its edge", file=sys.stderr)


def _threshold_span(args: argparse.Namespace) -> tuple[float, float]:
    """--start and --end of the continuation (defaults by parameter), checked."""
    if args.parameter == "intensity":
        default, bounds = (0.0, 150.0), dict(at_least=0.0)
    else:
        default, bounds = (20.0, 900.0), dict(above=0.0)
    unit = UNITS[args.parameter]
    start, end = (default[k] if v is None else parse_number(str(v), f"--{name}", unit=unit, **bounds)
                  for k, (name, v) in enumerate((("start", args.start), ("end", args.end))))
    if start == end:
        raise ArgumentError(f"--start and --end are both {start:g} {unit}: the continuation "
                            f"needs two different values")
    return start, end


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``analytic`` and its sub-commands to a top-level ``add_subparsers()`` object."""
    top = subparsers.add_parser("analytic", help="semi-analytical beam model (seconds per diagram)",
                                description=__doc__.split("\n\n")[0])
    sub = top.add_subparsers(dest="analytic_command", metavar="SUBCOMMAND",
                             parser_class=OneLineParser)
    sub.required = True

    p = sub.add_parser("energies", help="up/down energies against intensity or width")
    _common(p)
    p.add_argument("--width-um", type=_POSITIVE_UM, default=400.0,
                   help="mask width (µm, > 0) for --intensities (default 400)")
    p.add_argument("--intensities", metavar="A:B:N", type=_INTENSITIES,
                   help="intensity sweep: N values from A to B (mW/cm², >= 0)")
    p.add_argument("--intensity", type=_INTENSITY, default=60.0,
                   help="intensity (mW/cm², >= 0) for --widths (default 60)")
    p.add_argument("--widths", metavar="A:B:N", type=_WIDTHS,
                   help="width sweep: N values from A to B (µm, > 0)")
    p.set_defaults(func=_cmd_energies)

    p = sub.add_parser("shapes", help="lowest-energy up and down shapes, energies, stability")
    _common(p)
    p.add_argument("--width-um", type=_POSITIVE_UM, required=True, help="mask width (µm, > 0)")
    p.add_argument("--intensity", type=_INTENSITY, required=True, help="intensity (mW/cm², >= 0)")
    p.add_argument("--run", metavar="DIR", help="FE run folder to overlay (DIR/trajectory.npz)")
    p.add_argument("--at", metavar="T", type=_RUN_TIME, default=None,
                   help="run time (s) of the FE snapshot to overlay: the last at or before it "
                        "(default: the end of the run's lit stage, where the light is still on)")
    p.set_defaults(func=_cmd_shapes)

    p = sub.add_parser("phase", help="snap phase diagram over intensity x width")
    _common(p)
    p.add_argument("--intensities", metavar="A:B:N", type=_INTENSITIES, default="0:150:31",
                   help="intensities: N values from A to B (mW/cm², >= 0; default 0:150:31)")
    p.add_argument("--widths", metavar="A:B:N", type=_WIDTHS, default="50:900:35",
                   help="mask widths: N values from A to B (µm, > 0; default 50:900:35)")
    p.add_argument("--fe", metavar="RESULTS.csv", help="FE sweep results to overlay")
    p.set_defaults(func=_cmd_phase)

    p = sub.add_parser("threshold", help="continuation of the initial state to its fold")
    _common(p)
    p.add_argument("--parameter", choices=("intensity", "width"), default="intensity")
    p.add_argument("--width-um", type=_POSITIVE_UM, default=300.0,
                   help="fixed width (µm, > 0; default 300)")
    p.add_argument("--intensity", type=_INTENSITY, default=None,
                   help="fixed intensity (mW/cm², >= 0; needed with --parameter width)")
    p.add_argument("--start", type=number_type(), default=None,
                   help="first value of the parameter (default 0 mW/cm² or 20 µm)")
    p.add_argument("--end", type=number_type(), default=None,
                   help="last value of the parameter (default 150 mW/cm² or 900 µm)")
    p.set_defaults(func=cmd_threshold)

    p = sub.add_parser("laminate", help="laminate estimate of the free-strip curves")
    p.add_argument("--thickness-um", type=_POSITIVE_UM, default=30.0,
                   help="strip thickness h0 (µm, > 0; default 30)")
    p.add_argument("--penetration-um", type=_POSITIVE_UM, default=4.5,
                   help="penetration depth d (µm, > 0; default 4.5)")
    p.add_argument("--saturation-mW-cm2", type=number_type(above=0, unit="mW/cm²"), default=16.0,
                   help="saturation intensity I_s (mW/cm², > 0; default 16)")
    p.add_argument("--max", type=number_type(above=0, unit="mW/cm²"), default=200.0,
                   help="highest intensity (mW/cm², > 0; default 200)")
    p.add_argument("--step", type=number_type(above=0, unit="mW/cm²"), default=2.5,
                   help="intensity step (mW/cm², > 0; default 2.5)")
    p.add_argument("--write-table", metavar="CSV", help="also write a free-strip table there")
    p.add_argument("--out", metavar="DIR", default=DEFAULT_OUT)
    p.set_defaults(func=_cmd_laminate)
