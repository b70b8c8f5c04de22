"""What drives each headline number: one-at-a-time sensitivity (compiled by default).

Each choice the paper leaves open is varied alone, over a stated admissible range,
from the baseline scenario (the default, uncalibrated one), and every headline number
of Sect. 4 is read from :func:`~ahv_analysis.metrics.run_metrics` (the keys of ``summary.json``):

==================================  ====================================================
headline                            meaning (paper's value)
==================================  ====================================================
``t_precision_V_s``                 time to ``|e_V| < 5 ft/s`` for good (0.71 s)
``final_abs_eV_ftps``               final ``|e_V|`` (< 0.15 ft/s)
``fer_saturation_end_s``            end of FER saturation (113 s)
``max_ratio_eV_betaV`` ...          max ``|e_x,nor|`` of each loop (< 1)
``max_abs_delta_c_deg``, ``_e_``    peak canard and elevator deflections
==================================  ====================================================

The factors (:data:`FACTORS`): the choking-limit scale, the initial velocity error,
the adaptive constants ``kappa_V1`` / ``kappa_V2`` (with the Remark-5 rule
``rho_Vi = kappa_Vi / (2 k_V)``), ``rho_V1`` / ``rho_V2`` off the rule, ``eps``,
``Theta_Phi_hat(0)``, the disturbance frequency, a thrust-coefficient draw and the
coefficient draw (the nominal plant and several seeds).

Resolution: the time to precision is read on a 1-ms grid over the first
:data:`FINE_WINDOW_S` seconds (a second, short run of the same scenario), the other
numbers on the scenario's 0.1-s grid; when the summary's metrics become exact between
samples the second run can go.

:func:`run_sensitivity` returns (and :func:`write_sensitivity` writes) a JSON-ready
dictionary with the stable keys ``baseline``, ``factors``, ``headlines``,
``attribution``, ``quick``, ``engine``, ``wall_time_s``.  Every run is flown on the
engine named (default the compiled fast path, :mod:`ahv_analysis.simulation.engines`).
"""

import dataclasses
import math
import time
from pathlib import Path

from ahv_analysis.controllers.scenario import PAPER_REPORTED, paper_scenario
from ahv_analysis.outputs import atomic_savefig, atomic_write_json

__all__ = ["Factor", "FACTORS", "HEADLINES", "FINE_WINDOW_S", "headline_numbers",
           "run_sensitivity", "write_sensitivity", "plot_tornado"]

# Time window [s] and grid spacing [s] of the run that resolves the time to precision.
FINE_WINDOW_S = 5.0
FINE_STEP_S = 0.001

# headline key -> (label, unit, the paper's value or bound, None when it gives none)
HEADLINES = {
    "t_precision_V_s": ("time to |e_V| < 5 ft/s", "s", PAPER_REPORTED["t_precision_V_s"]),
    "final_abs_eV_ftps": ("final |e_V|", "ft/s", PAPER_REPORTED["final_abs_eV_ftps_below"]),
    "fer_saturation_end_s": ("end of FER saturation", "s",
                             PAPER_REPORTED["fer_saturation_end_s"]),
    "max_ratio_eV_betaV": ("max |e_V|/beta_V", "-", 1.0),
    "max_ratio_egamma_betagamma": ("max |e_gamma|/beta_gamma", "-", 1.0),
    "max_ratio_ealpha_betaalpha": ("max |e_alpha|/beta_alpha", "-", 1.0),
    "max_ratio_eQ_betaQ": ("max |e_Q|/beta_Q", "-", 1.0),
    "max_abs_delta_c_deg": ("peak |delta_c|", "deg", None),
    "max_abs_delta_e_deg": ("peak |delta_e|", "deg", None),
}

# Headlines whose paper value is an upper bound, not a value.
_PAPER_UPPER_BOUNDS = ("final_abs_eV_ftps", "max_ratio_eV_betaV",
                       "max_ratio_egamma_betagamma", "max_ratio_ealpha_betaalpha",
                       "max_ratio_eQ_betaQ")


@dataclasses.dataclass(frozen=True)
class Factor:
    """One open choice and the values it takes.

    Attributes
    ----------
    name : str
        Key in ``sensitivity.json``.
    values, quick_values : tuple
        The values of the full and of the ``--quick`` study.
    admissible : str
        The stated admissible range and where it comes from.
    changes : callable
        ``value -> dict`` of scenario fields to change.
    """

    name: str
    values: tuple
    quick_values: tuple
    admissible: str
    changes: object


def _rule(kappa, k_V=5.0):
    return kappa / (2.0 * k_V)


def _draw(value):
    return {"nominal": True} if value == "nominal" else {"seed": int(value)}


FACTORS = (
    Factor("choke_scale", (0.8, 0.9, 1.0, 1.1, 1.2, 1.35, 1.5), (0.9, 1.0, 1.2),
           "[0.8, 1.5] x the assumed Rayleigh / oblique-shock limit (its inputs, "
           "combustor Mach and heat release, are assumed, not published)",
           lambda v: {"choke_scale": v}),
    Factor("e_V0", (-45.0, -30.0, -15.0, -5.0, 0.0, 5.0, 15.0, 30.0, 45.0),
           (-30.0, 0.0, 30.0),
           "|e_V(0)| < varpi_V,0 = 50 ft/s (Sect. 3.1: velocity measurement error)",
           lambda v: {"e_V0": v}),
    Factor("kappa_V1", (1.0, 2.0, 5.0, 20.0, 50.0, 200.0), (1.0, 5.0, 200.0),
           "[1, 200], rho_V1 = kappa_V1 / (2 k_V) (Remark 5 rule; 200 the former default)",
           lambda v: {"kappa_V1": v, "rho_V1": _rule(v)}),
    Factor("kappa_V2", (0.005, 0.05, 0.5, 5.0), (0.05, 0.5),
           "[0.005, 5], rho_V2 = kappa_V2 / (2 k_V) (Remark 5 rule)",
           lambda v: {"kappa_V2": v, "rho_V2": _rule(v)}),
    Factor("rho_V1", (0.05, 0.5, 5.0, 50.0), (0.5, 50.0),
           "[0.05, 50] at kappa_V1 = 5 (off the rule above 0.5: rho_V1 > kappa_V1 / 10)",
           lambda v: {"rho_V1": v}),
    Factor("rho_V2", (0.005, 0.05, 0.5, 5.0, 50.0), (0.05, 50.0),
           "[0.005, 50] at kappa_V2 = 0.5 (off the rule above 0.05; 50 the former default)",
           lambda v: {"rho_V2": v}),
    Factor("eps", (0.001, 0.01, 0.1, 1.0), (0.01, 1.0),
           "[0.001, 1] (eq. (27): any eps > 0; Remark 5: small)",
           lambda v: {"eps": v}),
    Factor("theta_phi_hat0_scale", (0.5, 0.75, 1.0, 1.25, 1.5), (0.5, 1.5),
           "[0.5, 1.5] x nominal Theta_Phi (the projection box, +-50 %)",
           lambda v: {"theta_phi_hat0_scale": v}),
    Factor("disturbance_frequency", (0.1, 0.3, 1.0, 3.0, 10.0), (0.3, 3.0),
           "[0.1, 10] rad/s (Sect. 4 gives the 5 % amplitude, not the frequency)",
           lambda v: {"disturbance_frequency": v}),
    Factor("uncertainty_thrust", (0.0, 0.05, 0.1, 0.2), (0.0, 0.2),
           "[0, 0.2]: thrust coefficients drawn too (the paper perturbs only the "
           "aerodynamic ones; Assumption 1 allows them)",
           lambda v: {"uncertainty_thrust": v}),
    Factor("draw", ("nominal", 2020, 1, 2, 3, 4, 5, 6, 7, 8), ("nominal", 2020, 1),
           "the nominal plant and seeded draws within +-20 % of the aerodynamic groups "
           "(Assumption 1)",
           _draw),
)


def headline_numbers(scenario, *, engine="fast"):
    """Summary of one run, the time to precision read to the millisecond.

    The run on the scenario's grid gives every number; a second run over the first
    :data:`FINE_WINDOW_S` seconds on a 1-ms grid gives the time to precision whenever
    the first run's last excursion above 5 ft/s ends inside that window (both read
    through :func:`~ahv_analysis.metrics.run_metrics`).  A run whose
    samples never exceed 2.5 ft/s needs no second run: its time to precision is 0.

    Parameters
    ----------
    scenario : Scenario
    engine : str, optional
        The engine of both runs (:mod:`ahv_analysis.simulation.engines`; default the
        compiled fast path).

    Returns
    -------
    dict
        The summary of the full run with ``t_precision_V_s`` replaced as above and
        ``t_precision_resolution_s`` added.
    """
    from ahv_analysis.metrics import PRECISION_V_FTPS, run_metrics
    from ahv_analysis.simulation.run import fly

    summary = run_metrics(fly(scenario, engine=engine))
    coarse = summary.get("t_precision_V_s")
    step = scenario.duration / max(1, scenario.n_points - 1)
    summary["t_precision_resolution_s"] = step
    window = min(FINE_WINDOW_S, scenario.duration)
    # No sample reached 5 ft/s and the largest |e_V| at the samples is below half of
    # it (|e_V| <= max_ratio * beta_V(0)): no excursion hides between samples, and the
    # time to precision is 0 without a second run.
    quiet = coarse == 0.0 and summary.get("max_ratio_eV_betaV") is not None \
        and summary["max_ratio_eV_betaV"] * scenario.beta_V_w0 < 0.5 * PRECISION_V_FTPS
    if quiet:
        summary["t_precision_resolution_s"] = FINE_STEP_S
    elif coarse is not None and coarse <= window - step:
        fine = scenario.replace(duration=window,
                                n_points=int(round(window / FINE_STEP_S)) + 1)
        fine_summary = run_metrics(fly(fine, engine=engine))
        summary["t_precision_V_s"] = fine_summary["t_precision_V_s"]
        summary["t_precision_resolution_s"] = FINE_STEP_S
    return summary


def run_sensitivity(*, baseline=None, quick=False, factors=None, progress=None,
                    engine="fast"):
    """Vary each factor alone from ``baseline`` and collect the headline numbers.

    Parameters
    ----------
    baseline : Scenario, optional
        Default: :func:`~ahv_analysis.controllers.scenario.paper_scenario`.
    quick : bool, optional
        The factors' ``quick_values`` (about 20 runs) instead of ``values``.
    factors : sequence of str, optional
        Names of :data:`FACTORS` to run (default: all).
    progress : callable, optional
        Called as ``progress(factor, value)`` before each run.
    engine : str, optional
        The engine of every run (:mod:`ahv_analysis.simulation.engines`; default
        ``fast``).

    Returns
    -------
    dict
        JSON-ready: ``baseline`` (``scenario``, ``headline``), ``factors`` (per factor
        ``admissible``, ``values``, ``response`` per headline, ``completed``,
        ``all_bounds_held``, ``mission_completed``), ``headlines`` (label, unit,
        paper), ``attribution``, ``quick``, ``engine`` (the engine that flew the runs),
        ``wall_time_s``.

    Raises
    ------
    ValueError
        An unknown factor name.
    """
    start = time.perf_counter()
    known = {f.name: f for f in FACTORS}
    names = list(known) if factors is None else list(factors)
    unknown = [n for n in names if n not in known]
    if unknown:
        raise ValueError(f"factors: unknown {', '.join(map(repr, unknown))}; known: "
                         f"{', '.join(known)}")
    from ahv_analysis.simulation.engines import resolve_engine

    engine = resolve_engine(engine)
    base = paper_scenario() if baseline is None else baseline
    base_summary = headline_numbers(base, engine=engine)
    out = {
        "quick": bool(quick),
        "engine": engine,
        "baseline": {"scenario": base.to_dict(), "headline": _pick(base_summary)},
        "headlines": {k: {"label": lab, "unit": unit, "paper": paper}
                      for k, (lab, unit, paper) in HEADLINES.items()},
        "factors": {},
    }
    for name in names:
        factor = known[name]
        values = factor.quick_values if quick else factor.values
        entry = {"admissible": factor.admissible, "values": list(values),
                 "response": {k: [] for k in HEADLINES}, "completed": [],
                 "all_bounds_held": [], "mission_completed": [], "diagnostic": []}
        for value in values:
            if progress is not None:
                progress(name, value)
            summary = headline_numbers(base.replace(**factor.changes(value)), engine=engine)
            for key in HEADLINES:
                entry["response"][key].append(_finite_or_none(summary.get(key)))
            entry["completed"].append(bool(summary["completed"]))
            entry["all_bounds_held"].append(bool(summary["all_bounds_held"]))
            entry["mission_completed"].append(bool(summary.get("mission_completed")))
            diag = summary.get("diagnostic")
            entry["diagnostic"].append(None if diag is None else diag.get("message"))
        out["factors"][name] = entry
    out["attribution"] = attribution(out)
    out["wall_time_s"] = time.perf_counter() - start
    return out


def attribution(study):
    """Per headline, the factors ranked by the swing of their response.

    Returns
    -------
    dict
        ``{headline: {"baseline": v, "paper": p, "ranking": [{"factor", "min",
        "max", "swing", "at_min", "at_max"}, ...], "text": str}}``; ``None``
        responses (no saturation, never settled) are left out of the swing.
    """
    out = {}
    base = study["baseline"]["headline"]
    for key, (label, unit, paper) in HEADLINES.items():
        ranking = []
        for name, entry in study["factors"].items():
            pairs = [(v, r) for v, r in zip(entry["values"], entry["response"][key])
                     if r is not None]
            if not pairs:
                continue
            lo = min(pairs, key=lambda p: p[1])
            hi = max(pairs, key=lambda p: p[1])
            ranking.append({"factor": name, "min": lo[1], "max": hi[1],
                            "swing": hi[1] - lo[1], "at_min": lo[0], "at_max": hi[0]})
        ranking.sort(key=lambda r: -r["swing"])
        top = "; ".join(f"{r['factor']} {r['min']:.4g}-{r['max']:.4g} {unit} "
                        f"({r['at_min']} -> {r['at_max']})" for r in ranking[:3]
                        if r["swing"] > 0)
        value = base.get(key)
        below = "< " if key in _PAPER_UPPER_BOUNDS else ""
        text = (f"{label}: baseline {_fmt(value)} {unit}"
                + (f", paper {below}{paper:g} {unit}" if paper is not None else "")
                + (f"; largest swings: {top}" if top else "; no factor moves it"))
        out[key] = {"baseline": value, "paper": paper, "ranking": ranking, "text": text}
    return out


def plot_tornado(study, key):
    """Tornado figure of one headline number: each factor's range around the baseline."""
    import matplotlib.pyplot as plt

    label, unit, paper = HEADLINES[key]
    ranking = study["attribution"][key]["ranking"][::-1]
    base = study["baseline"]["headline"].get(key)
    fig, ax = plt.subplots(figsize=(7.5, 0.45 * max(4, len(ranking)) + 1.2),
                           constrained_layout=True)
    for i, r in enumerate(ranking):
        left = r["min"]
        ax.barh(i, max(r["swing"], 1e-12), left=left, color="tab:blue", alpha=0.7)
        ax.text(r["max"], i, f"  min at {r['at_min']}, max at {r['at_max']}", va="center",
                fontsize=7)
    ax.set_yticks(range(len(ranking)), [r["factor"] for r in ranking])
    ax.margins(x=0.3)
    if base is not None:
        ax.axvline(base, color="k", lw=1, label=f"baseline {_fmt(base)}")
    if paper is not None:
        ax.axvline(paper, color="tab:red", lw=1, ls="--", label=f"paper {paper:g}")
    ax.set_xlabel(f"{label} [{unit}]")
    ax.set_title(f"What moves {label} (one factor at a time, fast path)")
    ax.legend(fontsize=8, loc="best")
    return fig


def write_sensitivity(study, out_dir):
    """Write ``sensitivity.json`` and ``tornado_<headline>.png`` into ``out_dir``.

    Each file is written atomically (:mod:`ahv_analysis.outputs`), so a reader never
    sees a half-written file.

    Returns
    -------
    list of Path
        The files written.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    atomic_write_json(out / "sensitivity.json", study)
    written = [out / "sensitivity.json"]
    for key in HEADLINES:
        fig = plot_tornado(study, key)
        atomic_savefig(fig, out / f"tornado_{key}.png", dpi=100)
        plt.close(fig)
        written.append(out / f"tornado_{key}.png")
    return written


def _pick(summary):
    picked = {k: _finite_or_none(summary.get(k)) for k in HEADLINES}
    picked["t_precision_resolution_s"] = summary.get("t_precision_resolution_s")
    picked["completed"] = bool(summary["completed"])
    picked["all_bounds_held"] = bool(summary["all_bounds_held"])
    picked["mission_completed"] = bool(summary.get("mission_completed"))
    return picked


def _finite_or_none(value):
    if value is None or isinstance(value, bool):
        return value
    value = float(value)
    return value if math.isfinite(value) else None


def _fmt(value):
    return "None" if value is None else f"{value:.4g}"
