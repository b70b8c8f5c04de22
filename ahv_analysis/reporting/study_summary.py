"""The summary of a Monte Carlo study's runs, aggregated one chunk at a time: :class:`StudySummary`.

Counts, worst cases, failures, extremes and means exact; quantiles and Spearman rank
correlations exact up to :data:`EXACT_RUNS` completed runs, bounded beyond (a KLL
sketch, the first runs).  The keys of the summary: the module docstring of
:mod:`ahv_analysis.reporting.robustness`, which writes it as ``summary.json``.
"""

import math

import numpy as np

from ahv_analysis.reporting.probability import (CONFIDENCE, FAILURE_KINDS, failure_flags,
                                                failure_probabilities,
                                                runs_for_zero_failures)

__all__ = ["summarize_study", "StudySummary", "EXACT_RUNS", "SKETCH_K", "WORST_METRICS"]

# metric -> "max" or "min": the direction in which it gets worse
WORST_METRICS = {
    "max_ratio_eV_betaV": "max",
    "max_ratio_egamma_betagamma": "max",
    "max_ratio_ealpha_betaalpha": "max",
    "max_ratio_eQ_betaQ": "max",
    "alpha_band_margin_deg": "min",
    "max_abs_delta_c_deg": "max",
    "max_abs_delta_e_deg": "max",
}
_DISTRIBUTED = tuple(WORST_METRICS) + ("t_precision_V_s", "final_abs_eV_ftps")
_TOP = 5


#: Up to this many completed runs the quantiles and the rank correlations are exact
#: (every run's value is kept); beyond it the quantiles come from a KLL sketch of every
#: completed run (:data:`SKETCH_K`) and the rank correlations from the first
#: ``EXACT_RUNS`` completed runs, a uniform sample since every run is an independent
#: draw.  Counts, extremes, worst cases, means and failures are always exact.
EXACT_RUNS = 50_000
#: Size parameter ``k`` of the quantile sketches: normalized rank error 0.07 % at 99 %
#: confidence, about 90 kB a metric.
SKETCH_K = 4096


def summarize_study(table, study):
    """The robustness summary of a study (keys of the module table).

    Parameters
    ----------
    table : pandas.DataFrame or iterable of pandas.DataFrame
        One row per run (:func:`~ahv_analysis.simulation.montecarlo.read_results`), or
        the study's runs chunk by chunk in run order
        (:func:`~ahv_analysis.simulation.montecarlo.iter_results`), which keeps the
        memory bounded whatever the number of runs (:class:`StudySummary`).
    study : dict
        The study's ``study.json`` (:func:`~ahv_analysis.simulation.montecarlo.read_study`).

    Returns
    -------
    dict
        JSON-ready (no NaN).
    """
    summary = StudySummary(study)
    for frame in _frames(table):
        summary.add(frame)
    return summary.result()


class StudySummary:
    """The summary of :func:`summarize_study`, fed one chunk of runs at a time.

    Counts, worst cases, failures, minima, maxima and means are updated chunk by
    chunk; the quantiles and the rank correlations (``sensitivity``) are exact up to
    :data:`EXACT_RUNS` completed runs and bounded beyond (see there), so the memory
    does not grow with the number of runs past that.  Chunks must come in run order
    (a worst case that ties keeps the first run, as over the whole table).

    Parameters
    ----------
    study : dict
        The study's ``study.json``.
    exact_runs : int, optional
        Override of :data:`EXACT_RUNS`.
    """

    def __init__(self, study, *, exact_runs=None):
        self.study = study
        self.exact_runs = EXACT_RUNS if exact_runs is None else int(exact_runs)
        self.counts = dict.fromkeys(
            ("runs", "runs_completed", "runs_all_bounds_held", "runs_alpha_band_held",
             "runs_surface_limit_exceeded", "runs_bounds_held_only_beyond_surface_limit",
             "runs_bounds_held_within_surface_limit", "runs_mission_completed",
             "runs_fer_saturated_at_end", "runs_held_and_mission_completed"), 0)
        self.worst = {}             # metric -> (value, case)
        self.failures = []
        self.failure_counts = dict.fromkeys(FAILURE_KINDS, 0)
        self.rss = None
        self.chunks = 0
        self.moments = {m: [0, [], math.inf, -math.inf] for m in _DISTRIBUTED}
        self.exact = {m: [] for m in _DISTRIBUTED}
        self.sketch = {}
        self.sample = []            # the first exact_runs completed runs (sensitivity)
        self.sampled = 0

    def add(self, table):
        """Take one chunk of runs (a ``pandas.DataFrame``, columns of the report)."""
        self.chunks += 1
        held = _flag(table, "all_bounds_held")
        beyond = _flag(table, "surface_limit_exceeded")
        completed = table["status"] == "completed"
        margin = table["alpha_band_margin_deg"].astype(float)
        c = self.counts
        c["runs"] += int(len(table))
        c["runs_completed"] += int(completed.sum())
        c["runs_all_bounds_held"] += int(held.sum())
        c["runs_alpha_band_held"] += int((completed & (margin > 0.0)).sum())
        c["runs_surface_limit_exceeded"] += int(beyond.sum())
        c["runs_bounds_held_only_beyond_surface_limit"] += int((held & beyond).sum())
        c["runs_bounds_held_within_surface_limit"] += int((held & ~beyond).sum())
        mission = _flag(table, "mission_completed") if "mission_completed" in table \
            else completed
        c["runs_mission_completed"] += int(mission.sum())
        if "fer_saturated_at_end" in table:
            c["runs_fer_saturated_at_end"] += int(_flag(table, "fer_saturated_at_end").sum())
        c["runs_held_and_mission_completed"] += int((held & mission).sum())
        for kind, flags in failure_flags(table).items():
            self.failure_counts[kind] += int(flags.sum())
        flown = table[completed]
        for metric, direction in WORST_METRICS.items():
            values = flown[metric].astype(float)
            if not values.notna().any():
                continue
            idx = values.idxmax() if direction == "max" else values.idxmin()
            value = float(values[idx])
            known = self.worst.get(metric)
            if known is None or (value > known[0] if direction == "max"
                                 else value < known[0]):
                self.worst[metric] = (value, _case(flown.loc[idx], metric))
        for metric in _DISTRIBUTED:
            values = flown[metric].astype(float).dropna().to_numpy()
            if not values.size:
                continue
            n, sums, lo, hi = self.moments[metric]
            self.moments[metric] = [n + values.size, sums + [math.fsum(values)],
                                    min(lo, float(values.min())),
                                    max(hi, float(values.max()))]
            if metric not in self.sketch:
                import datasketches

                self.sketch[metric] = datasketches.kll_doubles_sketch(SKETCH_K)
            self.sketch[metric].update(np.array(values, dtype=np.float64, order="C"))
            if self.exact[metric] is not None:
                self.exact[metric].append(values)
                if self.moments[metric][0] > self.exact_runs:
                    self.exact[metric] = None       # from here on: the sketch
        if self.sampled < self.exact_runs and len(flown):
            take = flown.iloc[:self.exact_runs - self.sampled]
            keep = list(WORST_METRICS) + [
                col for col in take.columns if col.startswith(("d_", "tv_amp_"))]
            self.sample.append(take[keep])
            self.sampled += len(take)
        failed = table.loc[table["status"] != "completed",
                           ["run", "seed", "status", "stop_time_s", "stop_loop",
                            "diagnostic"]]
        self.failures += [
            {"run": int(r.run), "seed": int(r.seed), "status": r.status,
             "stop_time_s": _num(r.stop_time_s), "stop_loop": _text(r.stop_loop),
             "diagnostic": _text(r.diagnostic)} for r in failed.itertuples()]
        rss = table["worker_rss_mb"].astype(float)
        if rss.notna().any():
            self.rss = max(float(rss.max()), self.rss or -math.inf)

    def result(self):
        """The summary dictionary (keys of the module table)."""
        import pandas as pd

        study, scenario = self.study, self.study["scenario"]
        out = dict(self.counts)
        out["surface_limit_deg"] = float(scenario["surface_limit_deg"])
        for metric in WORST_METRICS:
            key = "worst_" + metric.removeprefix("max_") if metric.startswith("max_ratio") \
                else f"worst_{metric}"
            out[key] = self.worst[metric][0] if metric in self.worst else None
        out["worst_cases"] = {m: self.worst[m][1] for m in WORST_METRICS
                              if m in self.worst}
        sample = pd.concat(self.sample, ignore_index=True) if self.sample else \
            pd.DataFrame(columns=list(WORST_METRICS))
        out["sensitivity"] = _sensitivity(sample)
        out["distributions"] = {m: self._quantiles(m) for m in _DISTRIBUTED}
        out["failures"] = list(self.failures)
        out["failure_probability"] = failure_probabilities(self.failure_counts,
                                                           self.counts["runs"])
        target = self.study.get("target_p")
        out["runs_needed_for_target_p"] = None if target is None else {
            "target_p": float(target), "confidence": CONFIDENCE,
            "runs": runs_for_zero_failures(float(target))}
        sessions = study.get("sessions", [])
        wall = float(sum(s["wall_time_s"] for s in sessions))
        computed = int(sum(s["runs_computed"] for s in sessions))
        out["wall_time_s"] = wall
        out["runs_per_second"] = computed / wall if computed and wall > 0 else None
        out["engine"] = study["engine"]
        out["seed"] = int(study["seed"])
        out["uncertainty"] = float(scenario["uncertainty"])
        out["time_varying"] = bool(scenario["time_varying"])
        out["duration_s"] = float(scenario["duration"])
        out["max_worker_rss_mb"] = self.rss
        exact = all(v is not None for v in self.exact.values())
        out["aggregation"] = {
            "chunks": self.chunks,
            "exact_quantiles": exact,
            "quantile_rank_error": 0.0 if exact else _rank_error(),
            "sensitivity_runs": int(len(sample)),
        }
        return out

    def _quantiles(self, metric):
        n, sums, lo, hi = self.moments[metric]
        if n == 0:
            return None
        exact = self.exact[metric]
        if exact is not None:
            values = np.concatenate(exact)
            q = np.quantile(values, [0.0, 0.05, 0.5, 0.95, 1.0])
            mean = float(_mean(values))
        else:
            q = [lo, *self.sketch[metric].get_quantiles([0.05, 0.5, 0.95]), hi]
            mean = math.fsum(sums) / n
        return {"min": float(q[0]), "p05": float(q[1]), "p50": float(q[2]),
                "p95": float(q[3]), "max": float(q[4]), "mean": mean}


def _mean(values):
    """The mean as ``pandas.Series.mean`` gives it (the exact summaries use it)."""
    import pandas as pd

    return pd.Series(values).mean()


def _rank_error():
    import datasketches

    return float(datasketches.kll_doubles_sketch.get_normalized_rank_error(SKETCH_K,
                                                                           False))


def _frames(table):
    """A table, or an iterable of chunk tables, as an iterable of tables."""
    import pandas as pd

    return [table] if isinstance(table, pd.DataFrame) else table


def _flag(table, column):
    """A boolean column with missing values (runs that could not start) as False."""
    return table[column].map(lambda v: bool(v) if v is not None and v == v else False)


def _case(row, metric):
    deviations = {c[2:]: float(row[c]) for c in row.index if c.startswith("d_")}
    top = sorted(deviations, key=lambda k: -abs(deviations[k]))[:_TOP]
    return {"run": int(row["run"]), "seed": int(row["seed"]),
            "value": float(row[metric]), "status": row["status"],
            "largest_deviations": {k: deviations[k] for k in top}}


def _sensitivity(table):
    drawn = [c for c in table.columns if c.startswith(("d_", "tv_amp_"))
             and table[c].astype(float).nunique() > 1]
    out = {}
    if len(table) < 3 or not drawn:
        return out
    for metric in WORST_METRICS:
        values = table[metric].astype(float)
        if values.nunique() < 2:
            continue
        rho = table[drawn].astype(float).corrwith(values, method="spearman").dropna()
        top = rho.abs().sort_values(ascending=False).index[:_TOP]
        out[metric] = [{"coefficient": name, "spearman": float(rho[name])}
                       for name in top]
    return out


def _num(value):
    return None if value is None or value != value else float(value)


def _text(value):
    # pandas string columns hold a missing value as NaN
    return None if value is None or value != value else str(value)
