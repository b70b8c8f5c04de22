"""The tube's stated windows from flights, their check on other flights, the tube at +-15 %.

Sources of the expected values: windows of hand-made flights worked out by hand (hull,
20 % widening, outward rounding); the located ranges against a dense sampling of the
same run's interpolant (an independent reading of the trajectory); the recorded
derivation of ``STATED_WINDOWS`` (21 flights at +-20 %, its comment in
``ahv_analysis/certify/tube.py``) redone by the new function; the closed form of the
performance function (16) over a late interval; the tube's target (issue 24) measured
at +-15 % (``docs/certificate-tube.md``, "Windows from flights").
"""

import json
import math

import numpy as np
import pytest

from ahv_analysis.certify.tube_windows import (
    ROW_TIMES,
    _round_out,
    flight_windows,
    windows_from_flights,
    windows_from_json,
    windows_held,
    windows_to_json,
)
from ahv_analysis.cli import main


def _flight(rows, completed=True):
    return {"rows": [list(r) if r is not None else None for r in rows],
            "completed": completed, "stop_s": 1.0}


def test_windows_of_hand_made_flights():
    a = _flight([(0.0, 0.05, [7.0, 17.0], [0.3, 0.5], [-1.5, -1.0]),
                 (0.05, 1.0, [10.0, 20.0], [0.40, 0.60], [-100.0, 0.0])])
    b = _flight([(0.0, 0.05, [8.0, 18.0], [0.2, 0.6], [-1.0, 2.0]),
                 (0.05, 1.0, [12.0, 22.0], [0.45, 0.50], [-90.0, -10.0])])
    rows = windows_from_flights([a, b], margin=0.2)
    # row 0: before 0.05 s no delta_e / Phi; V_adj hull [-1.5, 2.0] (rose above 1), range
    # 3.5, pad 0.7 -> [-2.2, 2.7], outward to whole ft/s -> [-3, 3]
    assert rows[0] == (0.0, 0.05, None, None, (-3.0, 3.0))
    # row 1: delta_e hull [10, 22], pad 2.4 -> [7.6, 24.4] (already on the 0.1 grid);
    # Phi [0.40, 0.60], pad 0.04 -> [0.36, 0.64]; V_adj [-100, 0] never above 1: pad 20
    # on the lower end -> -120, the upper end 1 ft/s
    t0, t1, de, phi, vadj = rows[1]
    assert (t0, t1) == (0.05, 1.0)
    assert de == pytest.approx((7.6, 24.4), abs=1e-12)
    assert phi == pytest.approx((0.36, 0.64), abs=1e-12)
    assert vadj == (-120.0, 1.0)
    # rounding is outward and on the grid
    assert de[0] <= 7.6 + 1e-12 and de[1] >= 24.4 - 1e-12
    with pytest.raises(ValueError, match="margin"):
        windows_from_flights([a], margin=-0.1)
    with pytest.raises(ValueError, match="at least one flight"):
        windows_from_flights([])
    with pytest.raises(ValueError, match="no flight reached it"):
        windows_from_flights([_flight([(0.0, 1.0, [1, 2], [0, 1], [-1, 0]), None])])


@pytest.mark.parametrize("lo, hi, step", [(7.61, 24.39, 0.1), (-2.2, 2.7, 1.0),
                                          (0.355, 0.641, 0.01), (-0.001, 0.0, 0.01)])
def test_rounding_is_outward_and_on_the_grid(lo, hi, step):
    a, b = _round_out(lo, hi, step)
    assert a <= lo and b >= hi
    assert b - a <= (hi - lo) + 2 * step + 1e-12
    for v in (a, b):
        assert abs(v / step - round(v / step)) < 1e-9


def test_windows_held_names_the_first_exit_and_counts_an_unfinished_mission():
    rows = ((0.0, 0.05, None, None, (-3.0, 1.0)),
            (0.05, 1.0, (7.6, 24.4), (0.36, 0.64), (-120.0, 1.0)))
    inside = _flight([(0.0, 0.05, [9, 30], [0.0, 2.0], [-2.0, 0.0]),
                      (0.05, 1.0, [8.0, 24.0], [0.4, 0.6], [-100.0, 0.0])])
    outside = _flight([(0.0, 0.05, [9, 30], [0.0, 2.0], [-2.0, 0.0]),
                       (0.05, 1.0, [8.0, 25.0], [0.4, 0.7], [-100.0, 0.0])])
    stopped = _flight([(0.0, 0.05, [9, 30], [0.0, 2.0], [-2.0, 0.0]), None],
                      completed=False)
    held = windows_held(rows, [inside, outside, stopped])
    assert held["held"] == 1 and held["count"] == 3
    assert held["fraction_held"] == pytest.approx(1 / 3)
    first = held["runs"][1]["first_exit"]
    # the first quantity of the first row left: delta_e before Phi
    assert first == {"t0": 0.05, "t1": 1.0, "quantity": "delta_e", "value": 25.0,
                     "limit": 24.4}
    assert held["runs"][2]["first_exit"]["quantity"] == "not completed"
    assert not held["runs"][2]["held"]


def test_windows_read_back_and_bad_rows_are_named():
    rows = ((0.0, 0.05, None, None, (-3.0, 1.0)),
            (0.05, 1.0, (7.6, 24.4), (0.36, 0.64), (-120.0, 1.0)))
    assert windows_from_json(json.loads(json.dumps(windows_to_json(rows)))) == rows
    with pytest.raises(ValueError, match="row 1 Phi"):
        windows_from_json([[0.0, 0.05, None, None, [-3, 1]],
                           [0.05, 1.0, [1, 2], [0.5, 0.1], [-1, 1]]])
    with pytest.raises(ValueError, match="contiguous"):
        windows_from_json([[0.0, 0.05, None, None, [-3, 1]],
                           [0.1, 1.0, [1, 2], [0.1, 0.5], [-1, 1]]])
    with pytest.raises(ValueError, match="row 0 V_adj"):
        windows_from_json([[0.0, 0.05, None, None, None]])


@pytest.fixture(scope="module")
def flight():
    from ahv_analysis.controllers.scenario import paper_scenario
    from ahv_analysis.simulation.run import fly

    return fly(paper_scenario(seed=3), engine="fast")


def test_located_ranges_hold_a_dense_sampling_of_the_run(flight):
    w = flight_windows(flight)
    assert w["completed"] and w["stop_s"] == pytest.approx(250.0)
    traj = flight.trajectory
    labels = list(traj.output_labels)
    for i in (0, 1, 6, 20, 30):
        t0, t1 = ROW_TIMES[i]
        y = traj.outputs(np.linspace(t0, t1, 100001))
        for col, name, factor in ((2, "delta_e", 180 / math.pi), (3, "Phi", 1.0),
                                  (4, "V_adj", 1.0)):
            v = y[labels.index(name)] * factor
            lo, hi = w["rows"][i][col]
            scale = 1e-9 * max(1.0, abs(v).max())
            # the located range holds every dense sample and is no wider than the
            # samples' range by more than what lies between two samples
            assert lo <= v.min() + scale and hi >= v.max() - scale
            assert v.min() - lo <= 1e-6 * max(1.0, abs(v).max())
            assert hi - v.max() <= 1e-6 * max(1.0, abs(v).max())


def test_windows_from_the_21_flights_redo_the_stored_windows():
    # STATED_WINDOWS: the hull of 21 flights at +-20 % (seeds 1-20 and 2020, the paper's
    # scenario, fast path), widened by 20 % of the range; redone here from the located
    # ranges, every delta_e and Phi end agrees within one rounding step (0.1 deg, 0.01)
    # and V_adj within 1 ft/s (the table was read from the solver steps and the 0.1-s
    # samples, the function locates the extremes between steps)
    from ahv_analysis.certify.hypothesis import load_envelope
    from ahv_analysis.certify.tube import STATED_WINDOWS
    from ahv_analysis.certify.tube_windows import fly_windows

    env = load_envelope("ahv_analysis/certify/data/consistent-start.toml")
    rows = windows_from_flights(fly_windows(env, list(range(1, 21)) + [2020]), margin=0.2)
    assert len(rows) == len(STATED_WINDOWS)
    for mine, stored in zip(rows, STATED_WINDOWS):
        assert mine[:2] == stored[:2]
        for col, step in ((2, 0.1), (3, 0.01)):
            if stored[col] is None:
                assert mine[col] is None
                continue
            assert mine[col] == pytest.approx(stored[col], abs=step + 1e-9)
        assert mine[4][0] == pytest.approx(stored[4][0], abs=1.0 + 1e-9)
        assert mine[4][1] == stored[4][1] == 1.0


def test_a_flight_that_cannot_be_flown_is_outside_and_states_no_window(monkeypatch):
    # seed 2's flight raises (as a domain error would): it is kept as a mission that did
    # not complete, the windows come from seed 1 alone, and the check counts it outside
    import ahv_analysis.simulation.run as run_module
    from ahv_analysis.certify.hypothesis import load_envelope
    from ahv_analysis.certify.tube_windows import fly_windows

    real = run_module.fly

    def fly(scenario, **kwargs):
        if scenario.seed == 2:
            raise ValueError("math domain error")
        return real(scenario, **kwargs)
    monkeypatch.setattr(run_module, "fly", fly)
    env = load_envelope("ahv_analysis/certify/data/consistent-start.toml")
    flights = fly_windows(env, [1, 2], trace=True)
    assert flights[1]["completed"] is False and "math domain error" in flights[1]["error"]
    assert flights[1]["envelope"]["respected"] is False
    rows = windows_from_flights(flights)
    assert rows == windows_from_flights(flights[:1])
    held = windows_held(rows, flights)
    assert held["held"] == 1 and held["runs"][1]["first_exit"]["quantity"] == "not completed"


def test_sup_beta_over_a_late_interval_is_the_closed_form():
    from ahv_analysis.certify.closure import sup_beta
    from ahv_analysis.certify.hypothesis import default_envelope
    from ahv_analysis.symbolic.expressions import derive_expressions

    env = default_envelope().replace(time=(230.0, 240.0))
    k = derive_expressions(env.to_scenario()).constants
    for loop in ("V", "gamma"):
        w0, winf, tau = (float(k[f"beta_{loop}_{p}"]) for p in ("w0", "winf", "tau"))
        # (16) decays from w0 to winf: its sup over [230, 240] s is beta(230)
        exact = (w0 - winf) * math.exp(-230.0 / tau) + winf
        got = float(sup_beta(k, loop, env).upper())
        # sound (above) and tight to the ball's radius (arb keeps 30 bits of it)
        assert exact <= got <= exact * (1 + 1e-8)
        # and over the whole flight it is beta(0) = w0
        whole = float(sup_beta(k, loop, default_envelope()).upper())
        assert whole == pytest.approx(max(w0, winf), rel=1e-12)


@pytest.mark.parametrize("argv, message", [
    (["--windows-from", "5"], "--windows-from needs --close --tube"),
    (["--close", "--tube", "--windows-from", "-1"], "--windows-from -1"),
    (["--close", "--tube", "--windows-from", "5", "--windows", "x.json"], "exclude"),
    (["--close", "--tube", "--windows", "/nonexistent/w.json"], "--windows"),
    (["--close", "--tube", "--windows-margin", "-0.5"], "--windows-margin -0.5"),
    (["--close", "--tube", "--windows-check", "-2"], "--windows-check -2"),
    (["--uncertainty", "120"], "--uncertainty 120"),
    (["--recheck", "c.json", "--uncertainty", "10"], "--recheck does not combine with "
                                                     "--uncertainty"),
])
def test_window_options_refused_before_work(argv, message, capsys):
    assert main(["certify", "--no-progress"] + argv) == 2
    assert message in capsys.readouterr().err


def test_a_windows_file_with_a_bad_row_is_refused_before_work(tmp_path, capsys):
    # a tube.json whose windows table has a Phi box upside down: exit 2, the row named
    path = tmp_path / "tube.json"
    path.write_text(json.dumps({"windows": [[0.0, 0.05, None, None, [-3.0, 1.0]],
                                            [0.05, 1.0, [7.6, 24.4], [0.6, 0.3],
                                             [-120.0, 1.0]]]}))
    assert main(["certify", "--close", "--tube", "--no-progress", "--windows",
                 str(path)]) == 2
    err = capsys.readouterr().err
    assert "row 1 Phi" in err and str(path) in err


def test_the_tube_closes_every_loop_but_pitch_at_15_percent(tmp_path, capsys):
    # issue 24's tube target (closed_loops >= {gamma, alpha, V} and the canard in every
    # slice) met at +-15 %, with windows stated from 50 flights of that box and checked
    # on 20 others (docs/certificate-tube.md, measured 2026-12-24: 49 of 50 others held
    # them, the envelope held by all 50)
    env = "ahv_analysis/certify/data/consistent-start.toml"
    out = tmp_path / "tube15"
    assert main(["certify", "--close", "--tube", "--envelope", env, "--uncertainty", "15",
                 "--windows-from", "50", "--windows-check", "20", "--json",
                 "--no-progress", "--out", str(out)]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert {"V", "gamma", "alpha"} <= set(summary["closed_loops_all"])
    assert summary["canard_closes"] is True
    assert summary["uncertainty"] == {"lift": 0.15, "drag": 0.15, "moment": 0.15}
    assert summary["windows_source"]["kind"] == "flights"
    assert summary["windows_source"]["runs"] == 50
    check = summary["windows_check"]
    assert check["runs"] == 20 and check["fraction_held"] >= 0.95
    assert check["fraction_envelope_held"] == 1.0
    # every implied canard box inside +-30 deg, and the windows written with the tube
    for s in summary["slices"]:
        assert max(abs(v) for v in s["delta_c_implied_deg"]) <= 30.0
    body = json.loads((out / "tube.json").read_text())
    rows = windows_from_json(body["windows"])
    assert len(rows) == len(ROW_TIMES)
    # a slice's certificate re-checks, and the windows read back into the command
    assert main(["certify", "--recheck", str(out / "slice-41.json")]) == 0
    with pytest.raises(ValueError, match="must be"):
        windows_from_json({"rows": body["windows"][:1] + [[1.0]]})
