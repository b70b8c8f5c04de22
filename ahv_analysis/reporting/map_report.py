"""Figures and page of a robustness map (:mod:`ahv_analysis.comparison.robustness_map`).

:func:`figure_heatmap` draws one controller's cells: one panel per actuator model,
uncertainty level down, surface limit across, coloured by the fraction of runs that
held every bound without reaching a limit (``fraction_held``), each cell annotated
with it and, below, the fraction that diverged.  :func:`write_map_report` writes
``heatmap_<controller>.png`` and ``index.html`` into the map folder.
"""

import html
import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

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
        tmp = path.with_name(path.name + ".tmp.png")
        fig.savefig(tmp, dpi=100)
        plt.close(fig)
        tmp.replace(path)
        written.append(path)
    page = out / "index.html"
    tmp = page.with_name("index.html.tmp")
    tmp.write_text(_page(result, timing or {}))
    tmp.replace(page)
    written.append(page)
    return written


def _fmt(value, digits=3):
    if value is None:
        return "–"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, float):
        return f"{value:.{digits}g}" if math.isfinite(value) else str(value)
    return html.escape(str(value))


def _page(result, timing):
    s = result["settings"]
    parts = ["<!doctype html><html><head><meta charset='utf-8'>",
             "<title>Robustness map</title></head><body>",
             "<h1>Robustness map</h1>",
             f"<p>{s['runs_per_cell']} runs per cell, seed {s['seed']}, engine "
             f"{html.escape(result['engine'])}; uncertainty levels "
             f"{', '.join(f'{v:g}' for v in s['uncertainty_pct'])} %, position limits "
             f"{', '.join(f'±{v:g}' for v in s['limits_deg'])} deg, actuators "
             f"{', '.join(s['actuators'])}.</p>",
             "<p><em>held</em>: every bound held and no position or rate limit reached; "
             "<em>diverged</em>: the run did not reach its duration.</p>"]
    if timing.get("sessions"):
        parts.append(f"<p>Wall time of the sessions: "
                     f"{', '.join(f'{v:.0f} s' for v in timing['sessions'])}.</p>")
    for controller in s["controllers"]:
        parts.append(f"<h2>{html.escape(controller)}</h2>")
        parts.append(f"<img src='heatmap_{html.escape(controller)}.png' "
                     f"alt='heat map of {html.escape(controller)}'>")
        parts.append("<table border='1' cellspacing='0' cellpadding='3'><tr><th>cell</th>"
                     "<th>runs</th><th>held</th><th>mission completed</th><th>bounds held</th>"
                     "<th>diverged</th>"
                     "<th>worst bound margin</th><th>worst |δe| [deg]</th>"
                     "<th>longest at position limit [s]</th>"
                     "<th>longest at rate limit [s]</th></tr>")
        for c in result["cells"]:
            if c["controller"] != controller:
                continue
            parts.append(
                f"<tr><td>{html.escape(c['id'])}</td><td>{c['runs']}</td>"
                f"<td>{_fmt(c['fraction_held'])}</td>"
                f"<td>{_fmt(c.get('fraction_mission_completed'))}</td>"
                f"<td>{_fmt(c['fraction_bounds_held'])}</td>"
                f"<td>{_fmt(c['fraction_diverged'])}</td><td>{_fmt(c['worst_bound_margin'])}</td>"
                f"<td>{_fmt(c['worst_max_abs_delta_e_deg'])}</td>"
                f"<td>{_fmt(c['max_time_at_position_limit_s'])}</td>"
                f"<td>{_fmt(c['max_time_at_rate_limit_s'])}</td></tr>")
        parts.append("</table>")
    if result.get("worst_corner"):
        parts.append("<h2>Worst corners</h2><table border='1' cellspacing='0' "
                     "cellpadding='3'><tr><th>controller</th><th>uncertainty [%]</th>"
                     "<th>runs searched</th><th>score</th><th>fast: completed / margin / "
                     "|δe| max</th><th>python-control: completed / margin / |δe| max</th>"
                     "<th>confirmed</th></tr>")
        for w in result["worst_corner"]:
            cells = []
            for path in ("fast", "reference"):
                r = w[path]
                cells.append("–" if r is None else
                             f"{_fmt(r['completed'])} / {_fmt(r['bound_margin'])} / "
                             f"{_fmt(r['max_abs_delta_e_deg'])}")
            parts.append(f"<tr><td>{html.escape(w['controller'])}</td>"
                         f"<td>{w['uncertainty_pct']:g}</td><td>{w['evaluations']}</td>"
                         f"<td>{_fmt(w['score'])}</td><td>{cells[0]}</td><td>{cells[1]}</td>"
                         f"<td>{_fmt(w['confirmed'])}</td></tr>")
        parts.append("</table>")
    parts.append("</body></html>")
    return "\n".join(parts)
