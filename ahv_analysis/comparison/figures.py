"""Figures of the controller comparison; each takes a ComparisonResult, returns a figure.

None calls ``plt.show()``; they render headless (Agg) in tests and CI.
"""

import math
from collections.abc import Sequence
from typing import Any, Protocol

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.figure import Figure

from ahv_analysis.controllers.scenario import Scenario

__all__ = ["trajectories_figure", "complexity_figure", "perturbed_figure"]


class ComparisonResult(Protocol):
    """What the figures read of a comparison
    (:class:`ahv_analysis.comparison.study.ComparisonResult`, which imports this module).
    """

    @property
    def scenario(self) -> Scenario: ...

    @property
    def seeds(self) -> Sequence[int]: ...

    @property
    def controllers(self) -> Sequence[Any]: ...


def trajectories_figure(result: ComparisonResult) -> Figure:
    """Nominal runs overlaid: normalized errors, AoA in its band, FER, surfaces, altitude.

    Parameters
    ----------
    result : ComparisonResult

    Returns
    -------
    matplotlib.figure.Figure
    """
    s = result.scenario
    fig, axes = plt.subplots(4, 2, figsize=(11, 11), sharex=True, layout="constrained")
    ax = axes.ravel()
    t_end = 0.0
    for c in result.controllers:
        resp = c.nominal.response
        labels = list(resp.output_labels)

        def y(name, resp=resp, labels=labels):
            return np.asarray(resp.outputs[labels.index(name)], dtype=float)
        t = np.asarray(resp.time, dtype=float)
        t_end = max(t_end, t[-1])
        beta_V = s.beta_V.value(t, ops=np)
        beta_g = s.beta_gamma.value(t, ops=np)
        name = c.spec.name
        ax[0].plot(t, y("V"), label=name)
        ax[1].plot(t, y("h") - y("h_ref"), label=name)
        ax[2].plot(t, (y("V") - y("V_ref")) / beta_V, label=name)
        ax[3].plot(t, (y("gamma") - y("gamma_ref")) / beta_g, label=name)
        ax[4].plot(t, np.degrees(y("alpha")), label=name)
        ax[5].plot(t, y("Phi"), label=name)
        ax[6].plot(t, np.degrees(y("delta_c")), label=name)
        ax[7].plot(t, np.degrees(y("delta_e")), label=name)
    tb = np.linspace(0.0, t_end, 400)
    nom = np.array([math.degrees(s.alpha_nom(ti)) for ti in tb])
    band = np.degrees([s.beta_gamma.value(ti) + s.beta_alpha.value(ti) for ti in tb])
    ax[4].fill_between(tb, nom - band, nom + band, color="0.85", label="AoA band")
    for k in (2, 3):
        ax[k].axhline(1.0, color="k", lw=0.8, ls="--")
        ax[k].axhline(-1.0, color="k", lw=0.8, ls="--")
        ax[k].set_ylim(-1.5, 1.5)
    titles = (r"velocity $V$ [ft/s]", r"$h - h_{ref}$ [ft]",
              r"$e_V/\beta_V$ [-] (bound at ±1)",
              r"$e_\gamma/\beta_\gamma$ [-] (bound at ±1)",
              r"$\alpha$ [deg] and its band", r"applied FER $\Phi$ [-]",
              r"canard $\delta_c$ [deg]", r"elevator $\delta_e$ [deg]")
    for a, title in zip(ax, titles):
        a.set_title(title, fontsize=9)
        a.grid(True, alpha=0.3)
    ax[6].set_xlabel("time $t$ [s]")
    ax[7].set_xlabel("time $t$ [s]")
    for a in ax:
        a.set_xlim(0.0, t_end)
    fig.suptitle(f"Nominal runs of the scenario ({s.duration:g} s)")
    handles, names = ax[4].get_legend_handles_labels()
    fig.legend(handles, names, loc="outside lower center", ncols=len(names), fontsize=9)
    return fig


def complexity_figure(result: ComparisonResult) -> Figure:
    """Operations per control evaluation, dynamic order and update laws per controller."""
    names = [c.spec.name for c in result.controllers]
    fig, axes = plt.subplots(1, 3, figsize=(11, 3.5))
    for a, key, title in zip(axes, ("operations", "dynamic_order", "update_laws"),
                             ("operations per evaluation (count_ops after cse) [-]",
                              "controller states [-]", "parameter update laws [-]")):
        a.bar(names, [c.complexity[key] for c in result.controllers], color="C0")
        a.set_title(title, fontsize=9)
        a.grid(True, axis="y", alpha=0.3)
    fig.tight_layout()
    return fig


def perturbed_figure(result: ComparisonResult) -> Figure:
    """Worst normalized errors and AoA margin of every perturbed run, by controller."""
    fig, axes = plt.subplots(1, 3, figsize=(11, 3.5))
    keys = (("max_ratio_eV_betaV", r"max $|e_V|/\beta_V$ [-]"),
            ("max_ratio_egamma_betagamma", r"max $|e_\gamma|/\beta_\gamma$ [-]"),
            ("alpha_band_margin_deg", "AoA band margin [deg] (< 0: left)"))
    for i, c in enumerate(result.controllers):
        for a, (key, _) in zip(axes, keys):
            values = [m[key] for m in c.perturbed_metrics if m[key] is not None]
            a.scatter(np.full(len(values), i), values, label=c.spec.name)
    for a, (key, title) in zip(axes, keys):
        a.axhline(0.0 if key == "alpha_band_margin_deg" else 1.0, color="k", lw=0.8,
                  ls="--")
        a.set_xticks(range(len(result.controllers)),
                     [c.spec.name for c in result.controllers])
        a.set_title(title, fontsize=9)
        a.grid(True, alpha=0.3)
    fig.suptitle(f"{len(result.seeds)} perturbed runs (±{result.scenario.uncertainty:.0%})")
    fig.tight_layout()
    return fig
