"""The three engines of a closed-loop run, by one set of names (issue 22, item 1).

``reference`` (python-control over the Python blocks) is the independent formulation:
it evaluates the model and the laws numerically block by block through
python-control's wiring, while ``compiled-iosys`` (python-control over the generated,
numba-compiled closed loop) and ``fast`` (the same compiled code under Rodas5P) run
code generated symbolically.  The stated agreement is
:data:`ahv_analysis.simulation.engines.AGREEMENT_REL` on a short paper run at the
scenario's tolerances (rtol = atol = 1e-6): measured 4e-5 (compiled-iosys) and 5e-4
(fast) on a 10-s run, both on ``eta2_dot``, 2026-12-24.
"""

import json

import control as ct
import numpy as np
import pytest

from ahv_analysis.cli import build_parser, main
from ahv_analysis.controllers.closedloop import build_closed_loop
from ahv_analysis.simulation.reference import simulate
from ahv_analysis.controllers.scenario import paper_scenario
from ahv_analysis.simulation.engines import (AGREEMENT_REL, ENGINES, RESOLVED,
                                             resolve_engine, simulate_with)
from ahv_analysis.simulation.fast import compiled_iosys

SHORT = paper_scenario(duration=5.0, n_points=51)
# Surfaces limited to 12 deg against a 12.02 deg elevator trim: the pitch-rate error
# reaches its bound at t = 0.05095 s (tests/test_fast_path.py).
# (the zero-error start: no consistent start exists below the trim elevator)
STOPPING = paper_scenario(limit_surfaces=True, surface_limit_deg=12.0, start="zero-error",
                          duration=0.2,
                          n_points=201)


def _relative(new, ref):
    scale = np.maximum(np.max(np.abs(ref), axis=1), 1e-12)
    return np.max(np.abs(new - ref), axis=1) / scale


@pytest.fixture(scope="module")
def runs():
    return {name: simulate_with(build_closed_loop(SHORT), name) for name in RESOLVED}


def test_the_three_engines_agree_on_a_short_run(runs):
    ref = runs["reference"].response
    for name in ("compiled-iosys", "fast"):
        run = runs[name]
        assert run.completed and run.diagnostic is None
        resp = run.response
        assert list(resp.output_labels) == list(ref.output_labels)
        assert list(resp.state_labels) == list(ref.state_labels)
        np.testing.assert_array_equal(resp.time, ref.time)
        rel = _relative(resp.outputs, ref.outputs)
        worst = ref.output_labels[int(np.argmax(rel))]
        assert rel.max() < AGREEMENT_REL, (name, worst, rel.max())
        assert run.nfev > 0 and run.trajectory is not None
    # the compiled system is python-control's integration of the same problem: the
    # same solver sees a problem that differs by rounding and by the exact Jacobian
    assert runs["compiled-iosys"].response.title == ref.title


def test_compiled_iosys_stops_at_the_bound_as_the_reference():
    ref = simulate(build_closed_loop(STOPPING))
    new = simulate_with(build_closed_loop(STOPPING), "compiled-iosys")
    assert not ref.completed and not new.completed
    assert new.diagnostic["loop"] == ref.diagnostic["loop"] == "pitch rate"
    assert new.diagnostic["signal"] == "e_Q_nor"
    # the located crossing, within the integrators' error at rtol = atol = 1e-6
    assert new.diagnostic["time"] == pytest.approx(ref.diagnostic["time"], abs=1e-5)
    assert new.response.time[-1] == new.diagnostic["time"]
    assert abs(new.diagnostic["value"] / new.diagnostic["bound"]) == pytest.approx(
        0.999, abs=1e-4)


def test_compiled_iosys_carries_the_monitor_for_a_user_of_input_output_response():
    cl = build_closed_loop(STOPPING)
    system = compiled_iosys(cl)
    timepts = np.linspace(0.0, STOPPING.duration, STOPPING.n_points)
    resp = ct.input_output_response(
        system, timepts, 0.0, cl.x0, solve_ivp_method="Radau",
        solve_ivp_kwargs={"rtol": 1e-6, "atol": 1e-6, "jac": system.jacobian,
                          "events": [system.bound_event()]})
    # stopped by the event: the samples end before the 0.2-s duration, at the last
    # sample before the crossing at 0.05095 s
    assert resp.time[-1] == pytest.approx(0.05, abs=1e-12)
    assert compiled_iosys(cl, monitor=False).bound_event is None


def test_engine_names_are_one_set_on_every_command():
    parser = build_parser()
    sub = next(a for a in parser._actions if a.dest == "command")
    flown = {}
    for name, command in sub.choices.items():
        for action in command._actions:
            if "--engine" in action.option_strings:
                flown[name] = tuple(action.choices)
    assert set(flown) == {"reproduce", "compare", "montecarlo", "robustness-map",
                          "sensitivity", "certify"}
    assert all(choices == ENGINES for choices in flown.values()), flown
    assert ENGINES == ("auto", "fast", "compiled-iosys", "reference")
    assert resolve_engine("auto") == "fast"
    with pytest.raises(ValueError, match=r"engine = 'warp' must be one of auto, fast"):
        resolve_engine("warp")


@pytest.mark.parametrize("flags, engine", [([], "compiled-iosys"), (["--fast"], "fast")])
def test_reproduce_says_which_engine_ran(tmp_path, capsys, flags, engine):
    out = tmp_path / "run"
    code = main(["reproduce", "--out", str(out), "--duration", "1", "--no-progress",
                 *flags])
    assert code == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["engine"] == engine
    assert f'<code id="engine">{engine}</code>' in (out / "index.html").read_text()
    printed = capsys.readouterr().out
    assert f"engine                       {engine}" in printed


def test_fast_and_another_engine_are_refused_before_any_run(tmp_path, capsys):
    out = tmp_path / "run"
    code = main(["reproduce", "--out", str(out), "--fast", "--engine", "reference"])
    assert code == 2
    assert "--fast and --engine reference" in capsys.readouterr().err
    assert not out.exists()


def test_a_compiled_engine_without_the_compiled_path_is_refused(monkeypatch):
    import sys

    # as if numba were missing: the fast path's package does not import
    monkeypatch.setitem(sys.modules, "ahv_analysis.simulation.fast", None)
    assert resolve_engine("auto") == "reference"
    assert resolve_engine("reference") == "reference"
    for engine in ("fast", "compiled-iosys"):
        with pytest.raises(ValueError, match=rf"engine = '{engine}': the compiled path "
                                             r"does not import .*use engine 'reference'"):
            resolve_engine(engine)


def test_a_study_chunk_flies_on_every_engine_with_the_same_numbers():
    # The Monte Carlo task (run_chunk) on each engine: one perturbed 2-s run, its row's
    # metrics against the reference engine's within the stated agreement.
    from ahv_analysis.simulation.montecarlo import run_chunk, run_seeds

    fields = paper_scenario(duration=2.0, n_points=21).to_dict()
    seeds = [int(s) for s in run_seeds(2020, 1)]
    rows = {engine: run_chunk(fields, [0], seeds, engine)[0] for engine in RESOLVED}
    ref = rows["reference"]
    for engine, row in rows.items():
        assert row["engine"] == engine and row["status"] == "completed", row
        for key in ("max_ratio_eV_betaV", "max_ratio_egamma_betagamma",
                    "max_abs_delta_e_deg", "final_abs_eV_ftps"):
            assert row[key] == pytest.approx(ref[key], rel=AGREEMENT_REL), (engine, key)


def _edge_estimate(tol, engine):
    """Back-stepping's estimate ``d_CD_de`` over 20 s at ``rtol = atol = tol``, its box."""
    from ahv_analysis.simulation.run import fly

    scenario = paper_scenario(duration=20.0, n_points=41, rtol=tol, atol=tol)
    run = fly(scenario, controller="abs", engine=engine)
    labels = list(run.response.state_labels)
    return (run.response.states[labels.index("velocity_d_CD_de")],
            run.closed_loop.system.params["abv_box_CD_de"])


def test_backstepping_estimate_on_its_projection_edge_differs_by_the_tolerance():
    """Issue 20: ``abs``'s ``d_CD_de`` differs between the engines where it sits on its
    projection edge, by how far each integrator's steps overshoot the edge; the
    difference shrinks with the tolerance (docs/guide-comparison.md, "The engines on
    an estimate at its projection edge").  Expected values measured on 2026-12-24 with
    these runs (fast against compiled-iosys, Radau through python-control): relative
    difference 1.39 % at 1e-6 and 0.048 % at 1e-9; the fast path's largest overshoot
    beyond the edge 1.33 % and 0.05 % of the box half-width."""
    found = {}
    for tol in (1e-6, 1e-9):
        fast, box = _edge_estimate(tol, "fast")
        radau, _ = _edge_estimate(tol, "compiled-iosys")
        assert np.max(np.abs(radau)) >= box * (1.0 - 1e-6)   # both reach the edge
        assert np.max(np.abs(fast)) >= box * (1.0 - 1e-6)
        found[tol] = (np.max(np.abs(fast - radau)) / np.max(np.abs(radau)),
                      np.max(np.abs(fast)) / box - 1.0)
    rel_loose, over_loose = found[1e-6]
    rel_tight, over_tight = found[1e-9]
    assert 5e-3 < rel_loose < 5e-2
    assert rel_tight < 2e-3
    assert rel_loose > 10.0 * rel_tight
    assert 5e-3 < over_loose < 3e-2
    assert over_tight < 2e-3


def test_simulate_takes_a_scenario_as_simulate_fast_does():
    # Issue 20: the two engines' runs take the same arguments (docs/flying-a-run.md).
    # The same closed loop built here or by simulate: the same numbers, exactly.
    scenario = paper_scenario(duration=0.5, n_points=6)
    built = simulate(build_closed_loop(scenario))
    given = simulate(scenario)
    np.testing.assert_array_equal(given.response.states, built.response.states)
    assert given.nfev == built.nfev
    with pytest.raises(ValueError, match="replace: give the replacement blocks"):
        simulate(build_closed_loop(scenario), replace={"altitude": None})
