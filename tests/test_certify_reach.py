"""The reach set by the exact flow of the local linearisation (docs/certificate-reach.md).

Independent checks: the closed loop's own equations integrated by LSODA from the
corners of the initial set (and the thrust disturbance at its corners, held) must lie
inside the certified per-step bounds; and a linear system, whose exact reach set
``exp(A T) x0`` is known, must be held with little overestimate.
"""

import dataclasses
import math

import numpy as np
import pytest
import sympy as sp


def test_flow_reach_of_a_linear_system_holds_the_exact_set():
    import scipy.linalg

    from ahv_analysis.certify.reach import ReachSystem, Zonotope
    from ahv_analysis.certify.reach_flow import flow_reach, modal_frame

    # a stiff, non-normal pair like the pitch loop's fast mode (-100 +/- 600j, coupling
    # 9e4): x' = A x; the exact set at T is exp(A T) x0 (scipy.linalg.expm)
    a = np.array([[-1800.0, 35.0], [-9.26e4, 1600.0]])
    syms = sp.symbols("x0:2")
    rates = [sum(sp.Float(a[i, j]) * syms[j] for j in range(2)) for i in range(2)]
    system = ReachSystem(rates=rates, states=list(syms), parameters=[], inputs={},
                         outputs={"x1": syms[1]})
    frame = modal_frame(a)
    x0 = Zonotope(np.array([1e-3, 0.0]), np.array([[1e-4, 0.0], [0.0, 1e-3]]))
    cy, gy, ry = frame.to_y(x0.center, x0.generators, np.zeros(2))
    z0 = Zonotope(cy, gy).add_box(ry)
    horizon = 0.02
    res = flow_reach(system, frame, z0, 0.0, horizon, 20)
    exact = scipy.linalg.expm(a * horizon)
    centre, radius = exact @ x0.center, np.abs(exact @ x0.generators).sum(axis=1)
    assert np.all(res["lo"] <= centre - radius) and np.all(centre + radius <= res["hi"])
    # the linear flow is exact up to rounding: the hull is the exact one within 1e-6
    # relative (an explicit step would need h |A| << 1, i.e. microseconds, here)
    assert np.allclose(res["hi"] - res["lo"], 2 * radius, rtol=1e-6, atol=1e-15)
    # x1 over each step holds the exact trajectories of the vertices, sampled
    for signs in ((1, 1), (1, -1), (-1, 1), (-1, -1)):
        v = x0.center + x0.generators @ np.array(signs, dtype=float)
        for k, t in enumerate(res["times"]):
            for s in np.linspace(0.0, horizon / 20, 5):
                x1 = (scipy.linalg.expm(a * (t + s)) @ v)[1]
                lo, hi = res["outputs"]["x1"][k]
                assert lo <= x1 <= hi


@pytest.fixture(scope="module")
def nominal_reach():
    from ahv_analysis.certify.hypothesis import default_envelope
    from ahv_analysis.certify.reach import pitch_reach

    env = default_envelope()
    env = dataclasses.replace(env, uncertainty={k: 0.0 for k in env.uncertainty})
    radius = {"V": 1.0}
    res = pitch_reach(env, horizon=0.05, inputs={"Phi": PHI}, initial_radius=radius,
                      record_every=1)
    return env, radius, res


PHI = (0.3179, 0.3179)       # the trim's FER (the consistent start), held


def test_flow_pitch_reach_holds_simulated_corners(nominal_reach):
    from scipy.integrate import solve_ivp

    from ahv_analysis.certify.reach import consistent_start, pitch_system

    env, radius, res = nominal_reach
    assert res.error is None and res.reached == pytest.approx(0.05, abs=0)
    assert res.settings["method"] == "flow" and res.settings["step_s"] == pytest.approx(1e-3)
    system, _ = pitch_system(env, horizon=0.05, inputs={"Phi": PHI})
    names = [s.name for s in system.states]
    x0 = consistent_start(env)
    args = list(system.states) + list(system.parameters) + system.input_syms + [system.t]
    rates = sp.lambdify(args, list(system.rates), "math")
    outs = {k: sp.lambdify(args, system.outputs[k], "math") for k in ("delta_e", "v_Q_dot")}
    t_steps = np.array(res.series["t"])
    h = res.settings["step_s"]
    dist_lo, dist_hi = res.settings["inputs"]["thrust_dist"]
    extremes = {k: [math.inf, -math.inf] for k in outs}
    for dv in (-radius["V"], radius["V"]):
        for dist in (dist_lo, 0.0, dist_hi):
            start = [x0[n] + (dv if n == "V" else 0.0) for n in names]

            def rhs(t, y, dist=dist):
                return rates(*y, PHI[0], dist, t)

            sol = solve_ivp(rhs, (0.0, 0.05), start, method="LSODA", rtol=1e-10,
                            atol=1e-12, dense_output=True)
            assert sol.success
            for t in np.linspace(0.0, 0.05, 401):
                k = min(int(np.searchsorted(t_steps, t, side="right")) - 1, len(t_steps) - 1)
                y = sol.sol(t)
                for name, fn in outs.items():
                    value = fn(*y, PHI[0], dist, t)
                    lo, hi = res.series[name]["lo"][k], res.series[name]["hi"][k]
                    assert lo <= value <= hi, (name, t, value, lo, hi)
                    extremes[name] = [min(extremes[name][0], value),
                                      max(extremes[name][1], value)]
            assert t_steps[-1] + h == pytest.approx(0.05)
    # the simulated extremes lie inside the whole-horizon bounds, and the bounds are
    # not vacuous: |delta_e| within the 30 deg limit (measured 17.7 deg, nominal plant)
    for name, (lo, hi) in extremes.items():
        assert res.bounds[name][0] <= lo and hi <= res.bounds[name][1]
    assert res.within_limit and res.delta_e_max_deg < 30.0
    assert res.windows and res.windows[0]["t0"] == 0.0
    assert res.windows[0]["delta_e_deg"][1] == pytest.approx(res.delta_e_max_deg, rel=1e-12)


def test_pitch_reach_rejects_an_unknown_method():
    from ahv_analysis.certify.hypothesis import default_envelope
    from ahv_analysis.certify.reach import pitch_reach

    with pytest.raises(ValueError, match="method = 'rk4' must be 'flow', 'param' or 'euler'"):
        pitch_reach(default_envelope(), horizon=0.01, method="rk4")
    with pytest.raises(ValueError, match="products = 4 needs method = 'param'"):
        pitch_reach(default_envelope(), horizon=0.01, products=4)
    with pytest.raises(ValueError, match=r"fine = \(0.02, 10\) must be \(seconds in"):
        pitch_reach(default_envelope(), horizon=0.01, method="param", fine=(0.02, 10))


def _scalar_param_reach(param, steps):
    from ahv_analysis.certify.reach import ReachSystem, Zonotope
    from ahv_analysis.certify.reach_flow import flow_reach, modal_frame, param_setup

    # x' = p x, p = a0 + e a1 with e in [-1, 1] constant: x(t) = x0 exp((a0 + e a1) t)
    x, p = sp.symbols("x p", real=True)
    system = ReachSystem(rates=[p * x], states=[x], parameters=[p], inputs={},
                         outputs={"x": x})
    frame = modal_frame(np.array([[-1.0]]), origin=np.array([1.0]))
    par = param_setup(system) if param else None
    nq = par["nq"] if par else 0
    g = np.zeros((2, 1 + nq))
    g[1, 0] = 0.2
    z0 = Zonotope(np.array([0.0, -1.0]), g, keep=1 + nq)
    return flow_reach(system, frame, z0, 0.0, 1.0, steps, param=par,
                      max_generators=20 + nq)


def test_param_step_of_a_scalar_system_holds_the_exact_set():
    res = _scalar_param_reach(True, 100)
    # the exact set at t = 1: [exp(-1.2), exp(-0.8)] (x0 = 1, a0 = -1, a1 = 0.2)
    lo, hi = math.exp(-1.2), math.exp(-0.8)
    assert res["lo"][0] <= lo and hi <= res["hi"][0]
    # within 15 % of the exact width (measured 1.124 on 2026-12-24; the coefficient in
    # the remainder, method "flow", gives 1.152: the product e * e is kept)
    ratio = (res["hi"][0] - res["lo"][0]) / (hi - lo)
    flow = _scalar_param_reach(False, 100)
    assert ratio <= 1.15
    assert ratio < (flow["hi"][0] - flow["lo"][0]) / (hi - lo)
    # every exact trajectory (e sampled) inside each step's bound on x
    for k, t in enumerate(res["times"]):
        lo_k, hi_k = res["outputs"]["x"][k]
        for e in np.linspace(-1.0, 1.0, 9):
            for s in np.linspace(0.0, 0.01, 3):
                assert lo_k <= math.exp((-1.0 + 0.2 * e) * (t + s)) <= hi_k


def test_param_pitch_reach_at_20_percent_holds_simulated_corners():
    from ahv_analysis.certify.hypothesis import default_envelope
    from ahv_analysis.certify.reach import pitch_reach, pitch_simulator

    env = default_envelope()          # lift, drag, moment at +/-20 %
    horizon, steps = 0.004, 160
    res = pitch_reach(env, horizon=horizon, steps=steps, inputs={"Phi": PHI},
                      method="param", record_every=1)
    assert res.settings["method"] == "param" and res.error is None
    # measured 2026-12-24: the whole 4 ms, |delta_e| <= 18.9 deg (method "flow": 2.2 ms
    # reached, within the limit until 1.18 ms)
    assert res.reached == pytest.approx(horizon, abs=0) and res.within_limit
    # the products e_i f_k kept and a fine first millisecond (40 steps, then 60 of 50 us)
    kept = pitch_reach(env, horizon=horizon, steps=60, inputs={"Phi": PHI}, method="param",
                       record_every=1, products=22, fine=(0.001, 40))
    assert kept.settings["products"] == 22 and kept.settings["fine"] == [0.001, 40]
    assert kept.reached == pytest.approx(horizon, abs=0) and kept.within_limit
    info, fly = pitch_simulator(env, horizon=horizon, inputs={"Phi": PHI})
    names = list(info["nominal"])
    nominal = np.array([info["nominal"][n] for n in names])
    half = np.array([info["halfwidth"][n] for n in names])
    rng = np.random.default_rng(24)
    signs = [np.ones(len(half)), -np.ones(len(half))] + [
        rng.choice([-1.0, 1.0], len(half)) for _ in range(10)]
    flown = [math.inf, -math.inf]
    times = np.linspace(0.0, horizon, 161)[:-1] + horizon / 320
    for sgn in signs:
        values = fly(dict(zip(names, nominal + sgn * half)), (PHI[0], 0.0), times)
        for t, value in zip(times, values):
            for r in (res, kept):
                k = int(np.searchsorted(np.array(r.series["t"]), t, side="right")) - 1
                lo, hi = r.series["delta_e"]["lo"][k], r.series["delta_e"]["hi"][k]
                assert lo <= value <= hi, (r.settings["products"], t, value, lo, hi)
        flown = [min(flown[0], values.min()), max(flown[1], values.max())]
    assert res.bounds["delta_e"][0] <= flown[0] and flown[1] <= res.bounds["delta_e"][1]


def test_pitch_reach_split_unites_its_pieces_and_checks_them():
    from ahv_analysis.certify.hypothesis import default_envelope
    from ahv_analysis.certify.reach import pitch_reach_split

    env = default_envelope()
    kw = {"horizon": 0.0005, "steps": 20, "inputs": {"Phi": PHI}, "method": "param"}
    with pytest.raises(ValueError, match="pieces: 'CX' is not an uncertain coefficient"):
        pitch_reach_split(env, {"CX": 2}, **kw)
    with pytest.raises(ValueError, match=r"pieces\['CM_de'\] = 0 must be a positive"):
        pitch_reach_split(env, {"CM_de": 0}, **kw)
    res = pitch_reach_split(env, {"CM_de": 2}, **kw)
    pieces = res.settings["pieces"]
    assert len(pieces) == 2
    (a_lo, a_hi), (b_lo, b_hi) = (p["coefficient_box"]["CM_de"] for p in pieces)
    nominal, half = res.settings["coefficients"]["CM_de"]
    # the pieces meet and cover the envelope's box (rounded outward by 4 ulp)
    assert a_hi == b_lo and a_lo <= nominal - half and nominal + half <= b_hi
    assert res.reached == min(p["reached"] for p in pieces) == pytest.approx(0.0005)
    assert res.delta_e_max_deg == max(p["delta_e_max_deg"] for p in pieces)


def _bilinear_reach(products, schedule=None):
    from ahv_analysis.certify.reach import ReachSystem, Zonotope
    from ahv_analysis.certify.reach_flow import flow_reach, modal_frame, param_setup

    # x' = (a0 + e a1) x + b u, a0 = -1, a1 = 0.2, b = 1, e in [-1, 1] constant, u any
    # signal in [-0.5, 0.5]: the input's free generators meet the coefficient's factor
    x, p, u = sp.symbols("x p u", real=True)
    system = ReachSystem(rates=[p * x + u], states=[x], parameters=[p],
                         inputs={u: (-0.5, 0.5)}, outputs={"x": x})
    frame = modal_frame(np.array([[-1.0]]), origin=np.array([1.0]))
    par = param_setup(system)
    par["products"] = products
    g = np.zeros((2, 1 + par["nq"]))
    g[1, 0] = 0.2
    z0 = Zonotope(np.array([0.0, -1.0]), g, keep=1 + par["nq"])
    return flow_reach(system, frame, z0, 0.0, 1.0, 100, param=par, max_generators=21,
                      schedule=schedule)


def _bilinear_exact_hull(t):
    # the extremes are u = +/-0.5 held (x(t) is monotone in u); for each e, x(t) =
    # exp(a t) (1 +/- 0.5 (1 - exp(-a t)) / a), a = -1 + 0.2 e; e on a dense grid
    a = -1.0 + 0.2 * np.linspace(-1.0, 1.0, 4001)
    gain = (np.exp(a * t) - 1.0) / a
    return float((np.exp(a * t) - 0.5 * gain).min()), float((np.exp(a * t) + 0.5 * gain).max())


def test_param_products_of_a_bilinear_system_hold_the_exact_set():
    boxed = _bilinear_reach(0)
    kept = _bilinear_reach(4)
    fine = _bilinear_reach(4, schedule=[(0.05, 20), (0.95, 80)])
    lo, hi = _bilinear_exact_hull(1.0)
    widths = {}
    for name, res in (("boxed", boxed), ("kept", kept), ("fine", fine)):
        assert res["error"] is None and res["reached"] == 1.0
        assert res["lo"][0] <= lo and hi <= res["hi"][0], name
        widths[name] = (res["hi"][0] - res["lo"][0]) / (hi - lo)
    # measured 2026-12-24: the products e * f_k kept give 1.103 times the exact width,
    # boxed (products = 0, as before) 1.122, the fine schedule 1.105; the kept must be
    # tighter than the boxed, and within 11 % of the exact width
    assert widths["kept"] < widths["boxed"]
    assert widths["kept"] <= 1.11 and widths["fine"] <= 1.11
    # every step's bound holds the exact trajectories (e on 5 points, u = +/-0.5 held)
    for res in (kept, fine):
        for k, t in enumerate(res["times"]):
            lo_k, hi_k = res["outputs"]["x"][k]
            for e in np.linspace(-1.0, 1.0, 5):
                a = -1.0 + 0.2 * e
                for uu in (-0.5, 0.5):
                    value = math.exp(a * t) + uu * (math.exp(a * t) - 1.0) / a
                    assert lo_k <= value <= hi_k
    # the fine schedule's steps: 20 of 2.5 ms, then 80 of 11.875 ms
    assert len(fine["times"]) == 100 and fine["times"][20] == pytest.approx(0.05)
