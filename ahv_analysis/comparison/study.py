"""The controller comparison: every controller on the same scenario, measured alike.

:func:`run_comparison` runs each controller of
:data:`~ahv_analysis.baselines.registry.CONTROLLERS` on the scenario's nominal
plant and on ``runs`` seeded perturbed plants (:mod:`ahv_analysis.comparison.runs`),
measures each run (:mod:`ahv_analysis.comparison.metrics`) and the controller's
complexity (:mod:`ahv_analysis.comparison.complexity`).  :func:`write_comparison` writes

* ``compare.json``: ``{"schema", "scenario", "runs", "seeds", "engine", "controllers":
  [...]}`` (``engine``: ``"fast"``, ``"compiled-iosys"`` or ``"reference"``, the integration
  of every run, :mod:`ahv_analysis.simulation.engines`)
  with one object per controller, keys ``controller``, ``description``,
  ``monitored``, ``complexity`` (totals of
  :func:`~ahv_analysis.comparison.complexity.sum_complexities` plus ``blocks``: the
  per-block figures), ``nominal`` (:func:`~ahv_analysis.comparison.metrics.run_metrics`),
  ``perturbed`` (:func:`~ahv_analysis.comparison.metrics.aggregate_metrics`, ``None``
  without perturbed runs) and ``perturbed_runs`` (one ``run_metrics`` per seed, with
  ``seed``);
* ``compare.csv``: one row per controller, columns :data:`TABLE_COLUMNS`;
* ``compare.md``: the same as Markdown tables (complexity in total and by block,
  nominal run, perturbed runs);
* ``trajectories.png``, ``complexity.png`` and, with perturbed runs,
  ``perturbed.png`` (:mod:`ahv_analysis.comparison.figures`).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Any
import csv
import dataclasses
import json
import math
from pathlib import Path

from ahv_analysis.comparison.complexity import measure_complexity, sum_complexities
from ahv_analysis.baselines.registry import COMPARED, get_controller
from ahv_analysis.comparison.metrics import aggregate_metrics, run_metrics
from ahv_analysis.comparison.runs import case_list, resolve_engine, run_cases

from ahv_analysis._types import PathLike

if TYPE_CHECKING:
    from ahv_analysis.baselines.registry import ControllerSpec
    from ahv_analysis.comparison.complexity import Complexity
    from ahv_analysis.controllers.result import RunResult
    from ahv_analysis.controllers.scenario import Scenario

__all__ = ["ControllerComparison", "ComparisonResult", "run_comparison",
           "write_comparison", "comparison_table", "markdown_tables", "TABLE_COLUMNS",
           "SCHEMA"]

SCHEMA = "ahv_analysis.compare/2"

# (column, section, key) of the flat table; section "complexity", "nominal" or
# "perturbed" says where the value comes from in compare.json.
_COLUMNS = (
    ("dynamic_order", "complexity", "dynamic_order"),
    ("update_laws", "complexity", "update_laws"),
    ("operations", "complexity", "operations"),
    ("eval_time_compiled_ns", "complexity", "eval_time_compiled_s"),
    ("derivatives_needed", "complexity", "derivatives_needed"),
    ("nominal_completed", "nominal", "completed"),
    ("nominal_stopped_loop", "nominal", "stopped_loop"),
    ("nominal_all_bounds_held", "nominal", "all_bounds_held"),
    ("nominal_mission_completed", "nominal", "mission_completed"),
    ("nominal_first_breach_V_s", "nominal", "first_breach_V_s"),
    ("nominal_first_breach_gamma_s", "nominal", "first_breach_gamma_s"),
    ("nominal_first_breach_alpha_s", "nominal", "first_breach_alpha_s"),
    ("nominal_max_ratio_eV_betaV", "nominal", "max_ratio_eV_betaV"),
    ("nominal_max_ratio_egamma_betagamma", "nominal", "max_ratio_egamma_betagamma"),
    ("nominal_alpha_band_margin_deg", "nominal", "alpha_band_margin_deg"),
    ("nominal_rms_eV_ftps", "nominal", "rms_eV_ftps"),
    ("nominal_rms_egamma_deg", "nominal", "rms_egamma_deg"),
    ("nominal_max_abs_h_error_ft", "nominal", "max_abs_h_error_ft"),
    ("nominal_max_abs_delta_c_deg", "nominal", "max_abs_delta_c_deg"),
    ("nominal_max_abs_delta_e_deg", "nominal", "max_abs_delta_e_deg"),
    ("nominal_tv_delta_c_deg", "nominal", "tv_delta_c_deg"),
    ("nominal_tv_delta_e_deg", "nominal", "tv_delta_e_deg"),
    ("nominal_tv_Phi", "nominal", "tv_Phi"),
    ("nominal_fer_saturation_time_s", "nominal", "fer_saturation_time_s"),
    ("perturbed_runs", "perturbed", "runs"),
    ("perturbed_completed", "perturbed", "completed"),
    ("perturbed_all_bounds_held", "perturbed", "all_bounds_held"),
    ("perturbed_mission_completed", "perturbed", "mission_completed"),
    ("perturbed_stopped", "perturbed", "stopped"),
    ("perturbed_earliest_breach_V_s", "perturbed", "earliest_breach_V_s"),
    ("perturbed_earliest_breach_gamma_s", "perturbed", "earliest_breach_gamma_s"),
    ("perturbed_earliest_breach_alpha_s", "perturbed", "earliest_breach_alpha_s"),
    ("perturbed_max_ratio_eV_betaV_worst", "perturbed", "max_ratio_eV_betaV_worst"),
    ("perturbed_max_ratio_egamma_betagamma_worst", "perturbed",
     "max_ratio_egamma_betagamma_worst"),
    ("perturbed_alpha_band_margin_deg_worst", "perturbed", "alpha_band_margin_deg_worst"),
    ("perturbed_rms_eV_ftps_median", "perturbed", "rms_eV_ftps_median"),
    ("perturbed_rms_egamma_deg_median", "perturbed", "rms_egamma_deg_median"),
    ("perturbed_max_abs_delta_e_deg_worst", "perturbed",
     "max_abs_delta_e_deg_worst"),
    ("perturbed_tv_delta_e_deg_median", "perturbed", "tv_delta_e_deg_median"),
    ("perturbed_fer_saturation_time_s_median", "perturbed",
     "fer_saturation_time_s_median"),
)
TABLE_COLUMNS = ("controller",) + tuple(c for c, _, _ in _COLUMNS)


@dataclasses.dataclass
class ControllerComparison:
    """Everything measured for one controller.

    Attributes
    ----------
    spec : ControllerSpec
    complexity_blocks : dict of str to Complexity
    complexity : dict
        Totals (:func:`~ahv_analysis.comparison.complexity.sum_complexities`).
    nominal : RunResult
    nominal_metrics : dict
    perturbed_metrics : list of dict
        One per seed, each with its ``seed``.
    perturbed_summary : dict or None
    """

    spec: ControllerSpec
    complexity_blocks: dict[str, Complexity]
    complexity: dict[str, Any]
    nominal: RunResult
    nominal_metrics: dict[str, Any]
    perturbed_metrics: list[dict[str, Any]]
    perturbed_summary: dict[str, Any] | None

    def to_dict(self) -> dict[str, Any]:
        """The controller's object of ``compare.json``.

        Returns
        -------
        dict
            ``controller``, ``description``, ``monitored``, ``complexity``,
            ``nominal``, ``perturbed`` and ``perturbed_runs`` (module docstring).
        """
        complexity = dict(self.complexity)
        complexity["blocks"] = {k: c.to_dict() for k, c in self.complexity_blocks.items()}
        return {"controller": self.spec.name, "description": self.spec.description,
                "monitored": self.spec.monitored, "complexity": complexity,
                "nominal": self.nominal_metrics, "perturbed": self.perturbed_summary,
                "perturbed_runs": self.perturbed_metrics}


@dataclasses.dataclass
class ComparisonResult:
    """The comparison of several controllers on one scenario.

    Attributes
    ----------
    scenario : Scenario
    seeds : list of int
        Seeds of the perturbed runs.
    controllers : list of ControllerComparison
    engine : str
        ``"fast"`` or ``"reference"``: how the runs were integrated.
    """

    scenario: Scenario
    seeds: list[int]
    controllers: list[ControllerComparison]
    engine: str = "reference"

    def to_dict(self) -> dict[str, Any]:
        """``compare.json`` (see the module docstring).

        Returns
        -------
        dict
            ``schema``, ``scenario``, ``runs``, ``seeds``, ``engine`` and
            ``controllers``.
        """
        return {"schema": SCHEMA, "scenario": self.scenario.to_dict(),
                "runs": len(self.seeds), "seeds": list(self.seeds), "engine": self.engine,
                "controllers": [c.to_dict() for c in self.controllers]}


def run_comparison(scenario: Scenario, *, controllers: Sequence[str] | None = None,
                   runs: int = 0, seed: int | None = None,
                   runner: Callable[..., Any] | None = None, timing: bool = True,
                   progress: Callable[[str], object] | None = None,
                   engine: str = "auto") -> ComparisonResult:
    """Run and measure every controller on ``scenario``.

    Parameters
    ----------
    scenario : Scenario
        Its ``nominal``/``seed`` fields are overridden per case; everything else
        (duration, commands, bounds, solver) is shared by all controllers.
    controllers : sequence of str, optional
        Names from :data:`~ahv_analysis.baselines.registry.CONTROLLERS` (default:
        :data:`~ahv_analysis.baselines.registry.COMPARED`, the paper's and its three
        baselines).
    runs : int, optional
        Perturbed runs per controller (>= 0).
    seed : int, optional
        Seed of the perturbed draws (default ``scenario.seed``); run ``i`` is run ``i``
        of the Monte Carlo study with this seed
        (:func:`~ahv_analysis.comparison.runs.case_list`).
    runner : callable, optional
        A Monte Carlo engine for :func:`~ahv_analysis.comparison.runs.run_cases`.
    timing : bool, optional
        Measure evaluation times (compiles each law with numba once).
    progress : callable, optional
        Called with a one-line message before each controller's runs.
    engine : {"auto", "fast", "compiled-iosys", "reference"}, optional
        Integration of the runs (:func:`~ahv_analysis.comparison.runs.run_case`):
        compiled (the default when the fast path imports), python-control over the
        compiled closed loop, or python-control over the blocks.

    Returns
    -------
    ComparisonResult
    """
    names = list(COMPARED) if controllers is None else list(controllers)
    if not names:
        raise ValueError("controllers: give at least one controller name")
    specs = [get_controller(n) for n in names]
    cases = case_list(scenario, runs=runs, seed=seed)
    seeds = [c.scenario.seed for c in cases[1:]]
    out = []
    for spec in specs:
        if progress is not None:
            progress(f"{spec.name}: {len(cases)} run(s) of {scenario.duration:g} s")
        blocks = {k: measure_complexity(f, timing=timing)
                  for k, f in spec.forms(scenario).items()}
        results = run_cases(cases, spec.blocks, monitored=spec.monitored, runner=runner,
                            engine=engine)
        metrics = [run_metrics(r) for r in results]
        perturbed = [dict(m, seed=s) for m, s in zip(metrics[1:], seeds)]
        out.append(ControllerComparison(
            spec=spec, complexity_blocks=blocks,
            complexity=sum_complexities(blocks.values()), nominal=results[0],
            nominal_metrics=metrics[0], perturbed_metrics=perturbed,
            perturbed_summary=aggregate_metrics(metrics[1:]) if perturbed else None))
    return ComparisonResult(scenario, seeds, out,
                            "custom" if runner is not None else resolve_engine(engine))


def comparison_table(result: ComparisonResult) -> list[dict[str, Any]]:
    """Rows of the flat table (one dict per controller, keys :data:`TABLE_COLUMNS`)."""
    rows = []
    for c in result.controllers:
        sections = {"complexity": c.complexity, "nominal": c.nominal_metrics,
                    "perturbed": c.perturbed_summary or {}}
        row: dict[str, Any] = {"controller": c.spec.name}
        for column, section, key in _COLUMNS:
            value = sections[section].get(key)
            if key == "eval_time_compiled_s" and value is not None:
                value = value * 1e9
            if isinstance(value, list):
                value = " ".join(value) if value else "-"
            row[column] = value
        rows.append(row)
    return rows


def markdown_tables(result: ComparisonResult) -> str:
    """The table as Markdown: complexity (totals, by block), nominal run, perturbed runs."""
    rows = comparison_table(result)
    groups = (
        ("Complexity (one control evaluation)",
         ["dynamic_order", "update_laws", "operations", "eval_time_compiled_ns",
          "derivatives_needed"]),
        (f"Nominal run ({result.scenario.duration:g} s)",
         [c for c in TABLE_COLUMNS if c.startswith("nominal_")]),
        (f"Perturbed runs ({len(result.seeds)} seeded, ±{result.scenario.uncertainty:.0%} "
         "aerodynamic coefficients)",
         [c for c in TABLE_COLUMNS if c.startswith("perturbed_")]),
    )
    parts = []
    for title, columns in groups:
        if title.startswith("Perturbed") and not result.seeds:
            continue
        heads = ["controller"] + [c.removeprefix("nominal_").removeprefix("perturbed_")
                                  for c in columns]
        lines = [f"### {title}", "", "| " + " | ".join(heads) + " |",
                 "|" + "---|" * len(heads)]
        for row in rows:
            lines.append("| " + " | ".join([row["controller"]] +
                                           [_fmt(row[c]) for c in columns]) + " |")
        parts.append("\n".join(lines))
    lines = ["### Complexity by block", "",
             "| controller | block | states | update laws | operations | compiled [ns] | "
             "inputs used |", "|---|---|---|---|---|---|---|"]
    for c in result.controllers:
        for block, cx in c.complexity_blocks.items():
            ns = cx.eval_time_compiled_s
            lines.append(f"| {c.spec.name} | {block} | {cx.dynamic_order} | "
                         f"{cx.update_laws} | {cx.operations} | "
                         f"{_fmt(None if ns is None else ns * 1e9)} | "
                         f"{' '.join(cx.inputs_used)} |")
    parts.insert(1, "\n".join(lines))
    return "\n\n".join(parts) + "\n"


def write_comparison(result: ComparisonResult, out: PathLike, *,
                     figures: bool = True) -> dict[str, Path]:
    """Write ``compare.json``, ``compare.csv``, ``compare.md`` and the figures.

    Parameters
    ----------
    result : ComparisonResult
    out : str or path-like
        Output folder (created).
    figures : bool, optional

    Returns
    -------
    dict of str to Path
        The files written, by kind.
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    files = {"json": out / "compare.json", "csv": out / "compare.csv",
             "markdown": out / "compare.md"}
    files["json"].write_text(json.dumps(result.to_dict(), indent=2, default=_json_default)
                             + "\n")
    with files["csv"].open("w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=list(TABLE_COLUMNS))
        writer.writeheader()
        for row in comparison_table(result):
            writer.writerow({k: "" if v is None else v for k, v in row.items()})
    files["markdown"].write_text(markdown_tables(result))
    if figures:
        import matplotlib.pyplot as plt

        from ahv_analysis.comparison.figures import (complexity_figure, perturbed_figure,
                                                     trajectories_figure)
        makers = [("trajectories", trajectories_figure), ("complexity", complexity_figure)]
        if result.seeds:
            makers.append(("perturbed", perturbed_figure))
        for kind, maker in makers:
            fig = maker(result)
            files[kind] = out / f"{kind}.png"
            fig.savefig(files[kind], dpi=110)
            plt.close(fig)
    return files


def _fmt(value: object) -> str:
    if value is None:
        return "-"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, float):
        if not math.isfinite(value):
            return str(value)
        return f"{value:.3g}" if abs(value) < 1e4 else f"{value:.0f}"
    return str(value)


def _json_default(value: object) -> object:
    if hasattr(value, "item"):
        return value.item()
    return str(value)
