"""Summary of a closed-loop run (``summary.json``), beside the paper's values.

:func:`summarize_run` returns every metric of :mod:`ahv_analysis.metrics` (the table of
keys, units and how each is computed is there: every peak, margin and crossing is
located on the run's trajectory, between the output samples too) plus ``paper``, what
the paper reports for its own run (Sect. 4).  Its keys before the metrics module
(``t_precision_V_s``, ``final_abs_eV_ftps``, the four ``max_ratio_*``,
``alpha_band_margin_deg``, ``fer_saturated``, ``fer_saturation_end_s``,
``final_V_error_ftps``, ``final_h_error_ft``, ``max_abs_delta_c_deg``,
``max_abs_delta_e_deg``, ``surface_limit_deg``, ``surface_limit_exceeded``,
``all_bounds_held``, ``completed``, ``diagnostic``, ``duration_s``, ``nfev``,
``wall_time_s``, ``paper``) are kept with their meaning.  It adds the scenario's initial
errors ``e_V0_ftps`` (``V(0) - V_ref(0)``) and ``e_h0_ft`` (``h(0) - h_ref(0)``), and
where the run started (:mod:`ahv_analysis.controllers.start`):

``start``
    ``"consistent"`` (the plant at its own trim, the laws commanding that trim at
    ``t = 0``) or ``"zero-error"`` (the former start).
``initial_offsets``
    What the consistent start added to the trim, by quantity with its unit in the key
    (``gamma_deg``, ``alpha_deg``, ``V_adj_ftps``; ``z_V_ft``, ``z_gamma_rad_s`` for
    the LQR baseline's integrators); ``{}`` for ``zero-error``.
``initial_commands``
    Each matched command at ``t = 0`` beside the trim's input: ``{name: {"run":
    value, "trim": value}}`` [rad, FER]; ``{}`` for ``zero-error``.
``left_validated_envelope_at_s``
    The first time [s] the run's ``V`` or ``h`` is beyond
    :data:`~ahv_analysis.analysis.trim.VALIDATED_ENVELOPE` (the trim checks it at the
    start only), located on the trajectory between its steps; ``null`` when the run
    stays inside.
"""

from ahv_analysis.controllers.scenario import PAPER_REPORTED
from ahv_analysis.metrics import PRECISION_V_FTPS, run_metrics, signal

__all__ = ["summarize_run", "signal", "PRECISION_V_FTPS"]


def summarize_run(result, *, surface_limit_deg=None):
    """Summary metrics of a :class:`~ahv_analysis.controllers.closedloop.RunResult`.

    Parameters
    ----------
    result : RunResult
    surface_limit_deg : float, optional
        Physical deflection limit to report against (default: the scenario's).

    Returns
    -------
    dict
        :func:`ahv_analysis.metrics.run_metrics` and ``paper`` (JSON-ready).
    """
    out = run_metrics(result, surface_limit_deg=surface_limit_deg)
    scenario = result.closed_loop.scenario
    out["e_V0_ftps"] = float(scenario.e_V0)
    out["e_h0_ft"] = float(scenario.e_h0)
    start = getattr(result.closed_loop, "start", None)
    out["start"] = scenario.start
    out["initial_offsets"] = dict(start.offsets) if start is not None else {}
    out["initial_commands"] = {k: {"run": v[0], "trim": v[1]}
                               for k, v in (start.commands if start is not None
                                            else {}).items()}
    out["left_validated_envelope_at_s"] = left_validated_envelope_at(result)
    out["paper"] = dict(PAPER_REPORTED)
    return out


def left_validated_envelope_at(result):
    """First time [s] ``V`` or ``h`` of a run is beyond the validated envelope (or None).

    Read on the run's trajectory (every accepted step; between the step before and the
    first step outside, the crossing is located on the interpolant by bisection).
    """
    import numpy as np

    from ahv_analysis.analysis.trim import VALIDATED_ENVELOPE
    from ahv_analysis.metrics import RunView

    view = RunView(result)
    if not view.has("V", "h"):
        return None

    def outside(t, get):
        beyond = np.zeros(np.shape(t), dtype=bool)
        for name in ("V", "h"):
            low, high, _ = VALIDATED_ENVELOPE[name]
            value = np.asarray(get(name), dtype=float)
            beyond |= ~((value >= low) & (value <= high))
        return beyond

    steps = view.at_steps(outside).astype(bool)
    if not steps.any():
        return None
    k = int(np.argmax(steps))
    if k == 0:
        return float(view.t[0])
    lo, hi = float(view.t[k - 1]), float(view.t[k])
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        if view.at(outside, mid)[0]:
            hi = mid
        else:
            lo = mid
    return hi
