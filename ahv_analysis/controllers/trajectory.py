"""A run between its samples: the solver's accepted steps and an interpolant through them.

A :class:`Trajectory` is what a closed-loop run computed, independent of the output
grid it was asked for: the times and states of every accepted solver step, and a
continuous interpolant that gives the states (and from them every output) at any time
of the run.  The run metrics (:mod:`ahv_analysis.metrics`) read it, so a peak between
two output samples is found.

Interpolants:

* reference path (:func:`~ahv_analysis.simulation.reference.simulate`):
  :func:`hermite_trajectory`, a piecewise cubic Hermite interpolant
  (``scipy.interpolate.CubicHermiteSpline``) through the recorded steps with the
  closed loop's right-hand side at each step as the slope.  It is exact at the steps
  and its error inside a step of length ``h`` is ``O(h^4)`` (third degree, fourth
  order), the order of Radau's own collocation dense output.  ``solve_ivp``'s dense
  output is not reachable through ``control.input_output_response``, which discards
  the solution object.
* fast path (:func:`~ahv_analysis.simulation.fast.simulate_fast`): the Rodas5P
  solver's own order-4 dense output, step by step.
* a response without a step record (a constructed or reloaded response):
  :func:`sampled_trajectory`, piecewise linear through the samples, which are then
  the steps.
"""

from collections.abc import Callable, Sequence

import numpy as np
from numpy.typing import ArrayLike
from scipy.interpolate import CubicHermiteSpline

__all__ = ["Trajectory", "hermite_trajectory", "sampled_trajectory"]


class Trajectory:
    """A run's accepted steps and its interpolant.

    Parameters
    ----------
    step_times : array_like, shape (N,)
        Strictly increasing times of the accepted steps [s], from the start of the run
        to where it ended (the last one is the run's end: its duration, the located
        stop or the last step before a failure).
    step_states : array_like, shape (n_states, N)
        States at ``step_times``.
    states_at : callable
        ``states_at(times) -> (n_states, m)`` for an increasing 1-D array of times
        inside ``[step_times[0], step_times[-1]]``.
    outputs_at : callable
        ``outputs_at(times, states) -> (n_outputs, m)``.
    state_labels, output_labels : sequence of str
    interpolant : str
        How ``states_at`` interpolates (for reports).

    Attributes
    ----------
    step_times, step_states : ndarray
    t_start, t_end : float
        First and last time of the run [s].
    state_labels, output_labels : tuple of str
    interpolant : str
    """

    def __init__(self, step_times: ArrayLike, step_states: ArrayLike,
                 states_at: Callable[[np.ndarray], ArrayLike],
                 outputs_at: Callable[[np.ndarray, np.ndarray], ArrayLike],
                 state_labels: Sequence[str], output_labels: Sequence[str],
                 interpolant: str) -> None:
        self.step_times = np.asarray(step_times, dtype=float)
        self.step_states = np.asarray(step_states, dtype=float)
        if self.step_times.ndim != 1 or self.step_times.size < 1:
            raise ValueError(f"step_times must be a 1-D array of at least one time, got "
                             f"shape {self.step_times.shape}")
        if np.any(np.diff(self.step_times) <= 0.0):
            raise ValueError("step_times must be strictly increasing")
        self.t_start = float(self.step_times[0])
        self.t_end = float(self.step_times[-1])
        self._states_at = states_at
        self._outputs_at = outputs_at
        self.state_labels = tuple(state_labels or ())
        self.output_labels = tuple(output_labels or ())
        self.interpolant = interpolant
        self._step_outputs = None

    @property
    def step_outputs(self):
        """Outputs at :attr:`step_times`, shape ``(n_outputs, N)`` (computed once)."""
        if self._step_outputs is None:
            self._step_outputs = np.asarray(
                self._outputs_at(self.step_times, self.step_states), dtype=float)
        return self._step_outputs

    def states(self, t):
        """States at the times ``t`` (scalar or 1-D), shape ``(n_states, m)``."""
        t = self._times(t)
        return np.asarray(self._states_at(t), dtype=float)

    def evaluate(self, t):
        """States and outputs at the times ``t``: ``(n_states, m)``, ``(n_outputs, m)``."""
        t = self._times(t)
        x = np.asarray(self._states_at(t), dtype=float)
        return x, np.asarray(self._outputs_at(t, x), dtype=float)

    def outputs(self, t):
        """Outputs at the times ``t``, shape ``(n_outputs, m)``."""
        return self.evaluate(t)[1]

    def _times(self, t):
        t = np.atleast_1d(np.asarray(t, dtype=float))
        if t.ndim != 1:
            raise ValueError(f"t must be a scalar or a 1-D array, got shape {t.shape}")
        if not t.size:
            return t
        lo, hi = self.t_start, self.t_end
        first, last = (float(t[0]), float(t[0])) if t.size == 1 else (t.min(), t.max())
        if first < lo or last > hi:
            slack = 1e-9 * max(1.0, abs(hi))
            if first < lo - slack or last > hi + slack:
                raise ValueError(f"t outside the run [{lo:g}, {hi:g}] s: "
                                 f"[{first:g}, {last:g}]")
            t = np.clip(t, lo, hi)
        return t


def hermite_trajectory(step_times: ArrayLike, step_states: ArrayLike,
                       derivative: Callable[[float, np.ndarray], ArrayLike],
                       outputs_at: Callable[[np.ndarray, np.ndarray], ArrayLike],
                       state_labels: Sequence[str], output_labels: Sequence[str]) -> Trajectory:
    """A trajectory interpolated by cubic Hermite polynomials through recorded steps.

    Parameters
    ----------
    step_times : array_like, shape (N,)
        Strictly increasing step times [s].
    step_states : array_like, shape (n_states, N)
    derivative : callable
        ``derivative(t, x) -> dx/dt`` of the closed loop, evaluated at the two ends of
        a step when the interpolant is first asked for a time inside it (a run's
        metrics refine a few dozen steps, so few evaluations are made).
    outputs_at : callable
        ``outputs_at(times, states) -> (n_outputs, m)``.
    state_labels, output_labels : sequence of str

    Returns
    -------
    Trajectory
    """
    times = np.asarray(step_times, dtype=float)
    states = np.asarray(step_states, dtype=float)
    slopes, pieces = {}, {}

    def slope(i):
        if i not in slopes:
            slopes[i] = np.asarray(derivative(times[i], states[:, i]), dtype=float)
        return slopes[i]

    def piece(k):
        # the cubic of step k, built on first use: the slopes at its two ends are the
        # only right-hand-side evaluations it needs
        if k not in pieces:
            pieces[k] = CubicHermiteSpline(times[k:k + 2], states[:, k:k + 2],
                                           np.column_stack([slope(k), slope(k + 1)]),
                                           axis=1)
        return pieces[k]

    def states_at(t):
        if times.size == 1:
            return np.repeat(states[:, :1], np.size(t), axis=1)
        steps = np.clip(np.searchsorted(times, t, side="right") - 1, 0, times.size - 2)
        out = np.empty((states.shape[0], t.size))
        for k in np.unique(steps):
            at = steps == k
            out[:, at] = piece(int(k))(t[at])
        return out

    return Trajectory(times, states, states_at, outputs_at, state_labels, output_labels,
                      "cubic Hermite on the accepted steps (slopes: the closed loop's "
                      "right-hand side), O(h^4)")


def sampled_trajectory(response):
    """A trajectory through the samples of a response, piecewise linear between them.

    For a response without a step record (constructed, or read back from a file): its
    samples stand for the steps, and every metric is then exact for that polyline.

    Parameters
    ----------
    response : control.TimeResponseData
    """
    times = np.asarray(response.time, dtype=float)
    outputs = np.asarray(response.outputs, dtype=float).reshape(-1, times.size)
    states = np.asarray(response.states, dtype=float).reshape(-1, times.size)
    both = np.vstack([states, outputs])
    n = states.shape[0]

    def _interp(t):
        if times.size == 1:
            return np.repeat(both[:, :1], np.size(t), axis=1)
        return np.array([np.interp(t, times, row) for row in both]).reshape(-1, np.size(t))

    def states_at(t):
        return _interp(t)[:n]

    def outputs_at(t, x):
        return _interp(t)[n:]

    return Trajectory(times, states, states_at, outputs_at, response.state_labels,
                      response.output_labels, "piecewise linear through the samples")
