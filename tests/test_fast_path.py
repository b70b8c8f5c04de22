"""The compiled fast path against the python-control reference path.

Independent formulation in every case: the python-control interconnection of the
blocks (``cl.system._rhs``, ``cl.system.output``, ``simulate``), which evaluates the
same formulation numerically, block by block, through python-control's wiring; the
fast path is generated symbolically and compiled.  The first test in a clean checkout
generates and compiles the module (about a minute on two cores); later runs load it
from the cache.
"""

import json
import math

import numpy as np
import pytest

from ahv_analysis.controllers.closedloop import build_closed_loop
from ahv_analysis.simulation.reference import simulate
from ahv_analysis.model.plant import ahv_plant
from ahv_analysis.model.propulsion import ChokingTable
from ahv_analysis.reporting.summary import summarize_run
from ahv_analysis.simulation.fast import (
    STATUS_COMPLETED, FastPathError, fast_inputs, fast_system, simulate_fast)
from ahv_analysis.controllers.scenario import ScenarioError, paper_scenario

SCENARIOS = {
    "perturbed": paper_scenario(),
    "nominal": paper_scenario(nominal=True),
    "time-varying": paper_scenario(time_varying=True, seed=7),
    "constant-choking": paper_scenario(choking="0.9"),
}


# Half-widths of the random states around the initial state.  The laws have high
# gains on radians (k_alpha = 8, k_Q = 25 on tan(pi e_nor / 2)), so the states of the
# inner loops move little: with |e_alpha| < 4e-5 rad (e_alpha_nor < 6e-3) the virtual
# pitch rate stays below 0.04 rad/s, and |e_Q| < 3e-4 rad/s keeps delta_e within a
# few degrees of trim.  gamma_ref moves with (-k_h (h - h_ref) + h_ref_dot) / V and
# enters e_alpha, so h, h_ref and h_ref_dot move little too; the velocity loop's
# states move more (beta_V(1 s) = 24 ft/s).
SPREAD = {
    "plant_V": 5.0, "plant_h": 1.0, "plant_gamma": 2e-5, "plant_alpha": 2e-5,
    "plant_Q": 1e-4, "plant_eta1": 0.02, "plant_eta1_dot": 0.01, "plant_eta2": 0.005,
    "plant_eta2_dot": 0.01, "vfilter_V_des": 5.0, "vfilter_V_des_dot": 0.1,
    "hfilter_h_ref": 1.0, "hfilter_h_ref_dot": 0.05, "vgovernor_V_adj": 1.0,
    "velocity_theta_hat": 0.03,
}


def _random_points(cl, rng, count):
    """Seeded times [s] and states near the initial state (:data:`SPREAD`).

    The parameter estimates move by up to 2 % (their projection box is +-50 %).
    """
    x0 = np.asarray(cl.x0, dtype=float)
    spread = np.array([SPREAD.get(k, 0.02 * abs(v))
                       for k, v in zip(cl.system.state_labels, x0)])
    for _ in range(count):
        yield rng.uniform(0.0, 1.0), x0 + spread * rng.uniform(-1.0, 1.0, x0.size)


@pytest.mark.parametrize("name", sorted(SCENARIOS))
def test_rhs_and_outputs_match_python_control(name):
    cl = build_closed_loop(SCENARIOS[name])
    system, params, x0 = fast_inputs(cl)
    # the fast path solves the consistent start on its own outputs: the same state to
    # the last few bits (the python-control and compiled outputs round differently)
    np.testing.assert_allclose(x0, cl.x0, rtol=1e-13, atol=1e-15)
    rng = np.random.default_rng(2020)
    for t, x in _random_points(cl, rng, 20):
        ref = cl.system._rhs(t, x, np.zeros(0))
        np.testing.assert_allclose(system.rhs(t, x, params), ref, rtol=1e-9,
                                   atol=1e-12 * np.max(np.abs(ref)))
        y_ref = cl.system.output(t, x, np.zeros(0))
        y = system.outputs(t, x, params)
        # Outputs such as e_V = V - V_ref are differences of numbers of size 1e4: their
        # floating-point noise is ~1e-12 of the operands, hence the absolute term.
        np.testing.assert_allclose(y, y_ref, rtol=1e-9, atol=1e-9)


@pytest.mark.parametrize("name", ["perturbed", "time-varying"])
def test_jacobian_matches_central_differences(name):
    cl = build_closed_loop(SCENARIOS[name])
    system, params, _ = fast_inputs(cl)
    rng = np.random.default_rng(5)
    for t, x in _random_points(cl, rng, 3):
        jac, dfdt = system.jacobian(t, x, params)

        def central(fun, step):
            return (fun(step) - fun(-step)) / (2.0 * step)

        def richardson(fun, step):
            # error O(step^4): the inner loops vary on scales of 1e-6 rad (tangent
            # errors with gains 8 and 25 on radians), where a plain central difference
            # with a usable step is only 1e-4 accurate
            return (4.0 * central(fun, 0.5 * step) - central(fun, step)) / 3.0

        fd = np.empty_like(jac)
        for j in range(x.size):
            unit = np.zeros(x.size)
            unit[j] = 1.0
            fd[:, j] = richardson(
                lambda d, t=t, x=x, unit=unit: system.rhs(t, x + d * unit, params),
                1e-7 * max(abs(x[j]), 0.1))
        fd_t = richardson(lambda d, t=t, x=x: system.rhs(t + d, x, params), 1e-6)
        # Relative to each row's scale.  Looser than 1e-8: rounding (eps |f| / step)
        # and the remaining O(step^4) term leave up to ~6e-6 of the row scale in the
        # worst rows (the adaptive-law rates); the difference falls as the step
        # shrinks, down to 1e-10 at steps of 1e-8 on the governor row.
        row_scale = np.max(np.abs(fd), axis=1, keepdims=True) + 1e-12
        np.testing.assert_allclose(jac / row_scale, fd / row_scale, rtol=0, atol=2e-5)
        np.testing.assert_allclose(dfdt, fd_t, rtol=0, atol=1e-6 * np.max(np.abs(fd_t)))


def _scaled_difference(a, b):
    """Largest ``|a - b|`` of each signal relative to the signal's largest ``|b|``."""
    scale = np.max(np.abs(b), axis=1)
    scale[scale == 0.0] = 1.0
    return np.max(np.abs(a - b), axis=1) / scale


@pytest.mark.slow
@pytest.mark.parametrize("name", ["perturbed", "nominal"])
def test_trajectory_matches_reference_path(name):
    # Tight matched tolerances (Radau 1e-9 for the reference, Rodas5P 1e-10 here):
    # the agreement is then limited by the reference's own error, ~1e-6 of the
    # governor state V_adj (1.1e-6 nominal, 1.4e-7 perturbed); at the scenario's 1e-6
    # both paths carry ~1e-4 global errors (the benchmark).
    scenario = SCENARIOS[name].replace(duration=2.0, n_points=201, rtol=1e-9, atol=1e-9)
    ref = simulate(build_closed_loop(scenario))
    fast = simulate_fast(scenario, rtol=1e-10, atol=1e-10)
    assert ref.completed and fast.completed
    np.testing.assert_array_equal(fast.response.time, ref.response.time)
    assert list(fast.response.state_labels) == list(ref.response.state_labels)
    assert list(fast.response.output_labels) == list(ref.response.output_labels)
    assert np.max(_scaled_difference(fast.response.states, ref.response.states)) < 2e-6
    assert np.max(_scaled_difference(fast.response.outputs, ref.response.outputs)) < 2e-6
    summary = summarize_run(fast)
    assert summary["completed"] and summary["all_bounds_held"]


def test_early_stop_matches_reference_path():
    # Surfaces limited to 12 deg against a 12.02 deg elevator trim: the pitch-rate
    # error reaches its bound within 0.06 s on both paths.
    # (the zero-error start: no consistent start exists below the trim elevator)
    scenario = paper_scenario(limit_surfaces=True, surface_limit_deg=12.0, duration=0.2,
                              n_points=201, start="zero-error")
    ref = simulate(build_closed_loop(scenario))
    fast = simulate_fast(scenario)
    assert not ref.completed and not fast.completed
    assert fast.diagnostic["loop"] == ref.diagnostic["loop"] == "pitch rate"
    assert fast.diagnostic["signal"] == "e_Q_nor"
    # Both end at the located crossing (t = 0.05095 s, regression value of the
    # Remark-5 defaults rho_Vi = kappa_Vi / (2 k_V); 0.05122 s before them); at rtol =
    # atol = 1e-6 the two integrators place it within 1e-5 s of each other.
    assert fast.diagnostic["time"] == pytest.approx(ref.diagnostic["time"], abs=1e-5)
    assert fast.diagnostic["time"] == pytest.approx(0.05095, abs=1e-4)
    assert abs(fast.diagnostic["value"] / fast.diagnostic["bound"]) == pytest.approx(
        0.999, abs=1e-6)
    assert fast.response.time[-1] == fast.diagnostic["time"]
    np.testing.assert_array_equal(fast.response.time[:-1], ref.response.time[:-1])
    np.testing.assert_allclose(fast.response.states[:, -1], ref.response.states[:, -1],
                               rtol=1e-4, atol=5e-6)  # a few atol = 1e-6: global error


def test_integrate_counts_and_stop_threshold():
    cl = build_closed_loop(SCENARIOS["perturbed"].replace(start="zero-error"))
    system, params, x0 = fast_inputs(cl)
    times = np.linspace(0.0, 5.0, 51)
    sol = system.integrate(params, x0, times)
    assert sol.status == STATUS_COMPLETED and sol.t_stop == 5.0
    assert sol.states.shape == (19, 51) and sol.nsteps > 0 and sol.njev == sol.nsteps
    # max |e_gamma_nor| is 0.107 over the run (regression value of both paths, the
    # largest normalized error with the Remark-5 defaults): a threshold of 0.1 stops
    # it at the crossing, t = 4.824 s (regression value).
    stopped = system.integrate(params, x0, times, threshold=0.1)
    assert stopped.status == "stopped"
    assert stopped.t_stop == pytest.approx(4.824, abs=1e-3)
    y = system.outputs(stopped.t_stop, stopped.state_stop, params)
    assert abs(y[list(system.output_labels).index("e_gamma_nor")]) == pytest.approx(
        0.1, abs=1e-9)
    assert stopped.time[-1] <= stopped.t_stop


def test_generated_source_prints_for_numba():
    source = fast_system().source.read_text()
    for token in ("Heaviside", "DiracDelta", "Derivative", "Not supported", "zoo", "nan"):
        assert token not in source
    assert "if" in source and "min(" in source  # Piecewise and Min/Max became code


def test_refused_inputs():
    with pytest.raises(ValueError, match="choking = 'table'"):
        fast_system(choking="table")
    table = ChokingTable(mach=(4.0, 12.0), alpha=(-0.1, 0.2), values=((1.0, 1.0), (1.0, 1.0)))
    cl = build_closed_loop(paper_scenario(), replace={"plant": ahv_plant(choking=table)})
    with pytest.raises(FastPathError, match="block .plant.: its formulation cannot be "
                                            "compiled .*ChokingTable is numeric only"):
        fast_inputs(cl)
    system, params, x0 = fast_inputs(build_closed_loop(paper_scenario()))
    with pytest.raises(ValueError, match="rtol = 0"):
        system.integrate(params, x0, [0.0, 1.0], rtol=0)
    with pytest.raises(ValueError, match="strictly increasing"):
        system.integrate(params, x0, [0.0, 0.0])
    with pytest.raises(ValueError, match=r"x0 has shape \(3,\)"):
        system.integrate(params, x0[:3], [0.0, 1.0])
    with pytest.raises(ValueError, match="missing"):
        system.params_vector({"mass": 1.0})
    # gamma(0) = 0.5 deg against gamma_ref(0) = 0 and beta_gamma(0) = 0.4 deg.
    with pytest.raises(ScenarioError, match="flight-path angle loop: initial error"):
        simulate_fast(paper_scenario(gamma0_deg=0.5))
    assert math.isinf(system.params_vector(
        dict(build_closed_loop(paper_scenario()).system.params))[
            system.param_names.index("alt_limit_dc")])


def test_reproduce_fast_end_to_end(tmp_path, capsys):
    from ahv_analysis.cli import main

    code = main(["reproduce", "--fast", "--duration", "2", "--out", str(tmp_path),
                 "--no-progress", "--json", "--set", "start=zero-error"])
    assert code == 0
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["completed"] and summary["all_bounds_held"]
    # max |e_V| / beta_V and |e_gamma| / beta_gamma over the first 2 s: 0.0275258 and
    # 0.0953163 from the reference path's reproduce --duration 2 (independent
    # formulation, Remark-5 defaults); the paths differ by 6e-6 and 3e-7 at
    # rtol = atol = 1e-6 (|e_V| ~ 0.1 ft/s against a tolerance ~6e-3 ft/s on V).
    assert summary["max_ratio_eV_betaV"] == pytest.approx(0.0275258, abs=2e-5)
    assert summary["max_ratio_egamma_betagamma"] == pytest.approx(0.0953163, abs=1e-6)
    assert json.loads(capsys.readouterr().out)["duration_s"] == 2.0


def test_failed_run_names_the_quantity_that_left_the_model_domain():
    # The compiled equations give NaN where math would raise: a failure's diagnostic
    # names the quantity at the last state.  Source: at 800 ft/s and 80,000 ft the free
    # stream is subsonic (Mach 0.818, speed of sound 977.6 ft/s), outside the choking
    # model's oblique-shock domain (model/domain.py).
    from ahv_analysis.simulation.fast.engine import _domain_note

    cl = build_closed_loop(paper_scenario(duration=1.0, n_points=11))
    system, params, x0 = fast_inputs(cl)
    assert _domain_note(system, params, x0) == ""
    x = x0.copy()
    x[list(system.state_labels).index("plant_V")] = 800.0
    note = _domain_note(system, params, x)
    assert "free-stream Mach = 0.8183 is not supersonic" in note
    assert "V = 800 ft/s, h = 80000 ft" in note
