"""One wiring: a block added, removed or replaced by name reaches both simulation paths.

The reference for every comparison is the python-control path (``simulate``: the same
interconnection integrated by Radau); the fast path is generated from that
interconnection (``ahv_analysis.simulation.fast.wiring``).  Agreement is checked at
tight matched tolerances over a 2-s horizon (Radau 1e-9, Rodas5P 1e-10), where the
paths agree to ~1e-6 of each signal's scale (``test_fast_path.py``: the default loop).
"""

import math
import re

import control as ct
import numpy as np
import pytest

from ahv_analysis.controllers import blocks, laws
from ahv_analysis.controllers.closedloop import build_closed_loop
from ahv_analysis.simulation.reference import simulate
from ahv_analysis.controllers.scenario import controller_params, paper_scenario
from ahv_analysis.controllers.scenario import ScenarioError
from ahv_analysis.forms import ControllerForm, block_from_form, relabel
from ahv_analysis.model.parameters import load_parameters
from ahv_analysis.simulation.fast import FastPathError, fast_inputs, simulate_fast

SHORT = paper_scenario(duration=2.0, n_points=201, rtol=1e-9, atol=1e-9)


def _scaled_difference(a, b):
    """Largest ``|a - b|`` of each signal relative to the signal's largest ``|b|``."""
    scale = np.max(np.abs(b), axis=1)
    scale[scale == 0.0] = 1.0
    return np.max(np.abs(a - b), axis=1) / scale


def _both_paths(cl, *, monitor=True):
    ref = simulate(cl, monitor=monitor)
    fast = simulate_fast(cl, rtol=1e-10, atol=1e-10, monitor=monitor)
    assert list(fast.response.state_labels) == list(ref.response.state_labels)
    assert list(fast.response.output_labels) == list(ref.response.output_labels)
    return ref, fast


def _altitude_params(**changes):
    return controller_params(SHORT, load_parameters())["altitude"] | changes


def _user_altitude_law(t, x, u, p, ops):
    # A user's law written on the formulation: the paper's law, read from the ops
    # namespace it is given, so the fast path can evaluate it on symbols.
    gamma, gamma_ref, alpha, Q = u
    return (), laws.altitude_law(t, gamma, gamma_ref, alpha, Q, p, ops)


def test_replaced_altitude_block_on_the_formulation_flies_on_both_paths():
    mine = block_from_form(ControllerForm(
        name="altitude", inputs=blocks.ALTITUDE_INPUTS, states=(),
        outputs=blocks.ALTITUDE_OUTPUTS, control_outputs=("delta_c", "delta_e"),
        evaluate=_user_altitude_law, params=_altitude_params(alt_k_Q=50.0)))
    cl = build_closed_loop(SHORT, replace={"altitude": mine})
    system, params, _ = fast_inputs(cl)
    # the replacement's gain is the one compiled in (not the default 25)
    assert params[system.param_names.index("alt_k_Q")] == 50.0
    ref, fast = _both_paths(cl)
    assert ref.completed and fast.completed
    assert np.max(_scaled_difference(fast.response.states, ref.response.states)) < 2e-6
    assert np.max(_scaled_difference(fast.response.outputs, ref.response.outputs)) < 2e-6
    # and it is not the default law: twice the pitch-rate gain changes the elevator
    default = simulate_fast(SHORT, rtol=1e-10, atol=1e-10)
    i = list(fast.response.output_labels).index("delta_e")
    assert np.max(np.abs(fast.response.outputs[i] - default.response.outputs[i])) > 1e-4


def test_opaque_numpy_block_is_refused_naming_it():
    # The README's plain NumPy law: math.tan on a symbol cannot be traced.
    def my_law(t, x, u, p):
        r = laws.altitude_law(t, *u, p)
        return np.array([r[k] for k in blocks.ALTITUDE_OUTPUTS])

    mine = ct.nlsys(None, my_law, inputs=list(blocks.ALTITUDE_INPUTS),
                    outputs=list(blocks.ALTITUDE_OUTPUTS), name="altitude",
                    params=_altitude_params(alt_k_Q=50.0))
    cl = build_closed_loop(SHORT, replace={"altitude": mine})
    with pytest.raises(FastPathError, match=r"block 'altitude' cannot be compiled: .*"
                                            r"ControllerForm"):
        fast_inputs(cl)
    # the python-control path still flies it
    assert simulate(cl, duration=0.05).completed


def test_loop_with_an_added_sensor_filter_flies_on_both_paths():
    # One more block in the loop: a first-order altitude sensor (plain NumPy arithmetic,
    # traced on symbols), read by an FPA governor that takes the measured altitude.
    sensor = ct.nlsys(lambda t, x, u, p: (u[0] - x[0]) / p["hsens_tau"],
                      lambda t, x, u, p: x, inputs=["h"], states=["h_meas"],
                      outputs=["h_meas"], name="hsensor", params={"hsens_tau": 0.05})
    base = build_closed_loop(SHORT).blocks["fpa_governor"].form
    governor = block_from_form(ControllerForm(
        name="fpa_governor", inputs=("h_meas",) + base.inputs[1:], states=(),
        outputs=base.outputs, control_outputs=base.control_outputs,
        evaluate=base.evaluate, params=base.params, positive_inputs=base.positive_inputs))
    cl = build_closed_loop(SHORT, replace={"fpa_governor": governor},
                           add={"hsensor": sensor},
                           initial={"hsensor_h_meas": SHORT.h0})
    assert "hsensor_h_meas" in cl.system.state_labels
    ref, fast = _both_paths(cl)
    assert ref.completed and fast.completed
    assert np.max(_scaled_difference(fast.response.states, ref.response.states)) < 2e-6
    assert np.max(_scaled_difference(fast.response.outputs, ref.response.outputs)) < 2e-6


def test_added_sensor_starting_at_zero_is_refused_alike_by_both_paths():
    # An AoA sensor whose state starts at 0 (not at the trim AoA): the altitude law
    # reads alpha_meas = 0 at t = 0, so e_alpha(0) = 0 - alpha_ref(0), and alpha_ref(0)
    # is the trim AoA alpha0 = 3.5 deg (gamma = gamma_ref = 0, Q = 0 at the trim).
    # Every input of the altitude block is then exactly 0: both paths must see the
    # real outputs there and refuse with the same reason.
    sensor = ct.nlsys(lambda t, x, u, p: (u[0] - x[0]) / p["asens_tau"],
                      lambda t, x, u, p: x, inputs=["alpha"], states=["alpha_meas"],
                      outputs=["alpha_meas"], name="asensor", params={"asens_tau": 0.02})
    altitude = relabel(build_closed_loop(SHORT).blocks["altitude"],
                       inputs={"alpha": "alpha_meas"})
    cl = build_closed_loop(SHORT, replace={"altitude": altitude}, add={"asensor": sensor})
    expected = (r"angle of attack loop: initial error \|e_alpha\(0\)\| = "
                + re.escape(f"{math.radians(SHORT.alpha0_deg):.6g}") + r" rad is not below")
    with pytest.raises(ScenarioError, match=expected):
        simulate_fast(cl)
    with pytest.raises(ScenarioError, match=expected):
        simulate(cl)


def _relay(t, x, u, p, ops):
    # z follows alpha at the rate +-relay_K: a relay that chatters once it reaches it
    (alpha,), (z,) = u, x
    return (ops.where(ops.gt(alpha - z, 0.0), p["relay_K"], -p["relay_K"]),), \
        {"alpha_relay": z}


def test_a_loop_too_stiff_for_the_solvers_stops_on_both_paths():
    # The relay starts at z = 0 and reaches alpha(0) (the start's AoA, near 3.5 deg)
    # at t = alpha(0) / relay_K, about 6e-11 s; from there every step chatters across
    # the switch.  The fast path stops at its step-size floor; Radau keeps going
    # (in a trial, 100,000 evaluations, 35 s, did not take it past t = 6.2e-11 s), so
    # the python-control path stops on its budget, results kept.
    relay = block_from_form(ControllerForm(
        name="relay", inputs=("alpha",), states=("z",), outputs=("alpha_relay",),
        control_outputs=(), evaluate=_relay, params={"relay_K": 1e9}))
    scenario = SHORT.replace(rtol=1e-6, atol=1e-6, max_evaluations=2000)
    cl = build_closed_loop(scenario, add={"relay": relay})
    reach = cl.x0[list(cl.system.state_labels).index("plant_alpha")] / 1e9
    fast = simulate_fast(cl)
    assert not fast.completed
    assert fast.diagnostic["message"].endswith("the step size fell below 1e-12 s")
    assert fast.diagnostic["time"] == pytest.approx(reach, rel=0.05)
    ref = simulate(cl)
    assert not ref.completed and ref.diagnostic["loop"] is None
    assert re.fullmatch(r"integration failed at t = 0\.0000 s: the evaluation budget was "
                        r"reached \(max_evaluations = 2000 right-hand-side evaluations; "
                        r"the scenario field max_evaluations sets it\)",
                        ref.diagnostic["message"])
    assert ref.nfev == 2001
    assert ref.diagnostic["time"] == pytest.approx(reach, rel=0.05)
    # the results are kept up to the stop: the last sample is the last accepted step
    assert ref.response.time[-1] == ref.diagnostic["time"]
    # the wall-clock budget ends it alike (any run takes longer than 1 ns)
    late = simulate(build_closed_loop(scenario.replace(max_wall_s=1e-9),
                                      add={"relay": relay}))
    assert not late.completed
    assert "the wall-clock budget was reached (max_wall_s = 1e-09 s" \
        in late.diagnostic["message"]


def test_budget_fields_are_refused_out_of_range():
    with pytest.raises(ScenarioError, match=r"max_evaluations = 0 must be an integer >= 1"):
        SHORT.replace(max_evaluations=0)
    with pytest.raises(ScenarioError, match=r"max_wall_s = 0.0 must be a finite number "
                                            r"of seconds > 0"):
        SHORT.replace(max_wall_s=0.0)
    with pytest.raises(ScenarioError, match=r"max_evaluations = 1.5 must be"):
        SHORT.replace(max_evaluations=1.5)


def test_added_block_refusals():
    sensor = ct.nlsys(None, lambda t, x, u, p: u, inputs=["h"], outputs=["h_meas"],
                      name="other")
    with pytest.raises(ValueError, match="add\\['hsensor'\\]: the block is named 'other'"):
        build_closed_loop(SHORT, add={"hsensor": sensor})
    with pytest.raises(ValueError, match="add: block 'altitude' exists already"):
        build_closed_loop(SHORT, add={"altitude": sensor})
    with pytest.raises(ValueError, match="initial: 'nope' is not a state"):
        build_closed_loop(SHORT, initial={"nope": 1.0})


@pytest.mark.slow
@pytest.mark.parametrize("name", ["log_ppc", "lqr", "abs"])
def test_baselines_fly_compiled_and_agree_with_python_control(name):
    from ahv_analysis.comparison.controllers import get_controller

    spec = get_controller(name)
    cl = build_closed_loop(SHORT, replace=spec.blocks(SHORT))
    ref, fast = _both_paths(cl, monitor=spec.monitored)
    assert ref.completed and fast.completed
    assert np.max(_scaled_difference(fast.response.states, ref.response.states)) < 1e-5
    assert np.max(_scaled_difference(fast.response.outputs, ref.response.outputs)) < 1e-5
