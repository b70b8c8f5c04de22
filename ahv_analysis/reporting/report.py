"""Write a run's results to a folder: figures, time series, summary and an HTML page.

``summary.json`` holds the keys of :func:`ahv_analysis.reporting.summary.summarize_run`
(with its ``paper`` object) and, added here, ``scenario`` (every field of the run's
scenario), ``parameter_set`` (its name), ``perturbation`` (the drawn relative deviation
per coefficient), ``preset`` (``None``, or for a ``--preset`` run ``{"name",
"fitted", "objective", "residuals", "source", "description"}``: the scenario is a fit to
the paper's numbers, not its defaults, and the page says so at its top), ``verdicts``
(the paper's headline claims judged against this run,
:func:`ahv_analysis.reporting.verdicts.claim_verdicts`) and ``engine`` (the engine
that flew the run: ``compiled-iosys``, ``fast`` or ``reference``,
:mod:`ahv_analysis.simulation.engines`; ``null`` when the caller did not say).

``index.html`` is rendered from the template ``reproduce.html.j2``
(:mod:`ahv_analysis.reporting.pages`, every value escaped); it names the engine
(``#engine``) and shows the verdict table (``#verdicts``), the figures in a grid with a
caption each (:data:`CAPTIONS`: what it shows, the paper's figure, what to look for),
the run beside the paper (``#comparison``), the run's settings (``#settings``) and
links to the time series and ``summary.json``; see the documentation's reproduction
page (``docs/reproduce-page.md``).
"""

import json
import math
from pathlib import Path

import matplotlib.pyplot as plt

from ahv_analysis.reporting.figures import paper_figures
from ahv_analysis.reporting.pages import render, verdict_cells
from ahv_analysis.reporting.summary import summarize_run
from ahv_analysis.reporting.verdicts import attach_attribution, claim_verdicts

__all__ = ["write_run", "comparison_rows", "CAPTIONS"]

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
        value = summary.get(ours)
        if ours == "fer_saturation_end_s" and summary.get("fer_saturated_at_end"):
            value = "never ended"
        rows.append((label, value, summary["paper"].get(theirs) if theirs else None, unit))
    rows.append(("mission completed", summary.get("mission_completed"), None, ""))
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


def write_run(result, out_dir, *, formats=("csv",), sensitivity=None, engine=None,
              preset=None):
    """Write figures (PNG), the time series, ``summary.json`` and ``index.html``.

    Parameters
    ----------
    result : RunResult
    out_dir : path-like
        Folder, created if needed.
    formats : tuple of str, optional
        Time-series formats: ``"csv"`` and/or ``"parquet"``.
    sensitivity : tuple, optional
        ``(study, source)``: a ``sensitivity.json`` loaded and where it came from; its
        attribution fills the verdicts
        (:func:`~ahv_analysis.reporting.verdicts.attach_attribution`).
    engine : str, optional
        The engine that flew the run (:mod:`ahv_analysis.simulation.engines`): written
        as ``summary.json`` key ``engine`` and shown on the page.
    preset : dict, optional
        The shipped preset the scenario came from
        (:func:`~ahv_analysis.simulation.calibration.preset_record`): written as
        ``summary.json``'s ``preset`` (``None`` otherwise) and said at the top of the
        page.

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
    summary["preset"] = preset
    summary["verdicts"] = claim_verdicts(summary)
    summary["engine"] = engine
    if sensitivity is not None:
        study, source = sensitivity
        attach_attribution(summary["verdicts"], study, source=source)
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
                         surface_limit_deg=cl.scenario.surface_limit_deg, summary=summary)
    for name, fig in figs.items():
        fig.savefig(out / f"{name}.png", dpi=110)
        plt.close(fig)
    files = [f"timeseries.{'csv' if fmt == 'csv' else 'parquet'}" for fmt in formats]
    (out / "index.html").write_text(_html(summary, comparison_rows(summary, cl.trim),
                                          list(figs), files=[*files, "summary.json"]))
    return summary


# (figure name) -> (title, paper figure, what it shows and what to look for)
CAPTIONS = {
    "fig2_velocity": (
        "Velocity tracking", "Fig. 2",
        "V follows the governed reference V_ref, which the governor holds below the "
        "filtered command V_des while the FER is saturated. Look for V_ref joining "
        "V_des once the engine leaves its limit."),
    "fig3_velocity_error": (
        "Velocity tracking error", "Fig. 3",
        "e_V = V − V_ref inside its prescribed bound ±β_V; the inset shows the first "
        "second, where the paper needs 0.71 s to reach 5 ft/s. Look for the error staying "
        "well inside the bound."),
    "fig4_altitude": (
        "Altitude tracking", "Fig. 4",
        "Altitude h against the filtered command h_ref (80,000 ft to 90,000 ft). Look for "
        "the offset during the climb and how it closes."),
    "fig5_fpa": (
        "Flight-path angle tracking", "Fig. 5",
        "Top: γ and its reference γ_ref from the altitude loop. Bottom: e_γ inside "
        "±β_γ. Look for the margin to the bound."),
    "fig6_aoa": (
        "Angle of attack and its constraint", "Fig. 6",
        "α inside its band α_nom ± (β_γ + β_α), the edges dashed: |e_γ| < β_γ and "
        "|e_α| < β_α keep it there. Look for the smallest distance to an edge (the "
        "verdict table's AoA margin)."),
    "fig7_elastic": (
        "Generalized elastic coordinates", "Fig. 7",
        "The two bending modes η₁, η₂ (modal coordinates). Look for the static deflection "
        "following the angle of attack and the lightly damped oscillation on top."),
    "fig8_fer": (
        "Fuel equivalence ratio", "Fig. 8",
        "The applied FER Φ between Φ_cooling and the choking limit Φ_choking, with the "
        "command Φ_com; a command beyond the plotted range is drawn at the edge with a "
        "marker. Look for when the command returns inside the limits (end of "
        "saturation)."),
    "fig9_surfaces": (
        "Canard and elevator deflections", "Fig. 9",
        "Canard δc and elevator δe with the stated physical limit (dotted, always drawn). "
        "Look for the margin to the limit: the laws assume unlimited deflection."),
}


def _verdict_rows(verdicts):
    """The ``#verdicts`` rows; ``explained`` once a verdict carries an ``attribution``
    (from an attribution study, see :mod:`ahv_analysis.reporting.verdicts`)."""
    explained = any(v.get("attribution") for v in verdicts.values())
    rows = []
    for key, v in verdicts.items():
        why = v.get("attribution") or ""
        if isinstance(why, dict):
            why = why.get("summary") or json.dumps(why, default=str)
        rows.append(dict(verdict_cells(v), key=key, claim=v["claim"], figure=v["figure"],
                         explanation=str(why)))
    return rows, explained


def _settings_rows(summary):
    scenario = summary.get("scenario") or {}
    items = [("parameter set", summary.get("parameter_set"))]
    items += [(f"perturbation {k}", v) for k, v in (summary.get("perturbation") or {}).items()]
    items += sorted(scenario.items())
    return [(str(k), json.dumps(v, default=str)) for k, v in items]


def _html(summary, rows, figures, *, files):
    """``index.html``: the template ``reproduce.html.j2`` (:mod:`ahv_analysis.reporting.pages`)."""
    verdicts, explained = _verdict_rows(summary["verdicts"])
    cards = []
    for name in figures:
        title, paper_fig, text = CAPTIONS.get(name, (name, None, ""))
        cards.append({"name": name, "title": title, "paper_figure": paper_fig, "text": text})
    engine = summary.get("engine")
    return render("reproduce", summary=summary, engine=engine,
                  engine_text=ENGINE_TEXT.get(engine, ""), files=files,
                  diagnostic=summary.get("diagnostic"), preset=summary.get("preset"),
                  verdicts=verdicts,
                  explained=explained, cards=cards, comparison=rows,
                  settings=_settings_rows(summary))


#: How the page names each engine (``summary.json`` key ``engine``).
ENGINE_TEXT = {
    "compiled-iosys": "control.input_output_response over the compiled closed loop",
    "fast": "the compiled fast path, Rodas5P",
    "reference": "control.input_output_response over the Python blocks",
}


def _jsonable(value):
    if hasattr(value, "item"):
        return value.item()
    raise TypeError(f"not JSON-serialisable: {type(value).__name__}")
