"""Closing the certificate: the envelope the bounds imply, iterated to a fixed point.

A certificate (:func:`ahv_analysis.certify.certify`) is conditional: *if* the states,
surfaces and elastic accelerations stay in the envelope's boxes, the normalized
errors stay within ``2 arctan(lambda) / pi``.  The bounds themselves say where the
states then are.  :func:`implied_boxes` computes, rigorously (``arb`` balls, outward
rounding), the boxes a certificate implies:

* ``e_x_nor``: ``+- 2 arctan(lambda_x) / pi``, (45), (53), (60), (33);
* ``delta_c``, ``delta_e``: the laws (41), (56) over ``|e_nor| <= b``, i.e.
  ``k tan(pi b / 2)``;
* ``alpha``: ``alpha_nom - beta_gamma e_gamma_nor + beta_alpha e_alpha_nor``, (34)-(38);
* ``Q``: ``v_Q + beta_Q e_Q_nor`` with ``v_Q`` of (48);
* ``h``: ``h_ref`` (the command filter's range) ``+- max(|e_h(0)|, V beta_gamma b_gamma
  / k_h)``, from the governor (15);
* ``gamma``: ``gamma_ref`` of (15) over that ``h`` box, ``+- beta_gamma b_gamma``;
* ``V``: ``V_des`` (the filter's range) ``+- beta_V b_V``, (14), (33);
* ``eta_i``, ``eta_i_dot``, ``eta_i_ddot``: each mode's damped oscillator (6) driven by
  ``N_i + psi_i' Q_dot``.

The elastic boxes use the oscillator's exact peak-to-peak gains (:func:`oscillator_gains`:
the L1 norms of the impulse responses of position, rate and acceleration, in closed
form over half periods) and the free response from the trim's initial elastic state.
``h`` follows from the comparison lemma on ``e_h = h - h_ref``: the governor (15)
makes ``V sin(gamma_ref) = -k_h e_h + h_ref_dot``, so ``e_h_dot = -k_h e_h + V
(sin gamma - sin gamma_ref)`` with ``|sin gamma - sin gamma_ref| <= beta_gamma
|e_gamma_nor|``.

Not implied (stated, so the closure is conditional on them and says so):
``thrust_dist`` (the disturbance is an input), ``Phi`` (the FER after its limits),
``gamma_ref_dot``, the coefficient box and ``V``'s governor state ``V_adj`` (its
envelope box: ``V = V_des + V_adj + e_V``; the FER may saturate, the governor (14)
keeps (33), ``docs/guide-certify.md``).  The thrust disturbance's time-varying ``Theta_Phi`` is
covered: (33) is re-derived with ``d_dot`` as a bounded term
(:func:`~ahv_analysis.symbolic.chain.velocity_constants_tv`; the derivation is in
``docs/certificate-closure.md``).

:func:`fixed_point` iterates ``E_{k+1} = hull(E_k, inflate(I(E_k)))`` until the
implied boxes lie strictly inside the envelope (then it is invariant: a trajectory
that starts inside cannot reach its boundary, since up to that time the bounds hold
and keep it strictly inside), or until a box passes its limit (``broken_by``: the
quantity, the term that produced it and the iteration).  :func:`close` runs it on the
vehicle with the certificate as the implied-box map.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from typing import TYPE_CHECKING, Any

from flint import arb

from ahv_analysis.certify.fixed_point import (FixedPoint, fixed_point,
                                              representable)
from ahv_analysis.certify.interval import compile_arb, interval, lower_float, upper_float
from ahv_analysis.certify.oscillator import (
    filter_acceleration_range,
    filter_ranges,
    free_response_bound,
    oscillator_gains,
)
from ahv_analysis.symbolic import chain as lambda_chain

if TYPE_CHECKING:
    from ahv_analysis.certify.certificate import Certificate
    from ahv_analysis.certify.hypothesis import Envelope
    from ahv_analysis.symbolic.expressions import BoundExpressions

__all__ = ["fixed_point", "FixedPoint", "implied_boxes", "close", "recheck_closure",
           "default_limits", "STATED", "SURFACE_BOUNDS", "gamma_ref_rate", "v_adj_box",
           "evaluate", "representable"]

_DEG = math.pi / 180.0
# quantities the closure does not imply (see the module docstring)
STATED = ("Phi", "thrust_dist", "gamma_ref_dot")
# how the implied surface boxes are bounded: the chain's |f|max / |g|min, or sup |f/g|
SURFACE_BOUNDS = ("quotient", "ratio")


def _ball(value):
    """An ``arb`` ball of a number or of a ``[lo, hi]`` pair."""
    if isinstance(value, (list, tuple)):
        return interval(*value)
    return arb(float(value))


# --- the vehicle --------------------------------------------------------------------------
def v_adj_box(envelope: Envelope) -> tuple[float, float]:
    """The velocity governor's state ``V_adj`` [ft/s] (14): the envelope's box, else 0.

    ``V_ref = V_des + V_adj``, so ``V = V_des + V_adj + e_V``: the bound (33) on
    ``e_V`` holds under FER saturation, ``V`` lies in ``V_des``'s range plus this box.
    An envelope without a ``V_adj`` box states ``V_adj = 0`` (not choked).
    """
    return tuple(envelope.boxes.get("V_adj", (0.0, 0.0)))  # type: ignore[return-value]


def sup_beta(k: Mapping[str, Any], loop: str, envelope: Envelope) -> arb:
    """``sup beta_x`` over the envelope's time interval, an ``arb`` ball's upper end.

    ``beta_x(t) = (w0 - winf) exp(-t / tau) + winf`` (16), with the decay taken over the
    envelope's ``time_s`` (:meth:`Envelope.decay_box`): over a late time interval the
    performance function has decayed, and its supremum is that of the interval, not
    ``beta_x(0)``.
    """
    lo, hi = envelope.decay_box(k[f"beta_{loop}_tau"])
    w0, winf = arb(k[f"beta_{loop}_w0"]), arb(k[f"beta_{loop}_winf"])
    # beta never exceeds max(w0, winf): the clamp keeps beta(0) exact for [0, inf)
    return ((w0 - winf) * interval(lo, hi) + winf).abs_upper().min(w0.max(winf))


def evaluate(e: Any, envelope: Envelope, expr: BoundExpressions,
             boxes: Mapping[str, Sequence[float]]) -> arb:
    """An expression over the envelope's boxes, coefficients as balls (``arb``)."""
    syms = sorted(e.free_symbols, key=lambda x: x.name)
    fn = compile_arb([e], syms)
    args = []
    for sym in syms:
        if sym.name in expr.nominal:
            nom = arb(expr.nominal[sym.name])
            frac = arb(float(envelope.uncertainty.get(expr.groups[sym.name], 0.0)))
            args.append((nom * (1 - frac)).union(nom * (1 + frac)))
        elif sym.name in expr.decay:
            args.append(interval(*envelope.decay_box(expr.decay[sym.name])))
        else:
            args.append(interval(*boxes[sym.name]))
    (val,) = fn(*args)
    return val


def gamma_ref_rate(V: arb, e_h: arb, gamma_minus_ref: arb, h_ref_dot: arb,
                   h_ref_ddot: arb, V_dot: arb, k_h: float) -> arb:
    """``gamma_ref_dot`` of the FPA governor (15) over balls of its arguments.

    ``gamma_ref = asin(u)``, ``u = (-k_h e_h + h_ref_dot) / V`` (``e_h = h - h_ref``),
    so ``gamma_ref_dot = u_dot / sqrt(1 - u^2)`` with ``u_dot = (-k_h e_h_dot +
    h_ref_ddot - u V_dot) / V`` and ``e_h_dot = V sin gamma - h_ref_dot = V (sin gamma
    - sin gamma_ref) - k_h e_h``, ``|sin gamma - sin gamma_ref| <= |gamma - gamma_ref|``
    (``gamma_minus_ref`` = ``beta_gamma e_gamma_nor``).  Raises ``ValueError`` when
    ``|u|`` can reach 1.
    """
    kh = arb(float(k_h))
    u = (-kh * e_h + h_ref_dot) / V
    if not (u.upper() < 1 and u.lower() > -1):
        err = ValueError("the governor (15) argument can leave [-1, 1]")
        err.quantity = "gamma_ref_dot"  # type: ignore[attr-defined]
        raise err
    e_h_dot = V * interval(-1, 1) * gamma_minus_ref.abs_upper() - kh * e_h
    u_dot = (-kh * e_h_dot + h_ref_ddot - u * V_dot) / V
    return u_dot / (1 - u * u).sqrt()


def default_limits(envelope: Envelope, *, surface_limit_deg: float = 30.0,
                   limit_factor: float = 4.0) -> dict[str, tuple[float, float]]:
    """The limits a closing envelope must respect (native units).

    The surfaces within ``+- surface_limit_deg``; the normalized errors inside
    ``(-1, 1)`` (closed limit ``[-1, 1]``, the bound itself stays below 1 or the chain
    breaks); every other implied box within ``limit_factor`` times the envelope's
    width about its centre (a stated limit of growth, not a physical one).
    """
    lim = {}
    for name, (lo, hi) in envelope.boxes.items():
        c, r = 0.5 * (lo + hi), 0.5 * (hi - lo) * limit_factor
        lim[name] = (c - r, c + r)
    for name in ("delta_c", "delta_e"):
        lim[name] = (-surface_limit_deg * _DEG, surface_limit_deg * _DEG)
    for loop in ("V", "gamma", "alpha", "Q"):
        lim[f"e_{loop}_nor"] = (-1.0, 1.0)
    return lim


def implied_boxes(envelope: Envelope, certificate: Certificate, expr: BoundExpressions,
                  initial_eta: Mapping[str, Any], *, surface_bound: str = "quotient",
                  initial_e_h: float | None = None,
                  ratio_tolerance: float = 0.01,
                  ratio_max_boxes: int = 20000,
                  imply_gamma_ref_dot: bool = False,
                  growth_bound: bool = False) -> tuple[dict, dict]:
    """The boxes a certificate of ``envelope`` implies (see the module docstring).

    With ``surface_bound="ratio"`` the bounds on ``e_gamma_nor`` and ``e_Q_nor`` are
    ``2 arctan(lambda_ratio) / pi`` where smaller (``lambda_ratio = max(|e_tan(0)|,
    sup |f/g| / k)``, the threshold (43) gives), and the implied ``delta_c`` and
    ``delta_e`` boxes are
    the smaller of the chain's quotient ``k |f|max / (k |g|min)`` (two corners) and
    the certified ``sup |f/g|`` at one point that the paper's (43) needs
    (:func:`~ahv_analysis.certify.ratio.surface_ratios`; both are sound under the
    envelope's hypothesis), and ``extra["surface_ratio"]`` reports both; with
    ``"quotient"`` (the default) they stay the chain's (and :func:`close` reports the
    ratio of its last iteration once).

    Parameters
    ----------
    envelope : Envelope
    certificate : Certificate
        Of ``envelope``.
    expr : BoundExpressions
    initial_eta : mapping
        ``eta1``, ``eta1_dot``, ``eta2``, ``eta2_dot`` at the envelope's first time
        (the trim at ``t = 0``): numbers or ``[lo, hi]`` pairs.
    initial_e_h : float, optional
        ``|h - h_ref|`` at the envelope's first time (default ``|e_h0|`` of the
        scenario); the comparison lemma bounds ``|e_h|`` by the larger of it and the
        governor's term.  The command filters' ranges are taken over the envelope's
        time interval (``filter_ranges(window=...)``).
    surface_bound : {"quotient", "ratio"}, optional
    ratio_tolerance, ratio_max_boxes : optional
        Settings of the ratio's branch-and-bound.
    imply_gamma_ref_dot : bool, optional
        Also imply the ``gamma_ref_dot`` box, the rate of the governor (15)
        (:func:`gamma_ref_rate`), instead of leaving it stated (the tube does).
    growth_bound : bool, optional
        Also bound ``|e_gamma_nor|`` by ``|e_gamma_nor(t0)| + (t1 - t0) sup
        |e_gamma_nor_dot|`` over the envelope (a finite time interval only), where
        smaller: tight on a short time slice (the tube's first).

    Returns
    -------
    dict
        Name to ``{"box": [lo, hi], "term": str, "conditional": str or None}``.
    """
    from ahv_analysis.certify.ratio import surface_ratios
    from ahv_analysis.model.parameters import load_parameters

    if surface_bound not in SURFACE_BOUNDS:
        raise ValueError(f"surface_bound = {surface_bound!r} must be one of "
                         f"{', '.join(SURFACE_BOUNDS)}")
    scenario = envelope.to_scenario()
    k = expr.constants
    ch = certificate.chain
    b = {x: float(ch["bound_e_nor"][x]["certified"]) for x in ("V", "gamma", "alpha", "Q")}
    terms_e = {x: f"2 arctan(lambda_{x}) / pi {eq}" for x, eq in
               {"V": "(33)", "gamma": "(45)", "alpha": "(53)", "Q": "(60)"}.items()}
    ratios = surface_ratios(envelope, certificate, expr, tolerance=ratio_tolerance,
                            max_boxes=ratio_max_boxes) if surface_bound == "ratio" else None
    if ratios is not None:
        # (43) at one point: |e_tan| <= max(|e_tan(0)|, sup |f/g| / k) = lambda_ratio
        for entry in ratios.values():
            loop = entry["loop"]
            b_ratio = upper_float(lambda_chain.normalized_bound(
                arb(entry["lambda_ratio"]), lambda_chain.BALL))
            if b_ratio < b[loop]:
                b[loop] = b_ratio
                terms_e[loop] = (f"2 arctan(lambda_ratio_{loop}) / pi, lambda from sup "
                                 "|f/g| (43)")
    t0, t1 = (float(v) for v in envelope.time)
    if growth_bound and math.isfinite(t1):
        # on [t0, t1] the trajectory stays in the envelope (the closure's invariance), so
        # |e_nor(t)| <= |e_nor(t0)| + (t1 - t0) sup |e_nor_dot| over the envelope
        for loop in ("gamma",):
            rate = evaluate(expr.e_nor_dot[loop], envelope, expr, envelope.boxes)
            e0 = arb(abs(float(envelope.initial.get(f"e_{loop}_nor", 0.0))))
            b_growth = upper_float(e0 + (arb(t1) - arb(t0)) * rate.abs_upper())
            if b_growth < b[loop]:
                b[loop] = b_growth
                terms_e[loop] = (f"|e_{loop}_nor(t0)| + (t1 - t0) sup |e_{loop}_nor_dot| "
                                 "(growth over the slice)")
    if any(v >= 1.0 for v in b.values()):
        loop = next(x for x, v in b.items() if v >= 1.0)
        err = ValueError(f"the bound on |e_{loop}_nor| reaches 1: lambda_{loop} is infinite")
        err.quantity = f"e_{loop}_nor"
        raise err
    err_box = {f"e_{x}_nor": interval(-b[x], b[x]) for x in b}
    decay = {n: interval(*envelope.decay_box(tau)) for n, tau in expr.decay.items()}
    boxes = dict(envelope.boxes)
    out = {}
    for x in ("V", "gamma", "alpha", "Q"):
        out[f"e_{x}_nor"] = {"box": [-b[x], b[x]], "term": terms_e[x], "conditional": None}

    def over(name, env_extra=None):
        e = expr.implied[name]
        syms = sorted(e.free_symbols, key=lambda s: s.name)
        fn = compile_arb([e], syms)
        args = []
        for s in syms:
            if s.name in err_box:
                args.append(err_box[s.name])
            elif s.name in decay:
                args.append(decay[s.name])
            elif env_extra and s.name in env_extra:
                args.append(env_extra[s.name])
            elif s.name in expr.nominal:
                nom = arb(expr.nominal[s.name])
                frac = arb(float(envelope.uncertainty.get(expr.groups[s.name], 0.0)))
                args.append((nom * (1 - frac)).union(nom * (1 + frac)))
            else:
                args.append(interval(*boxes[s.name]))
        (val,) = fn(*args)
        return val

    def put(name, ball, term, conditional=None):
        out[name] = {"box": [lower_float(ball), upper_float(ball)], "term": term,
                     "conditional": conditional}

    dc, de = over("delta_c"), over("delta_e")
    terms = {"delta_c": "k_gamma tan(pi b_gamma / 2), law (41)",
             "delta_e": "k_Q tan(pi b_Q / 2), law (56)"}
    if surface_bound == "ratio":
        for name, ball in (("delta_c", dc), ("delta_e", de)):
            r = arb(ratios[name]["surface_bound"])
            if r.upper() < ball.abs_upper().upper():
                terms[name] = (f"max(k |e_tan(0)|, sup |f/g|) (43) at one point, law "
                               f"{ratios[name]['law']}")
                ball = interval(-ratios[name]["surface_bound"], ratios[name]["surface_bound"])
            if name == "delta_c":
                dc = ball
            else:
                de = ball
    put("delta_c", dc, terms["delta_c"])
    put("delta_e", de, terms["delta_e"])
    put("alpha", over("alpha"), "alpha_nom - beta_gamma e_gamma_nor + beta_alpha e_alpha_nor")
    put("Q", over("Q"), "v_Q + beta_Q e_Q_nor, v_Q = -k_alpha tan(pi e_alpha_nor / 2) (48)")

    # altitude and flight-path angle: command filter, governor (15), comparison lemma
    s = scenario
    from ahv_analysis.controllers.scenario import initial_references

    v_des0, h_ref0 = initial_references(s)
    window = tuple(envelope.time)
    (h_lo, h_hi), (hd_lo, hd_hi) = filter_ranges(h_ref0, s.h_cmd, s.filter_zeta,
                                                 s.filter_omega_n, window=window)
    (v_lo, v_hi), _ = filter_ranges(v_des0, s.V_cmd, s.filter_zeta, s.filter_omega_n,
                                    window=window)
    V = interval(*boxes["V"])
    sup_beta_g = sup_beta(k, "gamma", envelope)
    e_h0 = arb(abs(float(s.e_h0 if initial_e_h is None else initial_e_h)))
    e_h = (V.abs_upper() * sup_beta_g * arb(b["gamma"]) / arb(s.k_h)).max(e_h0)
    put("h", interval(h_lo, h_hi) + interval(-upper_float(e_h), upper_float(e_h)),
        "h_ref +- max(|e_h(t0)|, V beta_gamma b_gamma / k_h) (governor (15), comparison "
        "lemma)")
    e_h_box = interval(-upper_float(e_h), upper_float(e_h))
    arg = (-arb(s.k_h) * e_h_box + interval(hd_lo, hd_hi)) / V
    if not (arg.upper() < 1 and arg.lower() > -1):
        err = ValueError("the governor (15) argument can leave [-1, 1]")
        err.quantity = "gamma"
        raise err
    put("gamma", arg.asin() + over("gamma_minus_ref"),
        "gamma_ref = asin((-k_h e_h + h_ref_dot) / V) (15) + beta_gamma e_gamma_nor")
    if imply_gamma_ref_dot:
        vdot = evaluate(expr.V_dot, envelope, expr, boxes)
        rate = gamma_ref_rate(V, e_h_box, over("gamma_minus_ref"), interval(hd_lo, hd_hi),
                              interval(*filter_acceleration_range(
                                  h_ref0, s.h_cmd, s.filter_zeta, s.filter_omega_n,
                                  window)), vdot, s.k_h)
        put("gamma_ref_dot", rate, "d/dt asin((-k_h e_h + h_ref_dot) / V) (15): e_h_dot = "
            "V (sin gamma - sin gamma_ref) - k_h e_h, h_ref_ddot the filter's range, V_dot "
            "of the plant")
    beta_v = sup_beta(k, "V", envelope)
    if "V_adj" in envelope.boxes:
        put("V", interval(v_lo, v_hi) + interval(*v_adj_box(envelope))
            + beta_v * err_box["e_V_nor"], "V_des (filter range) + V_adj + beta_V e_V_nor "
            "(governor (14): V_ref = V_des + V_adj)",
            conditional="V_adj in its stated box (governor (14))")
    else:
        put("V", interval(v_lo, v_hi) + beta_v * err_box["e_V_nor"],
            "V_des (filter range) + beta_V e_V_nor",
            conditional="V_adj = 0 (FER not saturated, governor (14))")

    # elastic modes: x'' + 2 xi omega x' + omega^2 x = N_i + psi_i' Q_dot
    c = load_parameters(s.params).to_params()
    vq = arb(float(ch["v_Q_dot_max"]["certified"]))
    f_q = arb(float(certificate.brackets["Q"]["f_max"]["certified"]))
    g_q = over("e_Q_nor_dot_g").abs_upper()
    de_max = de.abs_upper()
    q_dot = (vq + over("beta_Q_dot_e").abs_upper()
             + over("beta_Q").abs_upper() * (f_q + g_q * de_max))
    extra = {"Q_dot": {"box": [-upper_float(q_dot), upper_float(q_dot)],
                       "term": "v_Q_dot + beta_Q_dot e_Q_nor + beta_Q (f_Q + g_Q delta_e)"},
             **({"surface_ratio": ratios} if ratios is not None else {})}
    surf = {"alpha": interval(*boxes["alpha"]), "delta_c": interval(*boxes["delta_c"]),
            "delta_e": interval(*boxes["delta_e"])}
    for i in (1, 2):
        zeta, omega = float(c[f"xi{i}"]), float(c[f"omega{i}"])
        n = over(f"N{i}", surf)
        w = n + interval(-1.0, 1.0) * arb(abs(float(c[f"psi{i}p"]))) * q_dot
        # |w - wc| <= wr (the ball's midpoint and radius, both exact)
        wc, wr = w.mid(), w.rad()
        # about the equilibrium of the forcing's centre, x~ = x - wc / omega^2
        eq = wc / (arb(omega) * arb(omega))
        gains = oscillator_gains(zeta, omega)
        x0 = _ball(initial_eta[f"eta{i}"]) - eq
        p0, r0, a0 = free_response_bound(zeta, omega, x0, _ball(initial_eta[f"eta{i}_dot"]))
        pos = p0 + gains["position"] * wr
        rate = r0 + gains["rate"] * wr
        acc = a0 + gains["acceleration"] * wr
        pm = interval(-1.0, 1.0)
        term = (f"mode {i}: free response from the trim + L1 gains "
                f"(position {float(gains['position'].mid()):.4g}) x |N{i} + psi{i}' Q_dot|")
        put(f"eta{i}", eq + pm * pos, term)
        put(f"eta{i}_dot", pm * rate, term)
        put(f"eta{i}_ddot", pm * acc, term)
        extra[f"forcing{i}"] = {"box": [lower_float(w), upper_float(w)],
                                "l1_position": upper_float(gains["position"]),
                                "l1_rate": upper_float(gains["rate"]),
                                "l1_acceleration": upper_float(gains["acceleration"])}
    return out, extra


def close(envelope: Envelope, *, surface_limit_deg: float = 30.0, limit_factor: float = 4.0,
          max_iterations: int = 8, tolerance: float = 0.01, max_boxes: int = 20000,
          progress: bool = False, limits: Mapping[str, Sequence[float]] | None = None,
          quantities: Sequence[str] | None = None,
          bounding: str = "interval", surface_bound: str = "quotient",
          initial_eta: Mapping[str, Any] | None = None,
          initial_e_h: float | None = None, ratio_max_boxes: int = 20000,
          imply_gamma_ref_dot: bool = False, growth_bound: bool = False) -> Certificate:
    """Iterate the vehicle's envelope to an invariant one, or find what breaks it.

    Every iteration certifies the current envelope (the branch-and-bound of
    :func:`~ahv_analysis.certify.certify`), computes :func:`implied_boxes`, and widens
    the boxes that are not yet strictly inside (:func:`fixed_point`).

    ``quantities`` restricts the closure to some implied boxes (default: all); the
    others are then stated, and listed so in ``closure["stated"]``.
    ``surface_bound`` is :func:`implied_boxes`'s (recorded in the closure);
    ``initial_eta`` (numbers or ``[lo, hi]`` pairs) and ``initial_e_h`` replace the
    trim's elastic state and ``|e_h0|`` at the envelope's first time (a later time
    slice starts where the flight is, see :mod:`ahv_analysis.certify.tube`);
    ``ratio_max_boxes`` is the budget of the ratio's branch-and-bound;
    ``imply_gamma_ref_dot`` implies the governor's rate too (:func:`implied_boxes`,
    recorded as ``closure.gamma_ref_dot_implied``), ``growth_bound`` the error's
    growth over a finite time interval (recorded as ``closure.growth_bound``).

    Returns
    -------
    Certificate
        The certificate of the last envelope, with ``closure``: ``closed``,
        ``invariant_envelope`` (file units, when closed), ``broken_by``, ``limits``,
        ``stated`` (quantities not implied), ``conditional`` (implied boxes that rest
        on a stated condition), ``iterations`` (each iteration's full certificate
        and implied boxes, which ``--recheck`` replays), ``surface_bound`` and
        ``surface_ratio`` (the last iteration's :func:`implied_boxes` ``extra``
        entry: ``sup |f/g|`` beside the quotient, per surface).
    """
    from ahv_analysis.certify.certificate import Certificate
    from ahv_analysis.certify.compute import certify
    from ahv_analysis.certify.hypothesis import Envelope

    if surface_bound not in SURFACE_BOUNDS:
        raise ValueError(f"surface_bound = {surface_bound!r} must be one of "
                         f"{', '.join(SURFACE_BOUNDS)}")
    limits = dict(limits or default_limits(envelope, surface_limit_deg=surface_limit_deg,
                                           limit_factor=limit_factor))
    eta0 = (initial_elastic_state(envelope) if initial_eta is None
            else {k: (list(map(float, initial_eta[k])) if isinstance(initial_eta[k],
                                                                     (list, tuple))
                      else float(initial_eta[k]))
                  for k in ("eta1", "eta1_dot", "eta2", "eta2_dot")})
    certs = []

    def implied(env_boxes):
        env_boxes.update(representable(env_boxes))
        env = envelope.replace(boxes={k: tuple(v) for k, v in env_boxes.items()})
        try:
            cert = certify(env, tolerance=tolerance, max_boxes=max_boxes, progress=progress,
                           bounding=bounding)
        except ValueError as exc:
            err = ValueError(str(exc))
            err.quantity = _vanishing(str(exc))
            raise err from None
        certs.append(cert)
        from ahv_analysis.symbolic.expressions import derive_expressions

        boxes, extra = implied_boxes(env, cert, derive_expressions(env.to_scenario()), eta0,
                                     surface_bound=surface_bound, initial_e_h=initial_e_h,
                                     ratio_max_boxes=ratio_max_boxes,
                                     imply_gamma_ref_dot=imply_gamma_ref_dot,
                                     growth_bound=growth_bound)
        return _only(boxes, quantities), extra

    fp = fixed_point(dict(envelope.boxes), implied, limits, max_iterations=max_iterations)
    last = certs[-1] if certs else certify(envelope, tolerance=tolerance,
                                           max_boxes=max_boxes, bounding=bounding)
    iterations = []
    for i, it in enumerate(fp.iterations):
        entry = {"implied": it["implied"], "extra": it["extra"]}
        if i < len(certs):
            entry["certificate"] = certs[i].to_dict()
        if "error" in it:
            entry["error"] = it["error"]
        iterations.append(entry)
    final_env = Envelope.from_dict(last.envelope, origin="closure")
    closure = {
        "closed": fp.closed,
        "invariant_envelope": final_env.to_dict() if fp.closed else None,
        "broken_by": fp.broken_by,
        "limits": {k: list(v) for k, v in limits.items()},
        "surface_limit_deg": float(surface_limit_deg),
        "limit_factor": float(limit_factor),
        "max_iterations": int(max_iterations),
        "initial_eta": eta0,
        # a caller's initial elastic state (a tube slice's, from the slice before) is
        # part of the hypothesis; without one it is the trim's, which a re-check redoes
        "initial_eta_given": initial_eta is not None,
        "quantities": None if quantities is None else list(quantities),
        "stated": list(STATED) + ["coefficients", "initial errors"] + (
            [] if quantities is None else sorted(set(envelope.boxes) - set(STATED)
                                                 - set(quantities)))
        + (["initial elastic state"] if initial_eta is not None else []),
        "conditional": sorted({b["conditional"] for it in fp.iterations
                               for b in it["implied"].values() if b.get("conditional")}),
        "iterations": iterations,
        "surface_bound": surface_bound,
        "initial_e_h": None if initial_e_h is None else float(initial_e_h),
        "ratio_max_boxes": int(ratio_max_boxes),
        "gamma_ref_dot_implied": bool(imply_gamma_ref_dot),
        "growth_bound": bool(growth_bound),
        "surface_ratio": _last_ratio(fp.iterations, certs, envelope, surface_bound,
                                     ratio_max_boxes),
    }
    data = last.to_dict()
    data["closure"] = closure
    return Certificate.from_dict(_jsonable(data))


def _last_ratio(iterations, certs, envelope, surface_bound, max_boxes):
    """``surface_ratio`` of the closure: the last iteration's (computed once if needed)."""
    from ahv_analysis.certify.hypothesis import Envelope
    from ahv_analysis.certify.ratio import surface_ratios
    from ahv_analysis.symbolic.expressions import derive_expressions

    if surface_bound == "ratio":
        return next((it["extra"]["surface_ratio"] for it in reversed(iterations)
                     if it.get("extra") and "surface_ratio" in it["extra"]), None)
    if not certs:
        return None
    cert = certs[-1]
    env = Envelope.from_dict(cert.envelope, origin="closure")
    try:
        return surface_ratios(env, cert, derive_expressions(env.to_scenario()),
                              max_boxes=max_boxes)
    except ValueError:
        return None


def initial_elastic_state(envelope: Envelope) -> dict[str, float]:
    """``eta_i``, ``eta_i_dot`` at ``t = 0``: the nominal trim the simulation starts from."""
    from ahv_analysis.analysis.trim import find_trim
    from ahv_analysis.model.dynamics import STATES
    from ahv_analysis.model.parameters import load_parameters
    from ahv_analysis.model.plant import plant_params

    s = envelope.to_scenario()
    choking = s.choking_model
    trim = find_trim(s.V0, s.h0, math.radians(s.gamma0_deg), alpha=math.radians(s.alpha0_deg),
                     params=plant_params(load_parameters(s.params), choking=choking))
    x = dict(zip(STATES, map(float, trim.states)))
    return {k: x[k] for k in ("eta1", "eta1_dot", "eta2", "eta2_dot")}


def recheck_closure(cert: Certificate, envelope: Envelope, expr: BoundExpressions,
                    recheck: Callable[[Certificate], Any]) -> tuple[str | None, str]:
    """Replay a certificate's closure: ``(first differing field or None, detail)``.

    Each iteration's certificate is re-checked in full (``recheck``, the caller's
    :func:`~ahv_analysis.certify.recheck.recheck_certificate`); its implied boxes are
    recomputed from it and compared; each next envelope must be the widening the
    rule gives; the verdict (``closed``, ``broken_by``) is recomputed, and so is the
    ``surface_ratio`` report (its branch-and-bound is deterministic).
    """
    from ahv_analysis.certify.certificate import Certificate, _first_difference
    from ahv_analysis.certify.hypothesis import Envelope

    closure = cert.closure
    limits = {k: tuple(v) for k, v in closure["limits"].items()}
    eta0 = closure["initial_eta"]
    saved_iterations = closure["iterations"]
    replay: list = []
    subs: list = []

    def implied(env_boxes):
        env_boxes.update(representable(env_boxes))
        i = len(replay)
        if i >= len(saved_iterations) or "certificate" not in saved_iterations[i]:
            err = ValueError(saved_iterations[i].get("error", "no certificate saved")
                             if i < len(saved_iterations) else "iteration missing")
            err.quantity = _vanishing(str(err))
            raise err
        sub = Certificate.from_dict(saved_iterations[i]["certificate"])
        sub_env = Envelope.from_dict(sub.envelope, origin="closure iteration")
        expected = envelope.replace(boxes={k: tuple(v) for k, v in env_boxes.items()})
        diff = _first_difference(sub.envelope, expected.to_dict(), f"iterations[{i}].envelope")
        result = recheck(sub)
        replay.append((diff, result))
        subs.append(sub)
        boxes, extra = implied_boxes(sub_env, sub, expr, eta0,
                                     surface_bound=closure.get("surface_bound", "quotient"),
                                     initial_e_h=closure.get("initial_e_h"),
                                     ratio_max_boxes=int(closure.get("ratio_max_boxes", 20000)),
                                     imply_gamma_ref_dot=bool(closure.get(
                                         "gamma_ref_dot_implied", False)),
                                     growth_bound=bool(closure.get("growth_bound", False)))
        return _only(boxes, closure.get("quantities")), extra

    start = Envelope.from_dict(saved_iterations[0]["certificate"]["envelope"],
                               origin="closure") if saved_iterations and \
        "certificate" in saved_iterations[0] else envelope
    fp = fixed_point(dict(start.boxes), implied, limits,
                     max_iterations=int(closure["max_iterations"]))
    for i, (diff, result) in enumerate(replay):
        if diff:
            return f"closure.{diff}", f"iteration {i}: envelope is not the widening rule's"
        if not result.ok:
            return (f"closure.iterations[{i}].certificate.{result.first_difference}",
                    f"iteration {i}: its certificate does not re-check")
    for i, it in enumerate(fp.iterations):
        for key in ("implied", "extra"):
            diff = _first_difference(saved_iterations[i].get(key), _jsonable(it[key]),
                                     f"closure.iterations[{i}].{key}")
            if diff:
                return diff, f"iteration {i}: {key} differs from the replay"
    for key, value in (("closed", fp.closed), ("broken_by", fp.broken_by)):
        diff = _first_difference(closure.get(key), _jsonable(value), f"closure.{key}")
        if diff:
            return diff, f"the verdict {key} differs from the replay"
    if "surface_ratio" in closure:
        ratio = _last_ratio(fp.iterations, subs, envelope,
                            closure.get("surface_bound", "quotient"),
                            int(closure.get("ratio_max_boxes", 20000)))
        diff = _first_difference(closure["surface_ratio"], _jsonable(ratio),
                                 "closure.surface_ratio")
        if diff:
            return diff, "the ratio sup |f/g| (43) differs from the replay"
    return None, (f"{len(fp.iterations)} iterations replayed: "
                  + ("closed" if fp.closed else f"broken by {fp.broken_by['quantity']}"))


def _only(boxes, quantities):
    if quantities is None:
        return boxes
    unknown = sorted(set(quantities) - set(boxes))
    if unknown:
        raise TypeError(f"quantities: {', '.join(unknown)} are not implied boxes (they are "
                        f"{', '.join(boxes)})")
    return {k: v for k, v in boxes.items() if k in quantities}


def _vanishing(message):
    for loop in ("gamma", "alpha", "Q"):
        if f"|g_{loop}|" in message:
            return f"g_{loop}"
    return "certificate"


def _jsonable(value):
    from ahv_analysis.certify.certificate import _jsonable as j
    return j(value)
