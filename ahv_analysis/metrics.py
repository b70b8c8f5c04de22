"""Run metrics: one set of keys for every report of a closed-loop run.

:func:`run_metrics` measures one :class:`~ahv_analysis.controllers.closedloop.RunResult`.
``summary.json`` (:func:`~ahv_analysis.reporting.summary.summarize_run`), the columns
of a Monte Carlo row (:data:`~ahv_analysis.simulation.montecarlo.METRIC_COLUMNS`), the
controller comparison (``compare.json``) and ``certify --from-run`` all read these keys.

**Exact between samples.**  The metrics are computed on the run's
:class:`~ahv_analysis.controllers.trajectory.Trajectory` — every accepted solver step
and the interpolant between them (cubic Hermite on the reference path, the Rodas5P
dense output on the fast path) — never on the ``n_points`` output samples, so they do
not depend on the output grid:

* a peak is the largest value over the steps, refined inside the steps around the
  largest local maxima of the step values: on ``[t_{i-1}, t_{i+1}]`` around each of
  the :data:`REFINED_PEAKS` largest, a zooming grid search (:data:`ZOOM_POINTS` times
  a round, :data:`ZOOM_ROUNDS` rounds, every bracket of every signal in one evaluation
  of the interpolant) and the vertex of a parabola through the last round's best
  three values locate the largest value;
* a crossing (a breach, the end of FER saturation, the time to ``|e_V| < 5 ft/s``) is
  located on the interpolant between the two steps where the signal changes side, or
  between a step and a located peak beyond the level: a narrowing grid over every
  bracket of the signal at once (:data:`ROOT_POINTS`, :data:`ROOT_ROUNDS`), then the
  straight line through the last sub-interval's ends;
* totals (RMS, total variation) are over the steps (trapezoidal rule for the RMS).

A crossing pair inside one step that no step value and no refined peak reveals is not
seen; the solver's step control keeps the solution resolved on its steps.  A response
without a step record (constructed, or read back) is measured on its samples, joined by
straight lines (:func:`~ahv_analysis.controllers.trajectory.sampled_trajectory`).

The prescribed bounds are checked from the plant's and the governors' signals with the
scenario's performance functions (:func:`ahv_analysis.controllers.performance.bound`,
eq. (16)) and its nominal AoA (:func:`ahv_analysis.controllers.laws.alpha_nominal`),
not from a controller's own outputs, so a controller that knows nothing of the bounds
(LQR) is measured as the prescribed-performance laws are; ``e_alpha`` and ``e_Q`` exist
only in the PPC laws and are their outputs ``e_alpha_nor``, ``e_Q_nor`` (``None``
otherwise).  A metric whose signals the closed loop does not output is ``None``.

Keys (units in the names; angles in degrees only here):

======================================  ====  ========================================  ====================
key                                     unit  meaning                                   how computed
======================================  ====  ========================================  ====================
``completed``                           --    the run reached the scenario's duration   the run result
``duration_s``                          s     simulated time (the stop time if          last step
                                              stopped)
``stopped_loop``                        --    loop whose normalized error stopped the   the diagnostic
                                              run (``velocity``, ``flight-path
                                              angle``, ``angle of attack``, ``pitch
                                              rate``), else ``None``
``diagnostic``                          --    why the run ended early (``time``,        the run result
                                              ``loop``, ``signal``, ``value``,
                                              ``bound``, ``message``); ``None`` when
                                              completed
``max_ratio_eV_betaV``                  --    ``max |e_V| / beta_V(t)``, ``e_V = V -    peak
                                              V_ref`` (< 1: the bound held)
``first_breach_V_s``                    s     first time ``|e_V| >= beta_V``            crossing
                                              (``None``: held)
``max_ratio_egamma_betagamma``          --    ``max |e_gamma| / beta_gamma(t)``,        peak
                                              ``e_gamma = gamma - gamma_ref``
``first_breach_gamma_s``                s     first time ``|e_gamma| >= beta_gamma``    crossing
``max_ratio_ealpha_betaalpha``          --    ``max |e_alpha_nor|`` (PPC laws only)     peak
``max_ratio_eQ_betaQ``                  --    ``max |e_Q_nor|`` (PPC laws only)         peak
``alpha_band_margin_deg``               deg   smallest distance of ``alpha`` to the     peak of ``-margin``
                                              edges of ``alpha_nom +- (beta_gamma +
                                              beta_alpha)`` (> 0: inside)
``first_breach_alpha_s``                s     first time ``alpha`` is on or outside     crossing
                                              the band
``all_bounds_held``                     --    completed, every ratio above < 1 and the  from the above
                                              margin > 0
``t_precision_V_s``                     s     time after which ``|e_V| < 5 ft/s`` for   last crossing
                                              good (0: never above; ``None``: above at
                                              the end)
``final_abs_eV_ftps``                   ft/s  ``|e_V|`` at the last time                last step
``rms_eV_ftps``                         ft/s  RMS of ``e_V`` over the run               trapezoid, steps
``max_abs_eV_after_10s_ftps``           ft/s  ``max |e_V|`` for ``t >= 10 s``           peak
                                              (``None``: shorter run)
``final_V_error_ftps``                  ft/s  ``V - V_des`` at the last time (filtered  last step
                                              command)
``rms_egamma_deg``                      deg   RMS of ``e_gamma``                        trapezoid, steps
``max_abs_h_error_ft``                  ft    ``max |h - h_ref|`` (filtered command)    peak
``final_h_error_ft``                    ft    ``h - h_ref`` at the last time            last step
``max_abs_delta_c_deg``                 deg   peak canard deflection ``max |delta_c|``  peak
``t_max_abs_delta_c_s``                 s     when it occurs                            peak
``max_abs_delta_e_deg``                 deg   peak elevator deflection ``max            peak
                                              |delta_e|``
``t_max_abs_delta_e_s``                 s     when it occurs                            peak
``surface_limit_deg``                   deg   the stated physical deflection limit      scenario or argument
``surface_limit_exceeded``              --    a peak deflection beyond that limit       from the peaks
``max_Phi_com``                         --    ``max Phi_com`` (the FER command, before  peak
                                              saturation)
``tv_delta_c_deg``                      deg   total variation ``sum |delta_c[k+1] -     over the steps
                                              delta_c[k]|``
``tv_delta_e_deg``                      deg   total variation of ``delta_e``            over the steps
``tv_Phi``                              --    total variation of the applied FER        over the steps
                                              ``Phi``
``fer_saturated``                       --    ``Phi_com`` left ``[Phi_cool,             intervals
                                              Phi_choke]`` by more than 1e-9 at some
                                              time
``fer_saturation_intervals_s``          s     the intervals ``[start, end]`` it was     crossings
                                              outside: where ``max(Phi_com -
                                              Phi_choke, Phi_cool - Phi_com) > 1e-9``
``fer_saturation_end_s``                s     end of the last interval (``None``:       crossing
                                              never saturated, or saturated to the
                                              run's end: "never ended")
``fer_saturated_at_end``                --    ``Phi_com`` outside the limits at the     intervals
                                              run's last time (saturation never ended)
``mission_completed``                   --    the run completed, its saturation ended,  last step
                                              and ``|V - V_des|``, ``|h - h_ref|`` at
                                              the end are within 1 % of the commanded
                                              change (20 ft/s, 100 ft in Sect. 4;
                                              ``mission_tolerances``); the filtered
                                              commands are the reference, since the
                                              filters are still 25 ft/s and 125 ft
                                              short of ``V_cmd``, ``h_cmd`` at 250 s
``fer_saturation_time_s``               s     total time outside the limits             sum of the intervals
``nfev``                                --    right-hand-side evaluations of the        the run result
                                              closed loop
``wall_time_s``                         s     wall time of the integration              the run result
``time_at_position_limit_delta_c_s``    s     time |delta_c| at (or beyond) the limit   crossings
``time_at_rate_limit_delta_c_s``        s     time the delta_c rate limiter acted       crossings
``max_abs_delta_c_rate_deg_s``          °/s   peak of the actuator's rate state         peak
``time_at_position_limit_delta_e_s``    s     time |delta_e| at (or beyond) the limit   crossings
``time_at_rate_limit_delta_e_s``        s     time the delta_e rate limiter acted       crossings
``max_abs_delta_e_rate_deg_s``          °/s   peak of the actuator's rate state         peak
======================================  ====  ========================================  ====================

Surfaces and their actuators (:mod:`ahv_analysis.controllers.actuators`), for ``<d>``
each of ``delta_c``, ``delta_e``:

* ``time_at_position_limit_<d>_s`` [s]: total time ``|<d>| >= surface_limit_deg``
  (within 1e-9 of it: a clipped surface sits at the limit), from the crossings;
* ``time_at_rate_limit_<d>_s`` [s]: total time the actuator's rate limiter acted, the
  rate it asks for beyond the limit, ``|<d>_rate_demand| > surface_rate_limit_deg_s``,
  from the crossings (``None`` without actuators);
* ``max_abs_<d>_rate_deg_s`` [deg/s]: peak of the actuator's rate state ``|<d>_rate|``
  (``None`` without actuators).

A metric is one entry of :data:`METRICS` (key, unit, meaning, Arrow type of its Monte
Carlo column, which value is worse, and the function computing it from a
:class:`RunView`); a new metric is a new entry and a row of the table above.
"""

import dataclasses
import math

import numpy as np

from ahv_analysis.controllers.trajectory import sampled_trajectory

__all__ = ["Metric", "METRICS", "METRIC_KEYS", "RATIO_KEYS", "PRECISION_V_FTPS",
           "MISSION_TOLERANCE_FRACTION", "MISSION_H_FLOOR_FT", "mission_tolerances",
           "SATURATION_TOLERANCE", "REFINED_PEAKS", "ZOOM_POINTS", "ZOOM_ROUNDS",
           "ROOT_POINTS", "ROOT_ROUNDS",
           "RunView", "run_metrics",
           "metric_columns", "signal", "signal_peak", "worse_direction"]

PRECISION_V_FTPS = 5.0
#: ``mission_completed``: V and h end within this fraction of the commanded change of
#: the filtered commands ``V_des(t)``, ``h_ref(t)`` (:func:`mission_tolerances`).
MISSION_TOLERANCE_FRACTION = 0.01
#: Smallest altitude tolerance of ``mission_completed`` [ft] (a hold with no change).
MISSION_H_FLOOR_FT = 50.0
# Phi_com counts as saturated when it is outside the limits by more than this (a
# command exactly at a limit is not clipped).
SATURATION_TOLERANCE = 1e-9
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
LATE_AFTER_S = 10.0
# max |e_x_nor| of each loop, by the loop names of the certificate.
RATIO_KEYS = {"V": "max_ratio_eV_betaV", "gamma": "max_ratio_egamma_betagamma",
              "alpha": "max_ratio_ealpha_betaalpha", "Q": "max_ratio_eQ_betaQ"}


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

    def __init__(self, result):
        self.result = result
        traj = getattr(result, "trajectory", None)
        self.trajectory = traj if traj is not None else sampled_trajectory(result.response)
        self.t = self.trajectory.step_times
        self.labels = list(self.trajectory.output_labels)
        self.scenario = result.closed_loop.scenario
        self._memo = {}
        self._deferred = None

    # -- signals --------------------------------------------------------------------

    def has(self, *names):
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

    def at(self, fn, t):
        """``fn`` at the times ``t`` (the interpolant)."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        return np.asarray(fn(t, self._accessor(self.trajectory.outputs(t))), dtype=float)

    # -- located extrema and crossings ----------------------------------------------

    def peak(self, fn, *, after=None):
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


# -- the run's signals: functions ``fn(t, y)`` of the times and of an accessor ``y(name)``
# of the outputs there; one function object per signal (the view memoizes by it) -------

def _out(name):
    """The output ``name`` as a signal (one function object per name, for the memo)."""
    if name not in _OUT:
        _OUT[name] = lambda t, y: y(name)
    return _OUT[name]


def _abs_out(name):
    key = "|" + name + "|"
    if key not in _OUT:
        _OUT[key] = lambda t, y: np.abs(y(name))
    return _OUT[key]


_OUT = {}


def _e_V(t, y):
    return y("V") - y("V_ref")


def _abs_e_V(t, y):
    return np.abs(y("V") - y("V_ref"))


def _e_gamma(t, y):
    return y("gamma") - y("gamma_ref")


def _e_h(t, y):
    return y("h") - y("h_ref")


def _abs_e_h(t, y):
    return np.abs(y("h") - y("h_ref"))


def _V_minus_V_des(t, y):
    return y("V") - y("V_des")


class _BoundSignals:
    """The signals measured against the scenario's bounds (one set per run view).

    ``beta`` by :meth:`PerformanceFunction.value` (eq. (16)), ``alpha_nom`` by
    :meth:`Scenario.alpha_nom` (``laws.alpha_nominal``), on arrays of times.
    """

    def __init__(self, scenario, cool):
        s = scenario

        def ratio_V(t, y):
            return np.abs(y("V") - y("V_ref")) / s.beta_V.value(t, ops=np)

        def ratio_gamma(t, y):
            return np.abs(y("gamma") - y("gamma_ref")) / s.beta_gamma.value(t, ops=np)

        def band_outside(t, y):
            # -(distance to the nearer band edge): > 0 outside the band
            nom = s.alpha_nom(t, ops=np)
            half = s.beta_gamma.value(t, ops=np) + s.beta_alpha.value(t, ops=np)
            a = y("alpha")
            return -np.minimum(a - (nom - half), nom + half - a)

        def saturation(t, y):
            phi = y("Phi_com")
            return np.maximum(phi - y("Phi_choke"), cool - phi) - SATURATION_TOLERANCE

        self.ratio_V, self.ratio_gamma = ratio_V, ratio_gamma
        self.band_outside, self.saturation = band_outside, saturation


def _signals(r):
    if "signals" not in r._memo:
        cool = r.result.closed_loop.plant_set["Phi_cool"]
        r._memo["signals"] = _BoundSignals(r.scenario, cool)
    return r._memo["signals"]


# -- the metrics ------------------------------------------------------------------------

@dataclasses.dataclass(frozen=True)
class Metric:
    """One run metric.

    Attributes
    ----------
    key : str
        Its name in every report.
    unit : str
    meaning : str
    compute : callable
        ``compute(view: RunView, options: dict) -> value`` (JSON-ready).
    arrow : str or None
        Arrow type name of its Monte Carlo column (``None``: not a column).
    worse : {"max", "min", None}
        Which value is worse (aggregation over runs), ``None`` for flags and counts.
    needs : tuple of str
        Outputs it needs; ``None`` is reported when the closed loop lacks one.
    """

    key: str
    unit: str
    meaning: str
    compute: object
    arrow: str | None = "float64"
    worse: str | None = "max"
    needs: tuple = ()


def _deg(value):
    return None if value is None else math.degrees(value)


def _peak_value(fn):
    return lambda r, o: r.peak(fn)[0]


def _peak_time(fn):
    return lambda r, o: r.peak(fn)[1]


def _ratio_alpha_Q(name):
    return lambda r, o: r.peak(_abs_out(name))[0]


def _margin_deg(r, o):
    return _deg(-r.peak(_signals(r).band_outside)[0])


def _t_precision(r, o):
    fn = _abs_e_V
    t, v = r.t, r.at_steps(fn)
    above = np.nonzero(v >= PRECISION_V_FTPS)[0]
    peak, t_peak = r.peak(fn)
    if above.size == 0 and peak < PRECISION_V_FTPS:
        return 0.0
    last = int(above[-1]) if above.size else -1
    if above.size == 0 or (t_peak > t[last] and peak >= PRECISION_V_FTPS):
        # above the precision only between steps: leaves it after the located peak
        i = int(np.searchsorted(t, t_peak, side="right"))
        if i >= t.size:
            return None
        return r.root(fn, PRECISION_V_FTPS, t_peak, t[i])
    if last + 1 >= t.size:
        return None
    return r.root(fn, PRECISION_V_FTPS, t[last], t[last + 1])


def _after_10s(r, o):
    return r.peak(_abs_e_V, after=LATE_AFTER_S)[0]


def _limit(r, o):
    limit = o.get("surface_limit_deg")
    return float(r.scenario.surface_limit_deg if limit is None else limit)


def _limit_exceeded(r, o):
    limit = _limit(r, o)
    peaks = [_deg(r.peak(_abs_out(n))[0]) for n in ("delta_c", "delta_e") if r.has(n)]
    return bool(any(p > limit for p in peaks))


def _ratios(r):
    return [r.peak(fn)[0] for fn, needs in
            ((_signals(r).ratio_V, ("V", "V_ref")),
             (_signals(r).ratio_gamma, ("gamma", "gamma_ref")),
             (_abs_out("e_alpha_nor"), ("e_alpha_nor",)),
             (_abs_out("e_Q_nor"), ("e_Q_nor",))) if r.has(*needs)]


def _all_held(r, o):
    margin = None if not r.has("alpha") else -r.peak(_signals(r).band_outside)[0]
    return bool(r.result.completed and all(x < 1.0 for x in _ratios(r))
                and (margin is None or margin > 0.0))


def _intervals(r, o):
    return r.intervals(_signals(r).saturation)


def _saturated_at_end(r, o):
    iv = _intervals(r, o)
    return bool(iv) and iv[-1][1] >= float(r.t[-1])


def _sat_end(r, o):
    # A saturation that lasts to the run's last time has no end: None, as for a run
    # that never saturated (fer_saturated and fer_saturated_at_end tell them apart).
    iv = _intervals(r, o)
    return None if not iv or _saturated_at_end(r, o) else iv[-1][1]


def mission_tolerances(scenario):
    """``(V, h)`` tolerances of ``mission_completed`` [ft/s, ft] for ``scenario``.

    :data:`MISSION_TOLERANCE_FRACTION` of the commanded change (``V_cmd - V0``,
    ``h_cmd - h0``), at least :data:`PRECISION_V_FTPS` and :data:`MISSION_H_FLOOR_FT`:
    20 ft/s and 100 ft for Sect. 4's 2,000-ft/s and 10,000-ft commands.
    """
    s = scenario
    return (max(MISSION_TOLERANCE_FRACTION * abs(s.V_cmd - s.V0), PRECISION_V_FTPS),
            max(MISSION_TOLERANCE_FRACTION * abs(s.h_cmd - s.h0), MISSION_H_FLOOR_FT))


def _mission_completed(r, o):
    if not r.result.completed or _saturated_at_end(r, o):
        return False
    tol_V, tol_h = mission_tolerances(r.scenario)
    return bool(abs(r.final(_V_minus_V_des)) <= tol_V and abs(r.final(_e_h)) <= tol_h)


def _diag(name):
    return lambda r, o: None if r.result.diagnostic is None \
        else r.result.diagnostic.get(name)


def _beyond(name, level):
    """``|name| - level`` as a signal (one function object per name and level)."""
    key = ("beyond", name, float(level))
    if key not in _OUT:
        _OUT[key] = lambda t, y: np.abs(y(name)) - level
    return _OUT[key]


def _time_at_position_limit(name):
    # a clipped surface sits at the limit up to rounding: "at" is within 1e-9 of it
    def compute(r, o):
        level = math.radians(_limit(r, o)) * (1.0 - 1e-9)
        return float(sum(b - a for a, b in r.intervals(_beyond(name, level))))
    return compute


def _time_at_rate_limit(name):
    # the actuator's rate limiter acts while the rate it asks for, r_dem, exceeds R
    def compute(r, o):
        level = math.radians(r.scenario.surface_rate_limit_deg_s)
        return float(sum(b - a for a, b in r.intervals(_beyond(f"{name}_rate_demand",
                                                               level))))
    return compute


def _actuator_metrics():
    """The metrics of the surfaces' limits (:mod:`ahv_analysis.controllers.actuators`)."""
    out = []
    for d, surface in (("delta_c", "canard"), ("delta_e", "elevator")):
        out += [
            Metric(f"time_at_position_limit_{d}_s", "s",
                   f"time the {surface} spent at (or beyond) ±surface_limit_deg",
                   _time_at_position_limit(d), needs=(d,)),
            Metric(f"time_at_rate_limit_{d}_s", "s",
                   f"time the {surface} actuator's rate limiter acted "
                   "(|r_dem| > surface_rate_limit_deg_s; null without actuators)",
                   _time_at_rate_limit(d), needs=(f"{d}_rate_demand",)),
            Metric(f"max_abs_{d}_rate_deg_s", "deg/s",
                   f"peak of the {surface} actuator's rate state (null without actuators)",
                   lambda r, o, d=d: _deg(r.peak(_abs_out(f"{d}_rate"))[0]),
                   needs=(f"{d}_rate",)),
        ]
    return tuple(out)


M = Metric
METRICS = (
    M("completed", "", "the run reached the scenario's duration",
      lambda r, o: bool(r.result.completed), "bool_", None),
    M("duration_s", "s", "simulated time", lambda r, o: float(r.t[-1]), "float64", None),
    M("stopped_loop", "", "loop whose normalized error stopped the run", _diag("loop"),
      None, None),
    M("diagnostic", "", "why the run ended early",
      lambda r, o: r.result.diagnostic, None, None),
    M("max_ratio_eV_betaV", "", "max |e_V| / beta_V",
      lambda r, o: r.peak(_signals(r).ratio_V)[0], needs=("V", "V_ref")),
    M("first_breach_V_s", "s", "first time |e_V| >= beta_V",
      lambda r, o: r.first_reach(_signals(r).ratio_V, 1.0), worse=None,
      needs=("V", "V_ref")),
    M("max_ratio_egamma_betagamma", "", "max |e_gamma| / beta_gamma",
      lambda r, o: r.peak(_signals(r).ratio_gamma)[0], needs=("gamma", "gamma_ref")),
    M("first_breach_gamma_s", "s", "first time |e_gamma| >= beta_gamma",
      lambda r, o: r.first_reach(_signals(r).ratio_gamma, 1.0), worse=None,
      needs=("gamma", "gamma_ref")),
    M("max_ratio_ealpha_betaalpha", "", "max |e_alpha_nor|", _ratio_alpha_Q("e_alpha_nor"),
      needs=("e_alpha_nor",)),
    M("max_ratio_eQ_betaQ", "", "max |e_Q_nor|", _ratio_alpha_Q("e_Q_nor"),
      needs=("e_Q_nor",)),
    M("alpha_band_margin_deg", "deg", "smallest distance of alpha inside its band",
      _margin_deg, worse="min", needs=("alpha",)),
    M("first_breach_alpha_s", "s", "first time alpha is outside the band",
      lambda r, o: r.first_reach(_signals(r).band_outside, 0.0), worse=None,
      needs=("alpha",)),
    M("all_bounds_held", "", "completed, every ratio < 1 and the margin > 0", _all_held,
      "bool_", None),
    M("t_precision_V_s", "s", "time after which |e_V| < 5 ft/s", _t_precision,
      needs=("V", "V_ref")),
    M("final_abs_eV_ftps", "ft/s", "|e_V| at the last time",
      lambda r, o: r.final(_abs_e_V), needs=("V", "V_ref")),
    M("rms_eV_ftps", "ft/s", "RMS of e_V", lambda r, o: r.rms(_e_V), needs=("V", "V_ref")),
    M("max_abs_eV_after_10s_ftps", "ft/s", "max |e_V| for t >= 10 s", _after_10s,
      needs=("V", "V_ref")),
    M("final_V_error_ftps", "ft/s", "V - V_des at the last time",
      lambda r, o: r.final(_V_minus_V_des), worse=None, needs=("V", "V_des")),
    M("rms_egamma_deg", "deg", "RMS of e_gamma", lambda r, o: _deg(r.rms(_e_gamma)),
      needs=("gamma", "gamma_ref")),
    M("max_abs_h_error_ft", "ft", "max |h - h_ref|", _peak_value(_abs_e_h),
      needs=("h", "h_ref")),
    M("final_h_error_ft", "ft", "h - h_ref at the last time",
      lambda r, o: r.final(_e_h), worse=None, needs=("h", "h_ref")),
    M("max_abs_delta_c_deg", "deg", "peak canard deflection",
      lambda r, o: _deg(r.peak(_abs_out("delta_c"))[0]), needs=("delta_c",)),
    M("t_max_abs_delta_c_s", "s", "time of the peak canard deflection",
      _peak_time(_abs_out("delta_c")), worse=None, needs=("delta_c",)),
    M("max_abs_delta_e_deg", "deg", "peak elevator deflection",
      lambda r, o: _deg(r.peak(_abs_out("delta_e"))[0]), needs=("delta_e",)),
    M("t_max_abs_delta_e_s", "s", "time of the peak elevator deflection",
      _peak_time(_abs_out("delta_e")), worse=None, needs=("delta_e",)),
    M("surface_limit_deg", "deg", "the stated physical deflection limit", _limit,
      worse=None),
    M("surface_limit_exceeded", "", "a peak deflection beyond the limit",
      _limit_exceeded, "bool_", None),
    M("max_Phi_com", "", "max Phi_com", _peak_value(_out("Phi_com")),
      needs=("Phi_com",)),
    M("tv_delta_c_deg", "deg", "total variation of delta_c",
      lambda r, o: _deg(r.total_variation(_out("delta_c"))), needs=("delta_c",)),
    M("tv_delta_e_deg", "deg", "total variation of delta_e",
      lambda r, o: _deg(r.total_variation(_out("delta_e"))), needs=("delta_e",)),
    M("tv_Phi", "", "total variation of Phi",
      lambda r, o: r.total_variation(_out("Phi")), needs=("Phi",)),
    M("fer_saturated", "", "Phi_com left [Phi_cool, Phi_choke] at some time",
      lambda r, o: bool(_intervals(r, o)), "bool_", None, ("Phi_com", "Phi_choke")),
    M("fer_saturation_intervals_s", "s", "intervals with Phi_com outside the limits",
      _intervals, None, None, ("Phi_com", "Phi_choke")),
    M("fer_saturation_end_s", "s", "end of the last saturation interval (null: none "
      "or saturated to the end)", _sat_end, worse=None, needs=("Phi_com", "Phi_choke")),
    M("fer_saturated_at_end", "", "Phi_com outside its limits at the run's last time",
      _saturated_at_end, "bool_", None, ("Phi_com", "Phi_choke")),
    M("mission_completed", "", "completed, saturation over, V and h at the filtered "
      "commands within the mission tolerances at the end", _mission_completed, "bool_",
      None, ("V", "V_des", "h", "h_ref", "Phi_com", "Phi_choke")),
    M("fer_saturation_time_s", "s", "time with Phi_com outside the limits",
      lambda r, o: float(sum(b - a for a, b in _intervals(r, o))),
      needs=("Phi_com", "Phi_choke")),
    M("nfev", "", "right-hand-side evaluations", lambda r, o: int(r.result.nfev),
      "int64", None),
    M("wall_time_s", "s", "wall time of the integration",
      lambda r, o: float(r.result.wall_time_s), None),
) + _actuator_metrics()
del M
METRIC_KEYS = tuple(m.key for m in METRICS)
_BY_KEY = {m.key: m for m in METRICS}


def run_metrics(result, keys=None, *, surface_limit_deg=None):
    """The metrics of one run.

    Parameters
    ----------
    result : RunResult
        From :func:`~ahv_analysis.controllers.closedloop.simulate`,
        :func:`~ahv_analysis.simulation.fast.simulate_fast` or any object with
        ``response``, ``closed_loop`` (``scenario``, ``plant_set``), ``completed``,
        ``diagnostic``, ``nfev``, ``wall_time_s`` and optionally ``trajectory``.
    keys : sequence of str, optional
        The metrics wanted (default: every key of :data:`METRIC_KEYS`, in that order).
    surface_limit_deg : float, optional
        Deflection limit to report against (default: the scenario's).

    Returns
    -------
    dict
        JSON-ready, keys in the order asked.

    Raises
    ------
    ValueError
        An unknown key.
    """
    keys = METRIC_KEYS if keys is None else tuple(keys)
    unknown = [k for k in keys if k not in _BY_KEY]
    if unknown:
        raise ValueError(f"keys: unknown metrics {unknown}; known: {', '.join(METRIC_KEYS)}")
    view = RunView(result)
    options = {"surface_limit_deg": surface_limit_deg}
    out = dict.fromkeys(keys)
    pending = [k for k in keys if view.has(*_BY_KEY[k].needs)]
    # Each pass computes what it can and defers the metrics that ask for a peak not
    # yet located; the peaks they asked for are then located together.  A pass
    # locates at least one new peak, so the passes end.
    while pending:
        view._deferred, deferred = [], []
        try:
            for key in pending:
                try:
                    out[key] = _BY_KEY[key].compute(view, options)
                except _Deferred:
                    deferred.append(key)
            requests = view._deferred
        finally:
            view._deferred = None
        view.locate_peaks(requests)
        pending = deferred
    return out


def metric_columns(keys=None):
    """Arrow type names of the metrics stored as Monte Carlo columns, by key.

    Parameters
    ----------
    keys : sequence of str, optional
        Restrict to these keys (default: every metric with a column type).
    """
    return {m.key: m.arrow for m in METRICS
            if m.arrow is not None and (keys is None or m.key in keys)}


def signal_peak(result, names, *, after=None):
    """``max |y|`` over the run of the outputs ``names`` (from ``after`` on) [their unit].

    Located as the metrics' peaks are; ``0.0`` when no time of the run is ``>= after``.
    """
    view = RunView(result)
    values = [view.peak(_abs_out(n), after=after)[0] for n in names]
    return float(max([v for v in values if v is not None], default=0.0))


def worse_direction(key):
    """``"max"``, ``"min"`` or ``None``: which value of metric ``key`` is worse."""
    return _BY_KEY[key].worse
