"""Monte Carlo on dask.distributed: seeds, determinism, resume, refusals, report.

The studies here are tiny (a few runs of 0.5 s on the python-control reference path,
Radau at rtol = atol = 1e-3: a third of the time of the scenario's 1e-6) so that the
file stays near a minute on two cores; what they check does not depend on the horizon
or the tolerances (each expectation is the same scenario flown another way).
"""

import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from ahv_analysis.cli import main
from ahv_analysis.reporting.robustness import summarize_study, write_robustness_report
from ahv_analysis.simulation.montecarlo import (TIMING_COLUMNS, MonteCarloError,
                                                read_results, read_study,
                                                result_columns, run_chunk, run_montecarlo,
                                                run_seeds)
from ahv_analysis.controllers.scenario import paper_scenario

SCENARIO = paper_scenario(duration=0.5, n_points=6, rtol=1e-3, atol=1e-3)
RUNS = 4
SEED = 31


def _study(out, **kw):
    options = dict(runs=RUNS, seed=SEED, out_dir=out, workers=2, engine="reference",
                   chunk_size=1, progress=False)
    options.update(kw)
    return run_montecarlo(SCENARIO, **options)


def _results(table):
    """The columns that are results (identical for a seed), not measurements."""
    return table.drop(columns=list(TIMING_COLUMNS))


@pytest.fixture(scope="module")
def two_worker_study(tmp_path_factory):
    out = tmp_path_factory.mktemp("mc2")
    return _study(out)


def test_run_seeds_follow_seedsequence_spawn_and_do_not_depend_on_runs():
    seeds = run_seeds(SEED, 6)
    # definition: the first word of the i-th spawned child of SeedSequence(SEED)
    children = np.random.SeedSequence(SEED).spawn(6)
    np.testing.assert_array_equal(seeds, [c.generate_state(1)[0] for c in children])
    np.testing.assert_array_equal(run_seeds(SEED, 3), seeds[:3])
    assert len(set(seeds.tolist())) == 6


def test_two_worker_local_cluster_writes_every_run_once(two_worker_study):
    result = two_worker_study
    assert result.engine == "reference"
    assert result.runs_computed == RUNS
    assert list(result.table["run"]) == list(range(RUNS))
    assert (result.table["status"] == "completed").all()
    np.testing.assert_array_equal(result.table["seed"], run_seeds(SEED, RUNS))
    files = sorted((result.out_dir / "chunks").glob("*.parquet"))
    assert len(files) == RUNS  # chunk_size 1: one file per run
    schema = result_columns(SCENARIO.params)
    for f in files:
        assert pq.read_schema(f).names == schema.names
    # the draw is recorded: constant aerodynamic deviations within ±20 %
    drawn = result.table[[c for c in result.table if c.startswith("d_CL")]]
    assert (drawn.abs().to_numpy() <= SCENARIO.uncertainty).all()
    assert (drawn.abs().to_numpy() > 0).any()
    assert (result.table["worker_rss_mb"] < 500.0).all()
    study = read_study(result.out_dir)
    assert study["engine"] == "reference" and len(study["sessions"]) == 1


def test_results_identical_for_a_seed_whatever_the_worker_count(two_worker_study,
                                                                 tmp_path):
    one = _study(tmp_path / "mc1", workers=1, chunk_size=3)
    pd.testing.assert_frame_equal(_results(one.table), _results(two_worker_study.table))
    # and equal to the same run simulated in this process, outside Dask
    rows = run_chunk(SCENARIO.to_dict(), [2], [int(run_seeds(SEED, RUNS)[2])],
                     "reference")
    here = pa.Table.from_pylist(rows, schema=result_columns(SCENARIO.params)).to_pandas()
    pd.testing.assert_frame_equal(
        _results(here), _results(two_worker_study.table).iloc[[2]].reset_index(drop=True))


def test_existing_scheduler_by_address_gives_the_same_runs(two_worker_study, tmp_path):
    from distributed import LocalCluster

    # An in-process cluster stands for any running scheduler: only its address is given.
    # Its HTTP servers on loopback at a free port: dashboard_address=None alone leaves
    # the scheduler's on 8787 of every interface ("Port 8787 is already in use").
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=False,
                      dashboard_address=None, worker_dashboard_address="127.0.0.1:0",
                      scheduler_kwargs={"dashboard_address": "127.0.0.1:0"}) as cluster:
        study = _study(tmp_path / "remote", runs=2, scheduler=cluster.scheduler_address)
    assert read_study(study.out_dir)["sessions"][0]["scheduler"] == cluster.scheduler_address
    # runs 0 and 1 of a study do not depend on its size (run_seeds is prefix-stable)
    pd.testing.assert_frame_equal(_results(study.table),
                                  _results(two_worker_study.table).iloc[:2])


def test_interrupted_study_resumed_has_every_run_once(tmp_path):
    out = tmp_path / "interrupted"
    cmd = [sys.executable, "-m", "ahv_analysis.cli", "montecarlo", "--runs", str(RUNS),
           "--seed", str(SEED), "--duration", "0.5", "--set", "rtol=1e-3", "--set",
           "atol=1e-3", "--workers", "1", "--chunk-size", "1", "--engine", "reference",
           "--no-progress", "--no-rerun", "--out", str(out)]
    proc = subprocess.Popen(cmd, start_new_session=True, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)
    chunks = out / "chunks"
    deadline = time.monotonic() + 60.0
    try:
        while not list(chunks.glob("*.parquet")) and time.monotonic() < deadline:
            time.sleep(0.1)
    finally:
        # Ctrl-C on the whole process group: client and its workers, mid-study.
        os.killpg(proc.pid, signal.SIGINT)
        proc.wait(timeout=30)
    before = {f.name: pq.read_table(f) for f in chunks.glob("*.parquet")}
    assert 1 <= len(before) < RUNS, "the interruption should leave a partial study"

    code = main(["montecarlo", "--out", str(out), "--resume", "--workers", "2",
                 "--no-progress", "--no-rerun", "--json"])
    assert code == 0
    seen = []
    for f in sorted(chunks.glob("*.parquet")):
        seen += pq.read_table(f).column("run").to_pylist()
    assert sorted(seen) == list(range(RUNS))  # every run exactly once, across files
    assert list(read_results(out)["run"]) == list(range(RUNS))
    for name, table in before.items():  # finished chunks were not recomputed
        assert pq.read_table(chunks / name).equals(table)
    study = read_study(out)
    assert sum(s["runs_computed"] for s in study["sessions"]) == RUNS
    summary = json.loads((out / "summary.json").read_text())
    assert summary["runs"] == RUNS and summary["engine"] == "reference"


def test_resume_of_a_finished_study_computes_nothing(two_worker_study):
    again = _study(two_worker_study.out_dir, resume=True)
    assert again.runs_computed == 0
    pd.testing.assert_frame_equal(again.table, two_worker_study.table)


@pytest.mark.parametrize("change, match", [
    ({"runs": 0}, r"runs = 0 must be an integer >= 1"),
    ({"runs": -3}, r"runs = -3 must be an integer >= 1"),
    ({"runs": 2.0}, r"runs = 2.0 must be an integer >= 1"),
    ({"seed": -1}, r"seed = -1 must be an integer >= 0"),
    ({"workers": 0}, r"workers = 0 must be an integer >= 1"),
    ({"chunk_size": 0}, r"chunk_size = 0 must be an integer >= 1"),
    ({"engine": "warp"},
     r"engine = 'warp' must be 'auto', 'fast', 'compiled-iosys' or 'reference'"),
    ({"connect_timeout": 0}, r"connect_timeout = 0 must be a number of seconds > 0"),
])
def test_refused_arguments(tmp_path, change, match):
    with pytest.raises(MonteCarloError, match=match):
        _study(tmp_path / "x", **change)
    assert not (tmp_path / "x").exists()


def test_refused_nominal_or_zero_uncertainty(tmp_path):
    for scenario in (SCENARIO.replace(uncertainty=0.0), SCENARIO.replace(nominal=True)):
        with pytest.raises(MonteCarloError, match=r"needs 0 < uncertainty < 1"):
            run_montecarlo(scenario, runs=1, seed=0, out_dir=tmp_path / "x")


def test_refused_non_empty_folder_without_resume(tmp_path):
    (tmp_path / "notes.txt").write_text("x")
    with pytest.raises(MonteCarloError, match=r"is not empty; pass resume=True"):
        _study(tmp_path)
    with pytest.raises(MonteCarloError, match=r"holds no study.json"):
        _study(tmp_path, resume=True)


@pytest.mark.parametrize("change, match", [
    ({"seed": SEED + 1}, r"seed = 32 differs from the study's seed 31"),
    ({"runs": RUNS - 1}, r"runs = 3 is below the study's 4 runs"),
])
def test_refused_resume_of_another_study(two_worker_study, change, match):
    with pytest.raises(MonteCarloError, match=match):
        _study(two_worker_study.out_dir, resume=True, **change)


def test_refused_resume_with_another_scenario(two_worker_study):
    with pytest.raises(MonteCarloError, match=r"scenario differs .*k_Q: 25.0 -> 30.0"):
        run_montecarlo(SCENARIO.replace(k_Q=30.0), runs=RUNS, seed=SEED, resume=True,
                       out_dir=two_worker_study.out_dir, engine="reference")


def test_unreachable_scheduler_fails_with_its_reason(tmp_path):
    # no hang: the subprocess's timeout is a guard only; the outcome is asserted
    done = subprocess.run(
        [sys.executable, "-m", "ahv_analysis.cli", "montecarlo", "--runs", "2",
         "--duration", "0.5", "--engine", "reference", "--no-progress", "--no-rerun",
         "--scheduler", "tcp://127.0.0.1:1", "--connect-timeout", "1",
         "--out", str(tmp_path / "x")], capture_output=True, text=True, timeout=120)
    assert done.returncode == 4, done.stderr          # UNFINISHED (commands/status.py)
    assert "scheduler = 'tcp://127.0.0.1:1': cannot connect within 1.0 s" in done.stderr
    assert not (tmp_path / "x").exists()  # nothing written for a study never started


def test_cli_refusals_name_the_flag(tmp_path, capsys):
    assert main(["montecarlo", "--uncertainty", "150", "--out", str(tmp_path / "a")]) == 2
    assert "--uncertainty = 150.0: the percentage must be in (0, 100)" in \
        capsys.readouterr().err
    assert main(["montecarlo", "--uncertainty", "0", "--out", str(tmp_path / "a")]) == 2
    assert "--uncertainty = 0.0: the percentage must be in (0, 100)" in \
        capsys.readouterr().err
    assert main(["montecarlo", "--runs", "0", "--out", str(tmp_path / "b")]) == 2
    assert "runs = 0 must be an integer >= 1" in capsys.readouterr().err


def test_report_of_a_study_with_reruns(two_worker_study):
    summary = write_robustness_report(two_worker_study.out_dir)
    for name in ("summary.json", "histograms.png", "sensitivity.png", "worst_cases.png"):
        assert (two_worker_study.out_dir / name).is_file()
    assert summary == json.loads((two_worker_study.out_dir / "summary.json").read_text())
    assert summary["runs"] == RUNS and summary["runs_completed"] == RUNS
    table = two_worker_study.table
    assert summary["worst_ratio_eV_betaV"] == table["max_ratio_eV_betaV"].max()
    case = summary["worst_cases"]["alpha_band_margin_deg"]
    assert case["value"] == table["alpha_band_margin_deg"].min()
    assert case["seed"] == int(table.loc[case["run"], "seed"])


SUMMARY_KEYS = {
    "runs", "runs_completed", "runs_all_bounds_held", "runs_alpha_band_held",
    "runs_surface_limit_exceeded", "runs_bounds_held_only_beyond_surface_limit",
    "runs_bounds_held_within_surface_limit", "surface_limit_deg",
    "runs_mission_completed", "runs_fer_saturated_at_end", "runs_held_and_mission_completed",
    "failure_probability", "runs_needed_for_target_p",
    "worst_ratio_eV_betaV", "worst_ratio_egamma_betagamma",
    "worst_ratio_ealpha_betaalpha", "worst_ratio_eQ_betaQ",
    "worst_alpha_band_margin_deg", "worst_max_abs_delta_c_deg",
    "worst_max_abs_delta_e_deg", "worst_cases", "sensitivity", "distributions",
    "failures", "wall_time_s", "runs_per_second", "engine", "seed", "uncertainty",
    "time_varying", "duration_s", "max_worker_rss_mb", "aggregation",
}


def _synthetic_table():
    """Five runs with hand-set outcomes (every count below follows from them)."""
    schema = result_columns(SCENARIO.params)
    rows = []
    outcomes = [  # (status, all_bounds_held, surface_limit_exceeded, ratio_eV, margin,
        #            mission_completed, fer_saturated_at_end)
        ("completed", True, False, 0.2, 0.5, True, False),
        ("completed", True, True, 0.9, 0.1, False, True),    # held, mission failed
        ("completed", False, True, 0.3, -0.2, False, False),
        ("stopped", False, False, 0.999, 0.3, False, False),
        ("error", None, None, None, None, None, None),
    ]
    rng = np.random.default_rng(5)
    for i, (status, held, beyond, ratio, margin, mission, sat_end) in enumerate(outcomes):
        row = {name: None for name in schema.names}
        row.update(run=i, seed=100 + i, status=status, engine="reference",
                   mission_completed=mission, fer_saturated_at_end=sat_end,
                   all_bounds_held=held, surface_limit_exceeded=beyond,
                   completed=status == "completed", max_ratio_eV_betaV=ratio,
                   alpha_band_margin_deg=margin, worker_rss_mb=200.0 + i,
                   diagnostic=None if status == "completed" else f"why {i}")
        for name in schema.names:
            if name.startswith("d_"):
                row[name] = float(rng.uniform(-0.2, 0.2))
        rows.append(row)
    return pa.Table.from_pylist(rows, schema=schema).to_pandas()


def test_summary_counts_and_keys_from_hand_set_outcomes():
    study = {"scenario": SCENARIO.to_dict(), "engine": "reference", "seed": 7,
             "sessions": [{"wall_time_s": 10.0, "runs_computed": 3},
                          {"wall_time_s": 5.0, "runs_computed": 2}]}
    summary = summarize_study(_synthetic_table(), study)
    assert set(summary) == SUMMARY_KEYS
    assert summary["runs"] == 5
    assert summary["runs_completed"] == 3
    assert summary["runs_all_bounds_held"] == 2
    assert summary["runs_surface_limit_exceeded"] == 2
    assert summary["runs_bounds_held_only_beyond_surface_limit"] == 1
    assert summary["runs_bounds_held_within_surface_limit"] == 1
    assert summary["runs_alpha_band_held"] == 2  # completed with margin > 0
    assert summary["runs_mission_completed"] == 1
    assert summary["runs_fer_saturated_at_end"] == 1
    # run 1 held every bound but failed its mission: a failure
    assert summary["runs_held_and_mission_completed"] == 1
    # 3 of 5 runs fail some way (runs 1 to 4 but run 0): kinds counted per run
    fp = summary["failure_probability"]
    assert fp["diverged"]["failures"] == 2 and fp["diverged"]["runs"] == 5
    assert fp["mission_not_completed"]["failures"] == 4
    assert fp["any"]["failures"] == 4
    assert summary["runs_needed_for_target_p"] is None
    assert summary["worst_ratio_eV_betaV"] == 0.9  # over completed runs: not run 3's 0.999
    assert summary["worst_alpha_band_margin_deg"] == -0.2
    assert summary["worst_cases"]["alpha_band_margin_deg"]["run"] == 2
    assert [f["run"] for f in summary["failures"]] == [3, 4]
    assert summary["failures"][0]["diagnostic"] == "why 3"
    assert summary["wall_time_s"] == 15.0
    assert summary["runs_per_second"] == pytest.approx(5 / 15.0, rel=1e-12)
    assert summary["max_worker_rss_mb"] == 204.0
    json.dumps(summary, allow_nan=False)  # JSON-ready: no NaN anywhere


def _random_table(runs, seed=3):
    """``runs`` runs with random outcomes and metrics (some missing), in run order."""
    from ahv_analysis.reporting.robustness import _DISTRIBUTED, WORST_METRICS

    rng = np.random.default_rng(seed)
    schema = result_columns(SCENARIO.params)
    rows = []
    for i in range(runs):
        status = rng.choice(["completed", "stopped", "error"], p=[0.85, 0.1, 0.05])
        row = {name: None for name in schema.names}
        row.update(run=i, seed=1000 + i, status=str(status), engine="fast",
                   all_bounds_held=bool(rng.random() < 0.7),
                   surface_limit_exceeded=bool(rng.random() < 0.3),
                   completed=status == "completed", worker_rss_mb=float(rng.uniform(300, 400)),
                   diagnostic=None if status == "completed" else f"why {i}")
        for name in schema.names:
            if name.startswith("d_"):
                row[name] = float(rng.uniform(-0.2, 0.2))
        drawn = sorted(n for n in schema.names if n.startswith("d_"))
        for name in sorted(set(WORST_METRICS) | set(_DISTRIBUTED)):
            # rounded: ties, which the worst cases and the ranks must treat as a table
            # does; each metric leans on one drawn coefficient, so correlations exist
            lean = 5.0 * row[drawn[len(name) % len(drawn)]]
            row[name] = None if rng.random() < 0.05 else \
                round(float(rng.gamma(2.0)) + lean, 2)
        rows.append(row)
    return pa.Table.from_pylist(rows, schema=schema).to_pandas()


def _whole_table_summary(table):
    """The summary's statistics computed on the whole table with pandas and numpy: the
    formulation the chunked aggregation must reproduce."""
    from ahv_analysis.reporting.robustness import _DISTRIBUTED, WORST_METRICS

    flown = table[table["status"] == "completed"]
    worst = {}
    for metric, direction in WORST_METRICS.items():
        values = flown[metric].astype(float)
        idx = values.idxmax() if direction == "max" else values.idxmin()
        worst[metric] = (float(values[idx]), int(flown.loc[idx, "run"]))
    dist = {}
    for metric in _DISTRIBUTED:
        values = flown[metric].astype(float).dropna()
        q = np.quantile(values.to_numpy(), [0.0, 0.05, 0.5, 0.95, 1.0])
        dist[metric] = dict(zip(("min", "p05", "p50", "p95", "max"), map(float, q)),
                            mean=float(values.mean()))
    drawn = [c for c in flown.columns if c.startswith("d_")]
    rho = {m: flown[drawn].astype(float).corrwith(flown[m].astype(float),
                                                  method="spearman")
           for m in WORST_METRICS}
    return worst, dist, rho


def test_chunked_summary_is_the_whole_table_summary():
    # Source: pandas and numpy on the whole table (_whole_table_summary); the report
    # reads the study chunk by chunk, any chunk size, and gives the same numbers.
    table = _random_table(600)
    study = {"scenario": SCENARIO.to_dict(), "engine": "fast", "seed": 7, "sessions": []}
    worst, dist, rho = _whole_table_summary(table)
    whole = summarize_study(table, study)
    for size in (7, 37, 600):
        chunks = [table.iloc[k:k + size] for k in range(0, len(table), size)]
        chunked = summarize_study(iter(chunks), study)
        assert chunked["aggregation"] == {"chunks": len(chunks), "exact_quantiles": True,
                                          "quantile_rank_error": 0.0,
                                          "sensitivity_runs": chunked["runs_completed"]}
        chunked["aggregation"] = whole["aggregation"]
        assert chunked == whole
    for metric, (value, run) in worst.items():
        key = "worst_" + metric.removeprefix("max_") if metric.startswith("max_ratio") \
            else f"worst_{metric}"
        assert whole[key] == value and whole["worst_cases"][metric]["run"] == run
    for metric, expected in dist.items():
        for stat, value in expected.items():
            assert whole["distributions"][metric][stat] == pytest.approx(value, rel=1e-12)
    for metric, entries in whole["sensitivity"].items():
        for entry in entries:
            assert entry["spearman"] == pytest.approx(rho[metric][entry["coefficient"]],
                                                      abs=1e-12)
    assert whole["runs"] == 600
    assert whole["failures"] == [
        {"run": int(r.run), "seed": int(r.seed), "status": r.status,
         "stop_time_s": None, "stop_loop": None, "diagnostic": r.diagnostic}
        for r in table[table["status"] != "completed"].itertuples()]


def test_summary_beyond_the_exact_runs_is_bounded_and_close():
    # Past exact_runs completed runs the values are no longer kept: the quantiles come
    # from the KLL sketch (a reported quantile's rank in the data is within the
    # sketch's rank error, here also within one rank: the sketch holds these few runs
    # exactly), the correlations from the first exact_runs completed runs, and the
    # extremes, means, counts and worst cases stay exact.
    from ahv_analysis.reporting.robustness import StudySummary

    table = _random_table(600, seed=4)
    study = {"scenario": SCENARIO.to_dict(), "engine": "fast", "seed": 7, "sessions": []}
    bounded = StudySummary(study, exact_runs=100)
    for k in range(0, 600, 50):
        bounded.add(table.iloc[k:k + 50])
    got = bounded.result()
    exact = summarize_study(table, study)
    assert got["aggregation"]["exact_quantiles"] is False
    assert 0.0 < got["aggregation"]["quantile_rank_error"] < 1e-3
    assert got["aggregation"]["sensitivity_runs"] == 100
    for key in ("runs", "runs_completed", "runs_all_bounds_held", "worst_cases",
                "failures", "worst_ratio_eV_betaV", "max_worker_rss_mb"):
        assert got[key] == exact[key], key
    flown = table[table["status"] == "completed"]
    for metric, d in got["distributions"].items():
        values = np.sort(flown[metric].astype(float).dropna().to_numpy())
        assert d["min"] == values[0] and d["max"] == values[-1]
        assert d["mean"] == pytest.approx(values.mean(), rel=1e-12)
        for stat, q in (("p05", 0.05), ("p50", 0.5), ("p95", 0.95)):
            lo = np.searchsorted(values, d[stat], side="left")
            hi = np.searchsorted(values, d[stat], side="right")
            assert lo - 1 <= q * (values.size - 1) <= hi, (metric, stat)
    sample = flown.iloc[:100]
    drawn = [c for c in sample.columns if c.startswith("d_")]
    for metric, entries in got["sensitivity"].items():
        rho = sample[drawn].astype(float).corrwith(sample[metric].astype(float),
                                                   method="spearman")
        for entry in entries:
            assert entry["spearman"] == pytest.approx(rho[entry["coefficient"]],
                                                      abs=1e-12)


@pytest.mark.slow
def test_fast_engine_study_matches_the_fast_path_run_in_this_process(tmp_path):
    # slow: on a cold cache the fast path first generates and compiles its module
    scenario = paper_scenario(duration=20.0, n_points=201)
    study = run_montecarlo(scenario, runs=RUNS, seed=SEED, out_dir=tmp_path / "fast",
                           workers=2, engine="fast", chunk_size=2, progress=False)
    assert study.engine == "fast" and (study.table["engine"] == "fast").all()
    assert (study.table["status"] == "completed").all()
    seeds = [int(s) for s in run_seeds(SEED, RUNS)]
    here = pa.Table.from_pylist(run_chunk(scenario.to_dict(), list(range(RUNS)), seeds,
                                          "fast"),
                                schema=result_columns(scenario.params)).to_pandas()
    pd.testing.assert_frame_equal(_results(here), _results(study.table))
    assert (study.table["worker_rss_mb"] < 500.0).all()


def test_time_varying_draws_are_recorded_per_coefficient():
    scenario = SCENARIO.replace(time_varying=True)
    (row,) = run_chunk(scenario.to_dict(), [0], [123], "reference")
    x = scenario.uncertainty
    # Assumption 1 as perturb_parameters draws it: d ~ U(-x/2, x/2), a ~ U(0, x/2),
    # w ~ U(0.05, 0.5) rad/s, phi ~ U(0, 2 pi), for the aerodynamic coefficients
    for key in ("CL_alpha", "CD_0", "CM_de"):
        assert abs(row[f"d_{key}"]) <= x / 2
        assert 0.0 <= row[f"tv_amp_{key}"] <= x / 2
        assert 0.05 <= row[f"tv_freq_{key}"] <= 0.5
        assert 0.0 <= row[f"tv_phase_{key}"] <= 2 * np.pi
    assert row["tv_amp_CT_0"] == 0.0  # thrust coefficients stay constant
    assert row["status"] == "completed"


def test_a_study_from_before_the_start_field_resumes_only_with_its_own_start():
    # A study written before Scenario.start flew the zero-error start: resuming it with
    # the consistent start would mix two starts in one study.
    from ahv_analysis.simulation.montecarlo.study import _as_now

    old = {k: v for k, v in SCENARIO.to_dict().items()
           if k not in ("start", "max_evaluations", "max_wall_s")}
    old["k_V_governor"] = old["k_V"]              # the former default: 5.0, not None
    now = _as_now(old)
    assert now["start"] == "zero-error" and now["k_V_governor"] is None
    assert now == SCENARIO.replace(start="zero-error").to_dict()
