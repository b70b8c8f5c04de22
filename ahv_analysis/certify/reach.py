"""A relational reach set of the closed loop's first seconds: zonotopes with coefficients.

The closure's boxes lose the correlation that makes the pitch loop work: (49)/(54)
bound ``|v_Q_dot|`` by a sum of absolute values, while in flight the terms nearly
cancel.  Here the set of states is a **zonotope** ``{c + G e : e in [-1, 1]^m}`` whose
first generators are the uncertain coefficients themselves (``p = p_c + diag(r) e_p``,
constant in time), so every state keeps its dependence on every coefficient, and on
the other states, along the flight.

The state is the plant's nine (:data:`ahv_analysis.model.dynamics.STATES`) and the
altitude command filter's two; the laws close the loop symbolically:
``gamma_ref`` is the governor (15) (:func:`~ahv_analysis.controllers.laws.fpa_reference`),
``delta_c``, ``delta_e`` and ``v_Q`` the laws (41), (48), (56)
(:func:`~ahv_analysis.controllers.laws.altitude_law`), the rates are
:func:`~ahv_analysis.model.dynamics.plant_equations` and
:func:`~ahv_analysis.controllers.laws.command_filter_rates` -- the one formulation,
evaluated on sympy symbols (:data:`ahv_analysis.ops.SYMBOLIC`), nothing written again.
The surfaces are the laws' commands (no actuator lag, as in the paper's analysis and
the certificate).  The FER ``Phi`` and the thrust disturbance are inputs held in
their envelope boxes (stated, not implied).

One step ``[t, t + h]`` (a first-order validated integrator in the style of CORA's
linearisation approach, written out here):

1. an a-priori box ``B`` of the states over the step, by Picard iteration in ``arb``
   balls: ``B' = hull(Z) + [0, h] F(B)`` until ``B'`` lies inside ``B``;
2. ``x(t + h) = x(t) + h f(x(t), p, T) + h^2/2 W``, ``W = J_x(B) F(B)`` (mean value
   over the step, ``T = [t, t + h]``: the difference ``f(x(t + s)) - f(x(t))`` is
   ``s J(xi) phi`` with ``phi`` in ``F(B)``; ``W``'s midpoint is added to the centre and
   only its radius kept as a remainder), and over the zonotope ``f(z, T) in f(c, T) + J_m (z - c) +
   (J(Z) - J_m)(z - c)`` with ``J_m`` the midpoint of the ball Jacobian over the
   zonotope's box;
3. so ``c' = c + h mid f(c, T)``, ``G' = G + h J_m G``, and every other term -- the
   radius of ``f(c, T)``, ``h |J(Z) - J_m| |G| 1``, the radius of ``h^2/2 W`` and a bound
   on the floating-point error of the products -- is an interval vector, added as
   new axis-aligned generators; beyond ``max_generators`` the smallest non-coefficient
   generators are boxed (Girard's reduction), the coefficient generators never.

Outputs (``delta_e``, ``v_Q_dot``, ...) over the step are bounded the same way (mean
value form on ``Z + [0, h] F(B)``, intersected with the direct ball evaluation on
``B``).  Every bound is sound for every coefficient in the box and every input in its
box, from the stated initial set.  ``docs/certificate-tube.md`` states the method,
the soundness argument and the measured bounds.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Mapping, Sequence

import numpy as np
import sympy as sp
from flint import arb

from ahv_analysis.certify.interval import interval
from ahv_analysis.certify.zonotope import (_EPS, LinearReach, ReachSystem, Zonotope, _mid_rad,
                                           reach, reach_linear)

__all__ = ["Zonotope", "LinearReach", "reach_linear", "PitchReach", "pitch_system",
           "pitch_reach", "pitch_reach_split", "pitch_simulator", "ReachSystem", "reach"]

# --- the vehicle's closed loop -----------------------------------------------------------
FILTER_STATES = ("h_ref", "h_ref_dot")


def pitch_system(envelope, *, horizon: float, inputs: Mapping[str, Sequence[float]] | None
                 = None, coordinates: str = "errors") -> tuple[ReachSystem, dict]:
    """The closed loop of :mod:`this module <ahv_analysis.certify.reach>` for ``envelope``.

    Returns ``(system, info)``: the :class:`ReachSystem` (states: the plant's and the
    altitude filter's; parameters: the coefficients the envelope perturbs; inputs:
    ``Phi`` and ``thrust_dist`` in their envelope boxes unless ``inputs`` gives them)
    and ``info`` with the nominal coefficient values, their half-widths and the laws'
    outputs.  With ``coordinates="errors"`` (the default) ``alpha`` and ``Q`` are
    replaced by the laws' normalized errors ``e_alpha_nor``, ``e_Q_nor`` (a change of
    coordinates by the chain rule: the high-gain cascade (48), (56) is then a
    contraction of each error, where in ``(alpha, Q)`` it multiplies ``dalpha`` by
    ``d delta_e / d alpha`` of order 1e5); ``"plant"`` keeps the plant's states.  The
    outputs: ``delta_e``, ``delta_c``, ``v_Q``, ``v_Q_dot`` (``v_Q`` differentiated along
    the closed loop), ``e_Q_nor``, ``e_alpha_nor``, ``e_gamma_nor``, ``Q_dot``,
    ``eta1_ddot``, ``eta2_ddot``.
    """
    from ahv_analysis.controllers.laws import (altitude_law, command_filter_rates,
                                               fpa_reference)
    from ahv_analysis.controllers.scenario import controller_params
    from ahv_analysis.model.dynamics import STATES, flight_condition, plant_equations
    from ahv_analysis.model.parameters import PERTURBABLE_GROUPS, load_parameters
    from ahv_analysis.model.propulsion import CONSTANT, fer_saturation
    from ahv_analysis.ops import SYMBOLIC

    s = envelope.to_scenario()
    if s.limit_surfaces:
        raise ValueError("scenario.limit_surfaces = True: the reach set follows the laws "
                         "(41), (56) unlimited, as the certificate does")
    nominal_set = load_parameters(s.params)
    c = nominal_set.to_params()
    t = sp.Symbol("t", real=True)
    x = [sp.Symbol(n, real=True) for n in STATES]
    fs = [sp.Symbol(n, real=True) for n in FILTER_STATES]
    params, nominal, halfwidth = [], {}, {}
    for key, coef in nominal_set.coefficients.items():
        frac = float(envelope.uncertainty.get(coef.group, 0.0))
        if coef.group in PERTURBABLE_GROUPS and frac > 0.0 and coef.value != 0.0:
            sym = sp.Symbol(key, real=True)
            c[key] = sym
            params.append(sym)
            nominal[key] = float(coef.value)
            halfwidth[key] = abs(float(coef.value)) * frac
    phi, dist = sp.Symbol("Phi", real=True), sp.Symbol("thrust_dist", real=True)
    phi_choke = sp.Symbol("Phi_choke", positive=True)
    cond = flight_condition(t, x, dict(c, choke_const=phi_choke), SYMBOLIC, choking=CONSTANT)
    ctl = controller_params(s, nominal_set)
    p_alt = ctl["altitude"]
    gamma_ref = fpa_reference(x[1], fs[0], fs[1], x[0], s.k_h, SYMBOLIC)
    alt = altitude_law(t, x[2], gamma_ref, x[3], x[4], p_alt, SYMBOLIC)
    u = (phi, alt["delta_c"], alt["delta_e"], dist)
    xdot, signals = plant_equations(t, x, u, c, SYMBOLIC, condition=cond)
    sat = {fer_saturation(phi, c["Phi_cool"], phi_choke, SYMBOLIC): phi}
    xdot = [sp.sympify(e).xreplace(sat) for e in xdot]
    fdot = command_filter_rates(fs[0], fs[1], s.h_cmd, s.filter_zeta, s.filter_omega_n)
    rates = xdot + [sp.sympify(e) for e in fdot]
    states = x + fs
    v_q = sp.sympify(alt["v_Q"])
    v_q_dot = sp.diff(v_q, t) + sum(sp.diff(v_q, v) * r for v, r in zip(states, rates))
    outputs = {"delta_e": alt["delta_e"], "delta_c": alt["delta_c"], "v_Q": v_q,
               "v_Q_dot": v_q_dot, "e_Q_nor": alt["e_Q_nor"],
               "e_alpha_nor": alt["e_alpha_nor"], "e_gamma_nor": alt["e_gamma_nor"],
               "alpha": x[3], "Q": x[4],
               "Q_dot": xdot[4], "eta1_ddot": xdot[6], "eta2_ddot": xdot[8]}
    outputs = {k: sp.sympify(v).xreplace(sat) for k, v in outputs.items()}
    if coordinates == "errors":
        # (alpha, Q) -> (e_alpha_nor, e_Q_nor): the laws' own error coordinates (34)-(38)
        # as states; the rates by the chain rule along the plant (d phi/dx f + d phi/dt),
        # then alpha, Q replaced by the inverse map alpha = v_alpha + beta_alpha e_alpha,
        # Q = v_Q + beta_Q e_Q
        ea, eq = sp.Symbol("e_alpha_nor", real=True), sp.Symbol("e_Q_nor", real=True)
        alpha_of = sp.sympify(alt["v_alpha"]) + sp.sympify(alt["beta_alpha"]) * ea
        q_of = sp.sympify(v_q).subs(x[3], alpha_of) + sp.sympify(alt["beta_Q"]) * eq
        inverse = {x[3]: alpha_of}
        new_rates = []
        for phi_k in (alt["e_alpha_nor"], alt["e_Q_nor"]):
            phi_k = sp.sympify(phi_k)
            new_rates.append(sp.diff(phi_k, t) + sum(sp.diff(phi_k, v) * r
                                                     for v, r in zip(states, rates)))

        def change(e):
            return sp.sympify(e).xreplace(sat).subs(x[4], q_of).subs(inverse)

        rates = [change(r) for r in rates]
        rates[3], rates[4] = change(new_rates[0]), change(new_rates[1])
        states = x[:3] + [ea, eq] + x[5:] + fs
        outputs = {k: change(v) for k, v in outputs.items()}
    elif coordinates != "plant":
        raise ValueError(f"coordinates = {coordinates!r} must be 'errors' or 'plant'")
    boxes = {"Phi": envelope.box("Phi"), "thrust_dist": envelope.box("thrust_dist")}
    boxes.update({k: tuple(map(float, v)) for k, v in (inputs or {}).items()})
    unknown = sorted(set(boxes) - {"Phi", "thrust_dist"})
    if unknown:
        raise ValueError(f"inputs: {', '.join(unknown)} are not inputs of the reach set "
                         "(Phi, thrust_dist)")
    system = ReachSystem(rates=rates, states=states, parameters=params,
                         inputs={phi: boxes["Phi"], dist: boxes["thrust_dist"]},
                         outputs=outputs)
    return system, {"nominal": nominal, "halfwidth": halfwidth, "inputs": boxes,
                    "horizon": float(horizon)}


def pitch_simulator(envelope, *, horizon: float,
                    inputs: Mapping[str, Sequence[float]] | None = None):
    """Fly the reach set's own equations for one coefficient draw: the independent check.

    The system of :func:`pitch_system` (the same sympy formulation) compiled to floats
    and integrated by SciPy's LSODA (``rtol = 1e-10``, ``atol = 1e-12``) from
    :func:`consistent_start`, with constant inputs.  A reach set must contain what this
    flies for every draw in its box (``tests/test_certify_reach.py``).

    Parameters
    ----------
    envelope : Envelope
    horizon : float
        [s].
    inputs : mapping, optional
        As :func:`pitch_system`'s.

    Returns
    -------
    tuple
        ``(info, fly)``: ``info`` as :func:`pitch_system` returns it, and
        ``fly(coefficients, input_values, times, output="delta_e")``, which gives the
        output at ``times`` [native units] for ``coefficients`` (by name; the nominal
        for any not given) and ``input_values`` (one float per input, in the order of
        ``system.input_syms``).
    """
    from scipy.integrate import solve_ivp

    system, info = pitch_system(envelope, horizon=horizon, inputs=inputs)
    names = [x.name for x in system.states]
    start = consistent_start(envelope)
    args = list(system.states) + list(system.parameters) + system.input_syms + [system.t]
    rates = sp.lambdify(args, list(system.rates), "math")
    compiled: dict[str, object] = {}

    def fly(coefficients: Mapping[str, float], input_values: Sequence[float],
            times: Sequence[float], output: str = "delta_e") -> np.ndarray:
        p = [float(coefficients.get(q.name, info["nominal"][q.name]))
             for q in system.parameters]
        u = [float(v) for v in input_values]
        if output not in compiled:
            compiled[output] = sp.lambdify(args, system.outputs[output], "math")
        fn = compiled[output]
        sol = solve_ivp(lambda t, y: rates(*y, *p, *u, t), (0.0, float(horizon)),
                        [start[n] for n in names], method="LSODA", rtol=1e-10,
                        atol=1e-12, dense_output=True)
        if not sol.success:
            raise ArithmeticError(f"LSODA failed: {sol.message}")
        return np.array([fn(*sol.sol(t), *p, *u, t) for t in times])
    return info, fly


def consistent_start(envelope) -> dict[str, float]:
    """The nominal plant's consistent start (``docs/certificate-tube.md``): state by name.

    The nominal trim at ``(V0, h0, gamma0)`` holding ``alpha0``, with ``gamma(0)`` and
    ``alpha(0)`` moved so that the laws (41), (56) command the trim's deflections at
    ``t = 0`` (the rule of :mod:`ahv_analysis.controllers.start`, solved here on the
    laws alone: no actuator), and the altitude filter at ``h_ref(0) = h0 - e_h0``, at
    rest.
    """
    import scipy.optimize

    from ahv_analysis.analysis.trim import find_trim
    from ahv_analysis.controllers.laws import altitude_law, fpa_reference
    from ahv_analysis.controllers.scenario import controller_params, initial_references
    from ahv_analysis.model.dynamics import STATES
    from ahv_analysis.model.parameters import load_parameters
    from ahv_analysis.model.plant import plant_params

    s = envelope.to_scenario()
    nominal_set = load_parameters(s.params)
    trim = find_trim(s.V0, s.h0, math.radians(s.gamma0_deg), alpha=math.radians(s.alpha0_deg),
                     params=plant_params(nominal_set, choking=s.choking_model))
    x = dict(zip(STATES, map(float, trim.states)))
    dc, de = float(trim.inputs[1]), float(trim.inputs[2])
    p_alt = controller_params(s, nominal_set)["altitude"]
    _, h_ref0 = initial_references(s)
    g_ref = fpa_reference(x["h"], h_ref0, 0.0, x["V"], s.k_h)

    def law(gamma, alpha):
        return altitude_law(0.0, gamma, g_ref, alpha, x["Q"], p_alt)

    b_g = law(g_ref, x["alpha"])["beta_gamma"]
    x["gamma"] = scipy.optimize.brentq(lambda g: law(g, x["alpha"])["delta_c"] - dc,
                                       g_ref - 0.999 * b_g, g_ref + 0.999 * b_g, xtol=1e-15)
    # alpha within the branch |e_alpha_nor|, |e_Q_nor| < 1 of the tangent errors
    first = law(x["gamma"], x["alpha"])
    v_a, b_a = first["v_alpha"], first["beta_alpha"]
    grid = np.linspace(v_a - 0.999 * b_a, v_a + 0.999 * b_a, 4001)

    def miss(a):
        out = law(x["gamma"], a)
        return out["delta_e"] - de if abs(out["e_Q_nor"]) < 1 else math.nan

    vals = np.array([miss(a) for a in grid])
    ok = np.nonzero(np.isfinite(vals[:-1]) & np.isfinite(vals[1:])
                    & (np.sign(vals[:-1]) != np.sign(vals[1:])))[0]
    if not len(ok):
        raise ValueError("consistent start: no alpha(0) within the error bounds makes the "
                         "law (56) command the trim's elevator")
    i = ok[np.argmin(np.abs(grid[ok] - x["alpha"]))]
    x["alpha"] = scipy.optimize.brentq(miss, grid[i], grid[i + 1], xtol=1e-15)
    final = law(x["gamma"], x["alpha"])
    x["e_alpha_nor"], x["e_Q_nor"] = float(final["e_alpha_nor"]), float(final["e_Q_nor"])
    x["h_ref"], x["h_ref_dot"] = h_ref0, 0.0
    return x


@dataclasses.dataclass(frozen=True)
class PitchReach:
    """Outcome of :func:`pitch_reach` (``to_dict`` is JSON-ready).

    Attributes
    ----------
    horizon : float
        Seconds from the start.
    reached : float
        Seconds the reach set was continued (``< horizon`` when a step failed).
    bounds : dict
        Output name -> ``[lo, hi]`` over ``[0, reached]``.
    delta_e_max_deg : float
        ``sup |delta_e|`` over ``[0, reached]`` [deg].
    within_limit : bool
        ``delta_e_max_deg <= limit_deg`` over the whole horizon.
    first_over : float or None
        Start of the first step whose ``|delta_e|`` bound passes the limit.
    series : dict
        ``t`` and per output ``lo``, ``hi`` every ``record_every`` steps.
    settings : dict
        Steps, step size, generators, the inputs' boxes, the initial set.
    error : str or None
        Why the reach set stopped early.
    wall_time_s : float
    windows : list of dict
        Per 0.1 s of ``[0, reached]`` (the last window possibly shorter): ``t0``, ``t1``,
        ``delta_e_deg`` (``[lo, hi]``, degrees) and ``v_Q_dot`` (``[lo, hi]``, rad/s^2),
        the certified bounds over the window.
    """

    horizon: float
    reached: float
    bounds: dict
    delta_e_max_deg: float
    within_limit: bool
    first_over: float | None
    series: dict
    settings: dict
    error: str | None
    wall_time_s: float
    windows: list = dataclasses.field(default_factory=list)

    def to_dict(self):
        return dataclasses.asdict(self)


def pitch_reach(envelope, *, horizon: float = 1.0, steps: int | None = None,
                max_generators: int | None = None, limit_deg: float = 30.0,
                initial_radius: Mapping[str, float] | None = None,
                inputs: Mapping[str, Sequence[float]] | None = None,
                record_every: int = 10, coordinates: str = "errors",
                method: str = "flow",
                coefficient_box: Mapping[str, Sequence[float]] | None = None,
                products: int = 0,
                fine: Sequence[float] | None = None) -> PitchReach:
    """The relational reach set of the closed loop from the consistent start.

    Parameters
    ----------
    envelope : Envelope
        Its scenario (gains, start, filter), uncertainty (the coefficient generators)
        and the boxes of ``Phi`` and ``thrust_dist`` (inputs).
    horizon : float, optional
        Seconds (> 0).
    steps : int, optional
        Steps of the validated integrator (>= 1); by default one per millisecond for
        ``method="flow"``, 2000 for ``"euler"``.
    max_generators : int, optional
        Generators kept (the coefficients' always); 80 for ``"flow"``, 60 for
        ``"euler"`` by default.
    limit_deg : float, optional
        The elevator's limit the bound is compared with.
    initial_radius : mapping, optional
        Half-widths of an initial box about the start, by state name (the start of a
        drawn plant is its own trim; zero by default: the nominal consistent start).
    inputs : mapping, optional
        Boxes of ``Phi``, ``thrust_dist`` replacing the envelope's.
    record_every : int, optional
    coordinates : {"errors", "plant"}, optional
        :func:`pitch_system`'s.
    method : {"flow", "param", "euler"}, optional
        ``"flow"`` (the default): the exact flow of the local linearisation in the
        modal coordinates of the start's Jacobian
        (:func:`ahv_analysis.certify.reach_flow.flow_reach`, ``docs/certificate-reach.md``);
        ``"param"``: the same with the coefficients' share of the Jacobian kept out of
        the remainder (the products of their factors as generators of their own);
        ``"euler"``: the first-order step of :func:`reach` (the earlier method, kept
        for comparison).
    coefficient_box : mapping, optional
        Coefficient name -> ``(lo, hi)``, a piece of its envelope box to use instead
        of the whole (:func:`pitch_reach_split` covers the box by such pieces).
    products : int, optional
        ``method="param"`` only: how many products ``e_i f_k`` of a coefficient's
        factor with a free generator's factor are kept per step as generator columns
        (0, the default, boxes them as before; ``docs/certificate-reach.md``).
    fine : (seconds, steps), optional
        ``method="flow"`` or ``"param"``: the first ``seconds`` in ``steps`` steps of
        their own, the rest of the horizon in ``steps`` (the parameter above).

    Raises
    ------
    ValueError
        For a non-positive ``horizon``, ``steps`` or ``max_generators``, an unknown
        state in ``initial_radius`` or an unknown ``method``.
    """
    if method not in ("flow", "euler", "param"):
        raise ValueError(f"method = {method!r} must be 'flow', 'param' or 'euler'")
    if isinstance(products, bool) or not isinstance(products, int) or products < 0:
        raise ValueError(f"products = {products!r} must be a non-negative integer")
    if products and method != "param":
        raise ValueError(f"products = {products} needs method = 'param' (not {method!r})")
    if fine is not None:
        if method == "euler":
            raise ValueError("fine needs method = 'flow' or 'param' (not 'euler')")
        fine_s, fine_n = fine
        if not (isinstance(horizon, (int, float)) and isinstance(fine_s, (int, float))
                and 0 < fine_s < horizon) or isinstance(fine_n, bool) or not isinstance(
                    fine_n, int) or fine_n < 1:
            raise ValueError(f"fine = {tuple(fine)!r} must be (seconds in (0, horizon), "
                             "a positive number of steps)")
    if steps is None:
        steps = max(1, round(horizon * 1000)) if method != "euler" and isinstance(
            horizon, (int, float)) and math.isfinite(horizon) and horizon > 0 else 2000
    if max_generators is None:
        max_generators = 60 if method == "euler" else 80
    if not (isinstance(horizon, (int, float)) and math.isfinite(horizon) and horizon > 0):
        raise ValueError(f"horizon = {horizon!r} must be a positive number of seconds")
    for name, value in (("steps", steps), ("max_generators", max_generators),
                        ("record_every", record_every)):
        if isinstance(value, bool) or not isinstance(value, int) or value < 1:
            raise ValueError(f"{name} = {value!r} must be a positive integer")
    start_time = time.perf_counter()
    system, info = pitch_system(envelope, horizon=horizon, inputs=inputs,
                                coordinates=coordinates)
    for key, box in (coefficient_box or {}).items():
        if key not in info["nominal"]:
            raise ValueError(f"coefficient_box: {key!r} is not an uncertain coefficient "
                             f"({', '.join(info['nominal'])})")
        lo_c, hi_c = map(float, box)
        whole = (info["nominal"][key] - info["halfwidth"][key] * (1 + 4 * _EPS),
                 info["nominal"][key] + info["halfwidth"][key] * (1 + 4 * _EPS))
        if not (whole[0] <= lo_c < hi_c <= whole[1]):
            raise ValueError(f"coefficient_box[{key!r}] = {(lo_c, hi_c)} must be an "
                             f"interval inside the envelope's {whole}")
        mid = 0.5 * (lo_c + hi_c)
        info["nominal"][key] = mid
        info["halfwidth"][key] = max(hi_c - mid, mid - lo_c)
    x0 = consistent_start(envelope)
    names = [s.name for s in system.states]
    radius = dict(initial_radius or {})
    unknown = sorted(set(radius) - set(names))
    if unknown:
        raise ValueError(f"initial_radius: {', '.join(unknown)} are not states "
                         f"({', '.join(names)})")
    n, npar = len(names), len(system.parameters)
    center = np.array([x0[k] for k in names] + [info["nominal"][p.name]
                                                  for p in system.parameters])
    gens = np.zeros((n + npar, npar))
    for j, p in enumerate(system.parameters):
        # the coefficient's float box contains its rigorous ball (rounded outward)
        gens[n + j, j] = info["halfwidth"][p.name] * (1 + 4 * _EPS)
    z0 = Zonotope(center, gens, keep=npar)
    z0 = z0.add_box(np.array([float(radius.get(k, 0.0)) for k in names] + [0.0] * npar))
    error, reached = None, float(horizon)
    if method in ("flow", "param"):
        schedule = None if fine is None else [(float(fine[0]), int(fine[1])),
                                               (horizon - float(fine[0]), int(steps))]
        res = _flow_run(system, info, names, center, radius, horizon, steps, max_generators,
                        param=method == "param", products=products, schedule=schedule)
        error, reached = res["error"], float(res["reached"])
    else:
        res = _euler_run(system, z0, horizon, steps, max_generators)
        error, reached = res.pop("error"), res.pop("reached")
        if reached == 0.0:
            res = None
    bounds, series = {}, {"t": []}
    delta_max, first_over = math.inf, None
    windows: list[dict] = []
    if res is not None and len(res["times"]):
        outs = res["outputs"]
        for name, arr in outs.items():
            bounds[name] = [float(arr[:, 0].min()), float(arr[:, 1].max())]
        de = outs["delta_e"]
        mags = np.maximum(np.abs(de[:, 0]), np.abs(de[:, 1]))
        delta_max = math.degrees(float(mags.max()))
        over = np.nonzero(np.degrees(mags) > limit_deg)[0]
        first_over = float(res["times"][over[0]]) if len(over) else None
        idx = np.arange(0, len(res["times"]), record_every)
        series["t"] = res["times"][idx].tolist()
        for name, arr in outs.items():
            series[name] = {"lo": arr[idx, 0].tolist(), "hi": arr[idx, 1].tolist()}
        for i, name in enumerate(names):
            bounds[name] = [float(res["states"][:, i, 0].min()),
                            float(res["states"][:, i, 1].max())]
        windows = _windows(res["times"], outs, horizon / steps, reached)
    settings = {"method": method, "steps": int(steps), "step_s": horizon / steps,
                "max_generators": int(max_generators), "limit_deg": float(limit_deg),
                "inputs": {k: list(v) for k, v in info["inputs"].items()},
                "initial": {k: float(x0[k]) for k in names},
                "initial_radius": {k: float(v) for k, v in radius.items()},
                "coefficients": {k: [info["nominal"][k], info["halfwidth"][k]]
                                 for k in info["nominal"]},
                "products": int(products),
                "fine": None if fine is None else [float(fine[0]), int(fine[1])]}
    if fine is not None:
        settings["step_s"] = (horizon - float(fine[0])) / steps
    return PitchReach(horizon=float(horizon), reached=float(reached), bounds=bounds,
                      delta_e_max_deg=delta_max, windows=windows,
                      within_limit=bool(error is None and delta_max <= limit_deg),
                      first_over=first_over, series=series, settings=settings, error=error,
                      wall_time_s=time.perf_counter() - start_time)


def pitch_reach_split(envelope, pieces: Mapping[str, int], **kwargs) -> PitchReach:
    """:func:`pitch_reach` on every piece of the coefficients named in ``pieces``, united.

    Each named coefficient's envelope box is cut into that many equal pieces (their
    float ends shared, so they cover it); every combination is one
    :func:`pitch_reach` (``coefficient_box``), the others whole.  The union holds for
    the whole box: ``reached`` and ``first_over`` are the pieces' smallest, ``bounds``
    and each window's bounds their hull (windows up to the smallest ``reached``),
    ``delta_e_max_deg`` their largest; ``series`` is left empty (the pieces' steps are
    not united); ``settings["pieces"]`` lists each piece's ``coefficient_box``,
    ``reached`` and ``delta_e_max_deg``.  ``docs/certificate-reach.md``.
    """
    import itertools

    start = time.perf_counter()
    for key, count in pieces.items():
        if isinstance(count, bool) or not isinstance(count, int) or count < 1:
            raise ValueError(f"pieces[{key!r}] = {count!r} must be a positive integer")
    _, info = pitch_system(envelope, horizon=kwargs.get("horizon", 1.0),
                           inputs=kwargs.get("inputs"))
    cuts = {}
    for key, count in pieces.items():
        if key not in info["nominal"]:
            raise ValueError(f"pieces: {key!r} is not an uncertain coefficient "
                             f"({', '.join(info['nominal'])})")
        lo = info["nominal"][key] - info["halfwidth"][key] * (1 + 4 * _EPS)
        hi = info["nominal"][key] + info["halfwidth"][key] * (1 + 4 * _EPS)
        ends = [lo + (hi - lo) * k / count for k in range(count)] + [hi]
        cuts[key] = list(zip(ends[:-1], ends[1:]))
    results = []
    for combo in itertools.product(*cuts.values()):
        results.append(pitch_reach(envelope, coefficient_box=dict(zip(cuts, combo)),
                                   **kwargs))
    reached = min(r.reached for r in results)
    bounds = {}
    for r in results:
        for k, (lo_b, hi_b) in r.bounds.items():
            old_b = bounds.get(k, [math.inf, -math.inf])
            bounds[k] = [min(old_b[0], lo_b), max(old_b[1], hi_b)]
    windows = []
    for w in results[0].windows:
        if w["t1"] > reached + 1e-12:
            break
        same = [next((v for v in r.windows if v["t0"] == w["t0"]), None) for r in results]
        if any(v is None or v["t1"] != w["t1"] for v in same):
            break
        windows.append({"t0": w["t0"], "t1": w["t1"],
                        "delta_e_deg": [min(v["delta_e_deg"][0] for v in same),
                                        max(v["delta_e_deg"][1] for v in same)],
                        "v_Q_dot": [min(v["v_Q_dot"][0] for v in same),
                                    max(v["v_Q_dot"][1] for v in same)]})
    overs = [r.first_over for r in results if r.first_over is not None]
    delta_max = max(r.delta_e_max_deg for r in results)
    errors = [r.error for r in results if r.error]
    settings = dict(results[0].settings)
    settings["pieces"] = [{"coefficient_box": {k: list(v) for k, v in zip(cuts, combo)},
                           "reached": r.reached, "delta_e_max_deg": r.delta_e_max_deg}
                          for combo, r in zip(itertools.product(*cuts.values()), results)]
    settings["coefficients"] = {k: [info["nominal"][k], info["halfwidth"][k]]
                                for k in info["nominal"]}
    return PitchReach(horizon=results[0].horizon, reached=reached, bounds=bounds,
                      delta_e_max_deg=delta_max, windows=windows,
                      within_limit=all(r.within_limit for r in results),
                      first_over=min(overs) if overs else None, series={},
                      settings=settings, error=errors[0] if errors else None,
                      wall_time_s=time.perf_counter() - start)


def _euler_run(system, z0, horizon, steps, max_generators):
    """:func:`pitch_reach`'s ``method="euler"``: continue as far as the steps go."""
    try:
        res = reach(system, z0, 0.0, horizon, steps, max_generators=max_generators,
                    record_every=1)
        return dict(res, error=None, reached=float(horizon))
    except ArithmeticError as exc:
        error = str(exc)
    # halve the horizon until it runs
    h = horizon / steps
    k = steps
    while k > 1:
        k //= 2
        try:
            res = reach(system, z0, 0.0, k * h, k, max_generators=max_generators,
                        record_every=1)
            return dict(res, error=error, reached=k * h)
        except ArithmeticError:
            pass
    return {"error": error, "reached": 0.0}


def _flow_run(system, info, names, center, radius, horizon, steps, max_generators,
              param=False, products=0, schedule=None):
    """:func:`pitch_reach`'s ``method="flow"`` or ``"param"``: the frame, the set, the run.

    With ``param`` the products of the coefficients' factors get zero columns of their
    own after the coefficients' (kept, like them), and ``max_generators`` counts the
    free generators beyond both.
    """
    from ahv_analysis.certify.reach_flow import flow_reach, modal_frame, param_setup

    n, npar = len(names), len(system.parameters)
    par = param_setup(system) if param else None
    if par is not None:
        par["products"] = int(products)
    nq = par["nq"] if par else 0
    x0 = center[:n]
    balls = [arb(float(v)) for v in center]
    jm, _ = _mid_rad(system.jac(balls, interval(0.0, 0.0)))
    frame = modal_frame(jm.reshape(n, n + npar)[:, :n], origin=x0)
    r0 = np.array([float(radius.get(k, 0.0)) for k in names])
    cy, gy, ry = frame.to_y(x0, np.diag(r0)[:, r0 > 0], np.zeros(n))
    gens = np.zeros((n + npar, npar + nq + gy.shape[1]))
    for j, p in enumerate(system.parameters):
        gens[n + j, j] = info["halfwidth"][p.name] * (1 + 4 * _EPS)
    gens[:n, npar + nq:] = gy
    z0 = Zonotope(np.concatenate([cy, center[n:]]), gens, keep=npar + nq).add_box(
        np.concatenate([ry, np.zeros(npar)]))
    return flow_reach(system, frame, z0, 0.0, horizon, steps,
                      max_generators=max_generators + nq,
                      partial=True, param=par, schedule=schedule)


def _windows(times, outs, step, reached):
    """The certified bounds of ``delta_e`` and ``v_Q_dot`` per 0.1 s window."""
    out, start = [], 0.0
    while start < reached - 1e-12:
        end = min(round(start + 0.1, 9), reached)
        sel = (times >= start - 1e-12) & (times < end - 1e-12)
        if np.any(sel):
            de, vq = outs["delta_e"][sel], outs["v_Q_dot"][sel]
            out.append({"t0": float(start), "t1": float(end),
                        "delta_e_deg": [math.degrees(float(de[:, 0].min())),
                                        math.degrees(float(de[:, 1].max()))],
                        "v_Q_dot": [float(vq[:, 0].min()), float(vq[:, 1].max())]})
        start = end
    return out
