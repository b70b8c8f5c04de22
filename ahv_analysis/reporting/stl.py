"""The paper's claims as a signal-temporal-logic formula, and its robustness (rtamt).

The claims of An et al. (2020) for one run, over the run's dense trajectory (every
accepted solver step, :mod:`ahv_analysis.controllers.trajectory`, and 0.71 s), in the
dense-time semantics of rtamt (``rtamt.StlDenseTimeSpecification``, which holds each
sample's value until the next sample)::

    always( abs(xV) < 1 and abs(xg) < 1 and abs(xa) < 1 and abs(xQ) < 1
            and abs(ab) < 1 and abs(dc) <= 1 and abs(de) <= 1 )
    and always[0.71:T]( abs(ev) < 1 )

with the signals, each normalized so that its predicate's robustness is a fraction of
its own bound (the formula's robustness is then the smallest of them, dimensionless):

* ``xV``, ``xg``, ``xa``, ``xQ``: the outputs ``e_V_nor``, ``e_gamma_nor``,
  ``e_alpha_nor``, ``e_Q_nor`` (claim: every ``|e_x,nor| < 1``);
* ``ab = (2 alpha - alpha_lo - alpha_hi) / (alpha_hi - alpha_lo)`` (claim: ``alpha``
  inside its band ``[alpha_lo, alpha_hi]``);
* ``dc = delta_c / limit``, ``de = delta_e / limit`` with the scenario's
  ``surface_limit_deg`` (claim: ``|delta|`` within the surface limit);
* ``ev = e_V / (5 ft/s)`` (claim: ``|e_V| < 5 ft/s`` from 0.71 s on).

A run the bound monitor stopped (at a normalized error of 0.999) never shows a
normalized error beyond it, so its trace alone would keep a robustness of at least
+0.001 on those clauses: a run that did not reach its duration ``T`` is scored as the
robustness map's :func:`~ahv_analysis.comparison.robustness_map.run_score` scores it,
``min(rho, 0) - (1 - t_stop / T)`` (below 0, lower the earlier it stopped).  See
``docs/guide-rare-events.md``.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["CLAUSES", "PRECISION_FROM_S", "claims_formula", "claim_signals",
           "stl_robustness", "claim_robustness", "stl_objective"]

#: Time from which the paper claims ``|e_V| < 5 ft/s`` [s] (Sect. 4).
PRECISION_FROM_S = 0.71
#: The clauses of the claims: name -> (STL formula, with ``{T}`` the duration).
CLAUSES = {
    "e_V_nor": "always(abs(xV) < 1)",
    "e_gamma_nor": "always(abs(xg) < 1)",
    "e_alpha_nor": "always(abs(xa) < 1)",
    "e_Q_nor": "always(abs(xQ) < 1)",
    "alpha_band": "always(abs(ab) < 1)",
    "delta_c_limit": "always(abs(dc) <= 1)",
    "delta_e_limit": "always(abs(de) <= 1)",
    "e_V_precision": "always[{t0}:{T}](abs(ev) < 1)",
}
_VARS = ("xV", "xg", "xa", "xQ", "ab", "dc", "de", "ev")


def claims_formula(duration, clauses=None):
    """The STL formula of the claims (or of some ``clauses``) for a run of ``duration``."""
    names = list(CLAUSES) if clauses is None else list(clauses)
    if float(duration) <= PRECISION_FROM_S:         # a run too short for that clause
        names = [n for n in names if n != "e_V_precision"]
    parts = [CLAUSES[n].format(t0=PRECISION_FROM_S, T=float(duration)) for n in names]
    return " and ".join(f"({p})" for p in parts)


def claim_signals(result, *, surface_limit_deg=None):
    """``(times, signals)`` of a run on its accepted steps (normalized, see the module).

    The times are the accepted steps and 0.71 s (the precision clause's start, read
    on the trajectory's interpolant): rtamt's dense time holds each sample's value
    until the next sample.

    Parameters
    ----------
    result : RunResult
        A run with a ``trajectory`` (fast or reference path).
    surface_limit_deg : float, optional
        Surface limit [deg] (default the scenario's ``surface_limit_deg``).
    """
    traj = result.trajectory
    if traj is None:
        raise ValueError("result has no trajectory: the claims are read on the run's "
                         "accepted steps")
    labels = list(traj.output_labels)
    times = np.asarray(traj.step_times, dtype=float)
    y = np.asarray(traj.step_outputs, dtype=float)
    # rtamt's dense time holds a sample's value until the next sample: the start of
    # the precision clause gets a sample of its own, from the trajectory's interpolant
    if times[0] < PRECISION_FROM_S < times[-1] and PRECISION_FROM_S not in times:
        k = int(np.searchsorted(times, PRECISION_FROM_S))
        extra = np.asarray(traj.outputs(np.array([PRECISION_FROM_S])), dtype=float)
        times = np.insert(times, k, PRECISION_FROM_S)
        y = np.insert(y, k, extra[:, 0], axis=1)

    def get(name):
        return np.asarray(y[labels.index(name)], dtype=float)

    scenario = result.closed_loop.scenario
    limit = math.radians(float(scenario.surface_limit_deg if surface_limit_deg is None
                               else surface_limit_deg))
    lo, hi = get("alpha_lo"), get("alpha_hi")
    from ahv_analysis.metrics import PRECISION_V_FTPS

    signals = {"xV": get("e_V_nor"), "xg": get("e_gamma_nor"), "xa": get("e_alpha_nor"),
               "xQ": get("e_Q_nor"), "ab": (2.0 * get("alpha") - lo - hi) / (hi - lo),
               "dc": get("delta_c") / limit, "de": get("delta_e") / limit,
               "ev": get("e_V") / PRECISION_V_FTPS}
    return times, signals


def stl_robustness(times, signals, duration, clauses=None):
    """Robustness at ``t = 0`` of :func:`claims_formula` on the signals (rtamt).

    Parameters
    ----------
    times : array_like
        Strictly increasing sample times [s].
    signals : mapping
        Each variable of the formula (``xV xg xa xQ ab dc de ev``) sampled at ``times``.
    duration : float
        ``T`` of the formula [s].
    clauses : sequence of str, optional
        Names of :data:`CLAUSES` (default all).
    """
    import rtamt

    times = np.asarray(times, dtype=float)
    spec = rtamt.StlDenseTimeSpecification()
    for name in _VARS:
        spec.declare_var(name, "float")
    spec.spec = claims_formula(duration, clauses)
    spec.parse()
    traces = [[name, np.column_stack([times, np.asarray(signals[name], dtype=float)])
               .tolist()] for name in _VARS]
    robustness = spec.evaluate(*traces)
    return float(robustness[0][1])


def claim_robustness(result, *, per_clause=False):
    """The claims' robustness for one run (lower is worse; < 0: a claim is violated).

    Returns
    -------
    dict
        ``robustness`` (with the stop rule of the module docstring), ``trace_robustness``
        (of the trace alone), ``completed``, ``stop_time_s``; with ``per_clause`` also
        ``clauses`` (name -> robustness of that clause alone) and ``most_violated``.
    """
    duration = float(result.closed_loop.scenario.duration)
    times, signals = claim_signals(result)
    rho = stl_robustness(times, signals, duration)
    completed = bool(result.completed)
    end = float(times[-1])
    score = rho if completed else min(rho, 0.0) - (1.0 - end / duration)
    out = {"robustness": score, "trace_robustness": rho, "completed": completed,
           "stop_time_s": None if completed else end}
    if per_clause:
        each = {name: stl_robustness(times, signals, duration, [name]) for name in CLAUSES
                if claims_formula(duration, [name])}
        out["clauses"] = each
        out["most_violated"] = min(each, key=each.get)
    return out


def stl_objective(result):
    """:func:`claim_robustness` ``["robustness"]``: the worst-corner search's objective."""
    return claim_robustness(result)["robustness"]
