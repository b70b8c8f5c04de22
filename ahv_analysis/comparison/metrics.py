"""Metrics of the comparison runs: the run metrics of :mod:`ahv_analysis.metrics`.

Every controller's run is measured by :func:`ahv_analysis.metrics.run_metrics` (the keys
and how each is computed are tabled there): the prescribed bounds are checked from the
plant's and the governors' signals with the scenario's performance functions, so a
controller that knows nothing of the bounds (LQR) is measured exactly as the
prescribed-performance laws are, and every peak, margin, breach and saturation time is
located on the run's trajectory, not read from its output samples.

:func:`aggregate_metrics` summarises the perturbed runs of one controller.
"""

from collections.abc import Iterable, Mapping
from typing import Any

import numpy as np

from ahv_analysis.metrics import METRIC_KEYS, METRICS, run_metrics

__all__ = ["run_metrics", "METRIC_KEYS", "aggregate_metrics", "AGGREGATED_KEYS"]

# Numeric metrics aggregated over runs, with the direction in which a value is worse.
AGGREGATED_KEYS = {m.key: m.worse for m in METRICS if m.worse in ("max", "min")}


def aggregate_metrics(metrics: Iterable[Mapping[str, Any]]) -> dict[str, Any]:
    """Summary over several runs (the perturbed cases of one controller).

    Parameters
    ----------
    metrics : sequence of dict
        :func:`run_metrics` of each run.

    Returns
    -------
    dict
        ``runs``; counts ``completed``, ``all_bounds_held``, ``mission_completed``,
        ``held_and_mission_completed`` (a failed mission is a failure whatever the
        bounds did), ``V_held``,
        ``gamma_held``, ``alpha_band_held`` (no breach; a run the bound monitor stopped
        counts in ``completed`` and ``all_bounds_held`` only), ``stopped`` (runs the
        bound monitor stopped); ``earliest_breach_V_s``, ``earliest_breach_gamma_s``,
        ``earliest_breach_alpha_s`` (``None``: held in every run); and for each metric
        of :data:`AGGREGATED_KEYS` ``<key>_median`` and ``<key>_worst`` (largest, or
        smallest where a smaller value is worse, e.g. ``alpha_band_margin_deg``),
        ``None`` where no run has the value.
    """
    metrics = list(metrics)
    out = {"runs": len(metrics)}
    out["completed"] = sum(m["completed"] for m in metrics)
    out["all_bounds_held"] = sum(m["all_bounds_held"] for m in metrics)
    out["mission_completed"] = sum(bool(m.get("mission_completed")) for m in metrics)
    out["held_and_mission_completed"] = sum(
        bool(m["all_bounds_held"] and m.get("mission_completed")) for m in metrics)
    out["V_held"] = sum(m["first_breach_V_s"] is None for m in metrics)
    out["gamma_held"] = sum(m["first_breach_gamma_s"] is None for m in metrics)
    out["alpha_band_held"] = sum(m["first_breach_alpha_s"] is None for m in metrics)
    out["stopped"] = sum(m["stopped_loop"] is not None for m in metrics)
    for loop in ("V", "gamma", "alpha"):
        times = [m[f"first_breach_{loop}_s"] for m in metrics
                 if m[f"first_breach_{loop}_s"] is not None]
        out[f"earliest_breach_{loop}_s"] = min(times) if times else None
    for key, worse in AGGREGATED_KEYS.items():
        values = [m[key] for m in metrics if m.get(key) is not None]
        if not values:
            out[f"{key}_median"] = out[f"{key}_worst"] = None
            continue
        out[f"{key}_median"] = float(np.median(values))
        out[f"{key}_worst"] = float(min(values) if worse == "min" else max(values))
    return out
