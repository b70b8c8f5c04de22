"""Located extremes and crossings of a run's signals: :class:`RunView` on the run's trajectory.

The run metrics (:mod:`ahv_analysis.metrics`) read a run through a :class:`RunView`:
its peaks are refined inside the solver's steps and its crossings located on the
interpolant between them (the search and its settings: the module docstring of
:mod:`ahv_analysis.metrics`), never on the output samples.
"""

import math
from collections.abc import Callable
from typing import Any, overload

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ahv_analysis.controllers.trajectory import sampled_trajectory

#: ``fn(t, get)`` of the metrics: ``get(name)`` is the output ``name`` at the times ``t``.
SignalFn = Callable[[np.ndarray, Callable[[str], np.ndarray]], ArrayLike]

__all__ = ["RunView", "signal", "REFINED_PEAKS", "ZOOM_POINTS", "ZOOM_ROUNDS",
           "ROOT_POINTS", "ROOT_ROUNDS"]

# Local maxima of the step values refined inside the steps, per peak.
REFINED_PEAKS = 3
#: Times per bracket in each round of the peak search (:meth:`RunView._zoom_max`).
ZOOM_POINTS = 17
#: Times per bracket in each round of the crossing search (:meth:`RunView.roots`).
ROOT_POINTS = 17
#: Rounds of the crossing search: the bracket shrinks by 16 each round.
ROOT_ROUNDS = 5
#: Grid rounds of the peak search (the bracket shrinks by 8 each), then a parabola.
ZOOM_ROUNDS = 2


def signal(response, name):
    """One named output of a response as a 1-D array (``None`` if absent)."""
    labels = list(response.output_labels)
    if name not in labels:
        return None
    return np.asarray(response.outputs[labels.index(name)], dtype=float)


class _Deferred(Exception):
    """A metric asked for a peak that is not located yet (see :func:`run_metrics`)."""


class RunView:
    """A run as the metrics read it: its trajectory, scenario and located extrema.

    Parameters
    ----------
    result : RunResult
        Its ``trajectory`` is used, or (without one) its response's samples.

    Attributes
    ----------
    trajectory : Trajectory
    t : ndarray
        The step times.
    scenario : Scenario
    """

    def __init__(self, result: Any) -> None:
        self.result = result
        traj = getattr(result, "trajectory", None)
        self.trajectory = traj if traj is not None else sampled_trajectory(result.response)
        self.t = self.trajectory.step_times
        self.labels = list(self.trajectory.output_labels)
        self.scenario = result.closed_loop.scenario
        self._memo = {}
        self._deferred = None

    # -- signals --------------------------------------------------------------------

    def has(self, *names: str) -> bool:
        """True when the closed loop outputs every one of ``names``."""
        return all(n in self.labels for n in names)

    def _accessor(self, outputs):
        labels = self.labels

        def get(name):
            return outputs[labels.index(name)]
        return get

    def at_steps(self, fn):
        """``fn(t, get)`` on the step times (``get(name)``: an output there)."""
        key = ("steps", fn)
        if key not in self._memo:
            self._memo[key] = np.asarray(
                fn(self.t, self._accessor(self.trajectory.step_outputs)), dtype=float)
        return self._memo[key]

    def at(self, fn: SignalFn, t: ArrayLike) -> NDArray[np.float64]:
        """``fn`` at the times ``t`` (the interpolant)."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        return np.asarray(fn(t, self._accessor(self.trajectory.outputs(t))), dtype=float)

    # -- located extrema and crossings ----------------------------------------------

    @overload
    def peak(self, fn: SignalFn, *, after: None = None) -> tuple[float, float]: ...

    @overload
    def peak(self, fn: SignalFn, *,
             after: float) -> tuple[float, float] | tuple[None, None]: ...

    def peak(self, fn: SignalFn, *,
             after: float | None = None) -> tuple[float, float] | tuple[None, None]:
        """Largest value of ``fn`` over the run (from ``after`` on) and its time.

        Returns ``(None, None)`` when no time of the run is ``>= after``.  Inside
        :func:`run_metrics` a peak not yet located is deferred, so that the peaks every
        metric asks for are located together (:meth:`locate_peaks`).
        """
        key = ("peak", fn, after)
        if key not in self._memo:
            if self._deferred is not None:
                self._deferred.append((fn, after))
                raise _Deferred
            self.locate_peaks([(fn, after)])
        return self._memo[key]

    def locate_peaks(self, requests):
        """Locate the peaks ``[(fn, after), ...]`` together (then :meth:`peak` reads them).

        Per request: the largest step value (from ``after`` on, and the value at
        ``after`` itself when it falls inside a step), and the brackets
        ``[t_{i-1}, t_{i+1}]`` around the :data:`REFINED_PEAKS` largest local maxima of
        the step values; the brackets of every request are then searched in the same
        rounds (:meth:`_zoom_max`), one evaluation of the interpolant per round.
        """
        t = self.t
        jobs = []
        for fn, after in dict.fromkeys(requests):
            key = ("peak", fn, after)
            if key in self._memo:
                continue
            if after is not None and after > t[-1]:
                self._memo[key] = (None, None)
                continue
            v = self.at_steps(fn)
            idx = np.arange(t.size) if after is None else np.nonzero(t >= after)[0]
            best = (-np.inf, None)
            if idx.size:
                k = idx[int(np.argmax(v[idx]))]
                best = (float(v[k]), float(t[k]))
            if after is not None and (idx.size == 0 or t[idx[0]] > after):
                value = float(self.at(fn, after)[0])
                if value > best[0]:
                    best = (value, float(after))
            brackets = []
            for i in self._local_maxima(v, idx):
                lo = t[max(i - 1, 0)] if after is None else max(t[max(i - 1, 0)], after)
                hi = t[min(i + 1, t.size - 1)]
                if hi > lo:
                    brackets.append((lo, hi))
            self._memo[key] = best
            if brackets:
                jobs.append((key, fn, np.array(brackets)))
        if jobs:
            found = self._zoom_max([fn for _, fn, _ in jobs], [b for _, _, b in jobs])
            for (key, _, _), (value, when) in zip(jobs, found):
                if value > self._memo[key][0]:
                    self._memo[key] = (value, when)

    def _zoom_max(self, fns, brackets):
        """Largest value of each ``fns[j]`` inside its brackets ``(K_j, 2)``, and its time.

        Every bracket of every signal is searched at once: each signal on
        :data:`ZOOM_POINTS` equally spaced times of each of its brackets (the outputs
        of all of them from one evaluation of the interpolant), then each bracket
        narrows to one spacing either side of its best time, for :data:`ZOOM_ROUNDS`
        rounds (each shrinks the bracket by ``(ZOOM_POINTS - 1) / 2 = 8``; the last
        round's spacing ``h`` is 1/128 of the first bracket).  Last, where the best
        time of the last round is inside its bracket and the three values around it
        are concave, the vertex of the parabola through them is evaluated too: for a
        smooth peak it is within ``O(h^3)`` of the true time, its value within
        ``O(h^4)``.  The largest value found is kept, so the result is never below
        the step values (the bracket's ends are among the first round's times) nor
        below the grid's.

        Returns
        -------
        list of tuple
            ``(value, time)`` per signal.
        """
        sizes = [b.shape[0] for b in brackets]
        bounds = np.concatenate([[0], np.cumsum(sizes)])
        lo0 = np.concatenate([b[:, 0] for b in brackets])
        hi0 = np.concatenate([b[:, 1] for b in brackets])
        lo, hi = lo0.copy(), hi0.copy()
        rows = np.arange(lo.size)
        best = [(-np.inf, None)] * len(fns)

        def evaluate(times):
            # fns[j] on its rows of times (B, m), every output from one interpolation
            m = times.shape[1]
            outputs = self.trajectory.outputs(times.ravel())
            values = np.empty(times.shape)
            for j, fn in enumerate(fns):
                a, b = bounds[j] * m, bounds[j + 1] * m
                values[bounds[j]:bounds[j + 1]] = np.asarray(
                    fn(times.ravel()[a:b], self._accessor(outputs[:, a:b])),
                    dtype=float).reshape(sizes[j], m)
            return np.where(np.isnan(values), -np.inf, values)

        def keep(times, values):
            top_j = np.argmax(values, axis=1)
            top = values[rows, top_j]
            for j in range(len(fns)):
                k = bounds[j] + int(np.argmax(top[bounds[j]:bounds[j + 1]]))
                if top[k] > best[j][0]:
                    best[j] = (float(top[k]), float(times[k, top_j[k]]))
            return top_j

        grid = np.linspace(0.0, 1.0, ZOOM_POINTS)
        for _ in range(ZOOM_ROUNDS):
            times = lo[:, None] + (hi - lo)[:, None] * grid
            values = evaluate(times)
            j = keep(times, values)
            spacing = (hi - lo) / (ZOOM_POINTS - 1)
            lo = np.maximum(lo0, times[rows, j] - spacing)
            hi = np.minimum(hi0, times[rows, j] + spacing)
        # the parabola's vertex around each best time of the last round
        inner = np.clip(j, 1, ZOOM_POINTS - 2)
        y0, y1, y2 = (values[rows, inner - 1], values[rows, inner],
                      values[rows, inner + 1])
        with np.errstate(invalid="ignore", over="ignore", divide="ignore"):
            curve = y0 - 2.0 * y1 + y2
            shift = 0.5 * (y0 - y2) / curve
        ok = (j == inner) & np.isfinite(shift) & (curve < 0.0) & (np.abs(shift) <= 1.0)
        vertex = times[rows, inner] + np.where(ok, shift, 0.0) * spacing
        keep(vertex[:, None], np.where(ok[:, None], evaluate(vertex[:, None]), -np.inf))
        return best

    @staticmethod
    def _local_maxima(v, idx):
        if idx.size == 0:
            return []
        w = v[idx]
        left = np.concatenate([[-np.inf], w[:-1]])
        right = np.concatenate([w[1:], [-np.inf]])
        local = np.nonzero((w >= left) & (w >= right))[0]
        order = local[np.argsort(-w[local], kind="stable")][:REFINED_PEAKS]
        return [int(idx[j]) for j in order]

    def root(self, fn, level, lo, hi):
        """The time in ``[lo, hi]`` where ``fn`` crosses ``level`` (see :meth:`roots`)."""
        return float(self.roots(fn, level, np.array([[lo, hi]], dtype=float))[0])

    def roots(self, fn, level, brackets):
        """The times where ``fn`` crosses ``level``, one in each bracket ``(K, 2)``.

        Every bracket is searched at once: ``fn`` on :data:`ROOT_POINTS` equally spaced
        times of each (one evaluation of the interpolant for all), the bracket narrowed
        to the first sub-interval where ``fn - level`` changes sign, for
        :data:`ROOT_ROUNDS` rounds (each shrinks it by ``ROOT_POINTS - 1 = 16``: the last
        is 1e-6 of the first), then the straight line through its two ends.  For a
        smooth crossing the time is within ``O(w^2)`` of the true one, ``w`` the last
        width.  A bracket with ``fn = level`` at its start gives its start; one without
        a change of sign, its end.
        """
        lo = np.asarray(brackets[:, 0], dtype=float)
        hi = np.asarray(brackets[:, 1], dtype=float)
        if not lo.size:
            return lo
        ends = self.at(fn, np.concatenate([lo, hi])) - level
        g_lo, g_hi = ends[:lo.size], ends[lo.size:]
        out = np.where(g_lo == 0.0, lo, hi)
        active = (g_lo != 0.0) & (g_hi != 0.0) & (np.sign(g_lo) != np.sign(g_hi))
        if not active.any():
            return out
        a, b, side = lo[active], hi[active], np.sign(g_lo[active])
        ga, gb = g_lo[active], g_hi[active]
        grid = np.linspace(0.0, 1.0, ROOT_POINTS)
        rows = np.arange(a.size)
        for _ in range(ROOT_ROUNDS):
            times = a[:, None] + (b - a)[:, None] * grid
            g = self.at(fn, times.ravel()).reshape(times.shape) - level
            g[:, 0], g[:, -1] = ga, gb          # the ends, as the round before found them
            # first time where fn - level is no longer on the start's side
            j = np.maximum(np.argmax(g * side[:, None] <= 0.0, axis=1), 1)
            a, b = times[rows, j - 1], times[rows, j]
            ga, gb = g[rows, j - 1], g[rows, j]
        with np.errstate(invalid="ignore", divide="ignore"):
            line = a - ga * (b - a) / (gb - ga)
        out[active] = np.where(np.isfinite(line) & (line >= a) & (line <= b), line, b)
        return out

    def first_reach(self, fn, level):
        """First time ``fn >= level`` (``None`` if never)."""
        t, v = self.t, self.at_steps(fn)
        above = np.nonzero(v >= level)[0]
        peak, t_peak = self.peak(fn)
        if above.size and above[0] == 0:
            return float(t[0])
        if above.size:
            i = int(above[0])
            if peak is not None and peak >= level and t_peak < t[i]:
                i = max(int(np.searchsorted(t, t_peak, side="right")) - 1, 0)
                return self.root(fn, level, t[i], t_peak)
            return self.root(fn, level, t[i - 1], t[i])
        if peak is not None and peak >= level:
            i = max(int(np.searchsorted(t, t_peak, side="right")) - 1, 0)
            return self.root(fn, level, t[i], t_peak)
        return None

    def intervals(self, fn):
        """The intervals ``[start, end]`` where ``fn > 0``."""
        key = ("intervals", fn)
        if key not in self._memo:
            self._memo[key] = self._intervals(fn)
        return [list(iv) for iv in self._memo[key]]

    def _intervals(self, fn):
        t, v = self.t, self.at_steps(fn)
        on = v > 0.0
        out = []
        start = float(t[0]) if on[0] else None
        changes = np.nonzero(on[1:] != on[:-1])[0]
        whens = self.roots(fn, 0.0, np.column_stack([t[changes], t[changes + 1]]))
        for i, when in zip(changes, whens):
            when = float(when)
            if on[i + 1]:
                start = when
            else:
                out.append([start, when])
                start = None
        if start is not None:
            out.append([start, float(t[-1])])
        return out

    def final(self, fn):
        """``fn`` at the last step."""
        return float(self.at_steps(fn)[-1])

    def rms(self, fn):
        """RMS of ``fn`` over the run (trapezoid on the steps)."""
        t, y = self.t, self.at_steps(fn)
        if t.size < 2 or t[-1] <= t[0]:
            return float(abs(y[0]))
        return float(math.sqrt(np.trapezoid(y * y, t) / (t[-1] - t[0])))

    def total_variation(self, fn):
        """``sum |fn[k+1] - fn[k]|`` over the steps."""
        return float(np.sum(np.abs(np.diff(self.at_steps(fn)))))
