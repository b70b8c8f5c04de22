"""Envelopes that follow the flight: a tube of time slices, each certified and closed.

One envelope for the whole flight must hold the climb's start and its end at once
(``V`` from 6,000 to 8,000 ft/s, ``h`` over 10,000 ft), and the performance functions
at ``t = 0``, their widest.  :func:`tube` cuts the flight into time slices
``[t_k, t_{k+1}]`` (:data:`DEFAULT_SLICES`) and builds each slice's envelope from what
the controller commands over it:

* ``V``: the velocity filter's exact range over the slice
  (:func:`~ahv_analysis.certify.oscillator.filter_ranges` with ``window``) plus the
  slice's ``V_adj`` box (the governor (14): ``V = V_des + V_adj + e_V``)
  ``+- beta_V(t_k)``;
* ``h``: the altitude filter's range ``+- V_max beta_gamma(t_k) / k_h`` (the governor
  (15) with ``|e_gamma_nor| < 1``, the closure's comparison lemma);
* ``gamma``: the governor (15) over those boxes, ``asin((-k_h e_h + h_ref_dot) / V)``,
  ``+- beta_gamma(t_k)``;
* ``alpha``: ``alpha_nom - beta_gamma e_gamma_nor + beta_alpha e_alpha_nor`` (34)-(38)
  over the slice with ``|e_nor| <= 1``;
* ``gamma_ref_dot``: the governor's rate over those boxes
  (:func:`~ahv_analysis.certify.closure.gamma_ref_rate`, with the altitude filter's
  exact acceleration range), implied again by the closure in every iteration;
* ``delta_e``, ``Phi``, ``V_adj``: stated per slice (:data:`STATED_WINDOWS`, from
  flights, listed per slice as ``stated_boxes``);
* every other box as the base envelope states it; the time interval is the slice (so
  every performance function and the nominal AoA are taken over it).

The FPA error's bound also uses its growth over the slice (``growth_bound``, tight on
the short first slices) and, handed to the next slice, its decay by (43) towards the
threshold ``2 arctan(R / k_gamma) / pi`` (:func:`_decayed`).

Each slice is then closed on its own (:func:`~ahv_analysis.certify.closure.close`,
with the ratio bound (43) for the surfaces, ``surface_bound="ratio"``): its initial
normalized errors are the previous slice's certified bounds, its initial elastic
state and ``|e_h|`` the previous slice's implied boxes (the trim and ``|e_h0|`` for the
first).  When the whole closure breaks, the loop of the quantity that broke it is
set aside and the others are closed over their own quantities (the set-aside loop's
boxes then stated): ``closed_loops`` lists the loops whose quantities close
(``LOOP_QUANTITIES``).  The method, its soundness argument and the measured slices
are in ``docs/certificate-tube.md``.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence

from flint import arb

from ahv_analysis.certify.interval import compile_arb, interval, lower_float, upper_float

__all__ = ["DEFAULT_SLICES", "LOOP_QUANTITIES", "STATED_WINDOWS", "slice_envelope",
           "stated_boxes", "tube"]

# slice boundaries [s]: short where the transient and the performance functions change
# fast, long later; the last slice ends at the scenario's duration
DEFAULT_SLICES = (0.0, 0.05, 0.25, 0.5, 1.0, 2.0, 5.0) + tuple(
    float(t) for t in range(10, 120, 5)) + tuple(float(t) for t in range(120, 250, 10))
# stated boxes per time window [s]: (t0, t1, delta_e [deg], Phi [-], V_adj [ft/s]), the
# hull of 21 flights of the paper's scenario at +-20 % (seeds 1-20 and 2020, every
# solver step and the 0.1-s samples of fly(paper_scenario(seed=k), engine="fast"),
# 2026-12-24) widened by 20 % of the range on each side (rounded outward; V_adj's upper
# end 1 ft/s: the governor lowers V_ref, the flights' V_adj reaches +5e-6 ft/s at most);
# before 0.05 s (the start's transient) the base envelope's delta_e and Phi boxes stay
# (None).  A hypothesis: stated, checked on flights, not implied
# (docs/certificate-tube.md).
STATED_WINDOWS = (
    (0.0, 0.05, None, None, (-2.0, 1.0)),
    (0.05, 0.25, (8.4, 19.2), (0.22, 0.78), (-3.0, 1.0)),
    (0.25, 0.5, (8.5, 18.6), (0.23, 0.57), (-2.0, 1.0)),
    (0.5, 1.0, (8.9, 19.3), (0.23, 0.55), (-2.0, 1.0)),
    (1.0, 2.0, (9.4, 19.5), (0.24, 0.60), (-2.0, 1.0)),
    (2.0, 5.0, (9.5, 19.6), (0.26, 0.77), (-2.0, 1.0)),
    (5.0, 10.0, (9.7, 19.7), (0.41, 0.76), (-5.0, 1.0)),
    (10.0, 20.0, (9.9, 19.7), (0.58, 0.76), (-59.0, 1.0)),
    (20.0, 30.0, (9.8, 19.8), (0.71, 0.77), (-152.0, 1.0)),
    (30.0, 40.0, (9.8, 20.4), (0.72, 0.80), (-266.0, 1.0)),
    (40.0, 50.0, (10.0, 20.9), (0.73, 0.84), (-392.0, 1.0)),
    (50.0, 60.0, (10.2, 21.5), (0.74, 0.88), (-519.0, 1.0)),
    (60.0, 70.0, (10.3, 22.3), (0.75, 0.92), (-650.0, 1.0)),
    (70.0, 80.0, (10.5, 22.8), (0.75, 0.97), (-775.0, 1.0)),
    (80.0, 90.0, (10.6, 23.7), (0.76, 1.02), (-898.0, 1.0)),
    (90.0, 100.0, (10.7, 24.2), (0.76, 1.07), (-1020.0, 1.0)),
    (100.0, 110.0, (10.7, 24.9), (0.76, 1.13), (-1136.0, 1.0)),
    (110.0, 120.0, (10.6, 25.7), (0.75, 1.20), (-1251.0, 1.0)),
    (120.0, 130.0, (9.4, 26.3), (0.49, 1.30), (-1354.0, 1.0)),
    (130.0, 140.0, (8.6, 27.2), (0.41, 1.34), (-1436.0, 1.0)),
    (140.0, 150.0, (9.0, 27.4), (0.37, 1.36), (-1513.0, 1.0)),
    (150.0, 160.0, (9.0, 28.1), (0.30, 1.41), (-1582.0, 1.0)),
    (160.0, 170.0, (8.9, 28.6), (0.27, 1.43), (-1649.0, 1.0)),
    (170.0, 180.0, (8.9, 29.0), (0.22, 1.45), (-1710.0, 1.0)),
    (180.0, 190.0, (8.8, 29.5), (0.18, 1.49), (-1771.0, 1.0)),
    (190.0, 200.0, (8.8, 29.8), (0.17, 1.39), (-1830.0, 1.0)),
    (200.0, 210.0, (8.7, 30.4), (0.13, 1.46), (-1889.0, 1.0)),
    (210.0, 220.0, (8.7, 30.8), (0.11, 1.53), (-1951.0, 1.0)),
    (220.0, 230.0, (8.7, 31.2), (0.09, 1.53), (-2013.0, 1.0)),
    (230.0, 240.0, (8.6, 31.9), (0.07, 1.55), (-2080.0, 1.0)),
    (240.0, 250.0, (8.6, 32.2), (0.10, 1.31), (-2150.0, 1.0)),
)
# the implied boxes that belong to each loop
LOOP_QUANTITIES = {
    "V": ("V", "e_V_nor"),
    "gamma": ("h", "gamma", "e_gamma_nor", "delta_c", "gamma_ref_dot"),
    "alpha": ("alpha", "e_alpha_nor"),
    "Q": ("Q", "e_Q_nor", "delta_e", "eta1", "eta1_dot", "eta1_ddot", "eta2", "eta2_dot",
          "eta2_ddot"),
}


def _beta(k, loop, envelope):
    """``sup beta_x`` over the envelope's time interval (16), an ``arb`` ball."""
    from ahv_analysis.certify.closure import sup_beta
    return sup_beta(k, loop, envelope)


# the slice's first normalized-error boxes +- rho (the closure widens them to what the
# certificate implies; the limits are those of rho = 1)
DEFAULT_RHO = {"V": 0.5, "gamma": 0.5, "alpha": 0.1}


def stated_boxes(base, t0: float, t1: float, windows=STATED_WINDOWS) -> dict:
    """The stated ``delta_e``, ``Phi`` (and ``V_adj``) boxes of the slice ``[t0, t1]``.

    The hull of the rows of ``windows`` that overlap the slice, native units; empty
    when the slice starts before the first row or runs past the last (then the base
    envelope's boxes stay).  ``V_adj`` only when the base envelope has such a box.
    """
    rows = [r for r in windows if r[0] < t1 and r[1] > t0]
    if not rows or t0 < rows[0][0] - 1e-12 or t1 > max(r[1] for r in windows) + 1e-12:
        return {}
    deg = math.pi / 180.0
    out = {}
    for name, col, unit in (("delta_e", 2, deg), ("Phi", 3, 1.0), ("V_adj", 4, 1.0)):
        if name == "V_adj" and "V_adj" not in base.boxes:
            continue
        # a row without a box (None) keeps the base's over the slice
        if any(r[col] is None for r in rows):
            continue
        out[name] = (min(r[col][0] for r in rows) * unit, max(r[col][1] for r in rows) * unit)
    return out


def slice_envelope(base, t0: float, t1: float, *, initial=None, rho=None, stated=None):
    """The envelope of the slice ``[t0, t1]`` (module docstring).

    Parameters
    ----------
    base : Envelope
        Scenario, uncertainty and the boxes the slice does not derive.
    t0, t1 : float
        The slice [s], ``0 <= t0 < t1`` (``t1`` may be ``inf``).
    initial : mapping, optional
        Initial normalized errors at ``t0`` (the base's when ``None``).
    rho : mapping, optional
        ``|e_x_nor| <= rho_x`` for ``x`` in V, gamma, alpha: the error boxes and the
        state boxes derived from them (default 1: the widest, ``|e_nor| < 1``).
    stated : mapping, optional
        Stated boxes of the slice (native units) over the base's, e.g.
        :func:`stated_boxes`; ``V_adj``'s enters ``V``.
    """
    from ahv_analysis.certify.closure import (
        evaluate,
        gamma_ref_rate,
        representable,
        v_adj_box,
    )
    from ahv_analysis.certify.oscillator import filter_acceleration_range, filter_ranges
    from ahv_analysis.controllers.scenario import initial_references
    from ahv_analysis.symbolic.expressions import derive_expressions

    if not (0.0 <= t0 < t1):
        raise ValueError(f"slice [{t0!r}, {t1!r}] must satisfy 0 <= t0 < t1")
    first = dict(initial if initial is not None else base.initial)
    rho = {x: float((rho or {}).get(x, 1.0)) for x in ("V", "gamma", "alpha")}
    for x, r in rho.items():
        if not 0.0 < r <= 1.0:
            raise ValueError(f"rho[{x!r}] = {r!r} must lie in (0, 1]")
    start = {f"e_{x}_nor": (-r, r) for x, r in rho.items()}
    for key, value in first.items():
        box = start.get(key, base.boxes.get(key))
        if box is not None and not box[0] <= value <= box[1]:
            r = min(abs(value) * 1.05, 1.0)
            start[key] = (min(box[0], -r), max(box[1], r))
            if key in ("e_V_nor", "e_gamma_nor", "e_alpha_nor"):
                rho[key[2:-4]] = r
    env = base.replace(time=(float(t0), float(t1)), name=f"{base.name} [{t0:g}, {t1:g}] s",
                       initial=first, boxes={**start, **dict(stated or {})})
    s = env.to_scenario()
    expr = derive_expressions(s)
    k = expr.constants
    v_des0, h_ref0 = initial_references(s)
    (v_lo, v_hi), _ = filter_ranges(v_des0, s.V_cmd, s.filter_zeta, s.filter_omega_n,
                                    window=(t0, t1))
    (h_lo, h_hi), (hd_lo, hd_hi) = filter_ranges(h_ref0, s.h_cmd, s.filter_zeta,
                                                 s.filter_omega_n, window=(t0, t1))
    b_v = _beta(k, "V", env)
    V = interval(v_lo, v_hi) + interval(*v_adj_box(env)) + interval(-1, 1) * b_v * arb(rho["V"])
    b_g = _beta(k, "gamma", env) * arb(rho["gamma"])
    e_h = (V.abs_upper() * b_g / arb(s.k_h)).max(arb(abs(float(s.e_h0))))
    h = interval(h_lo, h_hi) + interval(-1, 1) * e_h
    arg = (-arb(s.k_h) * interval(-1, 1) * e_h + interval(hd_lo, hd_hi)) / V
    if not (arg.upper() < 1 and arg.lower() > -1):
        raise ValueError(f"slice [{t0:g}, {t1:g}] s: the governor (15) argument can leave "
                         "[-1, 1]")
    gamma = arg.asin() + interval(-1, 1) * b_g
    a_expr = expr.implied["alpha"]
    syms = sorted(a_expr.free_symbols, key=lambda x: x.name)
    fn = compile_arb([a_expr], syms)
    args = []
    for sym in syms:
        if sym.name in expr.decay:
            args.append(interval(*env.decay_box(expr.decay[sym.name])))
        else:
            args.append(interval(*env.box(sym.name)))
    (alpha,) = fn(*args)
    boxes = {"V": (lower_float(V), upper_float(V)), "h": (lower_float(h), upper_float(h)),
             "gamma": (lower_float(gamma), upper_float(gamma)),
             "alpha": (lower_float(alpha), upper_float(alpha))}
    # the governor's rate over these boxes (the closure implies it again each iteration)
    env = env.replace(boxes=boxes)
    rate = gamma_ref_rate(V, interval(-1, 1) * e_h, b_g, interval(hd_lo, hd_hi),
                          interval(*filter_acceleration_range(
                              h_ref0, s.h_cmd, s.filter_zeta, s.filter_omega_n,
                              (t0, t1))),
                          evaluate(expr.V_dot, env, expr, env.boxes), s.k_h)
    env = env.replace(boxes={"gamma_ref_dot": (lower_float(rate), upper_float(rate))})
    # the boxes a saved envelope states exactly (the closure's first iteration keeps them)
    return env.replace(boxes={k: tuple(v) for k, v in representable(env.boxes).items()})


def _file_key(name):
    from ahv_analysis.certify.hypothesis import VARIABLES

    return VARIABLES[name][0]


def _e_h_bound(env, h_box):
    """``sup |h - h_ref|`` over a slice from an ``h`` box about the filter's range."""
    from ahv_analysis.certify.oscillator import filter_ranges
    from ahv_analysis.controllers.scenario import initial_references

    s = env.to_scenario()
    _, h_ref0 = initial_references(s)
    (r_lo, r_hi), _ = filter_ranges(h_ref0, s.h_cmd, s.filter_zeta, s.filter_omega_n,
                                    window=env.time)
    # the slice's boxes are h_ref's range +- e (implied and stated alike), so e is the
    # overhang of the h box beyond the range on either side
    return float(max(h_box[1] - r_hi, r_lo - h_box[0], 0.0))


def _decayed(cert, e0, bound, duration):
    """``|e_gamma_nor(t1)|`` from (43) over a slice of length ``duration`` [s].

    With ``delta_c = -k tan(pi e / 2)`` (41), ``e_nor_dot = f + g delta_c``, so above the
    threshold ``e* = 2 arctan(R / k) / pi`` (``R = sup |f / g|``) ``d|e|/dt <= -g_min (k
    |e_tan| - R) <= -g_min k pi / 2 (|e| - e*)`` (``tan`` has slope ``>= pi / 2`` in
    ``pi e / 2``): ``|e(t1)| <= e* + max(0, |e0| - e*) exp(-g_min k pi / 2 duration)``,
    never above the slice's certified ``bound``.  ``R`` and ``g_min`` are the slice's
    last certificate's (its final envelope, where the trajectory stays).
    """
    from ahv_analysis.certify.hypothesis import Envelope
    from ahv_analysis.symbolic.expressions import derive_expressions

    ratio = (cert.closure.get("surface_ratio") or {}).get("delta_c")
    if ratio is None or not math.isfinite(duration):
        return float(bound)
    scenario = Envelope.from_dict(cert.envelope, origin="tube slice").to_scenario()
    k = arb(float(derive_expressions(scenario).constants["k_gamma"]))
    r = arb(float(ratio["ratio"]["certified"]))
    g_min = arb(float(cert.brackets["gamma"]["g_min"]["certified"]))
    e_star = 2 * (r / k).atan() / arb.pi()
    excess = (arb(abs(float(e0))) - e_star).max(arb(0))
    rate = g_min * k * arb.pi() / 2
    end = e_star + excess * (-rate * arb(float(duration))).exp()
    return min(float(bound), upper_float(end))


def _loop_of(quantity):
    for loop, names in LOOP_QUANTITIES.items():
        if quantity in names or quantity == f"g_{loop}":
            return loop
    return None


def _verdict(cert):
    c = cert.closure
    b = c["broken_by"]
    return {"closed": bool(c["closed"]),
            "broken_by": None if b is None else {k: b[k] for k in ("quantity", "term",
                                                                   "iteration", "box",
                                                                   "limit", "also")},
            "iterations": len(c["iterations"])}


def tube(base, *, slices: Sequence[float] | None = None, end: float | None = None,
         tolerance: float = 0.01, max_boxes: int = 20000, max_iterations: int = 8,
         surface_limit_deg: float = 30.0, limit_factor: float = 4.0,
         bounding: str = "interval", progress: bool = False,
         rho: dict | None = None, ratio_max_boxes: int = 100000, stated=None,
         windows: Sequence | None = None) -> dict:
    """Close every time slice of the flight on its own (module docstring).

    Parameters
    ----------
    base : Envelope
    slices : sequence of float, optional
        Increasing slice starts [s], the first 0 (default :data:`DEFAULT_SLICES`).
    end : float, optional
        End of the last slice [s] (default: the scenario's duration).
    tolerance, max_boxes, max_iterations, surface_limit_deg, limit_factor, bounding
        As for :func:`~ahv_analysis.certify.closure.close`.
    rho : mapping, optional
        Each slice's first error boxes (:func:`slice_envelope`; default
        :data:`DEFAULT_RHO`); its limits are those of the slice's first envelope
        (:func:`~ahv_analysis.certify.closure.default_limits`).
    ratio_max_boxes : int, optional
        Budget of the ratio's branch-and-bound (43) per surface and iteration.
    stated : callable, optional
        ``stated(t0, t1)`` -> the slice's stated boxes (native units); default
        :func:`stated_boxes` of ``windows``.
    windows : sequence of rows, optional
        The stated windows, rows as :data:`STATED_WINDOWS` (default that table, made
        for the paper's scenario at +-20 %); for another coefficient box, windows from
        its own flights (:func:`~ahv_analysis.certify.tube_windows.fly_windows`,
        :func:`~ahv_analysis.certify.tube_windows.windows_from_flights`).  Not used
        with ``stated``.

    Returns
    -------
    dict
        ``slices``: per slice ``t0``, ``t1``, ``closed``, ``broken_by``, ``closed_loops``
        (loops whose quantities close), ``attempts`` (each closure tried: its
        ``quantities`` and verdict), ``envelope`` (the slice's first envelope, file
        units), ``surface_ratio`` (``sup |f/g|`` beside the quotient, of the last
        iteration), ``bound_e_nor`` (certified, per loop), ``hands_off`` (whether the
        slice's implied states at its end lie in the next slice's boxes) and
        ``wall_time_s``; ``certificates`` (slice index to the full certificate of the
        slice's last closure, re-checkable); per slice also ``stated_boxes`` (the
        slice's stated ``delta_e``, ``Phi``, ``V_adj`` boxes, file units),
        ``gamma_ref_dot_deg_s`` (the slice's first ``gamma_ref_dot`` box) and
        ``e_nor_end`` (the error bounds handed to the next slice);
        ``closed_loops_all`` (loops that close in
        every slice); ``canard_closes`` (``delta_c`` implied inside its limit in every
        slice); ``windows`` (the stated windows' rows, file units; ``None`` with
        ``stated``); ``wall_time_s``.

    Raises
    ------
    ValueError
        For slice starts that are not increasing from 0 or lie beyond ``end``.
    """
    from ahv_analysis.certify.closure import close, default_limits, initial_elastic_state

    start = time.perf_counter()
    cuts = [float(v) for v in (DEFAULT_SLICES if slices is None else slices)]
    stop = float(base.to_scenario().duration if end is None else end)
    if not cuts or cuts[0] != 0.0 or any(b <= a for a, b in zip(cuts, cuts[1:])):
        raise ValueError(f"slices = {cuts!r} must increase strictly from 0")
    if not stop > cuts[-1]:
        raise ValueError(f"end = {stop!r} must lie after the last slice start {cuts[-1]!r}")
    bounds = list(zip(cuts, cuts[1:] + [stop]))
    rows = STATED_WINDOWS if windows is None else tuple(tuple(r) for r in windows)
    if stated is None:
        def stated(t0, t1):
            return stated_boxes(base, t0, t1, rows)
        used = rows
    else:
        used = None
    initial = dict(base.initial)
    eta0 = initial_elastic_state(base)
    e_h0 = None
    out, certs = [], {}
    for index, (t0, t1) in enumerate(bounds):
        t_slice = time.perf_counter()
        given = dict(stated(t0, t1))
        env = slice_envelope(base, t0, t1, initial=initial,
                             rho=DEFAULT_RHO if rho is None else rho, stated=given)
        # the limits of the slice's own first envelope: what the closure's default gives
        # (so that certify --recheck re-derives them from the saved certificate)
        limits = default_limits(env, surface_limit_deg=surface_limit_deg,
                                limit_factor=limit_factor)
        opts = {"limits": limits, "surface_limit_deg": surface_limit_deg,
                "limit_factor": limit_factor,
                "max_iterations": max_iterations, "tolerance": tolerance,
                "max_boxes": max_boxes, "bounding": bounding, "progress": progress,
                "surface_bound": "ratio", "initial_eta": eta0, "initial_e_h": e_h0,
                "ratio_max_boxes": ratio_max_boxes, "imply_gamma_ref_dot": True,
                "growth_bound": True}
        attempts, loops = [], list(LOOP_QUANTITIES)
        cert = close(env, **opts)
        attempts.append({"quantities": None, **_verdict(cert)})
        first = cert
        closed_loops: list[str] = list(LOOP_QUANTITIES) if cert.closure["closed"] else []
        while not cert.closure["closed"] and loops:
            loop = _loop_of((cert.closure["broken_by"] or {}).get("quantity"))
            if loop is None or loop not in loops:
                break
            loops.remove(loop)
            if not loops:
                break
            quantities = [q for x in loops for q in LOOP_QUANTITIES[x]]
            quantities += [f"e_{x}_nor" for x in LOOP_QUANTITIES if x not in loops]
            cert = close(env, quantities=sorted(set(quantities)), **opts)
            attempts.append({"quantities": sorted(set(quantities)), **_verdict(cert)})
            if cert.closure["closed"]:
                closed_loops = list(loops)
        last = cert
        implied = last.closure["iterations"][-1]["implied"] if last.closure["iterations"] \
            else {}
        full_implied = first.closure["iterations"][-1]["implied"] \
            if first.closure["iterations"] else {}
        dc = full_implied.get("delta_c") or implied.get("delta_c")
        limit = math.radians(surface_limit_deg)
        # the certified error bounds: the closure's implied ones (the chain's, or the
        # ratio's (43) where tighter)
        bound_e = {x: float(implied[f"e_{x}_nor"]["box"][1]) if f"e_{x}_nor" in implied
                   else float(last.chain["bound_e_nor"][x]["certified"])
                   for x in ("V", "gamma", "alpha", "Q")}
        entry = {"t0": t0, "t1": t1, "closed": bool(first.closure["closed"]),
                 "broken_by": _verdict(first)["broken_by"], "closed_loops": closed_loops,
                 "attempts": attempts, "envelope": env.to_dict(),
                 "surface_ratio": last.closure.get("surface_ratio"),
                 "canard_within_limit": bool(dc is not None and -limit <= dc["box"][0]
                                             and dc["box"][1] <= limit),
                 "delta_c_implied_deg": None if dc is None else
                 [math.degrees(v) for v in dc["box"]],
                 "bound_e_nor": bound_e,
                 "stated_boxes": {q: list(env.to_dict()["boxes"][_file_key(q)])
                                  for q in given},
                 "gamma_ref_dot_deg_s": [math.degrees(v) for v in env.box("gamma_ref_dot")]}
        # the next slice starts where this one leaves the flight: the certified bounds,
        # the FPA error's decayed by (43) towards its threshold (_decayed)
        end_e = dict(bound_e)
        end_e["gamma"] = _decayed(last, initial.get("e_gamma_nor", 0.0), bound_e["gamma"],
                                  t1 - t0)
        entry["e_nor_end"] = end_e
        initial = {f"e_{x}_nor": min(b, 0.999999) for x, b in end_e.items()}
        # elastic state and |e_h| at t1: the implied boxes when their loop closes, else
        # the slice's stated boxes (its hypothesis)
        source = full_implied if "Q" in closed_loops else {}
        eta0 = {name: list(source[name]["box"]) if name in source else list(env.box(name))
                for name in ("eta1", "eta1_dot", "eta2", "eta2_dot")}
        h_box = full_implied["h"]["box"] if "gamma" in closed_loops and "h" in full_implied \
            else list(env.box("h"))
        e_h0 = _e_h_bound(env, h_box)
        if index + 1 < len(bounds):
            nb = bounds[index + 1]
            nxt = slice_envelope(base, *nb, initial=initial,
                                 rho=DEFAULT_RHO if rho is None else rho,
                                 stated=dict(stated(*nb)))
            entry["hands_off"] = {
                q: bool(q in full_implied and nxt.box(q)[0] <= full_implied[q]["box"][0]
                        and full_implied[q]["box"][1] <= nxt.box(q)[1])
                for q in ("V", "h", "gamma", "alpha")}
        else:
            entry["hands_off"] = None
        entry["wall_time_s"] = time.perf_counter() - t_slice
        out.append(entry)
        certs[index] = last
    every = set(LOOP_QUANTITIES)
    for entry in out:
        every &= set(entry["closed_loops"])
    return {"slices": out, "certificates": certs,
            "closed_loops_all": [x for x in LOOP_QUANTITIES if x in every],
            "canard_closes": all(e["canard_within_limit"] for e in out),
            "windows": None if used is None else [
                [r[0], r[1]] + [None if b is None else list(b) for b in r[2:]] for r in used],
            "slice_starts": cuts, "end": stop, "wall_time_s": time.perf_counter() - start}
