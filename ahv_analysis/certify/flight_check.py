"""The check of a flight against the certificate's hypothesis: whether and when it leaves it.

A run (a :class:`~ahv_analysis.controllers.closedloop.RunResult` or a ``reproduce``
folder) is held against every box of an :class:`~ahv_analysis.certify.hypothesis.Envelope`;
:func:`compare_with_run` sets a certificate's bounds beside what a run or a Monte Carlo
study observed.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any
import dataclasses
import json
import math
import os
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from ahv_analysis.certify.certificate import LOOPS, Certificate, _jsonable
from ahv_analysis.certify.hypothesis import VARIABLES, Envelope, _json_float
from ahv_analysis.controllers.scenario import Scenario

from ahv_analysis._types import PathLike

if TYPE_CHECKING:
    from ahv_analysis.controllers.closedloop import RunResult

__all__ = ["RunInputError", "RunCheck", "check_run", "compare_with_run",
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
    """

    items: dict
    respected: bool
    broken: list
    observed_e_nor: dict
    observed_v_Q_dot: float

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
    ``eta_i_ddot`` are recomputed from the plant at every sample (the run's
    perturbed parameter set); ``gamma_ref_dot`` and ``v_Q_dot`` are central finite
    differences of the sampled signals, so they can miss peaks between samples.
    """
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
    return RunCheck(items=items, respected=not broken, broken=broken,
                    observed_e_nor=observed,
                    observed_v_Q_dot=float(np.max(np.abs(derived["v_Q_dot"]))))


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
        ``assumptions_respected`` (bool), ``broken`` (names) and ``items`` (every
        assumption with its box and the observed range).
    """
    envelope = Envelope.from_dict(certificate.envelope, origin="certificate")
    if isinstance(run, (str, os.PathLike)) and (Path(run) / "study.json").is_file():
        return _compare_with_study(certificate, envelope, Path(run))
    checked = check_run(envelope, run)
    bound = {x: certificate.chain["bound_e_nor"][x]["certified"] for x in LOOPS + ("V",)}
    observed = checked.observed_e_nor
    return _jsonable({
        "observed_e_nor": observed, "bound_e_nor": bound,
        "dominates_observed": {x: bool(bound[x] >= observed[x]) for x in bound},
        "ratio": {x: (bound[x] / observed[x] if observed[x] > 0 else math.inf)
                  for x in bound},
        "assumptions_respected": checked.respected, "broken": checked.broken,
        "observed_v_Q_dot": checked.observed_v_Q_dot,
        "items": checked.items,
    })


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
    return _jsonable({
        "observed_e_nor": observed, "bound_e_nor": bound,
        "dominates_observed": {x: bool(bound[x] >= observed[x]) for x in bound},
        "ratio": {x: (bound[x] / observed[x] if observed[x] > 0 else math.inf)
                  for x in bound},
        "assumptions_respected": not broken, "broken": broken,
        "unchecked": sorted(envelope.boxes) + ["time"], "runs": int(len(frame)),
        "items": items,
    })
