"""Figures of a certificate: brackets tightening, certified against observed bounds.

Both take result objects and return a matplotlib figure; neither calls ``plt.show()``.
"""

import matplotlib.pyplot as plt
import numpy as np

__all__ = ["plot_refinement", "plot_bounds_vs_observed"]


def plot_refinement(certificate):
    """``found`` and ``certified`` of every bracket against the boxes evaluated.

    Parameters
    ----------
    certificate : Certificate

    Returns
    -------
    matplotlib.figure.Figure
    """
    items = [(loop, q, b) for loop, d in certificate.brackets.items() for q, b in d.items()
             if b["boxes"] > 1]
    fig, axes = plt.subplots(1, max(1, len(items)), figsize=(3.2 * max(1, len(items)), 3.0),
                             squeeze=False)
    for ax, (loop, quantity, b) in zip(axes[0], items):
        hist = np.asarray(b["history"], dtype=float)
        ax.plot(hist[:, 0], hist[:, 2], label="certified", color="C3")
        ax.plot(hist[:, 0], hist[:, 1], label="found", color="C0")
        ax.set_xscale("log")
        ax.set_title(f"{quantity} {loop}: gap {b['gap']:.2%}", fontsize=9)
        ax.set_xlabel("boxes evaluated")
    axes[0][0].legend(fontsize=8)
    fig.tight_layout()
    return fig


def plot_bounds_vs_observed(comparison):
    """Certified ``max |e_x_nor|`` beside the observed one (output of ``compare_with_run``).

    Returns
    -------
    matplotlib.figure.Figure
    """
    loops = list(comparison["bound_e_nor"])
    x = np.arange(len(loops))
    fig, ax = plt.subplots(figsize=(5.5, 3.0))
    ax.bar(x - 0.2, [comparison["bound_e_nor"][k] for k in loops], 0.4, label="certified")
    ax.bar(x + 0.2, [comparison["observed_e_nor"][k] for k in loops], 0.4, label="observed")
    ax.set_xticks(x, [f"e_{k}_nor" for k in loops])
    ax.set_yscale("log")
    ax.set_ylabel("max |e_nor|")
    ax.legend(fontsize=8)
    fig.tight_layout()
    return fig
