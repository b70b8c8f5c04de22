"""Verdicts on the paper's headline claims: met or missed, and by how much.

An et al. (2020), Sect. 4, state five things about their simulation run.  From a run's
summary (the keys of ``summary.json``, :func:`ahv_analysis.reporting.summary.summarize_run`
plus its ``paper`` object), :func:`claim_verdicts` sets each claim beside the run:

==========================  ===================================  ========================
key                         claim (paper's value)                met when
==========================  ===================================  ========================
``precision_time_V``        ``|e_V|`` below 5 ft/s after 0.71 s  run's time <= 0.71 s
                            (Fig. 3)
``final_abs_eV``            final ``|e_V|`` below 0.15 ft/s      run's value < 0.15 ft/s
``fer_saturation_end``      the FER leaves saturation at 113 s   run's end <= 113 s
                            (Fig. 8)
``normalized_errors``       every normalized error below 1       largest of the four
                            (Figs. 3, 5)                         ratios < 1, run completed
``alpha_band``              AoA inside its asymmetric band       smallest margin > 0 deg
                            (Fig. 6)
==========================  ===================================  ========================

Each verdict is a dictionary with stable keys:

``claim``
    The claim in words.
``figure``
    The paper's figure that shows it (``None`` when only the text states it).
``unit``
    Unit of ``paper`` and ``run`` (``""`` for ratios).
``paper``
    The paper's value (the threshold of the rule).
``run``
    The run's value (``None`` when the run has no such signal).
``rule``
    ``"at_most"`` (met when ``run <= paper``), ``"below"`` (``run < paper``) or
    ``"above"`` (``run > paper``).
``met``
    ``True``, ``False`` or ``None`` (no value to judge).
``margin``
    Signed distance from the paper's value in ``unit``: positive is on the claim's side
    (met by that much), negative is missed by that much; ``None`` with ``met``.
``attribution``
    What drives the run's value: ``None``, or, once a sensitivity study is attached
    (:func:`attach_attribution`, ``ahv-analysis reproduce --sensitivity DIR``), a
    dictionary ``{"summary", "source", "ranking"}``: the study's sentence on that
    headline number, the file it came from and its three factors of largest swing
    (``ahv_analysis.simulation.sensitivity.attribution``).  The page shows it.

The end of FER saturation is read as "saturation is over by 113 s": a run that never
saturates meets it with the whole 113 s to spare.  The paper states the first and third
claims for its own coefficient table, which is not public (see the model page of the
documentation), so a miss there says how far this parameter set is from the paper's,
not that the controller fails.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from ahv_analysis.metrics import RATIO_KEYS

__all__ = ["attach_attribution", "claim_verdicts", "VERDICT_KEYS"]

VERDICT_KEYS = ("precision_time_V", "final_abs_eV", "fer_saturation_end",
                "normalized_errors", "alpha_band")

# verdict -> the headline number of the sensitivity study that attributes it
_ATTRIBUTED = {"precision_time_V": "t_precision_V_s", "final_abs_eV": "final_abs_eV_ftps",
               "fer_saturation_end": "fer_saturation_end_s"}



def claim_verdicts(summary: Mapping[str, Any]) -> dict[str, dict[str, Any]]:
    """The verdict on each of the paper's headline claims for one run.

    Parameters
    ----------
    summary : mapping
        A run's summary: the keys of ``summary.json`` with its ``paper`` object.

    Returns
    -------
    dict of str to dict
        One verdict per key of :data:`VERDICT_KEYS`, with the keys of the module
        docstring.

    Raises
    ------
    ValueError
        ``summary`` has no ``paper`` object.
    """
    paper = summary.get("paper")
    if not isinstance(paper, Mapping):
        raise ValueError("summary: has no 'paper' object (the paper's reported values); "
                         "pass the dictionary written to summary.json")
    ratios = [float(summary[k]) for k in RATIO_KEYS.values() if summary.get(k) is not None]
    max_ratio = max(ratios) if ratios else None
    if max_ratio is not None and summary.get("completed") is False:
        max_ratio = max(max_ratio, 1.0)     # a stopped run did not keep its bounds
    saturation_end = summary.get("fer_saturation_end_s")
    if saturation_end is None and summary.get("fer_saturated") is False:
        saturation_end = 0.0
    return {
        "precision_time_V": _verdict(
            "time after which |e_V| stays below 5 ft/s", "Fig. 3", "s",
            paper.get("t_precision_V_s"), summary.get("t_precision_V_s"), "at_most"),
        "final_abs_eV": _verdict(
            "final |e_V| below the paper's value", None, "ft/s",
            paper.get("final_abs_eV_ftps_below"), summary.get("final_abs_eV_ftps"),
            "below"),
        "fer_saturation_end": _verdict(
            "end of FER saturation", "Fig. 8", "s",
            paper.get("fer_saturation_end_s"), saturation_end, "at_most"),
        "normalized_errors": _verdict(
            "every normalized error below 1 (largest of |e_x|/beta_x)", "Figs. 3, 5", "",
            1.0 if paper.get("bounds_held", True) else None, max_ratio, "below"),
        "alpha_band": _verdict(
            "AoA inside its band (smallest margin)", "Fig. 6", "deg",
            0.0 if paper.get("alpha_band_held", True) else None,
            summary.get("alpha_band_margin_deg"), "above"),
    }


def _verdict(claim: str, figure: str | None, unit: str, paper: Any, run: Any,
             rule: str) -> dict[str, Any]:
    met: bool | None = None
    margin: float | None = None
    if paper is not None and run is not None:
        paper, run = float(paper), float(run)
        margin = run - paper if rule == "above" else paper - run
        met = margin >= 0.0 if rule == "at_most" else margin > 0.0
    return {"claim": claim, "figure": figure, "unit": unit, "paper": paper, "run": run,
            "rule": rule, "met": met, "margin": margin, "attribution": None}


def attach_attribution(verdicts: dict[str, dict[str, Any]], study: Mapping[str, Any],
                       *, source: str | None = None) -> dict[str, dict[str, Any]]:
    """Fill each verdict's ``attribution`` from a sensitivity study (in place).

    Parameters
    ----------
    verdicts : dict
        From :func:`claim_verdicts`.
    study : mapping
        A ``sensitivity.json`` (``ahv-analysis sensitivity``): its ``attribution``
        object, per headline number ``{"text", "ranking", ...}``.
    source : str, optional
        Where the study was read from (shown with it).

    Returns
    -------
    dict
        ``verdicts``.

    Raises
    ------
    ValueError
        ``study`` has no ``attribution`` object.
    """
    table = study.get("attribution")
    if not isinstance(table, Mapping):
        raise ValueError(f"sensitivity study {source or ''}: has no 'attribution' object "
                         "(write it with ahv-analysis sensitivity)")
    for key, headline in _ATTRIBUTED.items():
        entry = table.get(headline)
        if key in verdicts and isinstance(entry, Mapping):
            verdicts[key]["attribution"] = {
                "summary": entry.get("text"), "source": source,
                "ranking": list(entry.get("ranking") or [])[:3]}
    return verdicts

