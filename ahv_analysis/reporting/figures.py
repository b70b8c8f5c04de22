"""Figures of a closed-loop run with the panels of the paper's Figs. 2-9.

Each function takes a ``TimeResponseData`` (with the closed loop's named signals) and
returns a matplotlib ``Figure``; none calls ``plt.show()``.  Angles are drawn in
degrees.  The conventions a reader of the paper expects:

* symbols in matplotlib mathtext (:math:`\\beta_V`, :math:`e_\\gamma`, :math:`\\eta_1`)
  and a unit on every axis;
* linear time axes; Fig. 3 adds a zoomed inset of the first second, where the paper's
  0.71-s precision claim lives;
* every stated limit drawn whether or not the data reach it (the FER limits, the
  surface limit), so the margin can be read;
* a command that leaves the plotted range (the FER command ``Phi_com`` beyond the
  choking limit) is clipped at the edge and marked, instead of stretching the axis;
* legends outside the axes, so they never cover the data.
"""

from __future__ import annotations

import math

import matplotlib.pyplot as plt
import numpy as np

from ahv_analysis.reporting.summary import signal

__all__ = ["paper_figures", "FIGURES", "LABELS"]

DEG = 180.0 / math.pi

# Signal name -> mathtext label, as the paper writes it.
LABELS = {
    "V": r"$V$", "V_ref": r"$V_{ref}$ (governed)", "V_des": r"$V_{des}$ (filtered command)",
    "e_V": r"$e_V$", "beta_V": r"$\pm\beta_V$",
    "h": r"$h$", "h_ref": r"$h_{ref}$",
    "gamma": r"$\gamma$", "gamma_ref": r"$\gamma_{ref}$",
    "e_gamma": r"$e_\gamma$", "beta_gamma": r"$\pm\beta_\gamma$",
    "alpha": r"$\alpha$", "alpha_nom": r"$\alpha_{nom}$",
    "alpha_band": r"band $\alpha_{nom} \pm (\beta_\gamma + \beta_\alpha)$",
    "eta1": r"$\eta_1$", "eta2": r"$\eta_2$",
    "Phi": r"$\Phi$ (applied)", "Phi_com": r"$\Phi_{com}$ (command)",
    "Phi_choke": r"$\Phi_{choking}$", "Phi_cool": r"$\Phi_{cooling}$",
    "delta_c": r"$\delta_c$", "delta_e": r"$\delta_e$",
}
_ETA_UNIT = r"ft$\cdot$slug$^{1/2}$/ft"
_LIMIT_STYLE = {"color": "r", "ls": ":", "lw": 1.0}


def figure_velocity(resp):
    """Fig. 2: velocity with ``V_ref`` and ``V_des``."""
    fig, (ax,) = _fig()
    t = resp.time
    _plot(ax, t, _get(resp, "V"), label=LABELS["V"])
    _plot(ax, t, _get(resp, "V_ref"), "--", label=LABELS["V_ref"])
    _plot(ax, t, _get(resp, "V_des"), ":", label=LABELS["V_des"])
    ax.set_ylabel("velocity [ft/s]")
    _finish(fig, ax, t, "Fig. 2  Velocity tracking")
    return fig


def figure_velocity_error(resp):
    """Fig. 3: ``e_V`` inside ``±beta_V``, with an inset of the first second."""
    fig, (ax,) = _fig()
    t = np.asarray(resp.time, dtype=float)
    beta, e_V = _get(resp, "beta_V"), _get(resp, "e_V")
    _inside(ax, t, e_V, None if beta is None else -beta, beta, label=LABELS["e_V"],
            edge_label=LABELS["beta_V"])
    ax.set_ylabel(r"$e_V$ [ft/s]")
    if e_V is not None and t.size and t[-1] > 2.0:
        first = t <= 1.0
        inset = ax.inset_axes((0.45, 0.42, 0.35, 0.42))
        inset.plot(t[first], e_V[first])
        inset.axhline(5.0, color="0.4", ls="-.", lw=0.8)
        inset.axhline(-5.0, color="0.4", ls="-.", lw=0.8)
        inset.set_xlim(0.0, 1.0)
        inset.set_title("first second, ±5 ft/s", fontsize=7, pad=2)
        inset.tick_params(labelsize=7)
        ax.plot([], [], color="0.4", ls="-.", lw=0.8, label="±5 ft/s (inset)")
    _finish(fig, ax, t, "Fig. 3  Velocity tracking error")
    return fig


def figure_altitude(resp):
    """Fig. 4: altitude with ``h_ref``."""
    fig, (ax,) = _fig()
    t = resp.time
    _plot(ax, t, _get(resp, "h"), label=LABELS["h"])
    _plot(ax, t, _get(resp, "h_ref"), "--", label=LABELS["h_ref"])
    ax.set_ylabel("altitude [ft]")
    _finish(fig, ax, t, "Fig. 4  Altitude tracking")
    return fig


def figure_fpa(resp):
    """Fig. 5: FPA with its reference, and ``e_gamma`` inside ``±beta_gamma``."""
    fig, (ax1, ax2) = _fig(2)
    t = resp.time
    _plot(ax1, t, _get(resp, "gamma", DEG), label=LABELS["gamma"])
    _plot(ax1, t, _get(resp, "gamma_ref", DEG), "--", label=LABELS["gamma_ref"])
    ax1.set_ylabel(r"$\gamma$ [deg]")
    _legend(ax1)
    ax1.set_title("Fig. 5  Flight-path angle tracking")
    beta = _get(resp, "beta_gamma", DEG)
    _inside(ax2, t, _get(resp, "e_gamma", DEG), None if beta is None else -beta, beta,
            label=LABELS["e_gamma"], edge_label=LABELS["beta_gamma"])
    ax2.set_ylabel(r"$e_\gamma$ [deg]")
    _finish(fig, ax2, t)
    return fig


def figure_aoa(resp):
    """Fig. 6: AoA inside its asymmetric band around ``alpha_nom``."""
    fig, (ax,) = _fig()
    t = resp.time
    _inside(ax, t, _get(resp, "alpha", DEG), _get(resp, "alpha_lo", DEG),
            _get(resp, "alpha_hi", DEG), label=LABELS["alpha"],
            edge_label=LABELS["alpha_band"])
    _plot(ax, t, _get(resp, "alpha_nom", DEG), ":", label=LABELS["alpha_nom"])
    ax.set_ylabel(r"$\alpha$ [deg]")
    _finish(fig, ax, t, "Fig. 6  Angle-of-attack tracking and constraint")
    return fig


def figure_elastic(resp):
    """Fig. 7: generalized elastic coordinates."""
    fig, (ax1, ax2) = _fig(2)
    t = resp.time
    _plot(ax1, t, _get(resp, "eta1"), label=LABELS["eta1"])
    ax1.set_ylabel(rf"$\eta_1$ [{_ETA_UNIT}]")
    ax1.set_title("Fig. 7  Generalized elastic coordinates")
    _legend(ax1)
    _plot(ax2, t, _get(resp, "eta2"), label=LABELS["eta2"], color="C1")
    ax2.set_ylabel(rf"$\eta_2$ [{_ETA_UNIT}]")
    _finish(fig, ax2, t)
    return fig


def figure_fer(resp, *, phi_cool=None, saturation_end=None, saturated_at_end=False):
    """Fig. 8: applied FER and command with the saturation limits.

    The axis spans the limits and the applied FER with some room; the command is
    clipped at the axis edges, and the samples where it is beyond them are marked.
    ``saturation_end`` [s] (the run metric ``fer_saturation_end_s``) is drawn as a
    dotted line; ``saturated_at_end`` writes "saturation never ended" instead.
    """
    fig, (ax,) = _fig()
    t = np.asarray(resp.time, dtype=float)
    phi, phi_com, choke = (_get(resp, k) for k in ("Phi", "Phi_com", "Phi_choke"))
    levels = [np.max(y) for y in (phi, choke) if y is not None and y.size]
    top = 1.25 * max([*levels, 0.1])
    bottom = -0.05 * top
    if phi_com is not None:
        _plot_clipped(ax, t, phi_com, bottom, top, color="0.55", lw=0.8,
                      label=LABELS["Phi_com"])
    _plot(ax, t, phi, label=LABELS["Phi"])
    _plot(ax, t, choke, "r--", label=LABELS["Phi_choke"])
    if phi_cool is not None:
        ax.axhline(phi_cool, color="b", ls="--", label=LABELS["Phi_cool"])
    ax.set_ylim(bottom, top)
    ax.set_ylabel(r"FER $\Phi$ [-]")
    if saturation_end is not None:
        ax.axvline(saturation_end, color="0.3", ls=":", lw=0.8)
        ax.annotate(f"saturation ends {saturation_end:.1f} s", (saturation_end, top),
                    xytext=(3, -12), textcoords="offset points", fontsize=8)
    elif saturated_at_end:
        ax.text(0.99, 0.95, "saturation never ended", transform=ax.transAxes,
                ha="right", va="top", color="#b00", fontsize=9)
    _finish(fig, ax, t, "Fig. 8  Control input of FER")
    return fig


def figure_surfaces(resp, *, surface_limit_deg=None):
    """Fig. 9: canard and elevator deflections with the stated limit, always drawn."""
    fig, (ax1, ax2) = _fig(2)
    t = np.asarray(resp.time, dtype=float)
    for ax, name, ylabel, color in ((ax1, "delta_c", r"canard $\delta_c$ [deg]", "C0"),
                                    (ax2, "delta_e", r"elevator $\delta_e$ [deg]", "C1")):
        y = _get(resp, name, DEG)
        if surface_limit_deg is None or y is None:
            _plot(ax, t, y, label=LABELS[name], color=color)
        else:
            peak = float(np.max(np.abs(y))) if y.size else 0.0
            edge = 1.15 * max(surface_limit_deg, min(peak, 2.0 * surface_limit_deg))
            _plot_clipped(ax, t, y, -edge, edge, label=LABELS[name], color=color)
            ax.axhline(surface_limit_deg, label=f"±{surface_limit_deg:g}° stated limit",
                       **_LIMIT_STYLE)
            ax.axhline(-surface_limit_deg, **_LIMIT_STYLE)
            ax.set_ylim(-edge, edge)
        ax.set_ylabel(ylabel)
        _legend(ax)
    ax1.set_title("Fig. 9  Control inputs of CDA and EDA")
    _finish(fig, ax2, t)
    return fig


FIGURES = {
    "fig2_velocity": figure_velocity,
    "fig3_velocity_error": figure_velocity_error,
    "fig4_altitude": figure_altitude,
    "fig5_fpa": figure_fpa,
    "fig6_aoa": figure_aoa,
    "fig7_elastic": figure_elastic,
    "fig8_fer": figure_fer,
    "fig9_surfaces": figure_surfaces,
}


def paper_figures(resp, *, phi_cool=None, surface_limit_deg=None, summary=None):
    """All eight figures as a dict of name to ``Figure`` (names of :data:`FIGURES`).

    ``summary`` (the run's metrics) marks the end of FER saturation on Fig. 8, or says
    it never ended.
    """
    figs = {}
    summary = summary or {}
    for name, fn in FIGURES.items():
        if name == "fig8_fer":
            figs[name] = fn(resp, phi_cool=phi_cool,
                            saturation_end=summary.get("fer_saturation_end_s"),
                            saturated_at_end=bool(summary.get("fer_saturated_at_end")))
        elif name == "fig9_surfaces":
            figs[name] = fn(resp, surface_limit_deg=surface_limit_deg)
        else:
            figs[name] = fn(resp)
    return figs


def _fig(rows=1):
    fig, axes = plt.subplots(rows, 1, figsize=(8.0, 2.8 * rows), sharex=True,
                             squeeze=False, layout="constrained")
    return fig, axes[:, 0]


def _get(resp, name, scale=1.0):
    y = signal(resp, name)
    return None if y is None else y * scale


def _plot(ax, t, y, *args, **kwargs):
    if y is not None:
        ax.plot(t, y, *args, **kwargs)


def _plot_clipped(ax, t, y, lo, hi, **kwargs):
    """Draw ``y`` clipped to ``[lo, hi]``, marking with triangles where it is beyond."""
    line, = ax.plot(t, np.clip(y, lo, hi), **kwargs)
    for beyond, edge, marker in ((y > hi, hi, "^"), (y < lo, lo, "v")):
        if np.any(beyond):
            idx = np.nonzero(beyond)[0]
            idx = idx[:: max(1, idx.size // 40)]       # at most ~40 markers
            ax.plot(t[idx], np.full(idx.size, edge), marker, color=line.get_color(),
                    ms=5, ls="none", clip_on=False,
                    label=f"{kwargs.get('label', '')} beyond the axis (clipped)")


def _inside(ax, t, y, lo, hi, *, label, edge_label):
    """Draw ``y`` with its lower and upper edges (dashed red) when they exist."""
    _plot(ax, t, y, label=label)
    if lo is not None and hi is not None:
        ax.plot(t, lo, "r--", label=edge_label)
        ax.plot(t, hi, "r--")


def _legend(ax):
    if ax.get_legend_handles_labels()[0]:
        ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0,
                  fontsize=9)


def _finish(fig, ax, t, title=None):
    """Time label, linear time axis over the run, the legend outside, the title."""
    ax.set_xlabel("time $t$ [s]")
    t = np.asarray(t, dtype=float)
    if t.size > 1 and t[-1] > t[0]:
        ax.set_xlim(float(t[0]), float(t[-1]))
    _legend(ax)
    if title:
        fig.axes[0].set_title(title)
