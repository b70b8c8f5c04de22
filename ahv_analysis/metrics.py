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
from collections.abc import Collection, Iterable
from typing import Any

import numpy as np

from ahv_analysis.extremes import (REFINED_PEAKS, ROOT_POINTS, ROOT_ROUNDS, ZOOM_POINTS,
                                   ZOOM_ROUNDS, RunView, _Deferred, signal)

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
LATE_AFTER_S = 10.0
# max |e_x_nor| of each loop, by the loop names of the certificate.
RATIO_KEYS = {"V": "max_ratio_eV_betaV", "gamma": "max_ratio_egamma_betagamma",
              "alpha": "max_ratio_ealpha_betaalpha", "Q": "max_ratio_eQ_betaQ"}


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


def run_metrics(result: Any, keys: Iterable[str] | None = None, *,
                surface_limit_deg: float | None = None) -> dict[str, Any]:
    """The metrics of one run.

    Parameters
    ----------
    result : RunResult
        From :func:`~ahv_analysis.simulation.reference.simulate`,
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


def metric_columns(keys: Collection[str] | None = None) -> dict[str, str]:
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
