"""The one entry point to fly a run (``ahv_analysis.simulation.run``).

Expected values are the runs of the paths ``fly`` replaces, flown here beside it: the
closed loop built by hand and integrated by ``simulate`` / ``simulate_fast``.  The
python-control and compiled runs of one draw agree to ~1e-6 of each signal's scale at
tight tolerances (``test_one_wiring.py``); equal inputs give equal numbers exactly.
"""

import numpy as np
import pytest

from ahv_analysis.controllers.closedloop import RunResult, build_closed_loop
from ahv_analysis.simulation.reference import simulate
from ahv_analysis.controllers.scenario import paper_scenario, parameter_sets
from ahv_analysis.metrics import run_metrics
from ahv_analysis.simulation.fast import compile_closed_loop, simulate_fast
from ahv_analysis.simulation.engines import RESOLVED, resolve_engine
from ahv_analysis.simulation.run import fly, fly_compiled

SHORT = paper_scenario(duration=1.0, n_points=101)


def _deviated_set(scenario, factor=1.15):
    nominal = parameter_sets(scenario)[0]
    return nominal.with_overrides({"CL_alpha": nominal["CL_alpha"] * factor,
                                   "CM_de": nominal["CM_de"] * factor}, source="test")


def test_fly_is_the_closed_loop_flown_on_each_engine():
    ref = fly(SHORT, engine="reference")
    by_hand = simulate(build_closed_loop(SHORT))
    np.testing.assert_array_equal(ref.response.states, by_hand.response.states)
    fast = fly(SHORT, engine="fast")
    np.testing.assert_array_equal(fast.response.states, simulate_fast(SHORT).response.states)
    assert isinstance(ref, RunResult) and isinstance(fast, RunResult)


def test_plant_set_flies_given_coefficients_alike_on_both_engines_without_mutation():
    tight = SHORT.replace(rtol=1e-9, atol=1e-9)
    pset = _deviated_set(tight)
    before = fly(tight, engine="fast")
    fast = fly(tight, engine="fast", plant_set=pset)
    ref = fly(tight, engine="reference", plant_set=pset)
    assert fast.closed_loop.plant_set is pset and ref.closed_loop.plant_set is pset
    assert ref.closed_loop.system.params["CL_alpha"] == pset["CL_alpha"]
    # and it is the run of the loop built on that set, to the bit
    built = simulate_fast(build_closed_loop(tight, plant_set=pset))
    np.testing.assert_array_equal(fast.response.states, built.response.states)
    # the compiled run flies the scenario's own loop with the set's parameter vector:
    # that loop's parameters stay the scenario's draw
    assert fast.closed_loop.system.params["CL_alpha"] == \
        parameter_sets(tight)[1]["CL_alpha"] != pset["CL_alpha"]
    # the two engines fly the same plant: at tolerances 1e-9 they agree within 1e-4 of
    # each state's scale (7e-4 at 1e-6), while the deviation moves the run by 45 %
    scale = np.max(np.abs(ref.response.states), axis=1)
    scale[scale == 0.0] = 1.0
    gap = np.max(np.abs(fast.response.states - ref.response.states), axis=1) / scale
    moved = np.max(np.abs(fast.response.states - before.response.states), axis=1) / scale
    assert np.max(gap) < 1e-4 and np.max(moved) > 0.1
    # nothing was changed in place: the default run again gives the same numbers
    np.testing.assert_array_equal(fly(tight, engine="fast").response.states,
                                  before.response.states)


def test_fly_compiled_is_fly_on_the_fast_engine():
    # What a Monte Carlo worker flies on plain arrays, against fly with the same set.
    pset = parameter_sets(SHORT, seed=11)[1]
    full = fly(SHORT, engine="fast", plant_set=pset)
    cl = build_closed_loop(SHORT)
    fast = compile_closed_loop(cl.system)
    arrays = fly_compiled(fast, SHORT, pset, base_params=cl.system.params, template=cl.x0,
                          times=np.linspace(0.0, SHORT.duration, SHORT.n_points),
                          monitor=True)
    assert isinstance(arrays, RunResult) and arrays.response is None
    assert arrays.completed == full.completed
    np.testing.assert_array_equal(arrays.trajectory.step_states, full.trajectory.step_states)
    keys = ("max_ratio_eV_betaV", "max_ratio_egamma_betagamma", "final_abs_eV_ftps")
    assert run_metrics(arrays, keys) == run_metrics(full, keys)


def test_a_baseline_flies_through_its_registry_entry():
    from ahv_analysis.baselines.registry import get_controller

    spec = get_controller("lqr")
    by_hand = simulate(build_closed_loop(SHORT, replace=spec.blocks(SHORT)),
                       monitor=spec.monitored)
    run = fly(SHORT, controller="lqr", engine="reference")
    np.testing.assert_array_equal(run.response.states, by_hand.response.states)


def test_engine_and_controller_refusals():
    assert {"fast", "reference"} <= set(RESOLVED)
    assert resolve_engine("reference") == "reference"
    with pytest.raises(ValueError, match=r"engine = 'warp'"):
        fly(SHORT, engine="warp")
    with pytest.raises(ValueError, match=r"controller 'nope' is unknown"):
        fly(SHORT, controller="nope")
