"""The tube's stated windows, derived from flights and checked on other flights.

Three boxes of every tube slice are stated, not implied (:mod:`ahv_analysis.certify.tube`):
the elevator ``delta_e`` (the pitch loop's, whose reach set holds only the first part of
the flight), the FER ``Phi`` and the governor state ``V_adj`` (driven by the FER's
saturation).  :data:`~ahv_analysis.certify.tube.STATED_WINDOWS` holds them for the
paper's scenario at +-20 %.  This module derives such windows for any envelope from
flights of its own coefficient box, and checks them on other draws, so that the tube
can be closed at any uncertainty level with a hypothesis the flights meet:

* :func:`flight_windows`: one run's range of each stated quantity per time window,
  located on its trajectory (every accepted solver step and the dense output between
  them, :class:`~ahv_analysis.extremes.RunView`), never the printed grid;
* :func:`windows_from_flights`: the hull over runs, widened by ``margin`` times its
  range on each side and rounded outward (``delta_e`` to 0.1 deg, ``Phi`` to 0.01,
  ``V_adj`` to 1 ft/s; its upper end is 1 ft/s, unwidened, when no flight's ``V_adj``
  rose above it, the governor having only lowered ``V_ref``); before ``early``
  seconds (the start's transient) ``delta_e`` and ``Phi`` are ``None`` (the base
  envelope's boxes stay), the rule behind ``STATED_WINDOWS``;
* :func:`windows_held`: whether each run stays inside every window; a run that did not
  complete its mission is outside whatever its windows did;
* :func:`fly_windows`: flies seeded draws of the envelope's coefficient box on the fast
  path and returns their windows.

The method and the measured levels are in ``docs/certificate-tube.md`` ("Windows from
flights, and the level where the tube closes").
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Sequence
from typing import Any

import numpy as np

__all__ = ["ROW_TIMES", "QUANTITIES", "flight_windows", "windows_from_flights",
           "windows_held", "fly_windows", "scenario_of", "windows_to_json",
           "windows_from_json"]

# a window row (t0, t1, delta_e [deg] or None, Phi or None, V_adj [ft/s]) and one
# flight's windows (flight_windows)
Row = tuple[Any, ...]
Flight = dict[str, Any]

# the stated quantities, in the order of a window row's columns 2, 3, 4, with their
# file unit factor (native -> file) and the outward rounding step in file units
QUANTITIES = (("delta_e", 180.0 / math.pi, 0.1), ("Phi", 1.0, 0.01), ("V_adj", 1.0, 1.0))


def _row_times() -> tuple[tuple[float, float], ...]:
    from ahv_analysis.certify.tube import STATED_WINDOWS
    return tuple((float(r[0]), float(r[1])) for r in STATED_WINDOWS)


ROW_TIMES = _row_times()


def _check_rows(rows: Sequence[Sequence[Any]]) -> list[tuple[float, float]]:
    out = [(float(r[0]), float(r[1])) for r in rows]
    if not out:
        raise ValueError("rows must hold at least one time window")
    for (a, b), nxt in zip(out, out[1:] + [None]):
        if not (math.isfinite(a) and math.isfinite(b) and 0.0 <= a < b):
            raise ValueError(f"row ({a!r}, {b!r}) must satisfy 0 <= t0 < t1 (finite)")
        if nxt is not None and nxt[0] != b:
            raise ValueError(f"rows must be contiguous: ({a!r}, {b!r}) is followed by "
                             f"({nxt[0]!r}, {nxt[1]!r})")
    return out


def flight_windows(run: Any, rows: Sequence[tuple[float, float]] = ROW_TIMES) -> Flight:
    """One run's located range of ``delta_e``, ``Phi``, ``V_adj`` per time window.

    Parameters
    ----------
    run : RunResult
        A flown run (its trajectory is read).
    rows : sequence of (t0, t1)
        Contiguous time windows [s] (default :data:`ROW_TIMES`).

    Returns
    -------
    dict
        ``rows``: per window ``[t0, t1, [de_lo, de_hi], [Phi_lo, Phi_hi], [Vadj_lo,
        Vadj_hi]]`` in file units (deg, -, ft/s), ``None`` for a window the run did not
        reach; ``completed`` (the mission: the run was not stopped) and ``stop_s``
        (the run's last time).
    """
    from ahv_analysis.extremes import RunView

    rows = _check_rows(rows)
    view = RunView(run)
    missing = [name for name, _, _ in QUANTITIES if not view.has(name)]
    if missing:
        raise ValueError(f"the run has no output {missing[0]!r}: flight_windows reads "
                         f"{[q[0] for q in QUANTITIES]}")
    t_end = float(view.t[-1])
    out: list[Any] = []
    for t0, t1 in rows:
        if t0 > t_end:
            out.append(None)
            continue
        row: list[Any] = [t0, t1]
        for name, factor, _ in QUANTITIES:
            lo, hi = _window_range(view, name, t0, min(t1, t_end))
            row.append([lo * factor, hi * factor])
        out.append(row)
    return {"rows": out, "completed": bool(run.completed), "stop_s": t_end}


def _window_range(view: Any, name: str, t0: float, t1: float) -> tuple[float, float]:
    """``(min, max)`` of output ``name`` over ``[t0, t1]``, located in the steps."""
    def inside(t: np.ndarray, get: Callable[[str], np.ndarray]) -> np.ndarray:
        v = np.asarray(get(name), dtype=float)
        return np.where((t >= t0) & (t <= t1), v, -np.inf)

    def inside_neg(t: np.ndarray, get: Callable[[str], np.ndarray]) -> np.ndarray:
        v = -np.asarray(get(name), dtype=float)
        return np.where((t >= t0) & (t <= t1), v, -np.inf)

    hi, _ = view.peak(inside, after=t0)
    lo, _ = view.peak(inside_neg, after=t0)
    ends = view.at(lambda t, get: np.asarray(get(name), dtype=float), [t0, t1])
    values = [v for v in (hi, None if lo is None else -lo) if v is not None
              and math.isfinite(v)] + [float(v) for v in ends]
    return min(values), max(values)


def _round_out(lo: float, hi: float, step: float) -> tuple[float, float]:
    # the nearest multiples of step outside [lo, hi]; round() removes the float noise
    # of the division (and the outward nudge keeps it outside)
    a = math.floor(lo / step + 1e-9) * step
    b = math.ceil(hi / step - 1e-9) * step
    digits = max(0, -int(math.floor(math.log10(step))))
    a, b = round(a, digits), round(b, digits)
    return (a if a <= lo else a - step), (b if b >= hi else b + step)


def windows_from_flights(flights: Iterable[Flight], *, margin: float = 0.2,
                         early: float = 0.05, v_adj_upper: float = 1.0) -> tuple[Row, ...]:
    """Stated windows: the hull of the flights' :func:`flight_windows`, widened.

    Parameters
    ----------
    flights : iterable of dict
        :func:`flight_windows` of each run (all over the same rows).
    margin : float, optional
        Relative widening of each window's range on each side (default 0.2).
    early : float, optional
        Rows that start before this time [s] state no ``delta_e`` and ``Phi`` (the
        base envelope's boxes stay), default 0.05.
    v_adj_upper : float, optional
        Upper end of ``V_adj`` [ft/s] when no flight rose above it (default 1); a
        flight above it widens that end like the others.

    Returns
    -------
    tuple
        Rows ``(t0, t1, delta_e [deg] or None, Phi or None, V_adj [ft/s])`` in the
        format of :data:`~ahv_analysis.certify.tube.STATED_WINDOWS`.

    Raises
    ------
    ValueError
        For a negative or non-finite ``margin``, no flights, flights over different
        rows, or a row no flight reached.
    """
    if isinstance(margin, bool) or not isinstance(margin, (int, float)) \
            or not math.isfinite(margin) or margin < 0.0:
        raise ValueError(f"margin = {margin!r} must be a finite number >= 0")
    flights = list(flights)
    if not flights:
        raise ValueError("flights is empty: windows need at least one flight")
    times = [[None if r is None else (r[0], r[1]) for r in f["rows"]] for f in flights]
    n = len(times[0])
    if any(len(t) != n for t in times):
        raise ValueError("the flights' windows are over different rows")
    out = []
    for i in range(n):
        reached = [f["rows"][i] for f in flights if f["rows"][i] is not None]
        if not reached:
            raise ValueError(f"row {i} ({ROW_TIMES[i] if n == len(ROW_TIMES) else i}): "
                             "no flight reached it")
        t0, t1 = reached[0][0], reached[0][1]
        row: list[Any] = [t0, t1]
        for col, (name, _, step) in enumerate(QUANTITIES, start=2):
            lo = min(r[col][0] for r in reached)
            hi = max(r[col][1] for r in reached)
            pad = margin * (hi - lo)
            box: tuple[float, float] | None
            if name == "V_adj" and hi <= v_adj_upper:
                # the governor only lowered V_ref (the flights' V_adj reach +5e-6 ft/s
                # at most): the upper end is v_adj_upper
                box = (_round_out(lo - pad, 0.0, step)[0], float(v_adj_upper))
            else:
                box = _round_out(lo - pad, hi + pad, step)
            if name == "V_adj":
                box = (box[0], max(box[1], float(v_adj_upper)))
            elif t0 < early:
                box = None
            row.append(box)
        out.append(tuple(row))
    return tuple(out)


def windows_held(windows: Sequence[Sequence[Any]],
                 flights: Iterable[Flight]) -> dict[str, Any]:
    """Whether each flight stays inside every window it reaches.

    A flight that did not complete its mission is counted outside (``"not completed"``),
    whatever its windows did; so is a flight that did not reach the last row.

    Returns
    -------
    dict
        ``runs`` (per flight: ``held``, ``first_exit`` ``{"t0", "t1", "quantity",
        "value", "limit"}`` of the earliest row left, or ``None``, ``completed``),
        ``held`` (count), ``fraction_held`` and ``count``.
    """
    rows = [tuple(w) for w in windows]
    runs: list[dict[str, Any]] = []
    for flight in flights:
        first = None
        for row, seen in zip(rows, flight["rows"]):
            if seen is None:
                continue
            for col, (name, _, _) in enumerate(QUANTITIES, start=2):
                box = row[col]
                if box is None:
                    continue
                lo, hi = seen[col]
                if lo < box[0] or hi > box[1]:
                    value, limit = (lo, box[0]) if lo < box[0] else (hi, box[1])
                    first = {"t0": row[0], "t1": row[1], "quantity": name,
                             "value": value, "limit": limit}
                    break
            if first is not None:
                break
        completed = bool(flight["completed"]) and flight["rows"][-1] is not None
        inside = first is None and completed
        if first is None and not completed:
            first = {"t0": None, "t1": None, "quantity": "not completed",
                     "value": flight.get("stop_s"), "limit": None}
        runs.append({"held": inside, "first_exit": first, "completed": completed})
    count = len(runs)
    held = sum(1 for r in runs if r["held"])
    return {"runs": runs, "held": held, "count": count,
            "fraction_held": held / count if count else None}


def scenario_of(envelope: Any, seed: int) -> Any:
    """The envelope's scenario drawing the envelope's coefficient box with ``seed``."""
    u = dict(envelope.uncertainty)
    fields = {f"uncertainty_{group}": float(u.get(group, 0.0))
              for group in ("lift", "drag", "moment", "thrust", "generalized_force")}
    return envelope.to_scenario().replace(seed=int(seed), **fields)


def fly_windows(envelope: Any, seeds: Iterable[int], *,
                rows: Sequence[tuple[float, float]] = ROW_TIMES, trace: bool = False,
                progress: Callable[[int, int], None] | None = None) -> list[Flight]:
    """Fly each seed's draw of the envelope's box (fast path) and take its windows.

    Parameters
    ----------
    envelope : Envelope
        Its scenario and coefficient box (:func:`scenario_of`).
    seeds : iterable of int
    rows : sequence of (t0, t1), optional
    trace : bool, optional
        Also check the run against the whole envelope on its trajectory
        (:func:`~ahv_analysis.certify.hypothesis_trace.trace`).
    progress : callable, optional
        ``progress(done, total)`` after each run.

    Returns
    -------
    list of dict
        :func:`flight_windows` of each run, with its ``seed``; with ``trace`` also
        ``envelope`` ``{"respected", "first_exit"}``.  A run that raises (a domain
        error, a failed start) gets no windows (``rows`` all ``None``), ``completed``
        false and its ``error``.
    """
    from ahv_analysis.certify.hypothesis_trace import trace as trace_run
    from ahv_analysis.simulation.run import fly

    seeds = [int(s) for s in seeds]
    rows = _check_rows(rows)
    out = []
    for i, seed in enumerate(seeds):
        try:
            run = fly(scenario_of(envelope, seed), engine="fast")
        except (ArithmeticError, RuntimeError, ValueError) as exc:
            # a flight that cannot be flown is a mission that did not complete: it
            # states no window and is outside every window it is checked against
            out.append({"seed": seed, "rows": [None] * len(rows), "completed": False,
                        "stop_s": None, "error": f"{type(exc).__name__}: {exc}",
                        **({"envelope": {"respected": False, "first_exit": {
                            "time_s": None, "box": "not flown", "value": None,
                            "limit": None}}} if trace else {})})
            if progress is not None:
                progress(i + 1, len(seeds))
            continue
        entry = {"seed": seed, **flight_windows(run, rows)}
        if trace:
            check = trace_run(envelope, run)
            entry["envelope"] = {"respected": bool(check["respected"]),
                                 "first_exit": check["first_exit"]}
        out.append(entry)
        if progress is not None:
            progress(i + 1, len(seeds))
    return out


def windows_to_json(windows: Sequence[Sequence[Any]]) -> list[list[Any]]:
    """Rows as JSON lists (``None`` kept)."""
    return [[float(r[0]), float(r[1])] + [None if b is None else [float(b[0]), float(b[1])]
                                          for b in r[2:]] for r in windows]


def windows_from_json(data: Any, *, origin: str = "windows") -> tuple[Row, ...]:
    """Rows from :func:`windows_to_json` (or a ``tube.json``'s ``windows`` table).

    Raises
    ------
    ValueError
        Naming the row and the rule it breaks.
    """
    if isinstance(data, dict):
        data = data.get("rows")
    if not isinstance(data, list) or not data:
        raise ValueError(f"{origin}: rows must be a non-empty list of [t0, t1, delta_e_deg, "
                         "Phi, V_adj] rows")
    out = []
    for i, row in enumerate(data):
        if not isinstance(row, list) or len(row) != 5:
            raise ValueError(f"{origin}: row {i} = {row!r} must be [t0, t1, delta_e_deg, "
                             "Phi, V_adj]")
        boxes: list[tuple[float, float] | None] = []
        for name, box in zip(("delta_e_deg", "Phi", "V_adj"), row[2:]):
            if box is None and name != "V_adj":
                boxes.append(None)
                continue
            if not (isinstance(box, list) and len(box) == 2
                    and all(isinstance(v, (int, float)) and not isinstance(v, bool)
                            and math.isfinite(v) for v in box) and box[0] <= box[1]):
                raise ValueError(f"{origin}: row {i} {name} = {box!r} must be [lo, hi] "
                                 "with finite lo <= hi")
            boxes.append((float(box[0]), float(box[1])))
        out.append((row[0], row[1], *boxes))
    _check_rows([(r[0], r[1]) for r in out])
    return tuple(out)
