"""Where the certificate closes: a search over gains, performance functions and uncertainty.

:func:`closure_search` runs the closure (:func:`ahv_analysis.certify.closure.close`) for
every setting of a small grid -- the AoA gain ``k_alpha``, a common scale of the
performance functions ``beta_gamma``, ``beta_alpha`` (their ``w0`` and ``winf``), and
the uncertainty level of the aerodynamic groups -- and records for each whether it
closes with the surfaces inside the stated limit, what breaks it, and the surfaces the
first certificate implies (the closure's first test).

The gains ``k_gamma`` and ``k_Q`` are not searched: with zero initial errors
``lambda = f_max / (k g_min)``, so the implied surface bound ``k lambda = f_max /
g_min`` does not depend on them.

:func:`fly_settings` flies a setting over a small Monte Carlo on the fast path and
holds the setting's certified bounds against what the runs observed
(:func:`~ahv_analysis.certify.flight_check.compare_with_run`).
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from matplotlib.figure import Figure

    from ahv_analysis._types import PathLike
    from ahv_analysis.certify.certificate import Certificate
    from ahv_analysis.certify.hypothesis import Envelope

__all__ = ["DEFAULT_GRID", "closure_search", "fly_settings", "plot_closure"]

DEFAULT_GRID = {"k_alpha": (0.5, 2.0, 8.0), "beta_scale": (1.0, 3.0),
                "uncertainty": (0.0, 0.05, 0.1, 0.2)}
_AERO = ("lift", "drag", "moment")


def _setting_envelope(envelope, k_alpha, beta_scale, uncertainty):
    s = envelope.to_scenario()
    scenario = dict(envelope.scenario)
    scenario["k_alpha"] = float(k_alpha)
    for loop in ("gamma", "alpha"):
        for part in ("w0", "winf"):
            key = f"beta_{loop}_{part}_deg"
            scenario[key] = float(getattr(s, key)) * float(beta_scale)
    scenario["uncertainty"] = float(uncertainty)
    return envelope.replace(scenario=scenario,
                            uncertainty={g: float(uncertainty) for g in _AERO},
                            name=f"{envelope.name} k_alpha={k_alpha:g} beta x{beta_scale:g} "
                                 f"u={uncertainty:g}")


def closure_search(envelope: Envelope, *, grid: Mapping[str, Sequence[float]] | None = None,
                   surface_limit_deg: float = 30.0, max_iterations: int = 4,
                   tolerance: float = 0.01, max_boxes: int = 4000,
                   progress: bool = False) -> dict:
    """Run the closure over the grid of settings.

    Parameters
    ----------
    envelope : Envelope
        The starting envelope of every setting (its scenario is modified).
    grid : mapping, optional
        ``k_alpha``, ``beta_scale`` and ``uncertainty`` sequences (default
        :data:`DEFAULT_GRID`).

    Returns
    -------
    dict
        ``settings`` (one row per setting: the setting, ``closed``, ``broken_by``,
        ``surface_bound_deg`` -- the larger implied ``|delta_c|``, ``|delta_e|`` of the
        first certificate -- and ``lambda``), ``best`` (the closing setting with the
        smallest surfaces, or else the one with the smallest surface bound),
        ``closed_any``, ``invariant_envelope`` (of ``best`` when it closed),
        ``by_uncertainty`` (per level: closed count and the smallest surface bound),
        ``flown`` (the best setting at the largest uncertainty level: the one a Monte
        Carlo can fly).
    """
    from ahv_analysis.certify.closure import close
    from ahv_analysis.progress import progress_bar

    grid = dict(DEFAULT_GRID if grid is None else grid)
    for key in ("k_alpha", "beta_scale", "uncertainty"):
        values = grid.get(key)
        if not values or any(not isinstance(v, (int, float)) or not math.isfinite(v)
                             for v in values):
            raise ValueError(f"grid[{key!r}] = {values!r} must be a non-empty sequence of "
                             "finite numbers")
    combos = list(itertools.product(grid["k_alpha"], grid["beta_scale"], grid["uncertainty"]))
    rows, certificates = [], []
    for k_alpha, scale, level in progress_bar(combos, desc="closure search",
                                              enabled=progress):
        env = _setting_envelope(envelope, k_alpha, scale, level)
        cert = close(env, surface_limit_deg=surface_limit_deg,
                     max_iterations=max_iterations, tolerance=tolerance, max_boxes=max_boxes)
        cl = cert.closure
        first = cl["iterations"][0]["implied"] if cl["iterations"] else {}
        surfaces = [max(abs(first[n]["box"][0]), abs(first[n]["box"][1]))
                    for n in ("delta_c", "delta_e") if n in first]
        rows.append({
            "k_alpha": k_alpha, "beta_scale": scale, "uncertainty": level,
            "closed": cl["closed"], "broken_by": cl["broken_by"],
            "surface_bound_deg": math.degrees(max(surfaces)) if surfaces else math.inf,
            "lambda": {x: cert.chain["lambda"][x]["certified"] for x in cert.chain["lambda"]},
        })
        certificates.append(cert)
    closed = [i for i, r in enumerate(rows) if r["closed"]]
    pool = closed or range(len(rows))
    best = min(pool, key=lambda i: rows[i]["surface_bound_deg"])
    by_level = {}
    for level in grid["uncertainty"]:
        sub = [r for r in rows if r["uncertainty"] == level]
        by_level[str(level)] = {"closed": sum(r["closed"] for r in sub),
                                "settings": len(sub),
                                "min_surface_bound_deg": min(r["surface_bound_deg"]
                                                             for r in sub)}
    # the setting flown over a Monte Carlo: the best at the largest uncertainty level
    # (a study needs a non-zero uncertainty to draw from)
    top = max(grid["uncertainty"])
    fly_pool = [i for i in pool if rows[i]["uncertainty"] == top] or \
        [i for i, r in enumerate(rows) if r["uncertainty"] == top]
    fly = min(fly_pool, key=lambda i: rows[i]["surface_bound_deg"])
    return {
        "grid": {k: list(v) for k, v in grid.items()},
        "surface_limit_deg": surface_limit_deg,
        "settings": rows,
        "closed_any": bool(closed),
        "best": rows[best],
        "invariant_envelope": certificates[best].closure["invariant_envelope"],
        "by_uncertainty": by_level,
        "flown": rows[fly],
        "_best_certificate": certificates[best],
        "_flown_certificate": certificates[fly],
    }


def fly_settings(certificate: Certificate, out_dir: PathLike, *, runs: int = 8, seed: int = 0,
                 duration: float | None = None, workers: int = 2,
                 engine: str = "fast") -> dict:
    """Fly a certificate's scenario over a small Monte Carlo (on ``engine``, default the
    compiled fast path; :mod:`ahv_analysis.simulation.engines`).

    Returns :func:`~ahv_analysis.certify.flight_check.compare_with_run` of the study:
    ``observed_e_nor`` (maxima over the runs), ``bound_e_nor``, ``dominates_observed``.
    """
    import dataclasses

    from ahv_analysis.certify.flight_check import compare_with_run
    from ahv_analysis.certify.hypothesis import Envelope
    from ahv_analysis.simulation.montecarlo import run_montecarlo

    env = Envelope.from_dict(certificate.envelope, origin="certificate")
    scenario = env.to_scenario()
    if duration is not None:
        scenario = dataclasses.replace(scenario, duration=float(duration))
    run_montecarlo(scenario, runs=runs, seed=seed, out_dir=out_dir, workers=workers,
                   engine=engine, progress=False)
    return compare_with_run(certificate, out_dir)


def plot_closure(result: Mapping[str, Any]) -> Figure:
    """Closure against the uncertainty level: the smallest implied surface bound per level.

    Returns
    -------
    matplotlib.figure.Figure
    """
    import matplotlib.pyplot as plt

    levels = sorted(float(k) for k in result["by_uncertainty"])
    fig, ax = plt.subplots(figsize=(5.5, 3.5))
    for scale in sorted({r["beta_scale"] for r in result["settings"]}):
        for k_alpha in sorted({r["k_alpha"] for r in result["settings"]}):
            rows = sorted((r for r in result["settings"] if r["beta_scale"] == scale
                           and r["k_alpha"] == k_alpha), key=lambda r: r["uncertainty"])
            ax.semilogy([100 * r["uncertainty"] for r in rows],
                        [r["surface_bound_deg"] for r in rows], marker="o", lw=1,
                        label=f"k_alpha {k_alpha:g}, beta x{scale:g}")
            for r in rows:
                if r["closed"]:
                    ax.plot(100 * r["uncertainty"], r["surface_bound_deg"], "k*", ms=12)
    ax.axhline(result["surface_limit_deg"], color="k", ls="--",
               label=f"limit {result['surface_limit_deg']:g} deg")
    ax.set_xlabel("aerodynamic uncertainty [%]")
    ax.set_ylabel("implied max |surface| [deg]")
    ax.set_title("closure " + ("found (stars)" if result["closed_any"] else
                               "not found at any setting"))
    ax.set_xticks([100 * v for v in levels])
    ax.legend(fontsize=7)
    fig.tight_layout()
    return fig
