"""``ahv-analysis reproduce``: the paper's simulation study (Sect. 4, Figs. 2-9).

Flown on ``--engine`` (default ``compiled-iosys``: ``control.input_output_response``
over the compiled closed loop; ``--fast`` is ``--engine fast``; the names are those of
:mod:`ahv_analysis.simulation.engines`, ``docs/commands.md``); ``summary.json`` key
``engine`` says which.  Prints the metrics and the table of the paper's claims (plain
text on a pipe).

Writes ``--out`` atomically (:func:`ahv_analysis.outputs.owned_output`): a rerun
replaces the previous output, a folder holding anything else needs ``--force``.  Exit
status (:mod:`ahv_analysis.commands.status`): 0 when the run reached the scenario's
duration, 1 when it stopped at a bound (the results are written either way), 2 for
refused input.
"""

import json
import sys
from pathlib import Path

from ahv_analysis.commands.flags import add_engine_argument, add_out_folder_arguments
from ahv_analysis.commands import status
from ahv_analysis.controllers.scenario import (ScenarioError, check_duration, load_scenario,
                                               paper_scenario, parse_field)
from ahv_analysis.outputs import owned_output

#: File names ``reproduce`` writes (ownership is decided by the marker alone, not by them).
OUTPUT_FILES = ("fig*_*.png", "timeseries.csv", "timeseries.parquet", "summary.json",
                "index.html")

__all__ = ["add_arguments", "run", "scenario_from_args", "add_scenario_arguments",
           "DEFAULT_ENGINE", "engine_from_args"]

#: The engine of ``reproduce`` without ``--engine``: python-control over the compiled
#: closed loop (:mod:`ahv_analysis.simulation.engines`).
DEFAULT_ENGINE = "compiled-iosys"


def add_scenario_arguments(parser):
    """Flags shared by the commands that run the paper's scenario."""
    parser.add_argument("--scenario", metavar="FILE",
                        help="TOML or JSON file of scenario fields (others default)")
    parser.add_argument("--preset", metavar="NAME",
                        help="a shipped scenario preset instead of the paper's defaults: "
                             "paper-calibrated (open choices fitted to the paper's "
                             "numbers; see README)")
    parser.add_argument("--params", metavar="NAME|FILE",
                        help="parameter set name or TOML file (default an2020-substitute)")
    parser.add_argument("--duration", type=float, metavar="S",
                        help="simulated time [s] (default 250)")
    parser.add_argument("--seed", type=int, help="seed of the coefficient draw (default 2020)")
    parser.add_argument("--nominal", action="store_true",
                        help="no coefficient uncertainty (nominal plant)")
    parser.add_argument("--set", action="append", default=[], metavar="FIELD=VALUE",
                        help="override any scenario field, e.g. --set k_Q=30 (repeatable)")


def scenario_from_args(args):
    """The scenario the flags describe (preset or file, then --set, then the named flags).

    Every value is checked (type and range, :data:`FIELD_RULES`) before any work; a
    refusal names its origin (the file, ``--set``, or the flag), the field, the value
    and the rule.
    """
    if args.duration is not None:
        check_duration(args.duration)
    preset = getattr(args, "preset", None)
    if preset and args.scenario:
        raise ScenarioError(f"--preset {preset} and --scenario {args.scenario}: give one "
                            "(a scenario file can start from a preset's fields)")
    if preset:
        from ahv_analysis.simulation.calibration import load_preset

        base = load_preset(preset)
    else:
        base = load_scenario(args.scenario) if args.scenario else paper_scenario()
    changes = {}
    for item in args.set:
        if "=" not in item:
            raise ScenarioError(f"--set {item!r}: expected FIELD=VALUE")
        key, text = item.split("=", 1)
        key = key.strip()
        changes[key] = parse_field(key, text.strip())
    if changes:
        try:
            base = base.replace(**changes)
        except ScenarioError as exc:
            raise ScenarioError(f"--set: {exc}") from exc
    changes = {}
    if args.params is not None:
        changes["params"] = args.params
    if args.duration is not None:
        changes["duration"] = float(args.duration)
        changes["n_points"] = max(2, int(round(args.duration * 10)) + 1)
    if args.seed is not None:
        changes["seed"] = args.seed
    if args.nominal:
        changes["nominal"] = True
    return base.replace(**changes) if changes else base


def add_arguments(parser):
    add_out_folder_arguments(parser, "reproduce")
    add_scenario_arguments(parser)
    parser.add_argument("--parquet", action="store_true",
                        help="also write the time series as Parquet")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    add_engine_argument(parser, default=None, shown=DEFAULT_ENGINE)
    parser.add_argument("--fast", action="store_true",
                        help="short for --engine fast (compiled right-hand side, Rodas5P)")
    parser.add_argument("--json", action="store_true", help="print summary.json")
    parser.add_argument("--sensitivity", metavar="DIR",
                        help="a folder written by 'ahv-analysis sensitivity': its "
                             "attribution explains the verdicts on the page and in "
                             "summary.json")


def _read_sensitivity(folder):
    """``(study, source)`` of ``--sensitivity DIR``, read before any simulation."""
    if folder is None:
        return None
    path = Path(folder) / "sensitivity.json"
    try:
        study = json.loads(path.read_text())
    except OSError as exc:
        raise ValueError(f"--sensitivity {folder!r}: cannot read {str(path)!r} "
                         f"({exc.strerror or exc})") from None
    except ValueError as exc:
        raise ValueError(f"--sensitivity {folder!r}: {str(path)!r} is not JSON ({exc})") \
            from None
    if not isinstance(study, dict) or not isinstance(study.get("attribution"), dict):
        raise ValueError(f"--sensitivity {folder!r}: {str(path)!r} has no 'attribution' "
                         "object (write it with ahv-analysis sensitivity)")
    return study, str(path)


def _preset_record(args):
    """``summary.json``'s ``preset`` object of a ``--preset`` run, else None."""
    name = getattr(args, "preset", None)
    if not name:
        return None
    from ahv_analysis.simulation.calibration import preset_record

    return preset_record(name)


def engine_from_args(args):
    """The engine the flags name (``--fast`` is ``--engine fast``), resolved."""
    from ahv_analysis.simulation.engines import resolve_engine

    engine = getattr(args, "engine", None)
    if getattr(args, "fast", False):
        if engine not in (None, "fast"):
            raise ValueError(f"--fast and --engine {engine}: --fast is short for --engine "
                             "fast; give one")
        engine = "fast"
    return resolve_engine(engine or DEFAULT_ENGINE)


def run(args):
    scenario = scenario_from_args(args)
    sensitivity = _read_sensitivity(getattr(args, "sensitivity", None))
    engine = engine_from_args(args)
    # python-control, matplotlib: imported once the flags are checked (a refusal is
    # said at once)
    from ahv_analysis.controllers.closedloop import build_closed_loop
    from ahv_analysis.reporting.report import write_run
    from ahv_analysis.simulation.engines import simulate_with

    with owned_output(args.out, "reproduce", force=args.force) as staging:
        cl = build_closed_loop(scenario, progress=not args.no_progress and engine != "fast")
        result = simulate_with(cl, engine)
        summary = write_run(result, staging,
                            formats=("csv", "parquet") if args.parquet else ("csv",),
                            sensitivity=sensitivity, engine=engine,
                            preset=_preset_record(args))
    if args.json:
        print(json.dumps(summary, indent=2, default=str))
    else:
        _print_human(summary, args.out)
    return status.OK if result.completed else status.STOPPED


def _print_human(summary, out):
    keys = ("t_precision_V_s", "final_abs_eV_ftps", "max_ratio_eV_betaV",
            "max_ratio_egamma_betagamma", "max_ratio_ealpha_betaalpha",
            "max_ratio_eQ_betaQ", "alpha_band_margin_deg", "fer_saturated",
            "fer_saturation_end_s", "final_V_error_ftps", "final_h_error_ft",
            "max_abs_delta_c_deg", "max_abs_delta_e_deg", "surface_limit_exceeded",
            "all_bounds_held", "wall_time_s")
    from ahv_analysis.reporting.pages import verdict_table_text

    for key in keys:
        value = summary.get(key)
        text = f"{value:.6g}" if isinstance(value, float) else str(value)
        print(f"{key:28s} {text}")
    print(f"{'engine':28s} {summary.get('engine')}")
    # the claims table of the page; plain text unless stdout is a terminal
    print()
    print(verdict_table_text(summary["verdicts"], colour=_colour(sys.stdout)))
    print()
    if summary.get("diagnostic"):
        print(f"stopped early: {summary['diagnostic']['message']}", file=sys.stderr)
    print(f"figures, time series, summary.json and index.html in {out}")


def _colour(stream):
    """ANSI colour on a terminal, unless ``NO_COLOR`` is set (https://no-color.org)."""
    import os

    return bool(getattr(stream, "isatty", lambda: False)()) and "NO_COLOR" not in os.environ
