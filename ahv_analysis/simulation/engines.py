"""The engines that fly a closed-loop run, by one set of names (``docs/commands.md``).

Every command that flies runs takes ``--engine NAME`` with these names:

``fast``
    The compiled fast path (:func:`~ahv_analysis.simulation.fast.simulate_fast`): the
    generated closed loop integrated by Rodas5P, no python-control object per run.
``compiled-iosys``
    python-control over the compiled closed loop:
    ``control.input_output_response`` on
    :func:`~ahv_analysis.simulation.fast.compiled_iosys` (one ``NonlinearIOSystem``
    whose update and output are the generated, numba-compiled functions), with the
    scenario's solver (Radau) and tolerances, the exact Jacobian and the bound monitor
    as a terminal event (:func:`~ahv_analysis.simulation.reference.simulate` with
    ``system=compiled_iosys(closed_loop)``).  The design card's way of running a closed
    loop, at compiled speed: ``reproduce``'s default.
``reference``
    python-control over the interconnection of the Python blocks
    (:func:`~ahv_analysis.simulation.reference.simulate`): the slowest, the one
    every other engine is checked against.
``auto``
    ``fast`` when the fast path imports, else ``reference``.

The three integrate the same equations (one formulation, one wiring) with the same
stop rule; they differ by their integrator's error only.  On a 10-s paper run at the
scenario's tolerances (rtol = atol = 1e-6) every output agrees with ``reference`` to
:data:`AGREEMENT_REL` of its largest magnitude (``tests/test_engines.py``).

This module imports nothing heavy: the command line's ``--help`` reads its names.
"""

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from ahv_analysis.controllers.result import ClosedLoop, RunResult

__all__ = ["ENGINES", "RESOLVED", "AGREEMENT_REL", "ENGINE_HELP", "resolve_engine",
           "simulate_with"]

#: The names ``--engine`` accepts.
ENGINES = ("auto", "fast", "compiled-iosys", "reference")
#: The engines a run is flown with (``auto`` resolved).
RESOLVED = ("fast", "compiled-iosys", "reference")
#: Agreement stated between the engines: the largest ``|other - reference|`` over every
#: output at the samples of a 10-s paper run, relative to that output's largest
#: ``|reference|`` (``tests/test_engines.py`` holds every engine to it).
AGREEMENT_REL = 5e-3
#: One line for ``--help``.
ENGINE_HELP = ("fast: compiled, Rodas5P; compiled-iosys: control.input_output_response "
               "over the compiled closed loop; reference: control.input_output_response "
               "over the Python blocks; auto: fast when it imports")


def resolve_engine(engine: str = "auto") -> str:
    """The engine a run is flown with: one of :data:`RESOLVED`.

    Raises
    ------
    ValueError
        ``engine`` is not one of :data:`ENGINES` (the message names them), or is a
        compiled engine (``fast``, ``compiled-iosys``) where the compiled path does not
        import (numba missing): said before any run, naming ``reference``.
    """
    if engine not in ENGINES:
        raise ValueError(f"engine = {engine!r} must be one of {', '.join(ENGINES)}")
    if engine == "reference":
        return engine
    try:
        import ahv_analysis.simulation.fast  # noqa: F401
    except ImportError as exc:
        if engine == "auto":
            return "reference"
        raise ValueError(f"engine = {engine!r}: the compiled path does not import "
                         f"({exc}); use engine 'reference'") from exc
    return "fast" if engine == "auto" else engine


def simulate_with(closed_loop: "ClosedLoop", engine: str, *, monitor: bool = True) -> "RunResult":
    """Fly an assembled closed loop on ``engine``; returns its ``RunResult``.

    Parameters
    ----------
    closed_loop : ClosedLoop
        From :func:`~ahv_analysis.controllers.closedloop.build_closed_loop`.
    engine : str
        One of :data:`ENGINES`.
    monitor : bool, optional
        Watch the normalized errors and stop at the bound (``False`` for laws defined
        everywhere).
    """
    engine = resolve_engine(engine)
    if engine == "fast":
        from ahv_analysis.simulation.fast import simulate_fast

        return simulate_fast(closed_loop, monitor=monitor)
    from ahv_analysis.simulation.reference import simulate

    if engine == "compiled-iosys":
        from ahv_analysis.simulation.fast import compiled_iosys

        return simulate(closed_loop, monitor=monitor,
                        system=compiled_iosys(closed_loop, monitor=monitor))
    return simulate(closed_loop, monitor=monitor)
