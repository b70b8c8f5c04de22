"""Closed-loop runs of the comparison: nominal and seeded perturbed plants.

A run is :func:`ahv_analysis.simulation.run.fly` with the controller's blocks swapped
in by ``replace=`` (the scenario is not touched), with one of two integrations:

* ``monitored`` (prescribed-performance laws): the toolkit's
  :func:`~ahv_analysis.simulation.reference.simulate`, whose bound monitor stops a
  run when a normalized error reaches 0.999, where the laws stop being defined;
* not monitored (laws defined everywhere, e.g. LQR): the same ``simulate`` with
  ``monitor=False``, without the terminal event, so a breach of a prescribed bound is
  measured over the whole run instead of ending it.

Both integrations exist on the compiled fast path too
(:func:`~ahv_analysis.simulation.fast.simulate_fast`, generated from the same
interconnection): ``engine="fast"`` flies every controller compiled, ``"reference"``
through python-control, ``"compiled-iosys"`` through python-control over the compiled
closed loop, ``"auto"`` (default) compiled when the fast path imports
(:mod:`ahv_analysis.simulation.engines`).

The perturbed cases are the scenario with ``nominal=False`` and one seed per run
(``perturb_parameters``: every aerodynamic coefficient drawn within ±``uncertainty``),
the seeds of the Monte Carlo study (:func:`case_list`).
:func:`run_cases` takes a ``runner`` so that a parallel or compiled Monte Carlo engine
can replace the serial loop.
"""

import dataclasses
from collections.abc import Callable, Mapping, Sequence
from typing import TYPE_CHECKING, Any

from ahv_analysis.simulation.engines import ENGINES, resolve_engine
from ahv_analysis.simulation.run import fly

if TYPE_CHECKING:
    import control as ct

    from ahv_analysis.controllers.result import RunResult
    from ahv_analysis.controllers.scenario import Scenario

#: ``blocks_factory(scenario) -> dict`` of replacement blocks (``replace=``).
BlocksFactory = Callable[["Scenario"], Mapping[str, "ct.InputOutputSystem"]]

__all__ = ["Case", "case_list", "run_case", "run_cases", "resolve_engine", "ENGINES"]


@dataclasses.dataclass(frozen=True)
class Case:
    """One run: ``label`` (``"nominal"`` or ``"seed <n>"``) and its scenario."""

    label: str
    scenario: "Scenario"


def case_list(scenario: "Scenario", *, runs: int = 0, seed: int | None = None) -> list[Case]:
    """The nominal case and ``runs`` perturbed cases of ``scenario``.

    Parameters
    ----------
    scenario : Scenario
    runs : int, optional
        Number of perturbed runs (>= 0).
    seed : int, optional
        Seed of the study (default ``scenario.seed``).  Perturbed run ``i`` draws its
        coefficients with ``run_seeds(seed, runs)[i]`` of
        :mod:`ahv_analysis.simulation.montecarlo`, so it is run ``i`` of the Monte
        Carlo study with the same seed.

    Returns
    -------
    list of Case
    """
    if isinstance(runs, bool) or not isinstance(runs, int) or runs < 0:
        raise ValueError(f"runs = {runs!r} must be an integer >= 0")
    seed = scenario.seed if seed is None else seed
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ValueError(f"seed = {seed!r} must be a non-negative integer")
    cases = [Case("nominal", scenario.replace(nominal=True))]
    if runs:
        from ahv_analysis.simulation.montecarlo import run_seeds

        cases += [Case(f"seed {int(s)}", scenario.replace(nominal=False, seed=int(s)))
                  for s in run_seeds(seed, runs)]
    return cases


def run_case(case: Case, blocks_factory: BlocksFactory, *, monitored: bool = True,
             engine: str = "auto") -> "RunResult":
    """One run of one controller.

    Parameters
    ----------
    case : Case
    blocks_factory : callable
        ``blocks_factory(scenario) -> dict`` of replacement blocks (``replace=``).
    monitored : bool, optional
        Use the bound-monitored integration (see the module docstring).
    engine : {"auto", "fast", "compiled-iosys", "reference"}, optional
        Compiled fast path or python-control (see the module docstring).

    Returns
    -------
    RunResult
    """
    return fly(case.scenario, engine=engine, replace=blocks_factory(case.scenario),
               monitor=monitored)


def run_cases(cases: Sequence[Case], blocks_factory: BlocksFactory, *, monitored: bool = True,
              runner: Callable[..., Any] | None = None, engine: str = "auto") -> list["RunResult"]:
    """Every case for one controller, serially or through ``runner``.

    Parameters
    ----------
    cases : sequence of Case
    blocks_factory : callable
        See :func:`run_case`.
    monitored : bool, optional
    runner : callable, optional
        ``runner(cases, blocks_factory, monitored) -> list of RunResult`` (a Monte
        Carlo engine); default: a serial loop over :func:`run_case`.
    engine : {"auto", "fast", "compiled-iosys", "reference"}, optional
        For the serial loop (see :func:`run_case`).

    Returns
    -------
    list of RunResult
        In the order of ``cases``.
    """
    if runner is not None:
        return list(runner(cases, blocks_factory, monitored))
    engine = resolve_engine(engine)
    return [run_case(case, blocks_factory, monitored=monitored, engine=engine)
            for case in cases]
