"""Metrics of one comparison run, the same for every controller.

The prescribed bounds are checked from the plant's and the governors' signals with
the scenario's performance functions, not from the controller's own outputs, so a
controller that knows nothing of the bounds (LQR) is measured exactly as the
prescribed-performance laws are: ``e_V = V - V_ref`` against ``beta_V``,
``e_gamma = gamma - gamma_ref`` against ``beta_gamma``, and ``alpha`` against the
asymmetric band ``alpha_nom +- (beta_gamma + beta_alpha)`` (Sect. 3.2).  The
back-stepping errors ``e_alpha``, ``e_Q`` exist only in the PPC laws and are taken from
their outputs (``None`` for the others).

Signals are sampled on the scenario's output grid (``n_points`` over ``duration``);
total variations and times are computed on that grid (0.1 s by default), so they
measure what a 10 Hz record shows.

Keys of :func:`run_metrics` (units in the names; angles in degrees):

===============================  ==============================================================
key                              meaning
===============================  ==============================================================
``completed``                    the run reached the scenario's duration
``stop_time_s``                  last simulated time
``diagnostic``                   why a run stopped early (message) or ``None``
``stopped_loop``                 loop whose normalized error reached the bound monitor's
                                 0.999 and stopped the run (``velocity``, ``flight-path
                                 angle``, ``angle of attack``, ``pitch rate``) or ``None``
``max_ratio_eV_betaV``           ``max |e_V| / beta_V`` (< 1: bound held)
``first_breach_V_s``             first time ``|e_V| >= beta_V`` (``None``: held)
``max_ratio_egamma_betagamma``   ``max |e_gamma| / beta_gamma``
``first_breach_gamma_s``         first time ``|e_gamma| >= beta_gamma``
``alpha_band_margin_deg``        smallest distance of ``alpha`` inside the band (< 0: left it)
``first_breach_alpha_s``         first time ``alpha`` is outside the band
``max_ratio_ealpha_betaalpha``   ``max |e_alpha| / beta_alpha`` (PPC laws only)
``max_ratio_eQ_betaQ``           ``max |e_Q| / beta_Q`` (PPC laws only)
``all_held``                     completed and every bound above held
``rms_eV_ftps``                  RMS of ``e_V`` over the run
``max_abs_eV_after_10s_ftps``    ``max |e_V|`` for ``t >= 10 s``
``final_abs_eV_ftps``            ``|e_V|`` at the last time
``rms_egamma_deg``               RMS of ``e_gamma``
``max_abs_h_error_ft``           ``max |h - h_ref|`` (filtered altitude command)
``final_V_error_ftps``           ``V - V_des`` at the last time (filtered command)
``final_h_error_ft``             ``h - h_ref`` at the last time
``peak_abs_delta_c_deg``         ``max |delta_c|``
``peak_abs_delta_e_deg``         ``max |delta_e|``
``peak_Phi_com``                 ``max Phi_com`` (the command, before saturation)
``tv_delta_c_deg``               total variation ``sum |delta_c[k+1] - delta_c[k]|``
``tv_delta_e_deg``               total variation of ``delta_e``
``tv_Phi``                       total variation of the applied FER ``Phi``
``fer_saturation_time_s``        time with ``Phi_com`` outside ``[Phi_cool, Phi_choke]``
``wall_time_s``, ``nfev``        integration wall time and right-hand-side evaluations
===============================  ==============================================================
"""

import math

import numpy as np

__all__ = ["run_metrics", "METRIC_KEYS", "aggregate_metrics"]

METRIC_KEYS = (
    "completed", "stop_time_s", "diagnostic", "stopped_loop",
    "max_ratio_eV_betaV", "first_breach_V_s",
    "max_ratio_egamma_betagamma", "first_breach_gamma_s",
    "alpha_band_margin_deg", "first_breach_alpha_s",
    "max_ratio_ealpha_betaalpha", "max_ratio_eQ_betaQ", "all_held",
    "rms_eV_ftps", "max_abs_eV_after_10s_ftps", "final_abs_eV_ftps", "rms_egamma_deg",
    "max_abs_h_error_ft", "final_V_error_ftps", "final_h_error_ft",
    "peak_abs_delta_c_deg", "peak_abs_delta_e_deg", "peak_Phi_com",
    "tv_delta_c_deg", "tv_delta_e_deg", "tv_Phi", "fer_saturation_time_s",
    "wall_time_s", "nfev",
)
# Keys where a larger value is worse, and where a smaller one is (for aggregation).
_WORSE_LARGER = (
    "max_ratio_eV_betaV", "max_ratio_egamma_betagamma", "max_ratio_ealpha_betaalpha",
    "max_ratio_eQ_betaQ", "rms_eV_ftps", "max_abs_eV_after_10s_ftps",
    "final_abs_eV_ftps", "rms_egamma_deg", "max_abs_h_error_ft", "peak_abs_delta_c_deg",
    "peak_abs_delta_e_deg", "peak_Phi_com", "tv_delta_c_deg", "tv_delta_e_deg", "tv_Phi",
    "fer_saturation_time_s", "wall_time_s")
_WORSE_SMALLER = ("alpha_band_margin_deg",)


def run_metrics(result):
    """Metrics of one run (keys: :data:`METRIC_KEYS`, see the module docstring).

    Parameters
    ----------
    result : RunResult
        From :mod:`ahv_analysis.comparison.runs` or
        :func:`~ahv_analysis.controllers.closedloop.simulate`.

    Returns
    -------
    dict
        JSON-ready.
    """
    resp = result.response
    scenario = result.closed_loop.scenario
    t = np.asarray(resp.time, dtype=float)
    sig = _Signals(resp)
    out = {"completed": bool(result.completed), "stop_time_s": float(t[-1]),
           "diagnostic": None if result.diagnostic is None
           else result.diagnostic.get("message"),
           "stopped_loop": None if result.diagnostic is None
           else result.diagnostic.get("loop")}

    e_V = sig["V"] - sig["V_ref"]
    beta_V = _bound(scenario.beta_V, t)
    out["max_ratio_eV_betaV"], out["first_breach_V_s"] = _ratio_and_breach(e_V, beta_V, t)
    e_g = sig["gamma"] - sig["gamma_ref"]
    beta_g = _bound(scenario.beta_gamma, t)
    out["max_ratio_egamma_betagamma"], out["first_breach_gamma_s"] = \
        _ratio_and_breach(e_g, beta_g, t)
    alpha_nom = np.array([scenario.alpha_nom(ti) for ti in t])
    band = beta_g + _bound(scenario.beta_alpha, t)
    margin = np.minimum(sig["alpha"] - (alpha_nom - band), alpha_nom + band - sig["alpha"])
    out["alpha_band_margin_deg"] = math.degrees(float(np.min(margin)))
    outside = np.nonzero(margin <= 0.0)[0]
    out["first_breach_alpha_s"] = float(t[outside[0]]) if outside.size else None
    for key, name in (("max_ratio_ealpha_betaalpha", "e_alpha_nor"),
                      ("max_ratio_eQ_betaQ", "e_Q_nor")):
        y = sig.get(name)
        out[key] = None if y is None else float(np.max(np.abs(y)))
    ratios = [out[k] for k in ("max_ratio_eV_betaV", "max_ratio_egamma_betagamma",
                               "max_ratio_ealpha_betaalpha", "max_ratio_eQ_betaQ")
              if out[k] is not None]
    out["all_held"] = bool(result.completed and all(r < 1.0 for r in ratios)
                           and out["alpha_band_margin_deg"] > 0.0)

    out["rms_eV_ftps"] = _rms(e_V, t)
    late = t >= 10.0
    out["max_abs_eV_after_10s_ftps"] = float(np.max(np.abs(e_V[late]))) if np.any(late) \
        else None
    out["final_abs_eV_ftps"] = float(abs(e_V[-1]))
    out["rms_egamma_deg"] = math.degrees(_rms(e_g, t))
    h_err = sig["h"] - sig["h_ref"]
    out["max_abs_h_error_ft"] = float(np.max(np.abs(h_err)))
    out["final_V_error_ftps"] = float(sig["V"][-1] - sig["V_des"][-1])
    out["final_h_error_ft"] = float(h_err[-1])

    dc, de = sig["delta_c"], sig["delta_e"]
    out["peak_abs_delta_c_deg"] = math.degrees(float(np.max(np.abs(dc))))
    out["peak_abs_delta_e_deg"] = math.degrees(float(np.max(np.abs(de))))
    out["peak_Phi_com"] = float(np.max(sig["Phi_com"]))
    out["tv_delta_c_deg"] = math.degrees(float(np.sum(np.abs(np.diff(dc)))))
    out["tv_delta_e_deg"] = math.degrees(float(np.sum(np.abs(np.diff(de)))))
    out["tv_Phi"] = float(np.sum(np.abs(np.diff(sig["Phi"]))))
    cool = result.closed_loop.plant_set["Phi_cool"]
    # A command exactly at a limit is not clipped; 1e-9 separates the two.
    sat = (sig["Phi_com"] > sig["Phi_choke"] + 1e-9) | (sig["Phi_com"] < cool - 1e-9)
    dt = np.diff(t)
    out["fer_saturation_time_s"] = float(np.sum(dt[sat[:-1]])) if t.size > 1 else 0.0
    out["wall_time_s"] = float(result.wall_time_s)
    out["nfev"] = int(result.nfev)
    return out


def aggregate_metrics(metrics):
    """Summary over several runs (the perturbed cases of one controller).

    Parameters
    ----------
    metrics : sequence of dict
        :func:`run_metrics` of each run.

    Returns
    -------
    dict
        ``runs``; counts ``completed``, ``all_held``, ``V_held``, ``gamma_held``,
        ``alpha_band_held`` (no breach on the run's output grid; a run the bound monitor
        stopped counts in ``completed`` and ``all_held`` only), ``stopped`` (runs the
        bound monitor stopped); ``earliest_breach_V_s``, ``earliest_breach_gamma_s``,
        ``earliest_breach_alpha_s`` (``None``: held in every run); and for each
        numeric metric ``<key>_median`` and ``<key>_worst`` (largest, or smallest for
        ``alpha_band_margin_deg``), ``None`` where no run has the value.
    """
    metrics = list(metrics)
    out = {"runs": len(metrics)}
    out["completed"] = sum(m["completed"] for m in metrics)
    out["all_held"] = sum(m["all_held"] for m in metrics)
    out["V_held"] = sum(m["first_breach_V_s"] is None for m in metrics)
    out["gamma_held"] = sum(m["first_breach_gamma_s"] is None for m in metrics)
    out["alpha_band_held"] = sum(m["first_breach_alpha_s"] is None for m in metrics)
    out["stopped"] = sum(m["stopped_loop"] is not None for m in metrics)
    for loop in ("V", "gamma", "alpha"):
        times = [m[f"first_breach_{loop}_s"] for m in metrics
                 if m[f"first_breach_{loop}_s"] is not None]
        out[f"earliest_breach_{loop}_s"] = min(times) if times else None
    for key in _WORSE_LARGER + _WORSE_SMALLER:
        values = [m[key] for m in metrics if m[key] is not None]
        if not values:
            out[f"{key}_median"] = out[f"{key}_worst"] = None
            continue
        out[f"{key}_median"] = float(np.median(values))
        out[f"{key}_worst"] = float(min(values) if key in _WORSE_SMALLER else max(values))
    return out


class _Signals:
    """Named outputs of a response as float arrays."""

    def __init__(self, response):
        self._labels = list(response.output_labels)
        self._outputs = response.outputs

    def get(self, name):
        if name not in self._labels:
            return None
        return np.asarray(self._outputs[self._labels.index(name)], dtype=float)

    def __getitem__(self, name):
        value = self.get(name)
        if value is None:
            raise ValueError(f"run metrics need the signal {name!r}, which the closed "
                             f"loop does not output (outputs: {', '.join(self._labels)})")
        return value


def _bound(perf, t):
    return (perf.w0 - perf.winf) * np.exp(-perf.tau * t) + perf.winf


def _ratio_and_breach(error, beta, t):
    ratio = np.abs(error) / beta
    above = np.nonzero(ratio >= 1.0)[0]
    return float(np.max(ratio)), (float(t[above[0]]) if above.size else None)


def _rms(y, t):
    if t.size < 2 or t[-1] <= t[0]:
        return float(abs(y[0]))
    return float(math.sqrt(np.trapezoid(y * y, t) / (t[-1] - t[0])))
