"""Write a run's results to a folder: figures, time series, summary and an HTML page."""

import html
import json
import math
from pathlib import Path

import matplotlib.pyplot as plt

from ahv_analysis.reporting.figures import paper_figures
from ahv_analysis.reporting.summary import summarize_run

__all__ = ["write_run", "comparison_rows"]

# (label, our key, paper key, unit)
_COMPARISON = (
    ("time to |e_V| < 5 ft/s", "t_precision_V_s", "t_precision_V_s", "s"),
    ("final |e_V|", "final_abs_eV_ftps", "final_abs_eV_ftps_below", "ft/s (paper: below)"),
    ("end of FER saturation", "fer_saturation_end_s", "fer_saturation_end_s", "s"),
    ("every prescribed bound held", "all_bounds_held", "bounds_held", ""),
    ("max |e_V| / beta_V", "max_ratio_eV_betaV", None, ""),
    ("max |e_gamma| / beta_gamma", "max_ratio_egamma_betagamma", None, ""),
    ("max |e_alpha| / beta_alpha", "max_ratio_ealpha_betaalpha", None, ""),
    ("max |e_Q| / beta_Q", "max_ratio_eQ_betaQ", None, ""),
    ("AoA band margin", "alpha_band_margin_deg", None, "deg"),
    ("peak |delta_c|", "max_abs_delta_c_deg", None, "deg"),
    ("peak |delta_e|", "max_abs_delta_e_deg", None, "deg"),
)


def comparison_rows(summary, trim=None):
    """Rows ``(quantity, ours, paper, unit)`` setting our run beside the paper's."""
    rows = []
    for label, ours, theirs, unit in _COMPARISON:
        rows.append((label, summary.get(ours), summary["paper"].get(theirs) if theirs
                     else None, unit))
    if trim is not None:
        paper = summary["paper"]
        rows += [
            ("initial trim Phi", trim.Phi, paper["trim_Phi"], ""),
            ("initial trim delta_c", math.degrees(trim.delta_c), paper["trim_delta_c_deg"], "deg"),
            ("initial trim delta_e", math.degrees(trim.delta_e), paper["trim_delta_e_deg"], "deg"),
            ("initial eta1", trim.eta1, paper["trim_eta1"], ""),
            ("initial eta2", trim.eta2, paper["trim_eta2"], ""),
        ]
    return rows


def write_run(result, out_dir, *, formats=("csv",)):
    """Write figures (PNG), the time series, ``summary.json`` and ``index.html``.

    Parameters
    ----------
    result : RunResult
    out_dir : path-like
        Folder, created if needed.
    formats : tuple of str, optional
        Time-series formats: ``"csv"`` and/or ``"parquet"``.

    Returns
    -------
    dict
        The summary written to ``summary.json``.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    cl = result.closed_loop
    summary = summarize_run(result)
    summary["scenario"] = cl.scenario.to_dict()
    summary["parameter_set"] = cl.plant_set.name
    summary["perturbation"] = dict(cl.plant_set.perturbation)
    (out / "summary.json").write_text(json.dumps(summary, indent=2, default=_jsonable))

    frame = result.response.to_pandas()
    for fmt in formats:
        if fmt == "csv":
            frame.to_csv(out / "timeseries.csv", index=False)
        elif fmt == "parquet":
            frame.to_parquet(out / "timeseries.parquet", index=False)
        else:
            raise ValueError(f"formats: {fmt!r} is not 'csv' or 'parquet'")

    figs = paper_figures(result.response, phi_cool=cl.plant_set["Phi_cool"],
                         surface_limit_deg=cl.scenario.surface_limit_deg)
    for name, fig in figs.items():
        fig.savefig(out / f"{name}.png", dpi=110)
        plt.close(fig)
    (out / "index.html").write_text(_html(summary, comparison_rows(summary, cl.trim),
                                          list(figs)))
    return summary


def _fmt(value):
    if value is None:
        return "–"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, float):
        return f"{value:.4g}"
    return html.escape(str(value))


def _html(summary, rows, figures):
    table = "\n".join(
        f"<tr><td>{html.escape(label)}</td><td>{_fmt(ours)}</td><td>{_fmt(paper)}</td>"
        f"<td>{html.escape(unit)}</td></tr>" for label, ours, paper, unit in rows)
    diag = summary.get("diagnostic")
    note = (f"<p class='warn'>Run stopped early: {html.escape(diag['message'])}</p>"
            if diag else "")
    imgs = "\n".join(f"<figure><img src='{name}.png' alt='{name}'>"
                     f"<figcaption>{name}</figcaption></figure>" for name in figures)
    return f"""<!doctype html>
<html><head><meta charset="utf-8"><title>ahv_analysis reproduce</title>
<style>body{{font-family:sans-serif;max-width:1100px;margin:auto}}
table{{border-collapse:collapse}}td,th{{border:1px solid #999;padding:3px 8px}}
figure{{display:inline-block;margin:6px}}img{{max-width:520px}}.warn{{color:#b00}}</style>
</head><body>
<h1>Reproduction of An et al. (2020), Sect. 4</h1>
<p>Parameter set <code>{html.escape(str(summary.get('parameter_set')))}</code>;
simulated {summary['duration_s']:.1f} s in {summary['wall_time_s']:.1f} s wall time
({summary['nfev']} right-hand-side evaluations).
The paper's own coefficient table is not public: its numbers come from a different
table (see the trim rows), so the comparison is of behaviour, not of digits.</p>
{note}
<table><tr><th>quantity</th><th>this run</th><th>paper</th><th>unit</th></tr>
{table}
</table>
<p>Surface limit stated: ±{summary['surface_limit_deg']:.0f} deg; exceeded:
{_fmt(summary['surface_limit_exceeded'])} (the laws assume unlimited deflection).</p>
{imgs}
</body></html>
"""


def _jsonable(value):
    if hasattr(value, "item"):
        return value.item()
    raise TypeError(f"not JSON-serialisable: {type(value).__name__}")
