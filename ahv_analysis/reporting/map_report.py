"""Figures and page of a robustness map (:mod:`ahv_analysis.comparison.robustness_map`).

:func:`figure_heatmap` draws one controller's cells: one panel per actuator model,
uncertainty level down, surface limit across, coloured by the fraction of runs that
held every bound without reaching a limit (``fraction_held``), each cell annotated
with it and, below, the fraction that diverged.  :func:`write_map_report` writes
``heatmap_<controller>.png`` and ``index.html`` into the map folder.
"""

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from ahv_analysis.outputs import atomic_savefig, atomic_write_text  # noqa: E402
from ahv_analysis.reporting.pages import render  # noqa: E402

__all__ = ["figure_heatmap", "write_map_report"]


def figure_heatmap(result, controller):
    """The heat map of ``controller`` in a map result (``map.json`` content).

    Returns
    -------
    matplotlib.figure.Figure
    """
    settings = result["settings"]
    levels, limits = settings["uncertainty_pct"], settings["limits_deg"]
    models = settings["actuators"]
    by_key = {(c["actuators"], c["uncertainty_pct"], c["surface_limit_deg"]): c
              for c in result["cells"] if c["controller"] == controller}
    fig, axes = plt.subplots(1, len(models), figsize=(4.2 * len(models), 3.6),
                             squeeze=False, constrained_layout=True)
    image = None
    for ax, model in zip(axes[0], models):
        grid = np.full((len(levels), len(limits)), np.nan)
        for i, u in enumerate(levels):
            for j, lim in enumerate(limits):
                cell = by_key.get((model, float(u), float(lim)))
                if cell is None:
                    continue
                grid[i, j] = cell["fraction_held"]
                ax.text(j, i, f"{cell['fraction_held']:.2f}\n({cell['fraction_diverged']:.2f})",
                        ha="center", va="center", fontsize=7,
                        color="k" if cell["fraction_held"] > 0.35 else "w")
        image = ax.imshow(grid, vmin=0.0, vmax=1.0, cmap="viridis", aspect="auto",
                          origin="upper")
        ax.set_xticks(range(len(limits)), [f"±{v:g}" for v in limits])
        ax.set_yticks(range(len(levels)), [f"{v:g}" for v in levels])
        ax.set_xlabel("surface position limit [deg]")
        ax.set_ylabel("uncertainty [%]")
        ax.set_title(f"{controller}, {model} actuators", fontsize=9)
    fig.colorbar(image, ax=axes[0].tolist(), shrink=0.9,
                 label="held every bound, no limit reached (diverged)")
    return fig


def write_map_report(out_dir, result, timing=None):
    """Write ``heatmap_<controller>.png`` per controller and ``index.html``.

    Parameters
    ----------
    out_dir : path-like
        The map folder.
    result : dict
        ``map.json`` content.
    timing : dict, optional
        ``timing.json`` content (wall times shown on the page).

    Returns
    -------
    list of pathlib.Path
        The files written.
    """
    out = Path(out_dir)
    written = []
    for controller in result["settings"]["controllers"]:
        fig = figure_heatmap(result, controller)
        path = out / f"heatmap_{controller}.png"
        atomic_savefig(fig, path, dpi=100)
        plt.close(fig)
        written.append(path)
    page = out / "index.html"
    atomic_write_text(page, _page(result, timing or {}))
    written.append(page)
    return written


def _page(result, timing):
    """``index.html``: the template ``robustness_map.html.j2``
    (:mod:`ahv_analysis.reporting.pages`, every value escaped)."""
    return render("robustness_map", result=result, s=result["settings"],
                  sessions=timing.get("sessions") or [])
