"""Gain sweeps: the trade-off between tracking margin and surface deflection.

The paper closes (Sect. 3.2.3) on a trade-off: larger ``k_gamma``, ``k_alpha``,
``k_Q`` tighten the tracking bounds (44), (52), (59) but demand larger canard and
elevator deflections.  :func:`gain_sweep` runs the scenario with the altitude-loop
gains scaled by each factor of a list (jointly, or one gain at a time) and records,
per run, the largest normalized errors and the peak deflections.  Each finished run is
appended to a CSV file at once, so an interrupted sweep resumes where it stopped.
"""

import csv
import math
from pathlib import Path

import matplotlib.pyplot as plt
import pandas as pd

from ahv_analysis.simulation.run import run_scenario
from ahv_analysis.metrics import METRIC_KEYS, run_metrics, signal_peak
from ahv_analysis.progress import progress_bar

__all__ = ["gain_sweep", "plot_gain_tradeoff", "SWEEP_GAINS"]

SWEEP_GAINS = ("k_gamma", "k_alpha", "k_Q")
_COLUMNS = ("gain", "factor", "k_gamma", "k_alpha", "k_Q", "completed",
            "max_ratio_egamma_betagamma", "max_ratio_ealpha_betaalpha",
            "max_ratio_eQ_betaQ", "alpha_band_margin_deg", "max_abs_delta_c_deg",
            "max_abs_delta_e_deg", "surface_limit_exceeded", "settled_max_e_nor",
            "wall_time_s")


def gain_sweep(scenario, factors, *, gains=("joint",), out_csv=None, progress=True,
               simulate=None, settle_time=1.0):
    """Run ``scenario`` with the altitude-loop gains scaled by each factor.

    Parameters
    ----------
    scenario : Scenario
        The base scenario (its gains are the factor-1 point).
    factors : sequence of float
        Scale factors, each > 0.
    gains : sequence of str, optional
        ``"joint"`` scales ``k_gamma``, ``k_alpha``, ``k_Q`` together; a gain name
        scales that gain alone.  Several entries give several sweeps.
    out_csv : path-like, optional
        File to append each finished run to; runs already in it are not rerun.
    progress : bool, optional
        Progress bar over runs.
    simulate : callable, optional
        ``simulate(scenario) -> RunResult`` (default: the python-control path).
    settle_time : float, optional
        ``settled_max_e_nor`` is the largest of ``|e_gamma_nor|``, ``|e_alpha_nor|``,
        ``|e_Q_nor|`` after this time [s], so an initial error does not mask the
        tracking that the gains achieve.

    Returns
    -------
    pandas.DataFrame
        One row per run (columns of the module's table, angles in degrees).
    """
    factors = [float(f) for f in factors]
    bad = [f for f in factors if not (math.isfinite(f) and f > 0.0)]
    if not factors or bad:
        raise ValueError(f"factors = {factors!r}: need at least one finite factor > 0")
    for g in gains:
        if g != "joint" and g not in SWEEP_GAINS:
            raise ValueError(f"gains: {g!r} is not 'joint' or one of {', '.join(SWEEP_GAINS)}")
    simulate = simulate or run_scenario
    done = set()
    rows = []
    if out_csv is not None and Path(out_csv).exists():
        previous = pd.read_csv(out_csv)
        rows = previous.to_dict("records")
        done = {(r["gain"], float(r["factor"])) for r in rows}
    todo = [(g, f) for g in gains for f in factors if (g, f) not in done]
    for gain, factor in progress_bar(todo, desc="gain sweep", enabled=progress):
        names = SWEEP_GAINS if gain == "joint" else (gain,)
        changes = {n: getattr(scenario, n) * factor for n in names}
        run = scenario.replace(**changes)
        result = simulate(run)
        s = run_metrics(result, [k for k in _COLUMNS if k in METRIC_KEYS])
        row = {"gain": gain, "factor": factor, "k_gamma": run.k_gamma,
               "k_alpha": run.k_alpha, "k_Q": run.k_Q, "completed": result.completed}
        row.update({k: s[k] for k in _COLUMNS if k in s})
        row["settled_max_e_nor"] = signal_peak(
            result, ("e_gamma_nor", "e_alpha_nor", "e_Q_nor"), after=settle_time)
        rows.append(row)
        if out_csv is not None:
            _append(out_csv, row)
    return pd.DataFrame(rows, columns=list(_COLUMNS))


def plot_gain_tradeoff(table):
    """Tracking margin against peak deflection, one line per sweep.

    The tracking margin of a run is ``1 - settled_max_e_nor`` (1: the FPA, AoA and
    pitch errors stayed at zero after the settling time; 0: one reached its bound).
    """
    fig, axes = plt.subplots(1, 2, figsize=(10, 4), layout="constrained")
    for gain, group in table.groupby("gain"):
        group = group.sort_values("factor")
        margin = 1.0 - group["settled_max_e_nor"]
        for ax, col, label in ((axes[0], "max_abs_delta_c_deg", r"peak $|\delta_c|$ [deg]"),
                               (axes[1], "max_abs_delta_e_deg", r"peak $|\delta_e|$ [deg]")):
            ax.plot(group[col], margin, "o-", label=gain)
            for x, y, f in zip(group[col], margin, group["factor"]):
                ax.annotate(f"×{f:g}", (x, y), fontsize=7, xytext=(3, 3),
                            textcoords="offset points")
            ax.set_xlabel(label)
            ax.set_ylabel(r"tracking margin $1 - \max|e_{nor}|$ (settled) [-]")
    axes[0].legend(title="gains scaled")
    fig.suptitle("Altitude-loop gains: tracking margin against control consumption")
    return fig


def _append(path, row):
    path = Path(path)
    new = not path.exists()
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("a", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=list(_COLUMNS), extrasaction="ignore")
        if new:
            writer.writeheader()
        writer.writerow(row)
