"""The hypothesis on a flight's trajectory: each box's located extremes and first exit.

A certificate is conditional on its hypothesis (an
:class:`~ahv_analysis.certify.hypothesis.Envelope`).  :func:`trace` reads one run's
:class:`~ahv_analysis.controllers.trajectory.Trajectory` -- every accepted solver step
and the dense output between them, located as the run metrics are
(:class:`ahv_analysis.metrics.RunView`: peaks refined inside the steps, crossings
located on the interpolant) -- never the printed output grid, and says for every box
whether and when the flight leaves it.  Its conditions (:data:`CONDITIONS`):

* every box of the envelope: the states, the surfaces, the FER, the thrust disturbance,
  the elastic accelerations ``eta_i_ddot`` (recomputed from the plant at each time with
  the run's own coefficients), ``gamma_ref_dot`` (a central difference of the
  interpolant, step ``1e-5`` s), the normalized errors;
* the governor state ``V_adj`` within its box (a box of the envelope like the others).
  The FER may saturate: the governor (14) then moves the reference, and the velocity
  error keeps the unsaturated loop's dynamics (``V_adj`` cancels from ``e_V_dot``), so
  (33) holds through saturation; where ``V`` can be, ``V_des + V_adj + e_V``, is what
  the box states.  Whether and when the FER saturated (``Sat(Phi_com) != Phi_com`` by
  more than ``1e-9``) is reported, informational, as ``choked`` and the item
  ``fer_not_saturated``; it is not a condition of the hypothesis;
* the initial normalized errors within the envelope's ``initial`` (``|e(0)| <= |stated|``);
* each drawn coefficient (with its time-varying amplitude) within its group's box;
* ``t`` within ``time_s``, and ``|v_Q_dot|`` within ``v_Q_dot_max`` when it is assumed.

:class:`StudyCheck` is the same check as the columns of a Monte Carlo row, computed in
the worker that flew the run (a study keeps no trajectories).
"""

from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Callable, Mapping
from typing import TYPE_CHECKING, Any, cast

import numpy as np

from ahv_analysis.certify.hypothesis import VARIABLES, Envelope, _json_float

if TYPE_CHECKING:
    from ahv_analysis.controllers.result import RunResult

__all__ = ["trace", "StudyCheck", "CONDITIONS", "INFORMATIONAL", "FER_TOLERANCE",
           "DIFFERENCE_STEP_S"]

CONDITIONS = ("every box of the envelope (states, surfaces, FER, governor state V_adj, "
              "thrust disturbance, eta_ddot, gamma_ref_dot, normalized errors) at every "
              "time of the flight",
              "initial normalized errors within the envelope's initial values",
              "every coefficient within its group's box at every time",
              "t within time_s")
# reported, not conditions: a saturated FER leaves (33) intact (the governor (14))
INFORMATIONAL = ("fer_not_saturated",)
# |Phi_com - Phi| at or below this is "not saturated" (the FER is dimensionless)
FER_TOLERANCE = 1e-9
# step of the central difference of gamma_ref and v_Q on the interpolant [s]
DIFFERENCE_STEP_S = 1e-5

Signal = Callable[[np.ndarray, Callable[[str], np.ndarray]], np.ndarray]


def _output(name: str) -> Signal:
    def fn(t: np.ndarray, y: Callable[[str], np.ndarray]) -> np.ndarray:
        return y(name)
    return fn


def _negated(fn: Signal) -> Signal:
    def neg(t: np.ndarray, y: Callable[[str], np.ndarray]) -> np.ndarray:
        return -np.asarray(fn(t, y), dtype=float)
    return neg


def _rate(view: Any, name: str) -> Signal:
    """``d name / dt`` by a central difference of the interpolant (one-sided at the ends)."""
    traj = view.trajectory
    index = list(traj.output_labels).index(name)
    h = DIFFERENCE_STEP_S

    def fn(t: np.ndarray, y: Callable[[str], np.ndarray]) -> np.ndarray:
        t = np.asarray(t, dtype=float)
        a = np.clip(t - h, traj.t_start, traj.t_end)
        b = np.clip(t + h, traj.t_start, traj.t_end)
        width = np.where(b > a, b - a, 1.0)
        return cast(np.ndarray, (traj.outputs(b)[index] - traj.outputs(a)[index]) / width)
    return fn


def _elastic(plant_set: Any) -> tuple[Signal, Signal]:
    """``eta1_ddot``, ``eta2_ddot`` from the plant at each time (the run's coefficients)."""
    from ahv_analysis.model.dynamics import STATES, plant_equations
    from ahv_analysis.model.plant import plant_params

    # the applied FER is an output; a limit far above it makes Sat(Phi) = Phi
    c = plant_params(plant_set, choking=1e9)
    inputs = ("Phi", "delta_c", "delta_e", "thrust_dist")
    memo: dict[bytes, tuple[np.ndarray, np.ndarray]] = {}

    def both(t: np.ndarray, y: Callable[[str], np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
        t = np.asarray(t, dtype=float)
        key = t.tobytes()
        if key not in memo:
            x = [np.asarray(y(k), dtype=float) for k in STATES]
            u = [np.asarray(y(k), dtype=float) for k in inputs]
            e1, e2 = np.empty(t.size), np.empty(t.size)
            for i in range(t.size):
                _, sig = plant_equations(float(t[i]), [v[i] for v in x], [v[i] for v in u], c)
                e1[i], e2[i] = sig["eta1_ddot"], sig["eta2_ddot"]
            if len(memo) > 64:
                memo.clear()
            memo[key] = (e1, e2)
        return memo[key]

    def eta1(t: np.ndarray, y: Callable[[str], np.ndarray]) -> np.ndarray:
        return both(t, y)[0]

    def eta2(t: np.ndarray, y: Callable[[str], np.ndarray]) -> np.ndarray:
        return both(t, y)[1]
    return eta1, eta2


def _fer_gap(t: np.ndarray, y: Callable[[str], np.ndarray]) -> np.ndarray:
    return cast(np.ndarray,
                np.asarray(y("Phi_com"), dtype=float) - np.asarray(y("Phi"), dtype=float))


def _located(view: Any, fn: Signal, lo: float, hi: float
             ) -> tuple[float, float, dict[str, Any] | None]:
    """``(min, max, exit)`` of ``fn`` over the run; ``exit`` the first leaving of [lo, hi]."""
    vmax, _ = view.peak(fn)
    neg = _negated(fn)
    vmin = -view.peak(neg)[0]
    exits = []
    if vmax > hi:
        exits.append({"time_s": view.first_reach(fn, hi), "value": vmax, "limit": hi})
    if vmin < lo:
        exits.append({"time_s": view.first_reach(neg, -lo), "value": vmin, "limit": lo})
    first = min(exits, key=lambda e: e["time_s"]) if exits else None
    if first is not None and first["time_s"] is None:
        first["time_s"] = float(view.t[0])
    return float(vmin), float(vmax), first


def trace(envelope: Envelope, run: RunResult) -> dict[str, Any]:
    """Whether and when a run leaves the hypothesis, on its trajectory.

    Parameters
    ----------
    envelope : Envelope
        The hypothesis.
    run : RunResult
        A run with its ``trajectory`` (without one, its samples joined by straight lines).

    Returns
    -------
    dict
        ``items`` (per condition: ``box``, ``observed`` ``[min, max]`` located on the
        trajectory, ``respected``, ``unit``, ``first_exit_s``), ``respected`` (bool),
        ``broken`` (names, earliest exit first), ``first_exit`` (``{"time_s", "box",
        "value", "limit"}`` of the earliest exit: ``value`` the extreme reached beyond
        ``limit`` on that side; ``None`` when the run stays inside), ``conditions`` and
        ``choked`` (``{"saturated", "first_s"}``: whether and from when the FER was
        saturated, informational; ``None`` without ``Phi_com``).  Informational items
        carry ``"informational": True`` and never enter ``respected`` or ``broken``.
    """
    from ahv_analysis.metrics import RunView

    view = RunView(run)
    plant_set: Any = run.closed_loop.plant_set
    signals: dict[str, Signal] = {}
    for name in envelope.boxes:
        if name in view.labels:
            signals[name] = _output(name)
    if view.has("gamma_ref"):
        signals["gamma_ref_dot"] = _rate(view, "gamma_ref")
    if plant_set is not None and view.has("Phi", "delta_c", "delta_e", "thrust_dist"):
        signals["eta1_ddot"], signals["eta2_ddot"] = _elastic(plant_set)
    items: dict[str, dict[str, Any]] = {}
    exits: list[dict[str, Any]] = []

    def record(name: str, fn: Signal | None, lo: float, hi: float, unit: str, *,
               condition: bool = True) -> None:
        extra = {} if condition else {"informational": True}
        if fn is None:
            items[name] = {"box": [lo, hi], "observed": None, "respected": None,
                           "unit": unit, "first_exit_s": None, **extra}
            return
        vmin, vmax, first = _located(view, fn, lo, hi)
        items[name] = {"box": [lo, hi], "observed": [vmin, vmax],
                       "respected": first is None, "unit": unit,
                       "first_exit_s": None if first is None else first["time_s"], **extra}
        if first is not None and condition:
            exits.append(dict(first, box=name))

    for name, (lo, hi) in envelope.boxes.items():
        record(name, signals.get(name), lo, hi, VARIABLES[name][2])
    record("fer_not_saturated", _fer_gap if view.has("Phi_com", "Phi") else None,
           -FER_TOLERANCE, FER_TOLERANCE, "-", condition=False)
    fer = items["fer_not_saturated"]
    choked = None if fer["respected"] is None else {
        "saturated": not fer["respected"], "first_s": fer["first_exit_s"]}
    if envelope.v_Q_dot_max is not None:
        vq = envelope.v_Q_dot_max
        record("v_Q_dot_max", _rate(view, "v_Q") if view.has("v_Q") else None, -vq, vq,
               "rad/s^2")
    t0, t1 = float(view.t[0]), float(view.t[-1])
    for loop in ("V", "gamma", "alpha", "Q"):
        key = f"e_{loop}_nor"
        if not view.has(key):
            continue
        stated = abs(envelope.initial.get(key, 0.0))
        value = float(view.at(_output(key), t0)[0])
        ok = abs(value) <= stated + 1e-12
        items[f"initial_{key}"] = {"box": [-stated, stated], "observed": [value, value],
                                   "respected": ok, "unit": "-",
                                   "first_exit_s": None if ok else t0}
        if not ok:
            exits.append({"time_s": t0, "box": f"initial_{key}", "value": value,
                          "limit": math.copysign(stated, value)})
    if plant_set is not None:
        for key, dev in plant_set.perturbation.items():
            frac = envelope.uncertainty.get(plant_set.coefficients[key].group, 0.0)
            amp = abs(plant_set.variation.get(key, (0.0, 0.0, 0.0))[0])
            # c / c_nom - 1 ranges over [dev - amp, dev + amp] (parameters.py)
            low, high = float(dev - amp), float(dev + amp)
            ok = bool(-frac <= low and high <= frac)
            items[f"coefficient_{key}"] = {"box": [-frac, frac], "observed": [low, high],
                                           "respected": ok, "unit": "relative",
                                           "first_exit_s": None if ok else t0}
            if not ok:
                beyond = high if high > frac else low
                exits.append({"time_s": t0, "box": f"coefficient_{key}", "value": beyond,
                              "limit": math.copysign(frac, beyond)})
    ok = envelope.time[0] <= t0 and t1 <= envelope.time[1]
    items["time"] = {"box": [envelope.time[0], _json_float(envelope.time[1])],
                     "observed": [t0, t1], "respected": ok, "unit": "s",
                     "first_exit_s": None if ok else t0}
    if not ok:
        exits.append({"time_s": t0 if t0 < envelope.time[0] else envelope.time[1],
                      "box": "time", "value": t0 if t0 < envelope.time[0] else t1,
                      "limit": envelope.time[0] if t0 < envelope.time[0]
                      else envelope.time[1]})
    exits.sort(key=lambda e: e["time_s"])
    first = None if not exits else {k: exits[0][k] for k in ("time_s", "box", "value",
                                                            "limit")}
    return {"items": items, "respected": not exits,
            "broken": list(dict.fromkeys(e["box"] for e in exits)),
            "first_exit": first, "conditions": list(CONDITIONS), "choked": choked}


@dataclasses.dataclass(frozen=True)
class StudyCheck:
    """The hypothesis check of one Monte Carlo run, as the columns of its row.

    A picklable callable (the envelope as plain data) that the study hands to its
    workers (``run_montecarlo(..., run_check=StudyCheck.of(envelope))``); each worker
    calls it on the run it flew.  Columns
    (:data:`~ahv_analysis.simulation.montecarlo.HYPOTHESIS_COLUMNS`):
    ``hypothesis_envelope`` (its name), ``hypothesis_held``, ``hypothesis_broken``
    (comma-separated, earliest first), ``hypothesis_first_exit_s``, ``_box``,
    ``_value``, ``_limit``, ``hypothesis_observed`` (JSON: ``{box: [min, max]}``
    located on the run's trajectory) and ``hypothesis_choked_at_s`` (when the FER first
    saturated, informational; null if it never did).

    Attributes
    ----------
    envelope : dict
        :meth:`Envelope.to_dict` of the hypothesis.
    """

    envelope: Mapping[str, Any]

    @classmethod
    def of(cls, envelope: Envelope) -> StudyCheck:
        """The check of ``envelope``.

        Parameters
        ----------
        envelope : Envelope

        Returns
        -------
        StudyCheck
        """
        return cls(envelope=envelope.to_dict())

    def __call__(self, run: RunResult) -> dict[str, Any]:
        """The columns of ``run`` (see the class docstring)."""
        envelope = Envelope.from_dict(self.envelope, origin="study envelope")
        out = trace(envelope, run)
        first = out["first_exit"] or {}
        observed = {k: v["observed"] for k, v in out["items"].items()
                    if v["observed"] is not None}
        return {"hypothesis_envelope": envelope.name,
                "hypothesis_held": bool(out["respected"]),
                "hypothesis_broken": ",".join(out["broken"]) or None,
                "hypothesis_first_exit_s": first.get("time_s"),
                "hypothesis_first_exit_box": first.get("box"),
                "hypothesis_first_exit_value": first.get("value"),
                "hypothesis_first_exit_limit": first.get("limit"),
                "hypothesis_observed": json.dumps(observed),
                "hypothesis_choked_at_s": (out["choked"] or {}).get("first_s")}
