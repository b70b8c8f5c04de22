"""Verdicts on the paper's headline claims, each judged by its kind.

An et al. (2020), Sect. 4, state things of two kinds about their run, and a claim is
judged by its kind:

* a **bound** (every error inside its prescribed bound, the AoA inside its band, the
  final ``|e_V|`` below 0.15 ft/s, the mission flown to its end) is *met* or *missed*;
* a **reported value** (0.71 s to precision, the end of FER saturation at 113 s) is
  *reproduced* when the run's value is within :data:`VALUE_TOLERANCE` (±20 %) of the
  paper's, else *not reproduced*, with its signed relative deviation;
* a claim the run cannot exercise (a velocity error that never reaches 5 ft/s, an FER
  that never saturates, a final error of a mission that did not end) is *not
  exercised*.

From a run's summary (the keys of ``summary.json``,
:func:`ahv_analysis.reporting.summary.summarize_run` plus its ``paper`` object),
:func:`claim_verdicts` sets each claim beside the run:

``precision_time_V`` (reported value, Fig. 3)
    ``|e_V|`` below 5 ft/s after 0.71 s: within ±20 % of 0.71 s; not exercised when
    ``|e_V|`` never reaches 5 ft/s (time 0).
``final_abs_eV`` (bound)
    final ``|e_V|`` below 0.15 ft/s: met when the run's value is below; not exercised
    when the FER is still saturated at the end.
``fer_saturation_end`` (reported value, Fig. 8)
    the FER leaves saturation at 113 s: within ±20 % of 113 s; not exercised when it
    never saturates; not reproduced when it never ends.
``normalized_errors`` (bound, Figs. 3, 5)
    every normalized error below 1: the largest of the four ratios < 1, run completed.
``alpha_band`` (bound, Fig. 6)
    AoA inside its asymmetric band: smallest margin > 0 deg.
``mission`` (bound, Figs. 2, 4)
    the climb and acceleration completed: ``mission_completed`` of the run metrics.

Each verdict is a dictionary with stable keys:

``claim``
    The claim in words.
``figure``
    The paper's figure that shows it (``None`` when only the text states it).
``unit``
    Unit of ``paper`` and ``run`` (``""`` for ratios).
``kind``
    ``"bound"`` or ``"reported_value"``.
``status``
    ``"met"``, ``"missed"`` (bounds), ``"reproduced"``, ``"not_reproduced"``
    (reported values) or ``"not_exercised"``.
``paper``
    The paper's value (the threshold of a bound, the value reported).
``run``
    The run's value (``None`` when the run has no such value).
``rule``
    ``"at_most"`` (met when ``run <= paper``), ``"below"`` (``run < paper``),
    ``"above"`` (``run > paper``), ``"within"`` (reproduced when ``|run - paper| <=
    tolerance |paper|``) or ``"true"`` (met when ``run`` is true; ``paper`` and
    ``run`` are booleans: the mission).
``met``
    ``True`` (met, reproduced), ``False`` (missed, not reproduced) or ``None`` (not
    exercised).
``margin``
    Signed distance in ``unit``: for a bound, from the paper's value, positive on the
    claim's side; for a reported value, from the edge of the ±20 % band, positive
    inside it; ``None`` when not exercised and for the mission.
``deviation``
    Reported values: ``(run - paper) / paper``, signed; ``None`` otherwise.
``tolerance``
    Reported values: :data:`VALUE_TOLERANCE`; ``None`` otherwise.
``note``
    Why a claim is not exercised or not reproduced without a value, else ``None``.
``attribution``
    What drives the run's value: ``None``, or, once a sensitivity study is attached
    (:func:`attach_attribution`, ``ahv-analysis reproduce --sensitivity DIR``), a
    dictionary ``{"summary", "source", "ranking"}``: the study's sentence on that
    headline number, the file it came from and its three factors of largest swing
    (``ahv_analysis.simulation.sensitivity.attribution``).  The page shows it.

The paper states its reported values for its own coefficient table, which is not
public (see the model page of the documentation), so a value not reproduced says how
far this parameter set is from the paper's, not that the controller fails.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from ahv_analysis.metrics import RATIO_KEYS

__all__ = ["attach_attribution", "claim_verdicts", "VERDICT_KEYS", "VALUE_TOLERANCE",
           "STATUSES"]

VERDICT_KEYS = ("precision_time_V", "final_abs_eV", "fer_saturation_end",
                "normalized_errors", "alpha_band", "mission")

#: A reported value is reproduced within this fraction of the paper's value.
VALUE_TOLERANCE = 0.2

#: Every value of a verdict's ``status``.
STATUSES = ("met", "missed", "reproduced", "not_reproduced", "not_exercised")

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
    saturated_at_end = summary.get("fer_saturated_at_end") is True
    precision = summary.get("t_precision_V_s")
    saturation = summary.get("fer_saturation_end_s")
    mission = summary.get("mission_completed")
    return {
        "precision_time_V": _value(
            "time after which |e_V| stays below 5 ft/s", "Fig. 3", "s",
            paper.get("t_precision_V_s"), precision,
            "|e_V| never reaches 5 ft/s: the run does not exercise the time to precision"
            if precision == 0.0 else None),
        "final_abs_eV": _bound(
            "final |e_V| below the paper's value", None, "ft/s",
            paper.get("final_abs_eV_ftps_below"), summary.get("final_abs_eV_ftps"),
            "below",
            "the FER is still saturated at the end: the governor (14) has moved V_ref "
            "onto the vehicle, so the final |e_V| says nothing of the tracking"
            if saturated_at_end else None),
        "fer_saturation_end": _value(
            "end of FER saturation", "Fig. 8", "s",
            paper.get("fer_saturation_end_s"), saturation,
            "the FER never saturates" if summary.get("fer_saturated") is False else None,
            missing="saturation never ended" if saturated_at_end else None),
        "normalized_errors": _bound(
            "every normalized error below 1 (largest of |e_x|/beta_x)", "Figs. 3, 5", "",
            1.0 if paper.get("bounds_held", True) else None, max_ratio, "below"),
        "alpha_band": _bound(
            "AoA inside its band (smallest margin)", "Fig. 6", "deg",
            0.0 if paper.get("alpha_band_held", True) else None,
            summary.get("alpha_band_margin_deg"), "above"),
        "mission": _mission(mission, summary),
    }


def _base(claim: str, figure: str | None, unit: str, kind: str, paper: Any, run: Any,
          rule: str) -> dict[str, Any]:
    return {"claim": claim, "figure": figure, "unit": unit, "kind": kind,
            "status": "not_exercised",
            "paper": None if paper is None else float(paper),
            "run": None if run is None else float(run), "rule": rule, "met": None,
            "margin": None, "deviation": None, "tolerance": None, "note": None,
            "attribution": None}


def _bound(claim: str, figure: str | None, unit: str, paper: Any, run: Any, rule: str,
           not_exercised: str | None = None) -> dict[str, Any]:
    """A bound claim: met or missed (``rule`` as in the module docstring)."""
    out = _base(claim, figure, unit, "bound", paper, run, rule)
    if not_exercised is not None:
        out["note"] = not_exercised
    elif out["paper"] is not None and out["run"] is not None:
        margin = out["run"] - out["paper"] if rule == "above" else out["paper"] - out["run"]
        met = margin >= 0.0 if rule == "at_most" else margin > 0.0
        out.update(margin=margin, met=met, status="met" if met else "missed")
    return out


def _value(claim: str, figure: str | None, unit: str, paper: Any, run: Any,
           not_exercised: str | None, *, missing: str | None = None) -> dict[str, Any]:
    """A reported value: reproduced within ``VALUE_TOLERANCE`` of the paper's, or not.

    ``missing`` says why the run has no value that contradicts the claim (reported as
    not reproduced); ``not_exercised`` why it cannot judge it.
    """
    out = _base(claim, figure, unit, "reported_value", paper, run, "within")
    out["tolerance"] = VALUE_TOLERANCE
    if not_exercised is not None:
        out["note"] = not_exercised
    elif missing is not None:
        out.update(note=missing, met=False, status="not_reproduced")
    elif out["paper"] is not None and out["run"] is not None:
        paper, run = out["paper"], out["run"]
        margin = VALUE_TOLERANCE * abs(paper) - abs(run - paper)
        met = margin >= 0.0
        out.update(margin=margin, met=met,
                   deviation=(run - paper) / paper if paper != 0.0 else None,
                   status="reproduced" if met else "not_reproduced")
    return out


def _mission(completed: Any, summary: Mapping[str, Any]) -> dict[str, Any]:
    """The mission claim: the run ended with the climb and acceleration done."""
    out = _base("mission completed (saturation over, V and h at the filtered commands)",
                "Figs. 2, 4", "", "bound", None, None, "true")
    out["paper"] = True
    if completed is None:
        return out
    out.update(met=bool(completed), status="met" if completed else "missed",
               run=bool(completed))
    if not completed:
        out["note"] = ("the run stopped early" if summary.get("completed") is False
                       else "the FER is still saturated at the end"
                       if summary.get("fer_saturated_at_end")
                       else "V or h ends outside the mission tolerance of the filtered "
                       "commands")
    return out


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

