"""The ``ahv-analysis`` command line.

Each subcommand lives in ``ahv_analysis/commands/<name>.py`` with two functions:
``add_arguments(parser)`` and ``run(args) -> int``.  This module only dispatches, and
turns the package's refusals (``ValueError``, ``TypeError``, ``FileNotFoundError``)
into a one-line message on stderr with exit status 2.
"""

import argparse
import importlib
import sys

__all__ = ["main", "COMMANDS"]

COMMANDS = {
    "trim": "Trim the vehicle at a flight condition",
    "linearize": "Linearise at a trim: poles, modes, zeros, non-minimum phase",
    "envelope": "Trim and linearise over a velocity x altitude grid (CSV + PNG)",
    "reproduce": "Reproduce the paper's simulation study (Sect. 4, Figs. 2-9)",
    "certify": "Certified bounds |f|max, |g|min and the lambda chain",
    "montecarlo": "Monte Carlo robustness study on Dask",
    "compare": "Compare the paper's controller with baselines",
}


def build_parser():
    """The argument parser with every available subcommand."""
    parser = argparse.ArgumentParser(
        prog="ahv-analysis",
        description="Flexible AHV model and tangent-error flight control (An et al. 2020)")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for name, help_text in COMMANDS.items():
        module = _command_module(name)
        if module is None:
            continue
        p = sub.add_parser(name, help=help_text, description=help_text)
        module.add_arguments(p)
        p.set_defaults(_module=module)
    return parser


def main(argv=None):
    """Entry point of the console script; returns the exit status."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args._module.run(args) or 0)
    except (ValueError, TypeError, FileNotFoundError, RuntimeError) as exc:
        print(f"ahv-analysis {args.command}: error: {exc}", file=sys.stderr)
        return 2


def _command_module(name):
    try:
        return importlib.import_module(f"ahv_analysis.commands.{name}")
    except ModuleNotFoundError as exc:
        if exc.name == f"ahv_analysis.commands.{name}":
            return None
        raise


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
