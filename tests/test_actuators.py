"""Actuator blocks, their metrics, and the ideal model's equality with the path before them."""

import math

import control as ct
import numpy as np
import pytest

from ahv_analysis.controllers import actuators
from ahv_analysis.controllers.closedloop import build_closed_loop
from ahv_analysis.controllers.scenario import ScenarioError, paper_scenario
from ahv_analysis.forms import ControllerForm, attach_form, relabel
from ahv_analysis.reporting.summary import summarize_run

WN, ZETA, LIMIT_DEG, RATE_DEG_S = 40.0, 0.7, 30.0, 60.0


def _elevator():
    return actuators.surface_actuator("delta_e", omega_n=WN, zeta=ZETA,
                                      position_limit_deg=LIMIT_DEG,
                                      rate_limit_deg_s=RATE_DEG_S, prefix="act_de_",
                                      name="elevator_actuator")


def _step_response(amplitude, t):
    """Unit-damped-step response of x'' = wn^2 (a - x) - 2 zeta wn x' from rest at 0."""
    wd = WN * math.sqrt(1.0 - ZETA ** 2)
    decay = np.exp(-ZETA * WN * t)
    x = amplitude * (1.0 - decay * (np.cos(wd * t) + ZETA / math.sqrt(1.0 - ZETA ** 2)
                                    * np.sin(wd * t)))
    v = amplitude * WN / math.sqrt(1.0 - ZETA ** 2) * decay * np.sin(wd * t)
    return x, v


def test_step_response_is_the_analytic_second_order_response():
    # A 1 deg step keeps the servo linear: the largest rate demand, wn/(2 zeta) * 1 deg
    # = 28.6 deg/s at t = 0, is below the 60 deg/s limit, and the surface stays far
    # from its 30 deg stop, so the response is the textbook underdamped one.
    a = math.radians(1.0)
    t = np.linspace(0.0, 0.5, 501)
    resp = ct.input_output_response(_elevator(), t, np.full_like(t, a), [0.0, 0.0],
                                    solve_ivp_method="LSODA",
                                    solve_ivp_kwargs={"rtol": 1e-10, "atol": 1e-13})
    x, v = _step_response(a, t)
    # tolerance: the solver's (rtol 1e-10) on a response of size 1.7e-2 rad
    np.testing.assert_allclose(resp.outputs[0], x, rtol=0, atol=1e-9)
    np.testing.assert_allclose(resp.outputs[1], v, rtol=0, atol=1e-8)
    # the overshoot of the analytic response, exp(-pi zeta / sqrt(1 - zeta^2)) = 4.6 %
    assert resp.outputs[0].max() / a == pytest.approx(
        1.0 + math.exp(-math.pi * ZETA / math.sqrt(1.0 - ZETA ** 2)), rel=1e-4)


def test_limits_are_never_exceeded_on_the_output():
    # A square wave of three times the stop (half-period 2 s: the 60 deg/s servo needs
    # 1 s from stop to stop) with a 3 Hz ripple of the same size: the servo rides its
    # rate limit between the stops and sits at each stop for a while.
    t = np.linspace(0.0, 6.0, 6001)
    command = math.radians(3 * LIMIT_DEG) * np.sign(np.sin(2 * np.pi * 0.25 * t)) \
        + math.radians(3 * LIMIT_DEG) * np.sin(2 * np.pi * 3.0 * t)
    resp = ct.input_output_response(_elevator(), t, command, [0.0, 0.0],
                                    solve_ivp_method="LSODA",
                                    solve_ivp_kwargs={"rtol": 1e-8, "atol": 1e-10,
                                                      "max_step": 1e-3})
    position, rate = resp.outputs[0], resp.outputs[1]
    limit, rate_limit = math.radians(LIMIT_DEG), math.radians(RATE_DEG_S)
    assert np.max(np.abs(position)) <= limit * (1 + 1e-12)
    assert np.max(np.abs(rate)) <= rate_limit * (1 + 1e-12)
    # and both limits are reached (the test would pass vacuously otherwise)
    assert np.max(np.abs(position)) == pytest.approx(limit, rel=1e-9)
    assert np.max(np.abs(rate)) == pytest.approx(rate_limit, rel=1e-3)


def test_actuator_metrics_measure_time_at_the_limits():
    # Synthetic run with known crossings: delta_c = L t/2 reaches the 30 deg limit at
    # t = 2 s and stays there to t = 4 s (2 s at the limit); the rate demand is a
    # triangle 2R (1 - |t - 1.25| / 0.5), above R for |t - 1.25| < 0.25 (0.5 s).
    import types

    from ahv_analysis.metrics import run_metrics

    t = np.linspace(0.0, 4.0, 401)
    limit, rate = math.radians(30.0), math.radians(60.0)
    dc = np.minimum(limit * t / 2.0, limit)
    demand = 2 * rate * np.maximum(0.0, 1.0 - np.abs(t - 1.25) / 0.5)
    outputs = np.vstack([dc, np.zeros_like(t), demand, np.full_like(t, 0.5)])
    resp = ct.TimeResponseData(t, outputs, np.zeros((1, t.size)), None, issiso=False,
                               output_labels=["delta_c", "delta_e", "delta_c_rate_demand",
                                              "delta_c_rate"])
    run = types.SimpleNamespace(
        response=resp, trajectory=None, completed=True, diagnostic=None, nfev=0,
        wall_time_s=0.0, closed_loop=types.SimpleNamespace(scenario=paper_scenario(),
                                                           plant_set=None))
    keys = ["time_at_position_limit_delta_c_s", "time_at_position_limit_delta_e_s",
            "time_at_rate_limit_delta_c_s", "time_at_rate_limit_delta_e_s",
            "max_abs_delta_c_rate_deg_s", "max_abs_delta_e_rate_deg_s"]
    out = run_metrics(run, keys)
    # tolerance: the crossings are located on the interpolant between 0.01-s samples
    assert out["time_at_position_limit_delta_c_s"] == pytest.approx(2.0, abs=1e-3)
    assert out["time_at_position_limit_delta_e_s"] == 0.0
    assert out["time_at_rate_limit_delta_c_s"] == pytest.approx(0.5, abs=1e-3)
    assert out["time_at_rate_limit_delta_e_s"] is None
    assert out["max_abs_delta_c_rate_deg_s"] == pytest.approx(math.degrees(0.5), rel=1e-9)
    assert out["max_abs_delta_e_rate_deg_s"] is None


def test_ideal_closed_loop_is_todays():
    s = paper_scenario()
    cl = build_closed_loop(s)
    assert list(cl.blocks) == ["plant", "vfilter", "hfilter", "fpa_governor", "vgovernor",
                               "velocity", "altitude", "disturbance"]
    # the servo fields do nothing with ideal actuators
    other = build_closed_loop(s.replace(surface_omega_n=5.0, surface_rate_limit_deg_s=1.0,
                                        fer_time_constant_s=3.0))
    assert other.system.state_labels == cl.system.state_labels
    assert other.system.params.keys() == cl.system.params.keys()
    # the paper's law clips itself with limit_surfaces: no block is added
    clipped = build_closed_loop(s.replace(limit_surfaces=True))
    assert list(clipped.blocks) == list(cl.blocks)


def test_ideal_run_equals_the_path_before_actuators(monkeypatch):
    from ahv_analysis.controllers import closedloop
    from ahv_analysis.simulation.fast import simulate_fast
    from ahv_analysis.simulation.fast.wiring import structure_key

    s = paper_scenario(duration=20.0, n_points=201, start="zero-error")
    cl = build_closed_loop(s)
    r = simulate_fast(cl)
    # the closed loop without the actuator step at all: the same structure and the
    # same numbers, to the bit
    monkeypatch.setattr(closedloop, "_add_actuators", lambda *a, **k: None)
    before = build_closed_loop(s)
    assert structure_key(before.system) == structure_key(cl.system)
    assert before.system.params == cl.system.params
    np.testing.assert_array_equal(simulate_fast(before).response.outputs, r.response.outputs)
    labels = list(r.response.output_labels)
    final = {k: r.response.outputs[labels.index(k)][-1]
             for k in ("V", "h", "delta_e", "delta_c", "Phi")}
    # regression values: this run on the code before the actuators existed (equal to
    # the bit then; the tolerance is the solver's, so a change of the solver alone
    # does not fail here while any change of the wiring does)
    expected = {"V": 6092.4332818953835, "h": 80678.6112885946,
                "delta_e": 0.2552220472911401, "delta_c": -0.08046037844831827,
                "Phi": 0.7217088078802122}
    for key, value in expected.items():
        assert final[key] == pytest.approx(value, rel=1e-6, abs=1e-7), key


def test_second_order_wiring_and_names():
    s = paper_scenario(actuators="second-order")
    cl = build_closed_loop(s)
    assert {"canard_actuator", "elevator_actuator", "fer_lag"} <= set(cl.blocks)
    assert "delta_c_cmd" in cl.blocks["altitude"].output_labels
    assert "Phi_lag" in cl.blocks["plant"].input_labels
    assert cl.blocks["velocity"].input_labels.count("delta_c") == 1
    acts = sorted(k for k in cl.system.params if k.startswith("act_"))
    assert acts == ["act_dc_surface_limit", "act_dc_surface_omega_n",
                    "act_dc_surface_rate_limit", "act_dc_surface_zeta",
                    "act_de_surface_limit", "act_de_surface_omega_n",
                    "act_de_surface_rate_limit", "act_de_surface_zeta",
                    "act_fer_time_constant_s"]
    labels = list(cl.system.state_labels)
    # the servos start at the trim deflections, the engine at the trim FER
    assert cl.x0[labels.index("elevator_actuator_delta_e")] == cl.trim.inputs[2]
    assert cl.x0[labels.index("canard_actuator_delta_c")] == cl.trim.inputs[1]
    assert cl.x0[labels.index("fer_lag_Phi_lag")] == cl.trim.inputs[0]
    no_lag = build_closed_loop(s.replace(fer_time_constant_s=0.0))
    assert "fer_lag" not in no_lag.blocks
    assert "Phi_com" in no_lag.blocks["plant"].input_labels


def test_second_order_run_keeps_the_limits_on_both_paths():
    from ahv_analysis.simulation.reference import simulate
    from ahv_analysis.simulation.fast import simulate_fast

    s = paper_scenario(actuators="second-order", nominal=True, duration=0.05, n_points=51)
    fast = simulate_fast(s)
    ref = simulate(build_closed_loop(s))
    limit, rate = math.radians(s.surface_limit_deg), math.radians(s.surface_rate_limit_deg_s)
    for r in (fast, ref):
        labels = list(r.response.output_labels)
        for d in ("delta_c", "delta_e"):
            assert np.max(np.abs(r.response.outputs[labels.index(d)])) <= limit
            assert np.max(np.abs(r.response.outputs[labels.index(f"{d}_rate")])) <= rate
    # the two paths fly the same actuator formulation: the same elevator to solver
    # tolerance (rtol 1e-6 of each integrator)
    lf, lr = list(fast.response.output_labels), list(ref.response.output_labels)
    n = min(fast.response.time.size, ref.response.time.size)
    np.testing.assert_allclose(fast.response.outputs[lf.index("delta_e")][1:n],
                               ref.response.outputs[lr.index("delta_e")][1:n],
                               rtol=0, atol=1e-5)
    summary = summarize_run(fast)
    assert summary["max_abs_delta_e_rate_deg_s"] <= s.surface_rate_limit_deg_s
    assert summary["time_at_rate_limit_delta_e_s"] is not None


def test_relabel_renames_signals_and_keeps_the_formulation():
    form = ControllerForm(name="gain", inputs=("u",), states=(), outputs=("y", "z"),
                          control_outputs=("y",),
                          evaluate=lambda t, x, u, p, ops: ((), {"y": 2 * u[0], "z": u[0]}),
                          params={"gain_k": 2.0})
    block = attach_form(ct.nlsys(None, lambda t, x, u, p: np.array([2 * u[0], u[0]]),
                                 inputs=["u"], outputs=["y", "z"], name="gain",
                                 params={"gain_k": 2.0}), form)
    new = relabel(block, inputs={"u": "w"}, outputs={"y": "y_cmd"})
    assert new.input_labels == ["w"] and new.output_labels == ["y_cmd", "z"]
    assert block.output_labels == ["y", "z"]
    _, outs = new.form.evaluate(0.0, (), (3.0,), {}, None)
    assert outs == {"y_cmd": 6.0, "z": 3.0}
    with pytest.raises(ValueError, match="has no outputs"):
        relabel(block, outputs={"q": "r"})


@pytest.mark.parametrize("field, value, rule", [
    ("actuators", "third-order", "actuators"),
    ("surface_rate_limit_deg_s", 0.0, "surface_rate_limit_deg_s"),
    ("surface_omega_n", -1.0, "surface_omega_n"),
    ("fer_time_constant_s", -0.1, "fer_time_constant_s"),
])
def test_bad_actuator_fields_are_refused(field, value, rule):
    with pytest.raises(ScenarioError, match=rule):
        paper_scenario(**{field: value})
