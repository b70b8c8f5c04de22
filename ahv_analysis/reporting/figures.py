"""Figures of a closed-loop run with the panels of the paper's Figs. 2-9.

Each function takes a ``TimeResponseData`` (with the closed loop's named signals) and
returns a matplotlib ``Figure``; none calls ``plt.show()``.  Angles are drawn in
degrees.
"""

import math

import matplotlib.pyplot as plt
import numpy as np

from ahv_analysis.reporting.summary import signal

__all__ = ["paper_figures", "FIGURES"]

DEG = 180.0 / math.pi


def _fig(rows=1):
    fig, axes = plt.subplots(rows, 1, figsize=(7.0, 2.8 * rows), sharex=True,
                             squeeze=False, layout="constrained")
    return fig, axes[:, 0]


def _get(resp, name, scale=1.0):
    y = signal(resp, name)
    return None if y is None else y * scale


def _plot(ax, t, y, *args, **kwargs):
    if y is not None:
        ax.plot(t, y, *args, **kwargs)


def _inside(ax, t, y, lo, hi, *, label, edge_label):
    """Draw ``y`` with its lower and upper edges (dashed red) when they exist."""
    _plot(ax, t, y, label=label)
    if lo is not None and hi is not None:
        ax.plot(t, lo, "r--", label=edge_label)
        ax.plot(t, hi, "r--")


def figure_velocity(resp):
    """Fig. 2: velocity with ``V_ref`` and ``V_des``."""
    fig, (ax,) = _fig()
    t = resp.time
    _plot(ax, t, _get(resp, "V"), label="V")
    _plot(ax, t, _get(resp, "V_ref"), "--", label="V_ref (governed)")
    _plot(ax, t, _get(resp, "V_des"), ":", label="V_des (filtered command)")
    ax.set_ylabel("velocity [ft/s]")
    ax.set_xlabel("time [s]")
    ax.set_title("Fig. 2  Velocity tracking")
    ax.legend(loc="lower right")
    return fig


def figure_velocity_error(resp):
    """Fig. 3: ``e_V`` inside ``±beta_V``."""
    fig, (ax,) = _fig()
    t = resp.time
    beta = _get(resp, "beta_V")
    _inside(ax, t, _get(resp, "e_V"), None if beta is None else -beta, beta, label="e_V",
            edge_label="±beta_V")
    ax.set_ylabel("e_V [ft/s]")
    ax.set_xlabel("time [s]")
    ax.set_title("Fig. 3  Velocity tracking error")
    ax.set_xscale("symlog", linthresh=10.0)
    ax.legend(loc="upper right")
    return fig


def figure_altitude(resp):
    """Fig. 4: altitude with ``h_ref``."""
    fig, (ax,) = _fig()
    t = resp.time
    _plot(ax, t, _get(resp, "h"), label="h")
    _plot(ax, t, _get(resp, "h_ref"), "--", label="h_ref")
    ax.set_ylabel("altitude [ft]")
    ax.set_xlabel("time [s]")
    ax.set_title("Fig. 4  Altitude tracking")
    ax.legend(loc="lower right")
    return fig


def figure_fpa(resp):
    """Fig. 5: FPA with its reference, and ``e_gamma`` inside ``±beta_gamma``."""
    fig, (ax1, ax2) = _fig(2)
    t = resp.time
    _plot(ax1, t, _get(resp, "gamma", DEG), label="gamma")
    _plot(ax1, t, _get(resp, "gamma_ref", DEG), "--", label="gamma_ref")
    ax1.set_ylabel("FPA [deg]")
    ax1.legend(loc="upper right")
    ax1.set_title("Fig. 5  Flight-path angle tracking")
    beta = _get(resp, "beta_gamma", DEG)
    _inside(ax2, t, _get(resp, "e_gamma", DEG), None if beta is None else -beta, beta,
            label="e_gamma", edge_label="±beta_gamma")
    ax2.set_ylabel("e_gamma [deg]")
    ax2.set_xlabel("time [s]")
    ax2.legend(loc="upper right")
    return fig


def figure_aoa(resp):
    """Fig. 6: AoA inside its asymmetric band around ``alpha_nom``."""
    fig, (ax,) = _fig()
    t = resp.time
    _inside(ax, t, _get(resp, "alpha", DEG), _get(resp, "alpha_lo", DEG),
            _get(resp, "alpha_hi", DEG), label="alpha", edge_label="band")
    _plot(ax, t, _get(resp, "alpha_nom", DEG), ":", label="alpha_nom")
    ax.set_ylabel("AoA [deg]")
    ax.set_xlabel("time [s]")
    ax.set_title("Fig. 6  Angle-of-attack tracking and constraint")
    ax.legend(loc="upper right")
    return fig


def figure_elastic(resp):
    """Fig. 7: generalized elastic coordinates."""
    fig, (ax1, ax2) = _fig(2)
    t = resp.time
    _plot(ax1, t, _get(resp, "eta1"), label="eta1")
    ax1.set_ylabel("eta1")
    ax1.set_title("Fig. 7  Generalized elastic coordinates")
    _plot(ax2, t, _get(resp, "eta2"), label="eta2", color="C1")
    ax2.set_ylabel("eta2")
    ax2.set_xlabel("time [s]")
    return fig


def figure_fer(resp, *, phi_cool=None):
    """Fig. 8: applied FER and command with the saturation limits."""
    fig, (ax,) = _fig()
    t = resp.time
    _plot(ax, t, _get(resp, "Phi_com"), color="0.6", lw=0.8, label="Phi_com")
    _plot(ax, t, _get(resp, "Phi"), label="Phi (applied)")
    _plot(ax, t, _get(resp, "Phi_choke"), "r--", label="Phi_choking")
    if phi_cool is not None:
        ax.axhline(phi_cool, color="b", ls="--", label="Phi_cooling")
    phi = _get(resp, "Phi")
    if phi is not None:
        top = max(1.5 * float(np.max(phi)), 0.1)
        ax.set_ylim(-0.05, top)
    ax.set_ylabel("FER [-]")
    ax.set_xlabel("time [s]")
    ax.set_title("Fig. 8  Control input of FER")
    ax.legend(loc="upper right")
    return fig


def figure_surfaces(resp, *, surface_limit_deg=None):
    """Fig. 9: canard and elevator deflections."""
    fig, (ax1, ax2) = _fig(2)
    t = resp.time
    _plot(ax1, t, _get(resp, "delta_c", DEG), label="delta_c")
    ax1.set_ylabel("CDA [deg]")
    ax1.set_title("Fig. 9  Control inputs of CDA and EDA")
    _plot(ax2, t, _get(resp, "delta_e", DEG), label="delta_e", color="C1")
    ax2.set_ylabel("EDA [deg]")
    ax2.set_xlabel("time [s]")
    if surface_limit_deg is not None:
        for ax in (ax1, ax2):
            lo, hi = ax.get_ylim()
            if hi > surface_limit_deg or lo < -surface_limit_deg:
                ax.axhline(surface_limit_deg, color="r", ls=":", lw=0.8)
                ax.axhline(-surface_limit_deg, color="r", ls=":", lw=0.8)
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


def paper_figures(resp, *, phi_cool=None, surface_limit_deg=None):
    """All eight figures as a dict of name to ``Figure`` (names of :data:`FIGURES`)."""
    figs = {}
    for name, fn in FIGURES.items():
        if name == "fig8_fer":
            figs[name] = fn(resp, phi_cool=phi_cool)
        elif name == "fig9_surfaces":
            figs[name] = fn(resp, surface_limit_deg=surface_limit_deg)
        else:
            figs[name] = fn(resp)
    return figs
