"""The paper's 250-s scenario on both simulation paths, side by side (issue 5, item 3).

Usage::

    python benchmarks/bench_simulation.py [--json] [--duration S] [--cold] [--repeat N]

Keys of the JSON output (stable):

=========================  ==================================================================
key                        meaning
=========================  ==================================================================
``scenario``               ``"paper"`` (Sect. 4, perturbed, seed 2020) and its ``duration_s``
``rtol``, ``atol``         tolerances of both paths (the scenario's)
``reference_path_s``       wall time of the python-control path (Radau), one run [s]
``reference_nfev``         its right-hand-side evaluations
``fast_path_s``            wall time of the fast path, best of ``--repeat`` runs, integration
                           and outputs, compile excluded [s]
``fast_nfev``              its right-hand-side evaluations (Jacobian evaluations included)
``fast_setup_s``           first call in this process: code generation and compilation when
                           the cache is cold, loading the cached machine code when warm [s]
``cache``                  ``"cold"`` (``--cold``: an empty cache folder) or ``"warm"``
``speedup``                ``reference_path_s / fast_path_s``
``realtime_factor``        simulated seconds per wall second of the fast path
``max_rel_diff``           largest ``|fast - reference|`` over every state and output at the
                           sample times, relative to that signal's largest ``|reference|``
``max_rel_diff_signal``    the signal where it occurs
``rel_diff_by_signal``     the same measure for every signal
``compiled_iosys_path_s``  wall time of ``control.input_output_response`` on the compiled
                           closed loop as one ``NonlinearIOSystem`` (``compiled_iosys``),
                           with the reference's solver and tolerances and the exact
                           Jacobian (``solve_ivp_kwargs={"jac": sys.jacobian}``) [s]
``compiled_iosys_speedup`` ``reference_path_s / compiled_iosys_path_s`` (target >= 10)
``compiled_iosys_max_rel_diff``  its agreement with the reference path (measure above),
                           and ``compiled_iosys_max_rel_diff_signal`` the signal
``compiled_iosys_fd_path_s``  the same without the Jacobian (the solver differences
                           ``f``, as it does for the reference path) [s]
``fast_controllers``       per baseline controller (``log_ppc``, ``lqr``, ``abs``, flown by
                           ``replace=`` and compiled through the same wiring): its 250-s run
                           compiled against its python-control run, ``{"reference_path_s",
                           "fast_path_s", "speedup", "max_rel_diff", "max_rel_diff_signal",
                           "completed", "target_met"}`` (target ``speedup >= 50``);
                           ``--no-controllers`` leaves it out
``reference_steps``        accepted solver steps of each path (the trajectory the metrics
``fast_steps``             read)
``metrics_reference_s``    wall time of ``ahv_analysis.metrics.run_metrics`` on each run [s]:
``metrics_fast_s``         the peaks, margins and crossings located on the trajectory
``metrics_max_rel_diff``   largest relative difference between the paths over the located
                           metrics (peaks, ratios, margin, end of FER saturation)
``metrics_max_rel_diff_key`` the metric where it occurs
``targets``                ``speedup >= 100``, ``realtime_factor >= 1000``, reference < 20 s,
                           ``compiled_iosys_speedup >= 10``
``targets_met``            each target's outcome
``machine``                platform, processor, CPU count, Python, numba
=========================  ==================================================================

At the scenario's tolerances (1e-6) both integrators carry global errors of ~1e-4 of
the smallest signals' scales (the adaptive estimate ``theta_hat``, whose scale is 0.03
with ``atol = 1e-6``); ``tests/test_fast_path.py`` checks 2e-6 agreement at tight
tolerances on a 2-s horizon.
"""

import argparse
import json
import os
import platform
import sys
import tempfile
import time

import numpy as np

TARGETS = {"speedup": 100.0, "realtime_factor": 1000.0, "reference_path_s": 20.0,
           "controller_speedup": 50.0, "compiled_iosys_speedup": 10.0}
BASELINES = ("log_ppc", "lqr", "abs")


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true", help="print the JSON record only")
    parser.add_argument("--duration", type=float, default=250.0, metavar="S",
                        help="simulated time [s] (default 250)")
    parser.add_argument("--cold", action="store_true",
                        help="generate and compile into an empty cache folder (measures "
                             "the first run of a clean checkout)")
    parser.add_argument("--repeat", type=int, default=3, metavar="N",
                        help="fast-path runs, the best is reported (default 3)")
    parser.add_argument("--no-controllers", action="store_true",
                        help="skip the baseline controllers (fast_controllers)")
    args = parser.parse_args(argv)
    if not args.duration > 0:
        parser.error(f"--duration {args.duration!r}: must be > 0")
    if args.repeat < 1:
        parser.error(f"--repeat {args.repeat!r}: must be >= 1")
    if args.cold:
        os.environ["AHV_ANALYSIS_CACHE"] = tempfile.mkdtemp(prefix="ahv-fast-cache-")
    record = run_benchmark(args.duration, repeat=args.repeat,
                           cache="cold" if args.cold else "warm",
                           controllers=not args.no_controllers)
    if args.json:
        print(json.dumps(record, indent=2))
    else:
        for key, value in record.items():
            if key != "rel_diff_by_signal":
                print(f"{key:22s} {value}")
    met = all(record["targets_met"].values()) and all(
        c["target_met"] for c in record.get("fast_controllers", {}).values())
    return 0 if met else 1


def _agreement(reference, fast):
    """``(max_rel_diff, its signal, {signal: rel_diff})`` of two runs (module docstring)."""
    if reference.response.time.size != fast.response.time.size:
        raise RuntimeError(f"the paths stopped at different times: reference "
                           f"{reference.response.time[-1]} s, fast "
                           f"{fast.response.time[-1]} s")
    labels, diffs = [], []
    for kind in ("states", "outputs"):
        ref = np.asarray(getattr(reference.response, kind))
        new = np.asarray(getattr(fast.response, kind))
        scale = np.max(np.abs(ref), axis=1)
        scale[scale == 0.0] = 1.0
        diffs.extend(np.max(np.abs(new - ref), axis=1) / scale)
        labels.extend(getattr(reference.response, f"{kind[:-1]}_labels"))
    worst = int(np.argmax(diffs))
    return float(diffs[worst]), labels[worst], {k: float(v) for k, v in zip(labels, diffs)}


def controller_benchmark(name, scenario, *, repeat):
    """One baseline's compiled 250-s run against its python-control run."""
    from ahv_analysis.comparison.controllers import get_controller
    from ahv_analysis.controllers.closedloop import build_closed_loop
    from ahv_analysis.simulation.reference import simulate
    from ahv_analysis.simulation.fast import simulate_fast

    spec = get_controller(name)
    cl = build_closed_loop(scenario, replace=spec.blocks(scenario))
    simulate_fast(cl, duration=min(1.0, scenario.duration), n_points=11,
                  monitor=spec.monitored)  # generation and compilation
    fast = min((simulate_fast(cl, monitor=spec.monitored) for _ in range(repeat)),
               key=lambda r: r.wall_time_s)
    reference = simulate(cl, monitor=spec.monitored)
    diff, signal, _ = _agreement(reference, fast)
    speedup = reference.wall_time_s / fast.wall_time_s
    return {"reference_path_s": reference.wall_time_s, "fast_path_s": fast.wall_time_s,
            "speedup": speedup, "max_rel_diff": diff, "max_rel_diff_signal": signal,
            "completed": {"reference": bool(reference.completed),
                          "fast": bool(fast.completed)},
            "target_met": speedup >= TARGETS["controller_speedup"]}


def compiled_iosys_benchmark(cl):
    """``control.input_output_response`` on the compiled closed loop, as a user calls it.

    The reference path's solver (the scenario's ``method``) and tolerances, the same
    sample times and initial state; once with the exact Jacobian, once without.
    Returns ``{"jacobian": run, "differenced": run}``, each with ``response`` and
    ``wall_time_s``.
    """
    import types

    import control as ct

    from ahv_analysis.simulation.fast import compiled_iosys

    s = cl.scenario
    system = compiled_iosys(cl)
    timepts = np.linspace(0.0, s.duration, s.n_points)
    ct.input_output_response(system, timepts[:2], 0.0, cl.x0)  # load the compiled code
    runs = {}
    for name, extra in (("jacobian", {"jac": system.jacobian}), ("differenced", {})):
        start = time.perf_counter()
        resp = ct.input_output_response(
            system, timepts, 0.0, cl.x0, solve_ivp_method=s.method,
            solve_ivp_kwargs={"rtol": s.rtol, "atol": s.atol, **extra})
        runs[name] = types.SimpleNamespace(response=resp,
                                           wall_time_s=time.perf_counter() - start)
    return runs


def run_benchmark(duration, *, repeat, cache, controllers=True):
    """Both paths on the paper's scenario; returns the record of the module docstring."""
    import numba

    from ahv_analysis.controllers.closedloop import build_closed_loop
    from ahv_analysis.simulation.reference import simulate
    from ahv_analysis.simulation.fast import simulate_fast
    from ahv_analysis.controllers.scenario import paper_scenario

    scenario = paper_scenario(duration=duration,
                              n_points=max(2, int(round(duration * 10)) + 1))
    start = time.perf_counter()
    simulate_fast(scenario.replace(duration=min(1.0, duration), n_points=11))
    setup = time.perf_counter() - start
    fast_runs = [simulate_fast(scenario) for _ in range(repeat)]
    fast = min(fast_runs, key=lambda r: r.wall_time_s)

    cl = build_closed_loop(scenario)
    reference = simulate(cl)
    diff, signal, by_signal = _agreement(reference, fast)
    iosys = compiled_iosys_benchmark(cl)
    iosys_diff, iosys_signal, _ = _agreement(reference, iosys["jacobian"])

    from ahv_analysis.metrics import run_metrics

    measured = {}
    for name, run in (("reference", reference), ("fast", fast)):
        start = time.perf_counter()
        measured[name] = run_metrics(run)
        measured[f"{name}_s"] = time.perf_counter() - start
    located = ("max_ratio_eV_betaV", "max_ratio_egamma_betagamma", "max_ratio_eQ_betaQ",
               "alpha_band_margin_deg", "max_abs_delta_c_deg", "max_abs_delta_e_deg",
               "max_abs_h_error_ft", "fer_saturation_end_s")
    metric_diffs = {k: abs(measured["fast"][k] - measured["reference"][k])
                    / abs(measured["reference"][k]) for k in located}
    worst_metric = max(metric_diffs, key=metric_diffs.get)
    record = {
        "scenario": "paper", "duration_s": duration,
        "rtol": scenario.rtol, "atol": scenario.atol,
        "reference_path_s": reference.wall_time_s, "reference_nfev": reference.nfev,
        "fast_path_s": fast.wall_time_s, "fast_nfev": fast.nfev,
        "fast_setup_s": setup, "cache": cache,
        "speedup": reference.wall_time_s / fast.wall_time_s,
        "realtime_factor": duration / fast.wall_time_s,
        "max_rel_diff": diff, "max_rel_diff_signal": signal,
        "rel_diff_by_signal": by_signal,
        "compiled_iosys_path_s": iosys["jacobian"].wall_time_s,
        "compiled_iosys_speedup": reference.wall_time_s / iosys["jacobian"].wall_time_s,
        "compiled_iosys_max_rel_diff": iosys_diff,
        "compiled_iosys_max_rel_diff_signal": iosys_signal,
        "compiled_iosys_fd_path_s": iosys["differenced"].wall_time_s,
        "reference_steps": int(reference.trajectory.step_times.size - 1),
        "fast_steps": int(fast.trajectory.step_times.size - 1),
        "metrics_reference_s": measured["reference_s"], "metrics_fast_s": measured["fast_s"],
        "metrics_max_rel_diff": float(metric_diffs[worst_metric]),
        "metrics_max_rel_diff_key": worst_metric,
        "completed": {"reference": bool(reference.completed),
                      "fast": bool(fast.completed)},
        "targets": {"speedup_min": TARGETS["speedup"],
                    "realtime_factor_min": TARGETS["realtime_factor"],
                    "reference_path_s_max": TARGETS["reference_path_s"],
                    "controller_speedup_min": TARGETS["controller_speedup"],
                    "compiled_iosys_speedup_min": TARGETS["compiled_iosys_speedup"]},
    }
    record["targets_met"] = {
        "speedup": record["speedup"] >= TARGETS["speedup"],
        "realtime_factor": record["realtime_factor"] >= TARGETS["realtime_factor"],
        "reference_path_s": record["reference_path_s"] < TARGETS["reference_path_s"],
        "compiled_iosys_speedup":
            record["compiled_iosys_speedup"] >= TARGETS["compiled_iosys_speedup"],
    }
    if controllers:
        record["fast_controllers"] = {
            name: controller_benchmark(name, scenario, repeat=repeat) for name in BASELINES}
    record["machine"] = {
        "platform": platform.platform(), "processor": platform.processor(),
        "cpu_count": os.cpu_count(), "python": sys.version.split()[0],
        "numba": numba.__version__,
    }
    return record


if __name__ == "__main__":
    sys.exit(main())
