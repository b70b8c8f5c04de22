"""Flags that several commands declare alike: an owned ``--out`` folder and ``--engine``.

Each is written here once, so a command's flag says the same thing (name, default,
help) as every other command's.
"""

from __future__ import annotations

import argparse

from ahv_analysis.outputs import add_force_argument
from ahv_analysis.simulation.engines import ENGINE_HELP, ENGINES

__all__ = ["add_out_folder_arguments", "add_engine_argument"]


def add_out_folder_arguments(parser: argparse.ArgumentParser | argparse._ArgumentGroup,
                             command: str) -> None:
    """``--out DIR`` (default ``out/<command>``, written whole) and ``--force``.

    Parameters
    ----------
    parser : argparse.ArgumentParser
        The command's parser.
    command : str
        The command's name: the default folder and the owner named in the help
        (:func:`ahv_analysis.outputs.owned_output`).
    """
    parser.add_argument("--out", default=f"out/{command}", metavar="DIR",
                        help=f"output folder (default out/{command}; a previous output "
                             f"of {command} there is replaced)")
    add_force_argument(parser)


def add_engine_argument(parser: argparse.ArgumentParser | argparse._ArgumentGroup, *,
                        default: str | None, what: str = "simulator",
                        shown: str | None = None, note: str = "") -> None:
    """``--engine NAME``, one of :data:`ahv_analysis.simulation.engines.ENGINES`.

    Parameters
    ----------
    parser : argparse.ArgumentParser or argument group
        Where the flag goes.
    default : str or None
        The default engine (``None``: the command decides, and ``shown`` says what).
    what : str, optional
        What the engine simulates, the start of the help (``"simulator of every run"``).
    shown : str, optional
        The default as the help shows it (default: ``default``).
    note : str, optional
        A last remark of the help, after the engines' description.
    """
    parser.add_argument("--engine", choices=ENGINES, default=default,
                        help=f"{what} (default {shown or default}; {ENGINE_HELP}{note})")
