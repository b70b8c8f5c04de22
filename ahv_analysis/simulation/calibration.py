"""The ``paper-calibrated`` preset: open choices fitted to the paper's reported numbers.

The paper reports three headline numbers for its Sect. 4 run: ``|e_V| < 5 ft/s`` from
0.71 s on, a final ``|e_V|`` below 0.15 ft/s and the end of FER saturation at 113 s,
with every bound held.  Three of the choices it leaves open move them (see the
sensitivity study, :mod:`ahv_analysis.simulation.sensitivity`): the initial velocity
error ``e_V0``, the choking-limit scale ``choke_scale`` and the adaptive constant
``kappa_V1`` (with the Remark-5 rule ``rho_V1 = kappa_V1 / (2 k_V)``, so the preset
keeps Remark 5).  The fit is a statement about those choices, not a measurement: the
choking scale found is the one that makes this model's saturation end when the
paper's does.

Objective (on the fast path, on the coefficient draw of ``base``, the default
seed-2020 draw)::

    J = ((t_prec - 0.71) / 0.71)^2 + (max(0, |e_V|_final - 0.15) / 0.15)^2
        + ((t_sat_end - 113) / 113)^2 + 100 [a bound not held or the run stopped]

minimised by :func:`scipy.optimize.brute` on a coarse grid and then
:func:`scipy.optimize.minimize` (Nelder-Mead, with bounds) from the best grid point,
in the variables of :data:`VARIABLES`.  :func:`fit_preset` returns everything the
preset file records: objective, bounds, result, residuals, the headline numbers at
the fit and on other coefficient draws.
"""

import json
import math
import time
from importlib import resources
from pathlib import Path

import numpy as np

from ahv_analysis.controllers.scenario import PAPER_REPORTED, paper_scenario
from ahv_analysis.outputs import atomic_write_json

__all__ = ["preset_record", "slow_adaptation_fit", "SLOW_ADAPTATION", "SLOW_ADAPTATION_TEXT",
           "VARIABLES", "TARGETS", "OBJECTIVE_TEXT", "SURFACE_LIMIT_DEG",
           "available_presets", "preset_path",
           "load_preset", "objective_terms", "fit_preset", "evaluate_draws",
           "precision_tradeoff", "write_preset"]

# name -> (lower, upper); scenario_at maps them onto scenario fields
VARIABLES = {
    "choke_scale": (0.8, 1.6),
    "e_V0": (-49.0, 49.0),
    "log10_kappa_V1": (0.0, math.log10(400.0)),
}
TARGETS = {
    "t_precision_V_s": PAPER_REPORTED["t_precision_V_s"],
    "final_abs_eV_ftps": PAPER_REPORTED["final_abs_eV_ftps_below"],
    "fer_saturation_end_s": PAPER_REPORTED["fer_saturation_end_s"],
}
OBJECTIVE_TEXT = (
    "J = ((t_prec - 0.71)/0.71)^2 + (max(0, final|e_V| - 0.15)/0.15)^2 "
    "+ ((t_sat_end - 113)/113)^2 + 100 if a bound is not held, the run stopped, the "
    "mission was not completed or a peak surface deflection exceeds 30 deg; "
    "variables choke_scale, e_V0, log10(kappa_V1) with rho_V1 = kappa_V1 / (2 k_V)")
#: The surface limit the fit keeps (deg): the located peaks of ``abs(delta_c)`` and
#: ``abs(delta_e)``.
SURFACE_LIMIT_DEG = 30.0
PRESETS = ("paper-calibrated", "paper-slow-adaptation")
#: The paper-slow-adaptation preset: off Remark 5 (rho_V1 = 1000 kappa_V1), found by the
#: grid of ``studies/slow_adaptation_search.py``.
SLOW_ADAPTATION = {"e_V0": -45.0, "choke_scale": 1.2, "kappa_V1": 5.0, "rho_V1": 5000.0}
SLOW_ADAPTATION_TEXT = (
    "Sect. 4 off Remark 5: rho_V1 = 5000 >> kappa_V1 = 5 (the remark asks for rho_V1 << "
    "kappa_V1), e_V0 = -45 ft/s, choke_scale = 1.2, from a 3^4 grid over e_V0, "
    "choke_scale, kappa_V1 and rho_V1 on the seed-2020 draw (consistent start); all three "
    "reported numbers within 20 %, every bound held, |delta| <= 30 deg; against the "
    "paper's own Remark 5")


def available_presets():
    """Names of the presets shipped with the package."""
    return PRESETS


def preset_path(name):
    """The file of a shipped preset."""
    if name not in PRESETS:
        raise ValueError(f"preset {name!r} is not one of {', '.join(PRESETS)}")
    return Path(str(resources.files("ahv_analysis.controllers") / "presets"
                    / f"{name}.json"))


def load_preset(name, **overrides):
    """The scenario of a shipped preset (its ``scenario`` table), with ``overrides``.

    The preset file also records its fit (``fit``, ``draws``, ``tradeoff``); only the
    ``scenario`` table sets fields.
    """
    path = preset_path(name)
    doc = json.loads(path.read_text())
    return paper_scenario().replace(**{**doc["scenario"], **overrides})


def preset_record(name):
    """What a run's ``summary.json`` says of the preset it came from.

    Returns
    -------
    dict
        ``name``, ``fitted`` (True: the fields were fitted to the paper's reported
        numbers), ``objective`` (the fit's objective in words), ``residuals`` (of the
        recorded fit), ``source`` (the preset file's name) and ``description``.
    """
    path = preset_path(name)
    doc = json.loads(path.read_text())
    fit = doc.get("fit") or {}
    return {"name": name, "fitted": bool(fit), "objective": fit.get("objective"),
            "residuals": fit.get("residuals"), "source": path.name,
            "description": doc.get("description")}


def scenario_at(x, base):
    """The scenario of the fit variables ``x`` (in the order of :data:`VARIABLES`)."""
    choke, e_V0, log_k = (float(v) for v in x)
    kappa = 10.0 ** log_k
    return base.replace(choke_scale=choke, e_V0=e_V0, kappa_V1=kappa,
                        rho_V1=kappa / (2.0 * base.k_V))


def objective_terms(summary):
    """Residuals of one run's headline numbers against :data:`TARGETS`.

    Returns
    -------
    dict
        ``t_precision``, ``final_eV`` (one-sided: 0 below 0.15 ft/s),
        ``saturation_end`` (relative), ``penalty`` and the total ``J``.
    """
    t_prec = summary.get("t_precision_V_s")
    sat = summary.get("fer_saturation_end_s")
    final = summary.get("final_abs_eV_ftps")
    r_t = 10.0 if t_prec is None else (t_prec - TARGETS["t_precision_V_s"]) \
        / TARGETS["t_precision_V_s"]
    r_f = 10.0 if final is None else max(0.0, final - TARGETS["final_abs_eV_ftps"]) \
        / TARGETS["final_abs_eV_ftps"]
    r_s = ((0.0 if sat is None else sat) - TARGETS["fer_saturation_end_s"]) \
        / TARGETS["fer_saturation_end_s"]
    surfaces = [summary.get(k) for k in ("max_abs_delta_c_deg", "max_abs_delta_e_deg")]
    feasible = (summary.get("all_bounds_held") and summary.get("completed")
                and summary.get("mission_completed") is not False
                and all(v is not None and v <= SURFACE_LIMIT_DEG for v in surfaces))
    penalty = 0.0 if feasible else 100.0
    return {"t_precision": r_t, "final_eV": r_f, "saturation_end": r_s,
            "penalty": penalty, "J": r_t * r_t + r_f * r_f + r_s * r_s + penalty}


def fit_preset(*, base=None, grid=5, maxfev=800):
    """Fit the preset's variables (see the module docstring).

    Parameters
    ----------
    base : Scenario, optional
        The scenario whose other fields the preset keeps (default: the paper's, with
        its seed-2020 draw).
    grid : int, optional
        Points per variable of the coarse grid (``scipy.optimize.brute``).
    maxfev : int, optional
        Largest number of objective evaluations of the Nelder-Mead polish; it stops
        earlier on its tolerances (``xatol`` 1e-3 of each variable's range, ``fatol``
        1e-4: the time to precision is read on a 1-ms grid, so ``J`` is a staircase
        finer tolerances cannot resolve), and the record says which
        (``optimizer_status``, ``converged``).

    Returns
    -------
    dict
        ``objective``, ``variables`` (bounds), ``x``, ``scenario_changes``,
        ``headline`` (the fitted run's located metrics, :mod:`ahv_analysis.metrics`),
        ``residuals``, ``nfev``, ``wall_time_s``, ``optimizer`` (the message of
        ``scipy.optimize.minimize``), ``optimizer_status``, ``converged``.
    """
    from scipy import optimize

    from ahv_analysis.simulation.sensitivity import headline_numbers

    base = paper_scenario() if base is None else base
    start = time.perf_counter()
    count = {"n": 0}

    def J(x):
        count["n"] += 1
        return objective_terms(headline_numbers(scenario_at(x, base)))["J"]

    bounds = list(VARIABLES.values())
    x_grid = optimize.brute(J, [slice(lo, hi, complex(0, grid)) for lo, hi in bounds],
                            finish=None)
    lo = np.array([b[0] for b in bounds])
    span = np.array([b[1] - b[0] for b in bounds])

    def J_unit(u):
        return J(lo + span * np.asarray(u))

    res = optimize.minimize(J_unit, (x_grid - lo) / span, method="Nelder-Mead",
                            bounds=[(0.0, 1.0)] * len(bounds),
                            options={"maxfev": maxfev, "xatol": 1e-3, "fatol": 1e-4})
    x = lo + span * res.x
    fitted = scenario_at(x, base)
    # The preset states rounded values; its headline numbers are those of the
    # rounded scenario (what `reproduce --preset` runs).
    changes = {k: _round(getattr(fitted, k)) for k in ("choke_scale", "e_V0",
                                                       "kappa_V1")}
    changes["rho_V1"] = changes["kappa_V1"] / (2.0 * base.k_V)
    scenario = base.replace(**changes)
    summary = headline_numbers(scenario)
    return {
        "objective": OBJECTIVE_TEXT,
        "variables": {k: list(v) for k, v in VARIABLES.items()},
        "x": dict(zip(VARIABLES, (float(v) for v in x))),
        "x_grid": dict(zip(VARIABLES, (float(v) for v in x_grid))),
        "scenario_changes": changes,
        "headline": _headline(summary),
        "residuals": objective_terms(summary),
        "nfev": count["n"],
        "optimizer": f"scipy.optimize.brute ({grid}^{len(bounds)} grid) then "
                     f"Nelder-Mead: {res.message}",
        "optimizer_status": int(res.status),
        "converged": bool(res.success),
        "wall_time_s": time.perf_counter() - start,
        "remark_5_kept": bool(math.isclose(changes["rho_V1"],
                                           changes["kappa_V1"] / (2 * base.k_V))
                              and base.rho_V2 <= base.kappa_V2 / (2 * base.k_V) * (1 + 1e-12)),
    }


def evaluate_draws(scenario, draws=("nominal", 1, 2, 3, 4, 5, 6, 7, 8)):
    """The headline numbers of ``scenario`` on other coefficient draws.

    Returns
    -------
    list of dict
        Per draw: ``draw`` and the headline numbers, ``within_20pct`` per target
        (the final ``|e_V|`` counts as met below 1.2 x 0.15 ft/s).
    """
    from ahv_analysis.simulation.sensitivity import headline_numbers

    rows = []
    for draw in draws:
        changes = {"nominal": True} if draw == "nominal" else {"seed": int(draw),
                                                               "nominal": False}
        summary = headline_numbers(scenario.replace(**changes))
        row = {"draw": draw, **_headline(summary)}
        row["within_20pct"] = _within(summary)
        rows.append(row)
    return rows


def precision_tradeoff(scenario, *, kappas=(5.0, 20.0, 68.87, 200.0, 1000.0, 4000.0),
                       e_V0s=tuple(float(v) for v in range(-48, 49, 2))):
    """The longest time to precision reachable at each ``kappa_V1``, and its final ``|e_V|``.

    For each ``kappa_V1`` (``rho_V1 = kappa_V1 / (2 k_V)``) the initial error of
    ``e_V0s`` [ft/s] that gives the longest time to precision with every bound held.

    Returns
    -------
    list of dict
        ``kappa_V1``, ``e_V0``, ``t_precision_V_s``, ``final_abs_eV_ftps``,
        ``fer_saturation_end_s``.
    """
    from ahv_analysis.simulation.sensitivity import headline_numbers

    rows = []
    for kappa in kappas:
        best = None
        for e in e_V0s:
            summary = headline_numbers(scenario.replace(
                kappa_V1=kappa, rho_V1=kappa / (2.0 * scenario.k_V), e_V0=e))
            t_prec = summary.get("t_precision_V_s")
            if summary["all_bounds_held"] and t_prec is not None \
                    and (best is None or t_prec > best["t_precision_V_s"]):
                best = {"kappa_V1": kappa, "e_V0": e, "t_precision_V_s": t_prec,
                        "final_abs_eV_ftps": summary["final_abs_eV_ftps"],
                        "fer_saturation_end_s": summary["fer_saturation_end_s"]}
        rows.append(best)
    return rows


def slow_adaptation_fit(base=None):
    """The record of the ``paper-slow-adaptation`` preset: its run's located metrics.

    Returns
    -------
    dict
        As :func:`fit_preset` (``objective``, ``scenario_changes``, ``headline``,
        ``residuals``, ``optimizer``, ``optimizer_status``, ``converged``,
        ``remark_5_kept`` False).
    """
    from ahv_analysis.simulation.sensitivity import headline_numbers

    base = paper_scenario() if base is None else base
    summary = headline_numbers(base.replace(**SLOW_ADAPTATION))
    return {
        "objective": OBJECTIVE_TEXT.split("; variables")[0] + "; settings e_V0, "
                     "choke_scale, kappa_V1, rho_V1 on a 3^4 grid",
        "scenario_changes": dict(SLOW_ADAPTATION),
        "headline": _headline(summary),
        "residuals": objective_terms(summary),
        "optimizer": "exhaustive grid (studies/slow_adaptation_search.py): 81 settings, "
                     "best by J",
        "optimizer_status": 0,
        "converged": True,
        "remark_5_kept": False,
    }


def write_preset(fit, draws, path, *, base_changes=None, tradeoff=None, description=None):
    """Write a preset file: ``scenario`` (the fitted fields), ``fit`` and ``draws``.

    Written atomically (:func:`ahv_analysis.outputs.atomic_write_json`).
    """
    path = Path(path)
    doc = {
        "description": description or (
            "Sect. 4 with the open choices e_V0, choke_scale and kappa_V1 "
            "(rho_V1 = kappa_V1 / (2 k_V), Remark 5) fitted to the paper's "
            "reported numbers (0.71 s, < 0.15 ft/s, 113 s) on the seed-2020 "
            "draw; a fit, not a measurement"),
        "scenario": {**(base_changes or {}), **fit["scenario_changes"]},
        "fit": fit,
        "draws": draws,
        "tradeoff": tradeoff,
    }
    atomic_write_json(path, doc)
    return path


def _round(value):
    # Rounded so the preset's file states values a reader can type; the regression
    # values of the tests are those of the rounded preset.
    return float(f"{value:.4g}")


def _headline(summary):
    keys = ("t_precision_V_s", "final_abs_eV_ftps", "fer_saturation_end_s",
            "max_ratio_eV_betaV", "max_ratio_egamma_betagamma",
            "max_ratio_ealpha_betaalpha", "max_ratio_eQ_betaQ", "max_abs_delta_c_deg",
            "max_abs_delta_e_deg", "t_max_abs_delta_e_s", "all_bounds_held", "completed",
            "mission_completed", "fer_saturated_at_end")
    return {k: summary.get(k) for k in keys}


def _within(summary):
    t_prec, final, sat = (summary.get(k) for k in TARGETS)
    return {
        "t_precision_V_s": t_prec is not None and abs(t_prec - 0.71) <= 0.2 * 0.71,
        "final_abs_eV_ftps": final is not None and final <= 1.2 * 0.15,
        "fer_saturation_end_s": sat is not None and abs(sat - 113.0) <= 0.2 * 113.0,
        "all_bounds_held": bool(summary.get("all_bounds_held")),
    }
