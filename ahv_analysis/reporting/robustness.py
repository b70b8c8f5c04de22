"""The robustness report of a Monte Carlo study: its summary.json, figures and worst-case reruns.

From the table of a study (:func:`~ahv_analysis.simulation.montecarlo.read_results`)
:func:`summarize_study` counts the runs that kept every prescribed bound and the AoA
band, and separates those that did so only with a surface deflection beyond the
stated physical limit (the laws of An et al. 2020 assume unlimited deflection, so a
run with -20 % lift and +20 % drag can ask for absurd angles).  It names the worst
margins and the perturbations that produced them, and gives the distributions of the
metrics and their rank correlation with each drawn coefficient.

Worst cases, distributions and correlations are taken over the runs that completed:
a run that stopped (a bound reached, or the solver failing as the commanded
deflections diverge) is counted and listed under ``failures`` with its diagnostic
instead, so that its metrics up to the stop do not pass for margins of a flight.

Keys of ``summary.json`` (stable):

==============================================  ====================================================
key                                             meaning
==============================================  ====================================================
``runs``                                        runs in the study
``runs_completed``                              runs that reached the scenario's duration
``runs_all_bounds_held``                        every ratio ``|e|/beta < 1`` and the AoA inside its
                                                band, over the whole run (``all_bounds_held``)
``runs_alpha_band_held``                        completed with a positive AoA band margin
``runs_surface_limit_exceeded``                 a surface went beyond ``surface_limit_deg``
``runs_bounds_held_only_beyond_surface_limit``  held every bound, but only with a deflection beyond
                                                the limit
``runs_bounds_held_within_surface_limit``       held every bound within the limit
``runs_mission_completed``                      completed the mission (``mission_completed``:
                                                saturation over, V and h at the filtered
                                                commands at the end)
``runs_fer_saturated_at_end``                   the FER still saturated at the end
``runs_held_and_mission_completed``             held every bound and completed the mission: a
                                                run that held its bounds but failed the mission
                                                is a failure
``failure_probability``                         per failure kind (``bound_reached``,
                                                ``mission_not_completed``, ``limit_reached``,
                                                ``diverged``, ``any``;
                                                :mod:`ahv_analysis.reporting.probability`):
                                                ``estimate``, ``lower``, ``upper`` (two-sided
                                                95 % Clopper-Pearson), ``confidence``, ``runs``,
                                                ``failures``, ``upper_one_sided`` (with zero
                                                failures: ``1 - 0.05^(1/runs)``, else null)
``runs_needed_for_target_p``                    with ``montecarlo --target-p P``: ``target_p``,
                                                ``confidence``, ``runs`` (zero-failure runs that
                                                show ``p < P``); null otherwise
``surface_limit_deg``                           the stated physical deflection limit [deg]
``worst_ratio_eV_betaV``                        largest ``max |e_V| / beta_V`` over the completed
                                                runs
``worst_ratio_egamma_betagamma``                largest ``max |e_gamma| / beta_gamma``
``worst_ratio_ealpha_betaalpha``                largest ``max |e_alpha| / beta_alpha``
``worst_ratio_eQ_betaQ``                        largest ``max |e_Q| / beta_Q``
``worst_alpha_band_margin_deg``                 smallest AoA band margin [deg] (< 0: left the band)
``worst_max_abs_delta_c_deg``                   largest canard deflection [deg]
``worst_max_abs_delta_e_deg``                   largest elevator deflection [deg]
``worst_cases``                                 per worst-case metric: ``run``, ``seed``, ``value``,
                                                ``status`` and ``largest_deviations`` (the five
                                                coefficients drawn farthest from nominal)
``sensitivity``                                 per metric: the five coefficients of largest
                                                Spearman rank correlation with it
``distributions``                               per metric: ``min``, ``p05``, ``p50``, ``p95``,
                                                ``max``, ``mean``
``failures``                                    runs that stopped or could not start: ``run``,
                                                ``seed``, ``status``, ``stop_time_s``,
                                                ``stop_loop``, ``diagnostic``
``wall_time_s``                                 wall time of the sessions that computed the runs [s]
``runs_per_second``                             runs computed / ``wall_time_s`` (null if none)
``engine``                                      simulator of the runs (``fast``,
                                                ``compiled-iosys`` or ``reference``)
``seed``                                        the study's seed
``uncertainty``                                 the relative range of the draws
``time_varying``                                whether the draws vary in time
``duration_s``                                  the simulated duration of each run [s]
``max_worker_rss_mb``                           largest worker resident memory seen [MB]
``missing_values``                              ``count`` of the numbers that were not finite
                                                (NaN, infinite) and are written as null (the
                                                file is strict JSON), and the first
                                                ``keys`` among them (at most 20)
``aggregation``                                 how the summary was aggregated: ``chunks`` (tables
                                                read one at a time), ``exact_quantiles`` (every
                                                value kept: at most ``EXACT_RUNS`` completed
                                                runs), ``quantile_rank_error`` (0, or the KLL
                                                sketch's normalized rank error at 99 %),
                                                ``sensitivity_runs`` (the completed runs the
                                                rank correlations are over)
==============================================  ====================================================

The report reads a study one chunk file at a time
(:func:`~ahv_analysis.simulation.montecarlo.iter_results`, only the columns it uses)
and aggregates as it goes (:class:`StudySummary`), so its memory does not grow with
the number of runs: counts, worst cases, failures, extremes and means are exact;
the quantiles and the Spearman correlations are exact up to :data:`EXACT_RUNS`
completed runs; beyond, the quantiles come from a KLL sketch of every completed run
(Apache DataSketches, :data:`SKETCH_K`) and the correlations from the first
:data:`EXACT_RUNS` completed runs, each an independent draw.
"""

import json
import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg", force=False)
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from ahv_analysis.outputs import (atomic_savefig, atomic_write_text,  # noqa: E402
                                  finite_or_null)
from ahv_analysis.reporting.study_summary import (  # noqa: E402
    _DISTRIBUTED, EXACT_RUNS, SKETCH_K, WORST_METRICS, StudySummary, _flag, summarize_study)
from ahv_analysis.reporting.summary import signal  # noqa: E402
from ahv_analysis.simulation.montecarlo import (iter_results, read_study,  # noqa: E402
                                                result_columns, simulator)
from ahv_analysis.controllers.scenario import Scenario  # noqa: E402

__all__ = ["summarize_study", "StudySummary", "EXACT_RUNS", "SKETCH_K",
           "rerun_worst_cases", "figure_histograms", "report_columns",
           "figure_sensitivity", "figure_worst_cases", "write_robustness_report",
           "WORST_METRICS"]

# histogram panels: (metric, label, reference line or None, scale).  The normalized
# errors are drawn on a logarithmic axis: their maxima span decades (|e_alpha|/beta_alpha
# is ~1e-4, the bound is 1), and on a linear axis beside the bound their bars are
# hair-thin.
_PANELS = (
    ("max_ratio_eV_betaV", r"max $|e_V|/\beta_V$", 1.0, "log"),
    ("max_ratio_egamma_betagamma", r"max $|e_\gamma|/\beta_\gamma$", 1.0, "log"),
    ("max_ratio_ealpha_betaalpha", r"max $|e_\alpha|/\beta_\alpha$", 1.0, "log"),
    ("max_ratio_eQ_betaQ", r"max $|e_Q|/\beta_Q$", 1.0, "log"),
    ("alpha_band_margin_deg", r"AoA band margin [deg]", 0.0, "linear"),
    ("t_precision_V_s", r"time to $|e_V| < 5$ ft/s [s]", None, "linear"),
    ("max_abs_delta_c_deg", r"peak $|\delta_c|$ [deg]", "limit", "linear"),
    ("max_abs_delta_e_deg", r"peak $|\delta_e|$ [deg]", "limit", "linear"),
)


def rerun_worst_cases(summary, study, *, engine=None, max_failures=3):
    """Simulate again the runs of the worst margins and the first stopped runs.

    Parameters
    ----------
    summary : dict
        From :func:`summarize_study` (its ``worst_cases`` and ``failures``).
    study : dict
        The study's ``study.json``.
    engine : {"fast", "compiled-iosys", "reference"}, optional
        Simulator (default: the study's).
    max_failures : int, optional
        How many of the runs that stopped to fly again (those that could not start
        have no trajectory to draw).

    Returns
    -------
    dict of str to RunResult
        By label ``run <i>: worst <metric>`` or ``run <i>: stopped``; a run worst in
        several metrics is simulated once, under the label of its first metric.
    """
    simulate = simulator(engine or study["engine"], study.get("controller", "tangent"))
    base = Scenario(**study["scenario"])
    labels, seen = {}, set()
    for metric, case in summary["worst_cases"].items():
        if case["run"] not in seen:
            seen.add(case["run"])
            labels[f"run {case['run']}: worst {metric}"] = case["seed"]
    stopped = [f for f in summary["failures"] if f["status"] == "stopped"]
    for failure in stopped[:max_failures]:
        labels[f"run {failure['run']}: stopped"] = failure["seed"]
    return {label: simulate(base.replace(seed=int(seed))) for label, seed in labels.items()}


def figure_histograms(table, *, surface_limit_deg):
    """Histograms of the metrics of the completed runs, stacked by surface-limit status.

    About ``sqrt(runs)`` bins (8 to 30) span the data; the axis is widened to show the
    panel's reference line (bound, band edge or surface limit); a metric with one value in every run
    is written in its panel instead of drawn as a single bar.

    Parameters
    ----------
    table : pandas.DataFrame or callable
        One row per run, or a function returning the study's runs chunk by chunk
        (``lambda: iter_results(folder, columns)``): it is called twice, once for the
        range of each metric and once for the counts, so the memory stays bounded
        whatever the number of runs.
    surface_limit_deg : float
        Stated physical deflection limit [deg], drawn on the deflection panels.

    Returns
    -------
    matplotlib.figure.Figure
    """
    chunks = table if callable(table) else (lambda: [table])
    # pass 1: per panel, the number of values, their range and smallest positive one
    ranges = {metric: [0, math.inf, -math.inf, math.inf] for metric, *_ in _PANELS}
    runs = completed = 0
    for frame in chunks():
        runs += len(frame)
        flown = frame[frame["status"] == "completed"]
        completed += len(flown)
        for metric, r in ranges.items():
            data = flown[metric].astype(float).dropna().to_numpy()
            if data.size:
                r[0] += data.size
                r[1], r[2] = min(r[1], data.min()), max(r[2], data.max())
                positive = data[data > 0]
                if positive.size:
                    r[3] = min(r[3], positive.min())
    bins = {metric: _bins(ranges[metric], scale) for metric, _, _, scale in _PANELS
            if ranges[metric][0] and ranges[metric][1] < ranges[metric][2]}
    # pass 2: the counts, within the surface limit and beyond it
    counts = {metric: np.zeros((2, b.size - 1)) for metric, b in bins.items()}
    if bins:
        for frame in chunks():
            flown = frame[frame["status"] == "completed"]
            beyond = _flag(flown, "surface_limit_exceeded")
            for metric, edges in bins.items():
                values = flown[metric].astype(float)
                for row, part in enumerate((values[~beyond], values[beyond])):
                    counts[metric][row] += np.histogram(part.dropna().to_numpy(),
                                                        edges)[0]
    fig, axes = plt.subplots(2, 4, figsize=(14.0, 6.4), layout="constrained")
    for ax, (metric, label, ref, scale) in zip(axes.flat, _PANELS):
        line = surface_limit_deg if ref == "limit" else ref
        ax.set_xlabel(label)
        n, lo, hi, _ = ranges[metric]
        if n == 0:
            ax.text(0.5, 0.5, "no completed run", ha="center", va="center",
                    transform=ax.transAxes)
            continue
        if metric not in bins:
            ax.text(0.5, 0.5, f"all {n} runs: {lo:.4g}", ha="center",
                    va="center", transform=ax.transAxes)
            ax.set_yticks([])
            continue
        edges = bins[metric]
        left = edges[:-1]
        ax.hist([left, left], bins=edges, weights=list(counts[metric]), stacked=True,
                color=["C0", "C3"], edgecolor="white", linewidth=0.4,
                label=["within surface limit", "beyond surface limit"])
        ax.set_xscale(scale)
        if line is not None:
            ax.axvline(line, color="k", ls="--", lw=1.0)
            _include(ax, line, scale)
    for row in axes:
        row[0].set_ylabel("runs")
    handles, labels = axes[0, 0].get_legend_handles_labels()
    if handles:
        fig.legend(handles, labels, loc="outside lower center", ncols=2)
    fig.suptitle(f"Monte Carlo: the {completed} completed runs of {runs} (dashed: "
                 f"bound, band edge or ±{surface_limit_deg:g}° limit)")
    return fig


def figure_sensitivity(summary):
    """Rank correlation of each worst-case metric with its most influential draws.

    Parameters
    ----------
    summary : dict
        From :func:`summarize_study` (its ``sensitivity``).

    Returns
    -------
    matplotlib.figure.Figure
    """
    metrics = [m for m in WORST_METRICS if summary["sensitivity"].get(m)]
    fig, axes = plt.subplots(1, max(1, len(metrics)), figsize=(2.6 * max(1, len(metrics)),
                             3.2), layout="constrained", squeeze=False)
    for ax, metric in zip(axes[0], metrics):
        entries = summary["sensitivity"][metric]
        names = [e["coefficient"] for e in entries]
        rho = [e["spearman"] for e in entries]
        ax.barh(range(len(names)), rho, color=["C3" if r > 0 else "C0" for r in rho])
        ax.set_yticks(range(len(names)), names, fontsize="small")
        ax.invert_yaxis()
        ax.set_xlim(-1.0, 1.0)
        ax.axvline(0.0, color="k", lw=0.6)
        ax.set_title(metric, fontsize="small")
        ax.set_xlabel(r"Spearman $\rho$ [-]")
    fig.suptitle("Which drawn coefficients drive the worst margins")
    return fig


def figure_worst_cases(results, *, surface_limit_deg):
    """The worst-case runs drawn: normalized errors, AoA band margin, deflections.

    Parameters
    ----------
    results : dict of str to RunResult
        From :func:`rerun_worst_cases`.
    surface_limit_deg : float
        Stated physical deflection limit [deg].

    Returns
    -------
    matplotlib.figure.Figure
    """
    fig, axes = plt.subplots(5, 1, figsize=(8.0, 11.0), sharex=True, layout="constrained")
    deg = 180.0 / math.pi
    for k, (label, result) in enumerate(results.items()):
        resp, color = result.response, f"C{k % 10}"
        t = resp.time
        for ax, name in zip(axes[:2], ("e_V_nor", "e_gamma_nor")):
            y = signal(resp, name)
            if y is not None:
                ax.plot(t, y, color=color, label=label)
        alpha, lo, hi = (signal(resp, n) for n in ("alpha", "alpha_lo", "alpha_hi"))
        if alpha is not None and lo is not None and hi is not None:
            axes[2].plot(t, np.minimum(alpha - lo, hi - alpha) * deg, color=color)
        for ax, name in zip(axes[3:], ("delta_c", "delta_e")):
            y = signal(resp, name)
            if y is not None:
                ax.plot(t, y * deg, color=color)
    for ax in axes[:2]:
        ax.axhline(1.0, color="k", ls="--", lw=0.8)
        ax.axhline(-1.0, color="k", ls="--", lw=0.8)
    axes[2].axhline(0.0, color="k", ls="--", lw=0.8)
    for ax in axes[3:]:
        ax.axhline(surface_limit_deg, color="r", ls=":", lw=0.8)
        ax.axhline(-surface_limit_deg, color="r", ls=":", lw=0.8)
    for ax, label in zip(axes, (r"$e_V/\beta_V$ [-]", r"$e_\gamma/\beta_\gamma$ [-]",
                                "AoA band margin [deg]", r"$\delta_c$ [deg]",
                                r"$\delta_e$ [deg]")):
        ax.set_ylabel(label)
    axes[-1].set_xlabel("time $t$ [s]")
    if results:
        axes[0].legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize="small")
    axes[0].set_title("Worst-case runs, simulated again")
    return fig


_TOP_MISSING = 20


def write_robustness_report(out_dir, *, rerun_worst=True, engine=None, target_p=None):
    """Write ``summary.json`` and the figures of a study folder.

    Parameters
    ----------
    out_dir : path-like
        A study folder (:func:`~ahv_analysis.simulation.montecarlo.run_montecarlo`).
    rerun_worst : bool, optional
        Simulate the worst cases again and draw them (``worst_cases.png``).
    engine : {"fast", "compiled-iosys", "reference"}, optional
        Simulator of the reruns (default: the study's).
    target_p : float, optional
        A failure probability to show: ``runs_needed_for_target_p`` gives the runs
        without a failure that would show ``p < target_p`` at 95 % confidence.

    Returns
    -------
    dict
        The summary written (keys of the module table).
    """
    out = Path(out_dir)
    study = read_study(out)
    columns = report_columns(study["scenario"]["params"])

    def chunks():
        # the runs one chunk file at a time: the report's memory does not grow with
        # the number of runs (StudySummary)
        return iter_results(out, columns=columns)

    summary = summarize_study(chunks(), study if target_p is None
                              else dict(study, target_p=float(target_p)))
    if summary["runs"] == 0:
        raise ValueError(f"out_dir = {str(out)!r} holds no finished runs yet; run or "
                         "resume the study first")
    # Each file is renamed into place whole: the study folder is written incrementally
    # (ahv_analysis.outputs.hold_study_folder), so its report is replaced file by file.
    # Strict JSON: a number that is missing (NaN, infinite) is null, and counted.
    summary, missing = finite_or_null(summary)
    summary["missing_values"] = {"count": len(missing), "keys": missing[:_TOP_MISSING]}
    atomic_write_text(out / "summary.json", json.dumps(summary, indent=2, allow_nan=False))
    limit = summary["surface_limit_deg"]
    figures = {"histograms": figure_histograms(chunks, surface_limit_deg=limit),
               "sensitivity": figure_sensitivity(summary)}
    if rerun_worst:
        figures["worst_cases"] = figure_worst_cases(
            rerun_worst_cases(summary, study, engine=engine), surface_limit_deg=limit)
    for name, fig in figures.items():
        atomic_savefig(fig, out / f"{name}.png", dpi=100)
        plt.close(fig)
    return summary


def _bins(extent, scale):
    """About ``sqrt(n)`` bins (8 to 30) over the data alone, so bars stay readable.

    ``extent`` is ``(n, min, max, smallest positive)`` of the data.
    """
    size, lo, hi, positive = extent
    n = int(np.clip(round(math.sqrt(size)), 8, 30))
    if scale == "log":
        return np.geomspace(float(positive), float(hi), n + 1)
    return np.linspace(float(lo), float(hi), n + 1)


def _include(ax, value, scale):
    """Widen the x axis so that the reference line at ``value`` is shown."""
    lo, hi = ax.get_xlim()
    if scale == "log":
        lo, hi = min(lo, value / 1.5), max(hi, value * 1.5)
    else:
        pad = 0.05 * (max(hi, value) - min(lo, value))
        lo, hi = min(lo, value - pad), max(hi, value + pad)
    ax.set_xlim(lo, hi)


def report_columns(params):
    """The result columns the report reads (:func:`write_robustness_report`).

    The outcome and diagnostic columns, the metrics it summarizes and draws, the
    constant deviations and time-variation amplitudes it correlates them with, and the
    worker memory; each chunk file is read for these alone, so a large study's report
    holds about 0.7 kB per run instead of the whole table.
    """
    names = result_columns(params).names
    keep = {"run", "seed", "status", "stop_time_s", "stop_loop", "diagnostic",
            "all_bounds_held", "surface_limit_exceeded", "worker_rss_mb",
            *WORST_METRICS, *_DISTRIBUTED}
    return [c for c in names if c in keep or c.startswith(("d_", "tv_amp_"))]
