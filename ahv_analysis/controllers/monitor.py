"""The bound monitor of a closed-loop run: which errors it watches, when a run stops, why.

Every engine applies it alike: python-control's ``input_output_response`` over the
blocks or over the compiled closed loop
(:func:`~ahv_analysis.simulation.reference.simulate`, whose terminal event is
:func:`bound_event`; :func:`~ahv_analysis.simulation.fast.compiled_iosys` carries the
same event) and the compiled fast path (:func:`~ahv_analysis.simulation.fast.fast_run`).
A run is refused before it starts when an initial error is outside its bound, and
stops when a watched normalized error reaches :data:`BOUND_THRESHOLD`; the diagnostic
says when, in which loop and with which values.
Nothing here builds a python-control system, so a Monte Carlo worker imports it alone.
"""

from collections.abc import Callable, Sequence
from typing import Any, Protocol

import numpy as np
from numpy.typing import ArrayLike

from ahv_analysis.controllers.scenario import ScenarioError

__all__ = ["NORMALIZED_ERRORS", "BOUND_THRESHOLD", "watched_errors",
           "check_initial_errors", "stop_diagnostic", "failure_diagnostic", "bound_event"]

# (loop name, normalized-error output, error output, bound output, unit)
NORMALIZED_ERRORS = (
    ("velocity", "e_V_nor", "e_V", "beta_V", "ft/s"),
    ("flight-path angle", "e_gamma_nor", "e_gamma", "beta_gamma", "rad"),
    ("angle of attack", "e_alpha_nor", "e_alpha", "beta_alpha", "rad"),
    ("pitch rate", "e_Q_nor", "e_Q", "beta_Q", "rad/s"),
)
# A run stops when a normalized error reaches this magnitude: the tangent transform
# is then within 0.1 % of its pole, and the laws are no longer defined beyond it.
BOUND_THRESHOLD = 0.999

# An entry of NORMALIZED_ERRORS: (loop, normalized error, error, bound, unit).
Watched = tuple[str, str, str, str, str]


class BoundEvent(Protocol):
    """The terminal event :func:`bound_event` returns (``solve_ivp``'s event protocol)."""

    terminal: bool
    crossing: dict[str, Any]

    def __call__(self, t: float, x: np.ndarray) -> float: ...


def watched_errors(labels: Sequence[str]) -> list[Watched]:
    """The entries of :data:`NORMALIZED_ERRORS` whose normalized error is in ``labels``."""
    return [w for w in NORMALIZED_ERRORS if w[1] in labels]


def check_initial_errors(labels: Sequence[str], y0: Any,
                         watched: Sequence[Watched] | None = None) -> None:
    """Refuse a run whose initial error is outside its bound in any watched loop.

    Both paths call it before integrating.

    Parameters
    ----------
    labels : sequence of str
        Output labels of the closed loop.
    y0 : array_like
        Outputs at ``t = 0``, in the order of ``labels``.
    watched : sequence, optional
        Entries of :data:`NORMALIZED_ERRORS` to check (default: every one in ``labels``).

    Raises
    ------
    ScenarioError
        ``|e_nor(0)| >= 1``, with the loop, ``|e(0)|`` and ``beta(0)``.
    """
    labels = list(labels)
    for loop, nor, err, bnd, unit in watched_errors(labels) if watched is None else watched:
        if not abs(y0[labels.index(nor)]) < 1.0:
            raise ScenarioError(
                f"{loop} loop: initial error |{err}(0)| = {abs(y0[labels.index(err)]):.6g} "
                f"{unit} is not below its bound {bnd}(0) = {y0[labels.index(bnd)]:.6g} "
                f"{unit}; the tangent transform needs |e(0)| < beta(0)")


def stop_diagnostic(labels: Sequence[str], t_stop: float, y: Any,
                    watched: Sequence[Watched] | None = None) -> dict[str, Any]:
    """Diagnostic of a run stopped by :data:`BOUND_THRESHOLD` (both paths).

    Parameters
    ----------
    labels : sequence of str
        Output labels.
    t_stop : float
        The located crossing [s].
    y : array_like
        Outputs there (the last point of the response).
    watched : sequence, optional
        Entries of :data:`NORMALIZED_ERRORS` watched (default: every one in ``labels``).

    Returns
    -------
    dict
        ``time``, ``loop``, ``signal``, ``value``, ``bound``, ``message``: the watched
        loop with the largest ``|e_nor|``.
    """
    labels = list(labels)
    watched = watched_errors(labels) if watched is None else watched
    loop, nor, err, bnd, unit = max(watched, key=lambda w: abs(y[labels.index(w[1])]))
    value, bound = float(y[labels.index(err)]), float(y[labels.index(bnd)])
    return {
        "time": float(t_stop), "loop": loop, "signal": nor, "value": value,
        "bound": bound,
        "message": (f"{loop} loop: |{nor}| reached {abs(y[labels.index(nor)]):.4f} at "
                    f"t = {t_stop:.4f} s ({err} = {value:.6g} {unit}, {bnd} = "
                    f"{bound:.6g} {unit}); run stopped, results kept up to this time"),
    }


def failure_diagnostic(t: float, message: str) -> dict[str, Any]:
    """Diagnostic of a run that ended early without reaching a bound (solver failure)."""
    return {"time": float(t), "loop": None, "signal": None, "value": None, "bound": None,
            "message": message}


def bound_event(output: Callable[[float, np.ndarray], ArrayLike], labels: Sequence[str],
                watched: Sequence[Watched] | None = None) -> BoundEvent:
    """The bound monitor as a terminal ``solve_ivp`` event.

    The event is ``BOUND_THRESHOLD - max |e_nor|`` over the watched loops: ``solve_ivp``
    stops where it reaches 0.  The evaluation nearest the crossing is kept in the
    event's ``crossing`` dict (``t``, ``x``, ``y``), so that a stopped run can end with
    the state at which it stopped.  A new event is made per run.

    Parameters
    ----------
    output : callable
        ``output(t, x) -> y``, the closed loop's outputs in the order of ``labels``.
    labels : sequence of str
        Output labels.
    watched : sequence, optional
        Entries of :data:`NORMALIZED_ERRORS` watched (default: every one in ``labels``).

    Returns
    -------
    callable
        ``event(t, x)`` with ``terminal = True`` and ``crossing``.
    """
    labels = list(labels)
    watched = watched_errors(labels) if watched is None else watched
    index = [labels.index(w[1]) for w in watched]
    crossing = {}

    def event(t, x):
        y = output(t, x)
        value = BOUND_THRESHOLD - max(abs(y[i]) for i in index)
        # Remember the evaluation nearest the crossing: it becomes the run's last
        # sample, so a stopped run keeps the state at which it stopped.
        if value <= 1e-6 and abs(value) < crossing.get("distance", float("inf")):
            crossing.update(distance=abs(value), t=float(t), x=[float(v) for v in x], y=y)
        return value

    event.terminal = True
    event.crossing = crossing
    return event
