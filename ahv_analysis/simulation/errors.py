"""Errors of the simulation layer, kept apart from the modules that raise them.

A caller names them without importing what raises them: the command line maps
:class:`SchedulerError` to its own exit status without importing Dask
(:mod:`ahv_analysis.simulation.montecarlo`), and :class:`FastPathError` is importable from
:mod:`ahv_analysis.simulation.fast` without sympy (:mod:`ahv_analysis.simulation.fast.wiring`
raises it).
"""

__all__ = ["SchedulerError", "FastPathError", "MonteCarloError"]


class SchedulerError(RuntimeError):
    """The Dask scheduler cannot be reached, has no worker, or lost the study's tasks.

    The study could not finish; the chunks already written stay and ``--resume``
    completes it.
    """


class FastPathError(ValueError):
    """A closed loop (or one of its blocks) that the fast path cannot compile."""


class MonteCarloError(ValueError):
    """A study that cannot be run as asked (bad size, folder, or resume mismatch)."""
