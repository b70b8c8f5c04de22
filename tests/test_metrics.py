"""Run metrics located on the trajectory: between samples, on both paths, one set of keys."""

import ast
import math
import re
import types
from pathlib import Path

import control as ct
import numpy as np
import pytest

import ahv_analysis.metrics as metrics_module
from ahv_analysis.controllers.closedloop import (
    BOUND_THRESHOLD, build_closed_loop, check_initial_errors, stop_diagnostic)
from ahv_analysis.simulation.reference import simulate
from ahv_analysis.controllers.scenario import ScenarioError, paper_scenario
from ahv_analysis.controllers.trajectory import Trajectory
from ahv_analysis.metrics import METRIC_KEYS, METRICS, run_metrics, signal, signal_peak
from ahv_analysis.reporting.summary import summarize_run

PACKAGE = Path(metrics_module.__file__).parent


def _compare(a, b, rel=1e-3, abs_=1e-9):
    for key in METRIC_KEYS:
        if key == "wall_time_s":   # a measurement, not a result
            continue
        x, y = a[key], b[key]
        if isinstance(x, float) and isinstance(y, float):
            assert x == pytest.approx(y, rel=rel, abs=abs_), key
        elif key == "fer_saturation_intervals_s":
            assert len(x) == len(y), key
            np.testing.assert_allclose(x, y, rtol=rel, atol=abs_, err_msg=key)
        else:
            assert x == y, key


# -- the module: one table of keys, below simulation and reporting -------------------

def test_docstring_table_lists_every_metric_once():
    doc = metrics_module.__doc__
    table = doc[doc.index("Keys (units"):doc.index("A metric is one entry")]
    keys = re.findall(r"^``(\w+)``", table, flags=re.MULTILINE)
    assert tuple(keys) == METRIC_KEYS
    assert len(set(METRIC_KEYS)) == len(METRIC_KEYS) == len(METRICS)


def _imports(path):
    tree = ast.parse(path.read_text())
    names = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.module:
            names.add(node.module)
        elif isinstance(node, ast.Import):
            names.update(a.name for a in node.names)
    return names


def test_layering_of_the_metrics_module():
    above = ("simulation", "reporting", "comparison", "certify", "commands")
    for module in _imports(PACKAGE / "metrics.py") | _imports(
            PACKAGE / "controllers" / "trajectory.py"):
        assert not any(module.startswith(f"ahv_analysis.{a}") for a in above), module
    for path in (*sorted((PACKAGE / "simulation" / "montecarlo").glob("*.py")),
                 PACKAGE / "simulation" / "sweeps.py"):
        assert not any(m.startswith("ahv_analysis.reporting") for m in _imports(path)), path


def test_summary_keeps_its_keys_and_adds_the_table():
    from ahv_analysis.simulation.montecarlo import METRIC_COLUMNS

    old = ("t_precision_V_s", "final_abs_eV_ftps", "max_ratio_eV_betaV",
           "max_ratio_egamma_betagamma", "max_ratio_ealpha_betaalpha", "max_ratio_eQ_betaQ",
           "alpha_band_margin_deg", "fer_saturated", "fer_saturation_end_s",
           "final_V_error_ftps", "final_h_error_ft", "max_abs_delta_c_deg",
           "max_abs_delta_e_deg", "surface_limit_deg", "surface_limit_exceeded",
           "all_bounds_held", "completed", "diagnostic", "duration_s", "nfev",
           "wall_time_s")
    assert set(old) <= set(METRIC_KEYS)
    # the Monte Carlo columns of before are still columns, with the same types
    before = {"fer_saturated": "bool_", "surface_limit_exceeded": "bool_",
              "all_bounds_held": "bool_", "completed": "bool_", "nfev": "int64"}
    for key in set(old) - {"diagnostic", "wall_time_s"}:
        assert METRIC_COLUMNS[key] == before.get(key, "float64"), key


# -- analytic signals on a coarse step grid ---------------------------------------------

def _analytic_result(step_times, scenario):
    """A run whose outputs are analytic functions of time (no states), measured through
    the interpolant only: the step grid is coarse and misses every extremum."""
    labels = ["V", "V_ref", "V_des", "h", "h_ref", "gamma", "gamma_ref", "alpha",
              "delta_c", "delta_e", "Phi_com", "Phi_choke", "Phi"]
    b = scenario.beta_gamma

    def outputs(t):
        beta_g = (b.w0 - b.winf) * np.exp(-b.tau * t) + b.winf   # eq. (16), written out
        nom = math.radians(scenario.alpha_nom_a_deg) * np.exp(
            -scenario.alpha_nom_rate * t) + math.radians(scenario.alpha_nom_b_deg)
        y = {"V": 6000.0 + 10.0 * np.exp(-t), "V_ref": np.full_like(t, 6000.0),
             "V_des": np.full_like(t, 6000.0), "h": 80000.0 + 3.0 * np.sin(t),
             "h_ref": np.full_like(t, 80000.0),
             "gamma": 1.2 * beta_g * np.sin(t), "gamma_ref": np.zeros_like(t),
             "alpha": nom + 0.001, "delta_c": 0.1 * np.cos(t),
             "delta_e": 0.3 * np.sin(2 * np.pi * t / 4), "Phi_com": 0.5 + 0.3 * np.sin(t),
             "Phi_choke": np.full_like(t, 0.7), "Phi": np.minimum(0.5 + 0.3 * np.sin(t), 0.7)}
        return np.array([y[k] for k in labels])

    traj = Trajectory(step_times, np.zeros((0, len(step_times))), lambda t: np.zeros((0, t.size)),
                      lambda t, x: outputs(t), [], labels, "analytic")
    resp = ct.TimeResponseData(step_times, outputs(np.asarray(step_times)),
                               np.zeros((0, len(step_times))), np.zeros((0, len(step_times))),
                               output_labels=labels, state_labels=[], input_labels=[],
                               issiso=False)
    cl = types.SimpleNamespace(scenario=scenario, plant_set={"Phi_cool": 0.01})
    return types.SimpleNamespace(response=resp, closed_loop=cl, completed=True,
                                 diagnostic=None, wall_time_s=0.0, nfev=0, trajectory=traj)


def test_metrics_locate_analytic_extrema_and_crossings_between_steps():
    s = paper_scenario(duration=10.0)
    steps = np.arange(0.0, 10.0, 0.65)      # 0, 0.65, ..., 9.75: misses the peaks
    steps = np.append(steps, 10.0)
    m = run_metrics(_analytic_result(steps, s))
    # peaks of 0.3 sin(pi t / 2) and 0.1 cos t (analytic: 0.3 rad, 0.1 rad)
    assert m["max_abs_delta_e_deg"] == pytest.approx(math.degrees(0.3), rel=1e-7)
    assert m["max_abs_delta_c_deg"] == pytest.approx(math.degrees(0.1), rel=1e-7)
    assert m["max_abs_h_error_ft"] == pytest.approx(3.0, rel=1e-7)
    assert m["max_Phi_com"] == pytest.approx(0.8, rel=1e-7)
    # |e_V| = 10 exp(-t) < 5 ft/s for t > ln 2 (analytic)
    assert m["t_precision_V_s"] == pytest.approx(math.log(2.0), abs=1e-8)
    # |e_gamma| / beta_gamma = 1.2 |sin t|: first reaches 1 at asin(1/1.2) (analytic)
    assert m["first_breach_gamma_s"] == pytest.approx(math.asin(1 / 1.2), abs=1e-8)
    assert m["max_ratio_egamma_betagamma"] == pytest.approx(1.2, rel=1e-7)
    assert m["first_breach_V_s"] is None and m["all_bounds_held"] is False
    # alpha = alpha_nom + 0.001 rad; the band's half-width decreases, so the margin is
    # the half-width at 10 s less 0.001 rad (eq. (16) at t = 10 s)
    bg, ba = s.beta_gamma, s.beta_alpha
    half = sum((p.w0 - p.winf) * math.exp(-p.tau * 10.0) + p.winf for p in (bg, ba))
    assert m["alpha_band_margin_deg"] == pytest.approx(math.degrees(half - 0.001), rel=1e-9)
    # 0.5 + 0.3 sin t > 0.7 + 1e-9 on (a, pi - a) and (2 pi + a, 3 pi - a),
    # a = asin((0.2 + 1e-9) / 0.3) (analytic)
    a = math.asin((0.2 + 1e-9) / 0.3)
    np.testing.assert_allclose(m["fer_saturation_intervals_s"],
                               [[a, math.pi - a], [2 * math.pi + a, 3 * math.pi - a]],
                               atol=1e-8)
    assert m["fer_saturation_end_s"] == pytest.approx(3 * math.pi - a, abs=1e-8)
    assert m["fer_saturation_time_s"] == pytest.approx(2 * (math.pi - 2 * a), abs=2e-8)
    # sampled on the same steps, the peaks are lower: the location is what finds them
    assert np.degrees(np.max(np.abs(signal(_analytic_result(steps, s).response,
                                           "delta_e")))) < 0.99 * math.degrees(0.3)


def test_signal_peak_after_a_time():
    s = paper_scenario(duration=10.0)
    steps = np.append(np.arange(0.0, 10.0, 0.65), 10.0)
    r = _analytic_result(steps, s)
    # max |0.1 cos t| over t >= 4: at t = 2 pi (analytic)
    assert signal_peak(r, ["delta_c"], after=4.0) == pytest.approx(0.1, rel=1e-7)
    # over t >= 9.5: |cos t| decreasing towards 3 pi = 9.42 ... so the peak is at 9.5
    assert signal_peak(r, ["delta_c"], after=9.5) == pytest.approx(0.1 * abs(math.cos(9.5)),
                                                                   rel=1e-9)
    assert signal_peak(r, ["delta_c"], after=11.0) == 0.0


# -- the simulated run: independent of the output grid, the true peak ------------------

@pytest.fixture(scope="module")
def fast_runs():
    fast = pytest.importorskip("ahv_analysis.simulation.fast")
    # the zero-error start: its millisecond transient is a peak between samples
    return {n: fast.simulate_fast(paper_scenario(n_points=n, start="zero-error"))
            for n in (26, 2501)}


def test_fast_path_metrics_do_not_depend_on_the_output_grid(fast_runs):
    a, b = (run_metrics(fast_runs[n]) for n in (26, 2501))
    _compare(a, b)


def test_default_run_reports_the_elevator_peak_between_samples(fast_runs):
    run = fast_runs[2501]
    m = summarize_run(run)
    # The 0.1-s samples of the default reproduce run show 18.34 deg ...
    sampled = math.degrees(np.max(np.abs(signal(run.response, "delta_e"))))
    assert sampled == pytest.approx(18.34, abs=0.01)
    # ... the elevator passes 26.47 deg 5.7 ms after t = 0.  Source: the reference path
    # (Radau, cubic Hermite) gives 26.46696 deg at 5.7181 ms, this Rodas5P run
    # 26.46691 deg at 5.7179 ms (two integrators; see test_reference_path_...), with the
    # Remark-5 velocity constants of the paper scenario.
    assert m["max_abs_delta_e_deg"] == pytest.approx(26.4669, abs=5e-4)
    assert m["t_max_abs_delta_e_s"] == pytest.approx(0.005717, abs=2e-6)
    # The located peak is the maximum of the interpolant: a brute-force grid of 20001
    # points over the first 20 ms neither exceeds it nor falls short by more than
    # its resolution.
    t = np.linspace(0.0, 0.02, 20001)
    labels = list(run.trajectory.output_labels)
    fine = math.degrees(np.max(np.abs(run.trajectory.outputs(t)[labels.index("delta_e")])))
    assert fine <= m["max_abs_delta_e_deg"] + 1e-9
    assert fine == pytest.approx(m["max_abs_delta_e_deg"], abs=1e-6)


def test_batched_peaks_match_an_independent_optimiser(fast_runs):
    # Source: an independent formulation of each peak, scipy's bounded scalar search
    # (xatol 1e-7 of the bracket) on the same interpolant around every local maximum of
    # the step values of the first 0.5 s, against the zooming grid and its parabola.
    from scipy.optimize import minimize_scalar

    from ahv_analysis.metrics import RunView, _abs_out

    run = fast_runs[2501]
    view = RunView(run)
    t = view.t
    for name in ("delta_e", "delta_c", "e_Q_nor", "Phi_com"):
        fn = _abs_out(name)
        v = view.at_steps(fn)
        first = t <= 0.5
        best = float(np.max(v[first]))
        for i in np.nonzero((v[1:-1] >= v[:-2]) & (v[1:-1] >= v[2:]) & first[1:-1])[0] + 1:
            lo, hi = t[i - 1], t[i + 1]
            res = minimize_scalar(lambda s, fn=fn: -view.at(fn, s)[0], bounds=(lo, hi),
                                  method="bounded", options={"xatol": 1e-7 * (hi - lo)})
            best = max(best, -float(res.fun))
        found, when = view.peak(fn)
        if when <= 0.5:
            assert found >= best * (1 - 1e-10), name
            assert found == pytest.approx(best, rel=1e-9), name


def test_run_metrics_locates_every_peak_in_one_batch(fast_runs, monkeypatch):
    # The metrics ask for their peaks one by one; run_metrics defers them and locates
    # them together: one zoom over every bracket of every signal, the same numbers as
    # peaks located one at a time.
    from ahv_analysis.metrics import RunView

    calls = []
    original = RunView._zoom_max

    def counting(self, fns, brackets):
        calls.append(len(fns))
        return original(self, fns, brackets)

    monkeypatch.setattr(RunView, "_zoom_max", counting)
    run = fast_runs[2501]
    batched = run_metrics(run)
    assert len(calls) == 1 and calls[0] >= 10
    calls.clear()
    view = RunView(run)
    one_by_one = {}
    for m in METRICS:
        if view.has(*m.needs):
            one_by_one[m.key] = m.compute(view, {"surface_limit_deg": None})
    assert len(calls) >= 10
    for key, value in one_by_one.items():
        if key != "wall_time_s":
            assert batched[key] == value, key


def test_fast_trajectory_is_the_solution_at_the_samples(fast_runs):
    run = fast_runs[2501]
    x, y = run.trajectory.evaluate(run.response.time)
    # the samples come from the same dense output: equal to rounding
    np.testing.assert_allclose(x, run.response.states, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(y, run.response.outputs, rtol=1e-10, atol=1e-10)
    assert run.trajectory.t_end == 250.0
    assert run.trajectory.step_times.size > 1000     # ~3000 accepted steps


@pytest.fixture(scope="module")
def reference_runs():
    # 0.5 s covers the elevator peak (5.7 ms) and the first FER saturation (to 4.7 ms)
    # the zero-error start, whose millisecond transient these values describe
    return {n: simulate(build_closed_loop(paper_scenario(duration=0.5, n_points=n,
                                                         start="zero-error")))
            for n in (26, 2501)}


def test_reference_path_metrics_do_not_depend_on_the_output_grid(reference_runs):
    a, b = (run_metrics(reference_runs[n]) for n in (26, 2501))
    _compare(a, b)


def test_reference_path_agrees_with_the_fast_path(reference_runs):
    fast = pytest.importorskip("ahv_analysis.simulation.fast")
    ref = run_metrics(reference_runs[26])
    fst = run_metrics(fast.simulate_fast(paper_scenario(duration=0.5, n_points=26,
                                                        start="zero-error")))
    # Radau and Rodas5P at rtol = atol = 1e-6, two interpolants: located values agree
    # to 1e-4 relative (totals over the steps are not compared: the steps differ)
    for key in ("max_abs_delta_e_deg", "t_max_abs_delta_e_s", "max_abs_delta_c_deg",
                "max_ratio_egamma_betagamma", "max_ratio_eQ_betaQ",
                "alpha_band_margin_deg", "fer_saturation_end_s", "max_Phi_com"):
        assert ref[key] == pytest.approx(fst[key], rel=1e-4), key
    # e_V = V - V_ref is a difference of two ~6000 ft/s signals, each carrying the
    # integrators' rtol * V ~ 6e-3 ft/s: its ratio to beta_V (~50 ft/s) agrees to 1e-4
    # absolute (seen: 6e-6), not relative (the ratio is only 0.024 here)
    assert ref["max_ratio_eV_betaV"] == pytest.approx(fst["max_ratio_eV_betaV"], abs=1e-4)
    assert ref["max_abs_delta_e_deg"] == pytest.approx(26.4669, abs=5e-4)


def test_reference_trajectory_matches_the_solver_samples(reference_runs):
    # The cubic Hermite interpolant (O(h^4)) against Radau's own dense output at the
    # samples: agreement at the level of the tolerances (1e-6 relative + 1e-6).
    run = reference_runs[2501]
    x = run.trajectory.states(run.response.time)
    scale = np.maximum(np.max(np.abs(run.response.states), axis=1, keepdims=True), 1.0)
    assert np.max(np.abs(x - run.response.states) / scale) < 1e-5


# -- one initial-error check and one stop diagnostic -------------------------------------

def test_initial_error_check_is_shared():
    labels = ["e_V_nor", "e_V", "beta_V"]
    check_initial_errors(labels, [0.5, 25.0, 50.0])
    with pytest.raises(ScenarioError, match=r"velocity loop: initial error \|e_V\(0\)\| = 60 "
                                            r"ft/s is not below its bound beta_V\(0\) = 50"):
        check_initial_errors(labels, [1.2, 60.0, 50.0])
    # the same refusal from both paths (gamma0 = 0.5 deg against beta_gamma(0) = 0.4 deg)
    with pytest.raises(ScenarioError, match="flight-path angle loop: initial error"):
        simulate(build_closed_loop(paper_scenario(gamma0_deg=0.5, duration=0.1)))


def test_stop_diagnostic_names_the_largest_error():
    labels = ["e_V_nor", "e_V", "beta_V", "e_Q_nor", "e_Q", "beta_Q"]
    y = [0.2, 1.0, 5.0, -BOUND_THRESHOLD, -0.0999, 0.1]
    d = stop_diagnostic(labels, 0.25, y)
    assert (d["loop"], d["signal"], d["time"]) == ("pitch rate", "e_Q_nor", 0.25)
    assert d["value"] == -0.0999 and d["bound"] == 0.1
    assert d["message"].startswith("pitch rate loop: |e_Q_nor| reached 0.9990 at t = 0.2500 s")
