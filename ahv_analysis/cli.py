"""The ``ahv-analysis`` command line.

Each subcommand lives in ``ahv_analysis/commands/<name>.py`` with two functions:
``add_arguments(parser)`` and ``run(args) -> int``.  This module only dispatches, and
turns the package's refusals (``ValueError``, ``TypeError``, ``FileNotFoundError``,
``OSError`` naming a file) into a one-line message on stderr with exit status 2, a
study that could not finish (``SchedulerError``) into status 4, SIGINT and SIGTERM into
130 and 143, and anything else into 70 with its traceback.  The statuses are those of
:mod:`ahv_analysis.commands.status` (printed by ``ahv-analysis --help``).

Only the module of the subcommand that runs is imported (``ahv-analysis --help`` and
``--version`` import none), so the top-level help stays fast.
"""

from __future__ import annotations

import argparse
import importlib
import sys
import traceback
import types

from ahv_analysis.commands import status

from ahv_analysis._version import __version__

__all__ = ["main", "COMMANDS"]

COMMANDS = {
    "trim": "Trim the vehicle at a flight condition",
    "linearize": "Linearise at a trim: poles, modes, zeros, non-minimum phase",
    "envelope": "Trim and linearise over a velocity x altitude grid (CSV + PNG)",
    "reproduce": "Reproduce the paper's simulation study (Sect. 4, Figs. 2-9)",
    "certify": "Certified bounds |f|max, |g|min and the lambda chain",
    "montecarlo": "Monte Carlo robustness study on Dask",
    "compare": "Compare the paper's controller with baselines",
    "sensitivity": "What drives each headline number: one factor at a time (fast path)",
    "robustness-map": "Monte Carlo map over uncertainty, surface limits and actuators",
    "design": "Search a controller variant's gains and bounds for real actuators",
    "rare-event": "Probability of a rare failure by importance sampling (OpenTURNS)",
    "falsify": "Most-violating draw of the paper's claims as an STL formula (rtamt)",
    "warm": "Compile the fast path's closed loops into the cache ahead of use",
}


def build_parser(command: str | None = None) -> argparse.ArgumentParser:
    """The argument parser.

    Parameters
    ----------
    command : str, optional
        Give the full arguments of this subcommand only; the others get their name and
        help line, so ``ahv-analysis --help`` imports no subcommand module.  By default
        every subcommand gets its full arguments (what the tests parse against).
    """
    parser = argparse.ArgumentParser(
        prog="ahv-analysis",
        description="Flexible AHV model and tangent-error flight control (An et al. 2020)",
        epilog=status.EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for name, help_text in COMMANDS.items():
        if command is not None and name != command:
            sub.add_parser(name, help=help_text, description=help_text)
            continue
        module = _command_module(name)
        if module is None:
            continue
        p = sub.add_parser(name, help=help_text, description=help_text,
                           epilog=status.EPILOG,
                           formatter_class=argparse.RawDescriptionHelpFormatter)
        module.add_arguments(p)
        p.set_defaults(_module=module)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point of the console script; returns the exit status."""
    argv = sys.argv[1:] if argv is None else list(argv)
    parser = build_parser(_chosen_command(argv))
    args = parser.parse_args(argv)
    from ahv_analysis.simulation.errors import SchedulerError

    from ahv_analysis.progress import silenced

    previous = status.sigterm_as_interrupt()
    try:
        # --no-progress silences every bar and line, the fast path's compile included
        with silenced(bool(getattr(args, "no_progress", False))):
            return int(args._module.run(args) or 0)
    except SchedulerError as exc:
        print(f"ahv-analysis {args.command}: error: {exc}", file=sys.stderr)
        return status.UNFINISHED
    except (ValueError, TypeError, FileNotFoundError, RuntimeError) as exc:
        if hasattr(exc, "for_command"):
            # a refusal that can name a flag: only if this command has it
            exc = exc.for_command(hasattr(args, "outside_envelope"))
        print(f"ahv-analysis {args.command}: error: {_short(exc)}", file=sys.stderr)
        return status.REFUSED
    except OSError as exc:
        # A file the user named that cannot be read or written (permissions, a file
        # where a folder is due): refused input, said in one line.
        if exc.filename is None:
            traceback.print_exc()
            return status.INTERNAL
        print(f"ahv-analysis {args.command}: error: {exc.strerror or exc}: "
              f"{exc.filename!r}", file=sys.stderr)
        return status.REFUSED
    except status.Terminated:
        print(f"ahv-analysis {args.command}: terminated (SIGTERM)", file=sys.stderr)
        return status.TERMINATED
    except KeyboardInterrupt:
        print(f"ahv-analysis {args.command}: interrupted", file=sys.stderr)
        return status.INTERRUPTED
    except SystemError as exc:
        # a signal that arrives while compiled code (numba) calls back into Python is
        # re-raised by it as a SystemError caused by the interrupt: still an interrupt
        cause = _interrupt_in(exc)
        if isinstance(cause, status.Terminated):
            print(f"ahv-analysis {args.command}: terminated (SIGTERM)", file=sys.stderr)
            return status.TERMINATED
        if cause is not None:
            print(f"ahv-analysis {args.command}: interrupted", file=sys.stderr)
            return status.INTERRUPTED
        traceback.print_exc()
        return status.INTERNAL
    except Exception:
        traceback.print_exc()
        return status.INTERNAL
    finally:
        if previous is not None:
            import signal

            signal.signal(signal.SIGTERM, previous)


def _interrupt_in(exc: BaseException) -> KeyboardInterrupt | None:
    """The ``KeyboardInterrupt`` (or :class:`~status.Terminated`) behind ``exc``, if any."""
    seen: set[int] = set()
    current: BaseException | None = exc
    while current is not None and id(current) not in seen:
        if isinstance(current, KeyboardInterrupt):
            return current
        seen.add(id(current))
        current = current.__cause__ or current.__context__
    return None


def _short(exc: object, limit: int = 2000) -> str:
    """The message of ``exc``, cut to ``limit`` characters (a refusal is one line)."""
    text = str(exc)
    return text if len(text) <= limit else text[:limit] + f"... [{len(text) - limit} more]"


def _chosen_command(argv: list[str]) -> str:
    """The subcommand named in ``argv`` (its first word that is not an option)."""
    for word in argv:
        if not word.startswith("-"):
            return word if word in COMMANDS else ""
    return ""          # no subcommand: the top-level help, usage or version only


def _command_module(name: str) -> types.ModuleType | None:
    try:
        module = name.replace("-", "_")
        return importlib.import_module(f"ahv_analysis.commands.{module}")
    except ModuleNotFoundError as exc:
        if exc.name == f"ahv_analysis.commands.{module}":
            return None
        raise


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
