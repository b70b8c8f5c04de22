"""The check of a flight against the certificate's hypothesis: whether and when it leaves it.

A run (a :class:`~ahv_analysis.controllers.closedloop.RunResult` or a ``reproduce``
folder) is held against every box of an :class:`~ahv_analysis.certify.hypothesis.Envelope`;
:func:`compare_with_run` sets a certificate's bounds beside what a run or a Monte Carlo
study observed.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, cast
import dataclasses
import json
import math
import os
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from ahv_analysis.certify.certificate import LOOPS, Certificate, _jsonable
from ahv_analysis.certify.hypothesis_trace import FER_TOLERANCE
from ahv_analysis.certify.hypothesis import VARIABLES, Envelope, _json_float
from ahv_analysis.controllers.scenario import Scenario

from ahv_analysis._types import PathLike

if TYPE_CHECKING:
    from ahv_analysis.controllers.closedloop import RunResult

__all__ = ["RunInputError", "RunCheck", "check_run", "compare_with_run", "restate_envelope",
           "validate_run_source", "RUN_COLUMNS", "PLANT_COLUMNS", "STUDY_COLUMNS"]

class RunInputError(ValueError):
    """A run or study folder given to the certificate that cannot be read as one."""


# what check_run and the study comparison read: the normalized errors, the signals
# differentiated for gamma_ref_dot and v_Q_dot, and (for eta_i_ddot) the plant's
# states and inputs whenever the run recorded Phi and the thrust disturbance
RUN_COLUMNS = ("time", "e_V_nor", "e_gamma_nor", "e_alpha_nor", "e_Q_nor", "gamma_ref", "v_Q")
PLANT_COLUMNS = ("V", "h", "gamma", "alpha", "Q", "eta1", "eta1_dot", "eta2", "eta2_dot",
                 "Phi", "delta_c", "delta_e", "thrust_dist")
STUDY_COLUMNS = ("status", "max_ratio_eV_betaV", "max_ratio_egamma_betagamma",
                 "max_ratio_ealpha_betaalpha", "max_ratio_eQ_betaQ")


def validate_run_source(path: PathLike) -> str:
    """Read and check a ``reproduce`` or ``montecarlo`` folder before any certificate work.

    A ``reproduce`` folder needs a ``timeseries.csv`` with the columns of
    :data:`RUN_COLUMNS` (and :data:`PLANT_COLUMNS` when it has ``Phi`` and
    ``thrust_dist``), numeric, finite and at least one row, and, if present, a
    ``summary.json`` object whose ``scenario`` is a valid scenario; a study folder
    needs a readable ``study.json`` and run results with :data:`STUDY_COLUMNS`.

    Returns
    -------
    str
        ``"run"`` or ``"study"``.

    Raises
    ------
    RunInputError
        Naming the file and what is wrong with it (messages are kept short).
    """
    folder = Path(path)
    if (folder / "study.json").is_file():
        _validate_study(folder)
        return "study"
    csv = folder / "timeseries.csv"
    if not csv.is_file():
        raise RunInputError(f"--from-run {str(folder)!r}: no timeseries.csv (a `reproduce` "
                            "folder) or study.json (a `montecarlo` folder) there")
    _read_timeseries(csv)
    summary = folder / "summary.json"
    if summary.is_file():
        _read_summary_scenario(summary)
    return "run"


def _read_timeseries(csv: Path) -> dict[str, np.ndarray]:
    import pandas as pd

    try:
        frame = pd.read_csv(csv)
    except (OSError, UnicodeDecodeError, ValueError, pd.errors.ParserError) as exc:
        raise RunInputError(f"{str(csv)!r} is not a readable CSV file: {_short(exc)}") \
            from None
    need = list(RUN_COLUMNS)
    if "Phi" in frame.columns and "thrust_dist" in frame.columns:
        need += [c for c in PLANT_COLUMNS if c not in need]
    missing = [c for c in need if c not in frame.columns]
    if missing:
        raise RunInputError(f"{str(csv)!r}: missing column(s) {_short(', '.join(missing))}")
    if frame.empty:
        raise RunInputError(f"{str(csv)!r}: no rows")
    data = {}
    for col in frame.columns:
        values = pd.to_numeric(frame[col], errors="coerce").to_numpy(dtype=float)
        if col in need and not np.all(np.isfinite(values)):
            row = int(np.flatnonzero(~np.isfinite(values))[0])
            raise RunInputError(f"{str(csv)!r}: column {col!r} has a non-numeric or "
                                f"non-finite value in data row {row + 1} "
                                f"({_short(repr(frame[col].iloc[row]), 40)})")
        data[col] = values
    t = data["time"]
    if np.any(np.diff(t) <= 0.0):
        raise RunInputError(f"{str(csv)!r}: column 'time' must increase strictly")
    return data


def _read_summary_scenario(path: Path) -> Scenario | None:
    try:
        summary = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        raise RunInputError(f"{str(path)!r} is not readable JSON: {_short(exc)}") from None
    if not isinstance(summary, dict):
        raise RunInputError(f"{str(path)!r}: top level must be an object, got "
                            f"{type(summary).__name__}")
    if "scenario" not in summary:
        return None
    fields = {f.name for f in dataclasses.fields(Scenario)}
    raw = summary["scenario"]
    if not isinstance(raw, dict):
        raise RunInputError(f"{str(path)!r}: 'scenario' must be an object")
    try:
        return Scenario(**{k: v for k, v in raw.items() if k in fields})
    except (TypeError, ValueError) as exc:
        raise RunInputError(f"{str(path)!r}: scenario: {_short(exc)}") from None


def _validate_study(folder: Path) -> tuple[dict[str, Any], Any]:
    from ahv_analysis.simulation.montecarlo import read_results

    path = folder / "study.json"
    try:
        study = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        raise RunInputError(f"{str(path)!r} is not readable JSON: {_short(exc)}") from None
    if not isinstance(study, dict) or not isinstance(study.get("scenario"), dict) \
            or "params" not in study["scenario"]:
        raise RunInputError(f"{str(path)!r}: needs an object with scenario.params")
    try:
        frame = read_results(folder)
    except Exception as exc:  # pyarrow and pandas raise many types for a bad chunk
        raise RunInputError(f"{str(folder / 'runs')!r}: run results not readable: "
                            f"{type(exc).__name__}: {_short(exc)}") from None
    missing = [c for c in STUDY_COLUMNS if c not in frame.columns]
    if missing:
        raise RunInputError(f"{str(folder)!r}: run results lack column(s) "
                            f"{', '.join(missing)}")
    if (frame["status"] != "error").sum() == 0:
        raise RunInputError(f"Monte Carlo study {str(folder)!r} has no run with results")
    return study, frame


def _short(value: object, limit: int = 300) -> str:
    text = str(value)
    return text if len(text) <= limit else text[:limit] + f"... ({len(text)} characters)"


@dataclasses.dataclass(frozen=True)
class RunCheck:
    """Which envelope assumptions a run respected.

    Attributes
    ----------
    items : dict
        Per assumption: ``{"box": [lo, hi], "observed": [min, max], "respected": bool,
        "unit": str}`` (boxes in native units); coefficient and time checks likewise.
    respected : bool
        True when every assumption held.
    broken : list of str
        Names of the assumptions the run broke.
    observed_e_nor : dict
        ``max |e_x_nor|`` over the run per loop (``V``, ``gamma``, ``alpha``, ``Q``).
    observed_v_Q_dot : float
        ``max |v_Q_dot|`` by finite differences [rad/s^2] (diagnostic).
    first_exit : dict or None
        The earliest leaving of the hypothesis: ``time_s``, ``box``, ``value`` (the
        extreme reached beyond the limit on that side), ``limit``; ``None`` inside.
    conditions : list of str
        The conditions checked (:data:`~ahv_analysis.certify.hypothesis_trace.CONDITIONS`).
    choked : dict or None
        ``{"saturated": bool, "first_s": float or None}``: whether and from when the
        FER saturated (informational: the governor (14) keeps (33) through it);
        ``None`` when the run does not carry ``Phi_com`` (a ``reproduce`` folder's
        samples are read for it when they do).
    """

    items: dict[str, Any]
    respected: bool
    broken: list[str]
    observed_e_nor: dict[str, float]
    observed_v_Q_dot: float
    first_exit: dict[str, Any] | None = None
    conditions: list[str] = dataclasses.field(default_factory=list)
    choked: dict[str, Any] | None = None

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


def check_run(envelope: Envelope, run: RunResult | PathLike) -> RunCheck:
    """Check a simulation against the envelope's assumptions.

    Parameters
    ----------
    envelope : Envelope
    run : RunResult or str or path-like
        A :class:`~ahv_analysis.controllers.closedloop.RunResult`, or a ``reproduce``
        output folder holding ``timeseries.csv`` and ``summary.json``.

    Returns
    -------
    RunCheck

    Notes
    -----
    A run is checked on its trajectory (every solver step and the dense output,
    :func:`~ahv_analysis.certify.hypothesis_trace.trace`): every box's extremes are
    located between the steps and the first exit is a located crossing.  A
    ``reproduce`` folder keeps only its samples: there ``eta_i_ddot`` are recomputed
    from the plant at every sample, ``gamma_ref_dot`` and ``v_Q_dot`` are central
    finite differences, and the first exit is the first sample outside, so peaks
    between samples can be missed.
    """
    if not isinstance(run, (str, os.PathLike)):
        return _check_trajectory(envelope, run)
    data, plant_set, scenario = _run_data(run)
    derived = _derived_signals(data, plant_set, scenario)
    items: dict[str, dict[str, Any]] = {}
    broken: list[str] = []
    for name, (lo, hi) in envelope.boxes.items():
        values = derived.get(name, data.get(name))
        if values is None:
            items[name] = {"box": [lo, hi], "observed": None, "respected": None,
                           "unit": VARIABLES[name][2]}
            continue
        vmin, vmax = float(np.min(values)), float(np.max(values))
        ok = bool(lo <= vmin and vmax <= hi)
        items[name] = {"box": [lo, hi], "observed": [vmin, vmax], "respected": ok,
                       "unit": VARIABLES[name][2]}
        if not ok:
            broken.append(name)
    t = data["time"]
    ok = bool(envelope.time[0] <= t[0] and t[-1] <= envelope.time[1])
    items["time"] = {"box": [envelope.time[0], _json_float(envelope.time[1])],
                     "observed": [float(t[0]), float(t[-1])], "respected": ok, "unit": "s"}
    if not ok:
        broken.append("time")
    for loop in ("V", "gamma", "alpha", "Q"):
        key = f"e_{loop}_nor"
        stated = envelope.initial.get(key, 0.0)
        value = float(data[key][0])
        ok = bool(abs(value) <= abs(stated) + 1e-12)
        items[f"initial_{key}"] = {"box": [-abs(stated), abs(stated)],
                                   "observed": [value, value], "respected": ok, "unit": "-"}
        if not ok:
            broken.append(f"initial_{key}")
    if plant_set is not None:
        for key, dev in plant_set.perturbation.items():
            group = plant_set.coefficients[key].group
            frac = envelope.uncertainty.get(group, 0.0)
            amp = abs(plant_set.variation.get(key, (0.0, 0.0, 0.0))[0])
            # c / c_nom - 1 ranges over [dev - amp, dev + amp] (parameters.py)
            low, high = float(dev - amp), float(dev + amp)
            ok = bool(-frac <= low and high <= frac)
            items[f"coefficient_{key}"] = {"box": [-frac, frac], "observed": [low, high],
                                           "respected": ok, "unit": "relative"}
            if not ok:
                broken.append(f"coefficient_{key}")
    if envelope.v_Q_dot_max is not None:
        vmax = float(np.max(np.abs(derived["v_Q_dot"])))
        ok = vmax <= envelope.v_Q_dot_max
        items["v_Q_dot_max"] = {"box": [-envelope.v_Q_dot_max, envelope.v_Q_dot_max],
                                "observed": [-vmax, vmax], "respected": ok,
                                "unit": "rad/s^2"}
        if not ok:
            broken.append("v_Q_dot_max")
    observed = _observed_e_nor(run, data)
    exits = []
    for name in broken:
        values = derived.get(name, data.get(name))
        if name not in envelope.boxes or values is None:
            exits.append({"time_s": float(t[0]), "box": name,
                          "value": items[name]["observed"][1], "limit": items[name]["box"][1]})
            continue
        lo, hi = envelope.boxes[name]
        k = int(np.argmax((values < lo) | (values > hi)))
        above = values[k] > hi
        exits.append({"time_s": float(t[k]), "box": name,
                      "value": float(np.max(values) if above else np.min(values)),
                      "limit": hi if above else lo})
    exits.sort(key=lambda e: e["time_s"])
    choked = None
    if "Phi_com" in data and "Phi" in data:
        gap = np.abs(np.asarray(data["Phi_com"]) - np.asarray(data["Phi"])) > FER_TOLERANCE
        choked = {"saturated": bool(gap.any()),
                  "first_s": float(t[int(np.argmax(gap))]) if gap.any() else None}
    return RunCheck(items=items, respected=not broken, choked=choked,
                    broken=[e["box"] for e in exits], observed_e_nor=observed,
                    observed_v_Q_dot=float(np.max(np.abs(derived["v_Q_dot"]))),
                    first_exit=exits[0] if exits else None)


def _check_trajectory(envelope: Envelope, run: RunResult) -> RunCheck:
    """:func:`check_run` of a :class:`RunResult`, on its trajectory."""
    from ahv_analysis.certify.hypothesis_trace import _rate, trace
    from ahv_analysis.metrics import RunView

    if not hasattr(run, "response") or not hasattr(run, "closed_loop"):
        raise TypeError(f"run must be a RunResult or a folder path, got "
                        f"{type(run).__name__}")
    out = trace(envelope, run)
    view = RunView(run)
    vq = 0.0
    if view.has("v_Q"):
        fn = _rate(view, "v_Q")
        vq = max(view.peak(fn)[0], view.peak(lambda t, y: -fn(t, y))[0])
    data = _run_data(run)[0]
    return RunCheck(items=out["items"], respected=out["respected"], broken=out["broken"],
                    observed_e_nor=_observed_e_nor(run, data), observed_v_Q_dot=float(vq),
                    first_exit=out["first_exit"], conditions=out["conditions"],
                    choked=out["choked"])


def _observed_e_nor(run: RunResult | PathLike,
                    data: Mapping[str, np.ndarray]) -> dict[str, float]:
    """``max |e_x_nor|`` per loop: the run metrics (located between samples) if known.

    A :class:`RunResult` is measured by :func:`ahv_analysis.metrics.run_metrics`; a
    ``reproduce`` folder gives its ``summary.json`` values; a folder without them
    falls back to the maxima over the samples of ``timeseries.csv``.
    """
    from ahv_analysis.metrics import RATIO_KEYS, run_metrics

    if not isinstance(run, (str, os.PathLike)):
        metrics = run_metrics(run, RATIO_KEYS.values())
    else:
        path = Path(run) / "summary.json"
        metrics = json.loads(path.read_text()) if path.is_file() else {}
    return {loop: float(metrics[key]) if metrics.get(key) is not None
            else float(np.max(np.abs(data[f"e_{loop}_nor"])))
            for loop, key in RATIO_KEYS.items()}


def _run_data(run: RunResult | PathLike) -> tuple[dict[str, np.ndarray], Any, Any]:
    """Signals as a dict of arrays, the plant's parameter set and the scenario."""
    if not isinstance(run, (str, os.PathLike)):
        if not hasattr(run, "response") or not hasattr(run, "closed_loop"):
            raise TypeError(f"run must be a RunResult or a folder path, got "
                            f"{type(run).__name__}")
        resp: Any = run.response
        data = {"time": np.asarray(resp.time, dtype=np.float64)}
        for label in resp.output_labels:
            data[label] = np.asarray(resp.outputs[label], dtype=np.float64)
        return data, run.closed_loop.plant_set, run.closed_loop.scenario
    folder = Path(run)
    csv = folder / "timeseries.csv"
    if not csv.is_file():
        raise FileNotFoundError(f"run folder {str(folder)!r} has no timeseries.csv (write "
                                "one with `ahv-analysis reproduce --out DIR`)")
    data = _read_timeseries(csv)
    summary_path = folder / "summary.json"
    plant_set, scenario = None, None
    if summary_path.is_file():
        scenario = _read_summary_scenario(summary_path)
        if scenario is not None:
            plant_set = _plant_set(scenario)
    return data, plant_set, scenario


def _plant_set(scenario: Scenario) -> Any:
    """The simulated plant's parameter set, drawn as the closed loop draws it."""
    from ahv_analysis.controllers.scenario import parameter_sets

    return parameter_sets(scenario)[1]


def _derived_signals(data: Mapping[str, np.ndarray], plant_set: Any,
                     scenario: Scenario | None) -> dict[str, np.ndarray]:
    from ahv_analysis.model.dynamics import STATES, plant_equations
    from ahv_analysis.model.plant import plant_params

    t = data["time"]
    out = {}
    if len(t) > 1:
        out["gamma_ref_dot"] = np.gradient(data["gamma_ref"], t)
        out["v_Q_dot"] = np.gradient(data["v_Q"], t)
    else:
        out["gamma_ref_dot"] = np.zeros_like(t)
        out["v_Q_dot"] = np.zeros_like(t)
    if plant_set is not None and all(k in data for k in ("Phi", "thrust_dist")):
        # the applied FER is recorded; a constant limit far above it makes Sat(Phi) = Phi
        # and spares the choking model, which does not enter eta_ddot otherwise
        c = plant_params(plant_set, choking=1e9)
        states = STATES
        inputs = ("Phi", "delta_c", "delta_e", "thrust_dist")
        e1, e2 = np.empty_like(t), np.empty_like(t)
        for i, ti in enumerate(t):
            _, sig = plant_equations(ti, [data[k][i] for k in states],
                                     [data[k][i] for k in inputs], c)
            e1[i], e2[i] = sig["eta1_ddot"], sig["eta2_ddot"]
        out["eta1_ddot"], out["eta2_ddot"] = e1, e2
    return out



def compare_with_run(certificate: Certificate,
                     run: RunResult | PathLike) -> dict[str, Any]:
    """Certified bounds beside what a simulation observed.

    Parameters
    ----------
    certificate : Certificate
    run : RunResult or str or path-like
        A run, a ``reproduce`` output folder, or a Monte Carlo study folder
        (``study.json``; then the observed values are the maxima over its runs, and
        only the coefficient assumptions can be checked: a study keeps metrics, not
        time series, so the state boxes are listed in ``unchecked``).

    Returns
    -------
    dict
        ``observed_e_nor`` and ``bound_e_nor`` per loop, ``dominates_observed``
        (bound >= observed), ``ratio`` (bound / observed: how conservative),
        ``assumptions_respected`` (bool), ``broken`` (names), ``first_exit``,
        ``choked`` (whether and from when the FER saturated, informational) and
        ``items`` (every assumption with its box and the observed range).
    """
    envelope = Envelope.from_dict(certificate.envelope, origin="certificate")
    if isinstance(run, (str, os.PathLike)) and (Path(run) / "study.json").is_file():
        return _compare_with_study(certificate, envelope, Path(run))
    checked = check_run(envelope, run)
    bound = {x: certificate.chain["bound_e_nor"][x]["certified"] for x in LOOPS + ("V",)}
    observed = checked.observed_e_nor
    return cast(dict[str, Any], _jsonable({
        "observed_e_nor": observed, "bound_e_nor": bound,
        "dominates_observed": {x: bool(bound[x] >= observed[x]) for x in bound},
        "ratio": {x: (bound[x] / observed[x] if observed[x] > 0 else math.inf)
                  for x in bound},
        "assumptions_respected": checked.respected, "broken": checked.broken,
        "first_exit": checked.first_exit, "choked": checked.choked,
        "observed_v_Q_dot": checked.observed_v_Q_dot,
        "items": checked.items,
    }))


def _compare_with_study(certificate: Certificate, envelope: Envelope,
                        folder: Path) -> dict[str, Any]:
    from ahv_analysis.model.parameters import load_parameters

    study, frame = _validate_study(folder)
    frame = frame[frame["status"] != "error"]
    from ahv_analysis.metrics import RATIO_KEYS

    observed = {x: float(frame[c].max()) for x, c in RATIO_KEYS.items()}
    bound = {x: certificate.chain["bound_e_nor"][x]["certified"] for x in LOOPS + ("V",)}
    pset = load_parameters(study["scenario"]["params"])
    items: dict[str, dict[str, Any]] = {}
    broken: list[str] = []
    for col in frame.columns:
        if not col.startswith("d_"):
            continue
        key = col[2:]
        frac = envelope.uncertainty.get(pset.coefficients[key].group, 0.0)
        amp = frame[f"tv_amp_{key}"].abs() if f"tv_amp_{key}" in frame else 0.0
        low, high = float((frame[col] - amp).min()), float((frame[col] + amp).max())
        ok = bool(-frac <= low and high <= frac)
        items[f"coefficient_{key}"] = {"box": [-frac, frac], "observed": [low, high],
                                       "respected": ok, "unit": "relative"}
        if not ok:
            broken.append(f"coefficient_{key}")
    out: dict[str, Any] = {
        "observed_e_nor": observed, "bound_e_nor": bound,
        "dominates_observed": {x: bool(bound[x] >= observed[x]) for x in bound},
        "ratio": {x: (bound[x] / observed[x] if observed[x] > 0 else math.inf)
                  for x in bound},
        "assumptions_respected": not broken, "broken": broken,
        "unchecked": sorted(envelope.boxes) + ["time"], "runs": int(len(frame)),
        "items": items, "fraction_hypothesis_held": None,
    }
    if "hypothesis_held" in frame and frame["hypothesis_held"].notna().any():
        out.update(_study_hypothesis(envelope, frame[frame["hypothesis_held"].notna()]))
        out["broken"] = sorted(set(broken) | set(out["broken_in_runs"]))
        out["assumptions_respected"] = not out["broken"]
        out["unchecked"] = []
    return cast(dict[str, Any], _jsonable(out))


def _study_hypothesis(envelope: Envelope, frame: Any) -> dict[str, Any]:
    """The hypothesis columns of a study's runs (checked in the workers) summed up.

    ``fraction_hypothesis_held`` (runs inside the hypothesis at every time / runs
    checked; a run whose only "broken" names are informational, as a study written
    when ``fer_not_saturated`` was a condition records, is held),
    ``fraction_boxes_held`` (kept for studies of that time: the same fraction),
    ``fraction_choked`` (runs whose FER saturated, informational),
    ``fraction_held_by_condition`` (per condition a run broke, the fraction
    of runs that kept it), ``first_exit`` (the earliest over the runs, with its
    ``run``), ``first_exit_boxes`` (how many runs left first through each box),
    ``hypothesis_envelope`` (the names of the envelopes the runs were checked against;
    ``hypothesis_matches_certificate`` whether that is the certificate's) and
    ``items`` per box (the range over every run's located extremes).
    """
    from ahv_analysis.certify.hypothesis_trace import INFORMATIONAL

    n = int(len(frame))
    runs_broken = [str(b).split(",") if isinstance(b, str) and b else []
                   for b in frame["hypothesis_broken"]]
    held = sum(1 for names in runs_broken if set(names) <= set(INFORMATIONAL))
    choked_at = frame["hypothesis_choked_at_s"] if "hypothesis_choked_at_s" in frame \
        else [None] * n
    choked = sum(1 for names, at in zip(runs_broken, choked_at)
                 if "fer_not_saturated" in names
                 or (at is not None and not (isinstance(at, float) and math.isnan(at))))
    counts: dict[str, int] = {}
    for names in runs_broken:
        for name in names:
            if name not in INFORMATIONAL:
                counts[name] = counts.get(name, 0) + 1
    exits = frame[frame["hypothesis_first_exit_s"].notna()]
    first = None
    if len(exits):
        row = exits.loc[exits["hypothesis_first_exit_s"].idxmin()]
        first = {"run": int(row["run"]), "time_s": float(row["hypothesis_first_exit_s"]),
                 "box": row["hypothesis_first_exit_box"],
                 "value": float(row["hypothesis_first_exit_value"]),
                 "limit": float(row["hypothesis_first_exit_limit"])}
    items: dict[str, dict[str, Any]] = {}
    for text in frame["hypothesis_observed"]:
        for name, (lo, hi) in json.loads(text).items():
            if name.startswith(("coefficient_", "initial_")):
                continue
            item = items.setdefault(name, {"observed": [lo, hi]})
            item["observed"] = [min(item["observed"][0], lo), max(item["observed"][1], hi)]
    for name, item in items.items():
        if name in envelope.boxes:
            box = list(envelope.boxes[name])
            item.update(box=box, unit=VARIABLES[name][2])
        item["respected"] = counts.get(name, 0) == 0
        if name in INFORMATIONAL:
            item["informational"] = True
    names = sorted(set(frame["hypothesis_envelope"].dropna()))
    return {"fraction_hypothesis_held": held / n, "runs_checked": n,
            "fraction_boxes_held": held / n, "fraction_choked": choked / n,
            "fraction_held_by_condition": {k: 1.0 - v / n for k, v in
                                           sorted(counts.items(), key=lambda kv: -kv[1])},
            "first_exit": first,
            "first_exit_boxes": {str(k): int(v) for k, v in
                                 exits["hypothesis_first_exit_box"].value_counts().items()},
            "hypothesis_envelope": names,
            "hypothesis_matches_certificate": names == [envelope.name],
            "broken_in_runs": sorted(counts), "hypothesis_items": items}


def restate_envelope(envelope: Envelope, study: PathLike, *, margin: float,
                     name: str, description: str) -> Envelope:
    """An envelope restated from the flights of a Monte Carlo study, with a margin.

    Every box becomes the range its runs reached (located on each run's trajectory by
    the workers' hypothesis check) widened by ``margin`` times that range's width on
    each side; the normalized-error boxes stay within ``[-1, 1]``; each initial
    normalized error becomes ``(1 + margin)`` times the largest ``|e_x_nor(0)|``.  The
    coefficient box, the time interval and the scenario are kept.  Restate from other
    draws (another ``--seed``) than those the envelope is then checked on.

    Parameters
    ----------
    envelope : Envelope
        The envelope the study was checked against (its other fields are kept).
    study : str or path-like
        A ``montecarlo`` folder whose runs carry the hypothesis columns.
    margin : float
        Relative widening, ``>= 0``.
    name, description : str
        Of the restated envelope.

    Returns
    -------
    Envelope
    """
    if isinstance(margin, bool) or not isinstance(margin, (int, float)) \
            or not math.isfinite(margin) or margin < 0.0:
        raise ValueError(f"margin = {margin!r} must be a finite number >= 0")
    _, frame = _validate_study(Path(study))
    frame = frame[frame["status"] != "error"]
    if "hypothesis_observed" not in frame or frame["hypothesis_observed"].isna().all():
        raise RunInputError(f"Monte Carlo study {str(study)!r}: its runs carry no "
                            "hypothesis check (run it with `montecarlo --envelope`)")
    ranges: dict[str, list[float]] = {}
    for text in frame["hypothesis_observed"].dropna():
        for key, (lo, hi) in json.loads(text).items():
            r = ranges.setdefault(key, [lo, hi])
            r[0], r[1] = min(r[0], lo), max(r[1], hi)
    boxes = {}
    for key in envelope.boxes:
        if key not in ranges:
            continue
        lo, hi = ranges[key]
        pad = margin * (hi - lo)
        lo, hi = lo - pad, hi + pad
        if key.endswith("_nor"):
            lo, hi = max(lo, -1.0), min(hi, 1.0)
        boxes[key] = (lo, hi)
    initial = {}
    for key in envelope.initial:
        seen = ranges.get(f"initial_{key}")
        if seen is not None:
            value = (1.0 + margin) * max(abs(seen[0]), abs(seen[1]))
            hi = boxes.get(key, envelope.boxes[key])[1]
            initial[key] = min(value, hi, math.nextafter(1.0, 0.0))
    return envelope.replace(name=name, description=description, boxes=boxes,
                            initial=initial)
