"""Flags that several commands declare alike: ``--out``, ``--engine``, scenario, cluster.

Each is written here once, so a command's flag says the same thing (name, default,
help) as every other command's.
"""

from __future__ import annotations

import argparse

from ahv_analysis.outputs import add_force_argument
from ahv_analysis.simulation.engines import ENGINE_HELP, ENGINES

__all__ = ["add_out_folder_arguments", "add_engine_argument", "add_scenario_arguments",
           "add_cluster_arguments"]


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


def add_scenario_arguments(parser: argparse.ArgumentParser, *, title: str = "scenario",
                           duration: str = "250") -> None:
    """The scenario group: ``--scenario FILE``, ``--params``, ``--duration``, ``--set``.

    Read by :func:`ahv_analysis.commands.reproduce.scenario_from_args`.

    Parameters
    ----------
    parser : argparse.ArgumentParser
        The command's parser (the group is added to it).
    title : str, optional
        The group's title in the help.
    duration : str, optional
        The default duration as the help states it [s].
    """
    group = parser.add_argument_group(title)
    group.add_argument("--scenario", metavar="FILE",
                       help="TOML or JSON file of scenario fields (others default)")
    group.add_argument("--params", metavar="NAME|FILE",
                       help="parameter set name or TOML file (default an2020-substitute)")
    group.add_argument("--duration", type=float, metavar="S",
                       help=f"simulated time per run [s] (default {duration})")
    group.add_argument("--set", action="append", default=[], metavar="FIELD=VALUE",
                       help="override any scenario field, e.g. --set k_Q=30 (repeatable)")


def add_cluster_arguments(group: argparse.ArgumentParser | argparse._ArgumentGroup, *,
                          connect_timeout: float = 5.0, scheduler: bool = True,
                          workers_note: str = "") -> None:
    """``--workers K``, ``--scheduler ADDRESS`` and ``--connect-timeout S`` (Dask).

    Parameters
    ----------
    group : argparse.ArgumentParser or argument group
        Where the flags go (the command's "execution" group).
    connect_timeout : float, optional
        Default seconds to wait for the scheduler or a worker.
    scheduler : bool, optional
        Whether the command can use a running scheduler (``--scheduler``).
    workers_note : str, optional
        A remark added to ``--workers``' help (e.g. what 1 means for the command).
    """
    group.add_argument("--workers", type=int, default=2, metavar="K",
                       help="worker processes of the LocalCluster, one thread each "
                            f"(default 2{workers_note})")
    if scheduler:
        group.add_argument("--scheduler", metavar="ADDRESS",
                           help="use the Dask scheduler at ADDRESS (tcp://host:8786) "
                                "instead of a LocalCluster; its workers need ahv_analysis "
                                "installed")
    group.add_argument("--connect-timeout", type=float, default=connect_timeout,
                       metavar="S", help="seconds to wait for the scheduler or a worker "
                                         f"(default {connect_timeout:g})")
