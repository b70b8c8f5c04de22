"""Faults, bad input and concurrency: what a hostile user (or an unlucky cluster) does.

Every expected value here is a rule of the project's contract stated in the README
(exit statuses of ``ahv_analysis.commands.status``, the ownership rule of
``ahv_analysis.outputs``, the field rules of ``Scenario``), or the result of the same
runs flown without the fault (``run_chunk`` in this process, seed by seed): a resumed
study must hold exactly those rows.

Studies are tiny (runs of 0.5 s on the python-control reference path, at loose solver
tolerances: what is checked here is bookkeeping, identical to the same scenario flown
here, whatever the tolerances); the external Dask scheduler and workers are started by
the tests on 127.0.0.1 and stopped by them.
"""

import dataclasses
import http.server
import json
import math
import os
import re
import signal
import socket
import subprocess
import sys
import threading
import time
import typing
import urllib.error
import urllib.request
from pathlib import Path

import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from ahv_analysis.cli import main
from ahv_analysis.commands import status
from ahv_analysis.controllers.scenario import (DURATION_MAX_S, FIELD_RULES, Scenario,
                                               ScenarioError, load_scenario,
                                               paper_scenario)
from ahv_analysis.model.parameters import ParameterError, load_parameters
from ahv_analysis.outputs import MARKER, OutputBusy, OutputError, owned_file, owned_output
from ahv_analysis.simulation.montecarlo import (TIMING_COLUMNS, CorruptChunkWarning,
                                                read_results, read_study, result_columns,
                                                run_chunk, run_seeds)

ROOT = Path(__file__).resolve().parents[1]
RUNS = 4
SEED = 7
DURATION = "0.5"
# Radau at 1e-3 instead of the scenario's 1e-6: a third of a run's time, the same
# bookkeeping (the expected rows are this scenario's, flown here).
TOLERANCES = ["--set", "rtol=1e-3", "--set", "atol=1e-3"]
# The scenario the CLI flags below describe (--duration 0.5 gives n_points 6).
CLI_SCENARIO = paper_scenario(duration=0.5, n_points=6, rtol=1e-3, atol=1e-3)


def _env():
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT)] + [p for p in
                                                      env.get("PYTHONPATH", "").split(
                                                          os.pathsep) if p])
    return env


def _cli(*args):
    return [sys.executable, "-m", "ahv_analysis.cli", *args]


def _mc_args(out, *extra):
    return ["montecarlo", "--runs", str(RUNS), "--seed", str(SEED), "--duration", DURATION,
            *TOLERANCES, "--chunk-size", "1", "--engine", "reference", "--no-progress",
            "--no-rerun", "--out", str(out), *extra]


def _results(table):
    return table.drop(columns=list(TIMING_COLUMNS)).reset_index(drop=True)


@pytest.fixture(scope="module")
def uninterrupted():
    """The study's rows flown here without any fault (the independent expectation)."""
    seeds = [int(s) for s in run_seeds(SEED, RUNS)]
    # the command checks no hypothesis unless given --envelope: those columns are null
    rows = run_chunk(CLI_SCENARIO.to_dict(), list(range(RUNS)), seeds, "reference")
    table = pa.Table.from_pylist(rows, schema=result_columns(CLI_SCENARIO.params))
    return _results(table.to_pandas())


def _wait_for(predicate, timeout, what, interval=0.05):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return
        time.sleep(interval)
    raise AssertionError(f"timed out after {timeout} s waiting for {what}")


def _chunks(out):
    return sorted((Path(out) / "chunks").glob("runs-*.parquet"))


def _every_run_once(out):
    seen = []
    for f in _chunks(out):
        seen += pq.read_table(f).column("run").to_pylist()
    return sorted(seen) == list(range(RUNS))


# ---------------------------------------------------------------------------------
# 1. Outputs: locked, owned, atomic, checked before any work
# ---------------------------------------------------------------------------------
def test_second_writer_on_one_folder_is_refused_by_another_process(tmp_path, capsys,
                                                                   monkeypatch):
    out = tmp_path / "run"
    holder = subprocess.Popen(
        [sys.executable, "-c",
         "import sys, time\n"
         "from ahv_analysis.outputs import owned_output\n"
         f"with owned_output({str(out)!r}, 'reproduce') as d:\n"
         "    print('locked', flush=True)\n"
         "    time.sleep(30)\n"],
        stdout=subprocess.PIPE, text=True, env=_env())
    try:
        assert holder.stdout.readline().strip() == "locked"
        with monkeypatch.context() as patch:
            _no_work(patch, "reproduce")        # refused before any simulation
            code = main(["reproduce", "--out", str(out), "--duration", "1",
                         "--no-progress"])
        err = capsys.readouterr().err
    finally:
        holder.kill()
        holder.wait(timeout=10)
    assert code == status.REFUSED
    assert f"is being written by `ahv-analysis reproduce`, process {holder.pid}" in err
    assert not out.exists()               # the holder was killed before renaming
    # The kernel released the dead holder's lock: the folder can be written now.
    assert main(["reproduce", "--out", str(out), "--duration", "1", "--no-progress",
                 "--nominal"]) == status.OK


def test_concurrent_writer_in_this_process_is_refused(tmp_path):
    out = tmp_path / "o"
    with owned_output(out, "envelope"):
        with pytest.raises(OutputBusy, match="is being written by `ahv-analysis envelope`"):
            with owned_output(out, "envelope"):
                pass
    with owned_file(tmp_path / "cert.json", "certify") as staging:
        staging.write_text("{}")
        with pytest.raises(OutputBusy):
            with owned_file(tmp_path / "cert.json", "certify"):
                pass


def test_rerun_replaces_its_own_output_and_a_kill_leaves_the_previous_one(tmp_path):
    out = tmp_path / "reproduce"
    base = ["reproduce", "--out", str(out), "--nominal", "--no-progress"]
    assert main(base + ["--duration", "1"]) == status.OK
    first = json.loads((out / "summary.json").read_text())
    assert first["scenario"]["duration"] == 1.0
    assert json.loads((out / MARKER).read_text())["command"] == "reproduce"
    # A second writer killed mid-run (SIGKILL: no cleanup at all) changes nothing.
    proc = subprocess.Popen(_cli(*base, "--duration", "60"), env=_env(),
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    _wait_for(lambda: list(tmp_path.glob(".reproduce.tmp-*")), 60, "the staging folder")
    proc.kill()
    proc.wait(timeout=10)
    assert json.loads((out / "summary.json").read_text()) == first
    frame = pd.read_csv(out / "timeseries.csv")
    assert frame["time"].iloc[-1] == pytest.approx(1.0, abs=1e-9)   # time series of run 1
    # A rerun replaces the folder whole and removes the dead writer's staging folder.
    assert main(base + ["--duration", "2"]) == status.OK
    summary = json.loads((out / "summary.json").read_text())
    frame = pd.read_csv(out / "timeseries.csv")
    assert summary["scenario"]["duration"] == 2.0
    assert frame["time"].iloc[-1] == pytest.approx(2.0, abs=1e-9)
    assert frame.notna().all().all()
    assert not list(tmp_path.glob(".reproduce.tmp-*"))


# Every command that writes --out, with the flags of a tiny run, the function that
# starts its work (replaced by one that fails, to show a refusal comes before it),
# the kind of --out (a folder written whole, a file, a study folder) and file names
# it writes (a user's files of those names are still the user's: no marker).
_ONE_POINT = ["--velocity-points", "1", "--velocity-min", "6000", "--velocity-max", "6000",
              "--altitude-points", "1", "--altitude-min", "80000", "--altitude-max",
              "80000", "--no-progress"]
WRITERS = {
    "reproduce": (["--duration", "0.5", "--nominal", "--no-progress"],
                  "ahv_analysis.controllers.closedloop", "build_closed_loop", "folder",
                  ("index.html", "summary.json")),
    "envelope": (_ONE_POINT, "ahv_analysis.analysis.flight_envelope", "sweep_envelope", "folder",
                 ("envelope.csv",)),
    "compare": (["--controllers", "tangent", "--runs", "0", "--duration", "0.5",
                 "--no-timing", "--no-figures", "--engine", "reference", "--nominal"],
                "ahv_analysis.comparison.study", "run_comparison", "folder",
                ("compare.json", "compare.md")),
    "sensitivity": (["--quick", "--duration", "0.5"], "ahv_analysis.simulation.sensitivity",
                    "run_sensitivity", "folder", ("sensitivity.json",)),
    "certify": (["--no-progress", "--max-boxes", "50", "--tolerance", "0.5"],
                "ahv_analysis.certify.compute", "certify", "file", ()),
    "montecarlo": (["--runs", "1", "--duration", "0.5", "--workers", "1", "--engine",
                    "reference", "--no-progress", "--no-rerun"],
                   "ahv_analysis.simulation.montecarlo", "run_montecarlo", "study",
                   ("study.json", "summary.json")),
    "robustness-map": (["--engine", "reference", "--uncertainty", "0", "--limits", "30",
                        "--actuators", "ideal", "--worst-corner-evals", "0", "--duration",
                        "0.5", "--no-progress", "--workers", "1"],
                       "ahv_analysis.comparison.robustness_map", "run_robustness_map",
                       "study", ("map.json", "index.html")),
}


def _no_work(monkeypatch, command):
    """Make the command's work fail loudly (status 70, not 2) if it ever starts."""
    import importlib

    _, module, name, _, _ = WRITERS[command]

    def work(*args, **kwargs):
        raise AssertionError(f"{command}: the work started")
    monkeypatch.setattr(importlib.import_module(module), name, work)


def _leftovers(root):
    """Lock files, staging and old copies anywhere under ``root`` (none may stay)."""
    return sorted(str(p.relative_to(root)) for p in root.rglob(".*")
                  if p.name.endswith(".lock") or ".tmp-" in p.name or ".old-" in p.name)


def _tree(path):
    return {str(p.relative_to(path)): p.read_text() for p in sorted(path.rglob("*"))
            if p.is_file()}


_OUT_CASES = ["file", "user_folder", "dangling_link", "link"]


@pytest.mark.parametrize("case", _OUT_CASES)
@pytest.mark.parametrize("command", list(WRITERS))
def test_every_writer_refuses_a_bad_out_before_any_work(tmp_path, capsys, monkeypatch,
                                                        command, case):
    """Issue 21, items 1 and 5: the --out rule of ahv_analysis.outputs, command by command.

    The user's things are left as they were, nothing is left beside them (no lock, no
    staging), and the refusal (status 2, one line naming --out) comes before the work.
    """
    argv, _, _, kind, names = WRITERS[command]
    _no_work(monkeypatch, command)
    out = tmp_path / "out"
    mine = tmp_path / "mine"
    if kind == "file":
        mine.mkdir()
        (mine / "notes.txt").write_text("mine")
    else:
        mine.mkdir()
        for name in names:          # the command's own file names, but the user's files
            (mine / name).write_text("mine")
    if case == "file":
        if kind == "file":
            out.mkdir()
            expected = "is a folder; give a file name"
        else:
            out.write_text("mine")
            expected = "is a file; give a folder"
    elif case == "user_folder":
        if kind == "file":
            out.write_text("my notes")
            expected = "exists and is not an output of `ahv-analysis certify`; pass --force"
        else:
            out = mine
            expected = "holds other files (" if kind == "folder" else \
                f"not a `{command}` study; choose another folder, or pass --force"
    elif case == "dangling_link":
        out.symlink_to(tmp_path / "nowhere")
        expected = f"is a symbolic link (to {str(tmp_path / 'nowhere')!r}, which does not exist)"
    else:
        out.symlink_to(mine / "notes.txt" if kind == "file" else mine)
        expected = "is a symbolic link (to "
    before = _tree(tmp_path)
    code = main([command, "--out", str(out), *argv])
    err = capsys.readouterr().err
    assert code == status.REFUSED, err
    assert f"ahv-analysis {command}: error: --out {str(out)!r}" in err and expected in err
    assert len(err.strip().splitlines()) == 1
    assert _tree(tmp_path) == before
    assert _leftovers(tmp_path) == []
    assert not (tmp_path / "nowhere").exists()


_SECONDS = [(c, False) for c in WRITERS] + [(c, True) for c in WRITERS
                                            if WRITERS[c][3] == "study"]


@pytest.mark.parametrize("command, resume", _SECONDS,
                         ids=[f"{c}-{'resumers' if r else 'writers'}" for c, r in _SECONDS])
def test_a_second_writer_or_resumer_is_refused_at_once(tmp_path, capsys, monkeypatch,
                                                       command, resume):
    """One lock per --out: the second command is refused before its work, naming the
    holder; the holder's lock file is gone once it ends."""
    from ahv_analysis.outputs import hold_study_folder

    argv, _, _, kind, _ = WRITERS[command]
    _no_work(monkeypatch, command)
    out = tmp_path / ("cert.json" if kind == "file" else "out")
    holder = {"file": lambda: owned_file(out, command),
              "folder": lambda: owned_output(out, command),
              "study": lambda: hold_study_folder(out, command, resume=resume)}[kind]
    with holder():
        code = main([command, "--out", str(out), *argv, *(["--resume"] if resume else [])])
        err = capsys.readouterr().err
        assert code == status.REFUSED, err
        assert f"is being written by `ahv-analysis {command}`, process {os.getpid()}" in err
    assert _leftovers(tmp_path) == []


@pytest.mark.parametrize("command", ["reproduce", "certify", "montecarlo"])
def test_force_on_a_link_replaces_the_link_and_not_what_it_points_to(tmp_path, capsys,
                                                                     command):
    """--force through a symbolic --out: the link becomes the output; the folder (or
    file) it pointed to keeps every byte, and no renamed link or copy stays behind.
    One command per function of ahv_analysis.outputs (owned_output, owned_file,
    hold_study_folder)."""
    argv, _, _, kind, _ = WRITERS[command]
    target = tmp_path / "mine"
    target.mkdir()
    (target / "notes.txt").write_text("mine")
    out = tmp_path / "out"
    out.symlink_to(target / "notes.txt" if kind == "file" else target)
    before = _tree(target)
    code = main([command, "--out", str(out), "--force", *argv])
    assert code == status.OK, capsys.readouterr().err
    assert not out.is_symlink()
    if kind == "file":
        assert out.is_file() and "chain" in json.loads(out.read_text())
    else:
        assert json.loads((out / MARKER).read_text())["command"] == command
    assert _tree(target) == before
    assert _leftovers(tmp_path) == []


def test_modes_follow_the_umask(tmp_path):
    """A folder and a file written through ahv_analysis.outputs get 0o777 / 0o666 less
    the umask, as mkdir and open give (not mkdtemp's 0o700 and mkstemp's 0o600)."""
    previous = os.umask(0o022)
    try:
        for mask in (0o022, 0o027):
            os.umask(mask)
            folder, file = tmp_path / f"d{mask:o}", tmp_path / f"f{mask:o}.json"
            with owned_output(folder, "reproduce") as staging:
                (staging / "a.txt").write_text("x")
            with owned_file(file, "certify") as staging:
                staging.write_text("{}")
            assert folder.stat().st_mode & 0o777 == 0o777 & ~mask
            assert (folder / "a.txt").stat().st_mode & 0o777 == 0o666 & ~mask
            assert file.stat().st_mode & 0o777 == 0o666 & ~mask
    finally:
        os.umask(previous)


def test_folder_holding_something_else_is_refused_unless_force(tmp_path, capsys,
                                                              monkeypatch):
    out = tmp_path / "mine"
    out.mkdir()
    (out / "notes.txt").write_text("keep me")
    with monkeypatch.context() as patch:
        _no_work(patch, "compare")              # refused before any run
        assert main(["compare", "--out", str(out), "--controllers", "tangent", "--runs",
                     "0", "--duration", "1", "--no-timing", "--no-figures"]) == \
            status.REFUSED
    err = capsys.readouterr().err
    assert "holds other files (notes.txt), not an output of `ahv-analysis compare`" in err
    assert "--force" in err and (out / "notes.txt").read_text() == "keep me"
    # Another command's output is refused too, naming that command.
    run = tmp_path / "run"
    assert main(["reproduce", "--out", str(run), "--duration", "1", "--nominal",
                 "--no-progress"]) == status.OK
    capsys.readouterr()
    assert main(["envelope", "--out", str(run), "--velocity-points", "1",
                 "--velocity-min", "6000", "--velocity-max", "6000", "--altitude-points",
                 "1", "--altitude-min", "80000", "--altitude-max", "80000",
                 "--no-progress"]) == status.REFUSED
    assert "holds the output of `ahv-analysis reproduce`" in capsys.readouterr().err
    # --force replaces it.
    assert main(["envelope", "--out", str(run), "--velocity-points", "1",
                 "--velocity-min", "6000", "--velocity-max", "6000", "--altitude-points",
                 "1", "--altitude-min", "80000", "--altitude-max", "80000",
                 "--no-progress", "--force", "--json"]) == status.OK
    assert sorted(p.name for p in run.iterdir()) == sorted(
        [MARKER, "envelope.csv", "rhp_zeros.png", "unstable_pole.png"])


def test_out_that_cannot_be_written_is_refused_before_the_simulation(tmp_path, capsys,
                                                                     monkeypatch):
    afile = tmp_path / "afile"
    afile.write_text("x")
    _no_work(monkeypatch, "reproduce")          # a simulation started would give 70
    for out, message in ((afile, "is a file; give a folder"),
                         (afile / "sub", "is a file, not a folder")):
        assert main(["reproduce", "--out", str(out), "--duration", "200",
                     "--no-progress"]) == status.REFUSED
        assert message in capsys.readouterr().err
    assert main(["certify", "--out", str(tmp_path), "--no-progress"]) == status.REFUSED
    assert "is a folder; give a file name" in capsys.readouterr().err


def test_the_current_folder_is_never_replaced(tmp_path, monkeypatch, capsys):
    here = tmp_path / "here"
    here.mkdir()
    (here / "work.txt").write_text("mine")
    monkeypatch.chdir(here)
    for out in (".", ".."):
        assert main(["reproduce", "--out", out, "--force", "--duration", "1",
                     "--no-progress"]) == status.REFUSED
        assert "is the current folder, one above it or the home folder" in \
            capsys.readouterr().err
    assert (here / "work.txt").read_text() == "mine"


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into read-only folders")
def test_read_only_parent_is_refused(tmp_path, capsys):
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o555)
    try:
        assert main(["reproduce", "--out", str(ro / "x"), "--duration", "200",
                     "--no-progress"]) == status.REFUSED
        assert "cannot write in" in capsys.readouterr().err
    finally:
        ro.chmod(0o755)


def test_certificate_file_is_replaced_only_when_it_is_a_certificate(tmp_path):
    target = tmp_path / "cert.json"
    target.write_text("my notes")
    from ahv_analysis.commands.certify import _is_certificate

    with pytest.raises(OutputError, match="exists and is not an output of `ahv-analysis "
                                          "certify`; pass --force"):
        with owned_file(target, "certify", owned=_is_certificate):
            raise AssertionError("not reached")
    assert target.read_text() == "my notes"
    cert = {"envelope": {}, "brackets": {}, "chain": {}, "assumptions": {}, "method": ""}
    with owned_file(target, "certify", force=True) as staging:
        staging.write_text(json.dumps(cert))
        assert target.read_text() == "my notes"          # not before the rename
    assert json.loads(target.read_text()) == cert
    with owned_file(target, "certify", owned=_is_certificate) as staging:
        staging.write_text(json.dumps(dict(cert, method="again")))
    assert json.loads(target.read_text())["method"] == "again"
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".cert.json.tmp")] == []


# ---------------------------------------------------------------------------------
# 2. Every field checked, before any work
# ---------------------------------------------------------------------------------
def _wrong_type(field):
    """A value of the wrong type for ``field`` (by its annotation)."""
    kind = typing.get_type_hints(Scenario)[field.name]
    text = str(kind)
    if kind is bool:
        return "false"                      # the string, not the boolean
    if kind is int:
        return 1.5
    if kind is str:
        return 5
    assert "float" in text, text
    return "one"


_FIELDS = [f for f in dataclasses.fields(Scenario)]


@pytest.mark.parametrize("field", _FIELDS, ids=[f.name for f in _FIELDS])
def test_every_scenario_field_refuses_a_wrong_type_naming_file_field_value(tmp_path,
                                                                          field):
    path = tmp_path / "s.json"
    value = _wrong_type(field)
    path.write_text(json.dumps({field.name: value}))
    with pytest.raises(ScenarioError) as info:
        load_scenario(path)
    message = str(info.value)
    assert f"scenario file {str(path)!r}" in message
    assert f"{field.name} = {value!r} must be" in message


def test_a_new_field_is_type_checked_without_a_rule_of_its_own():
    # Validation reads the fields' annotations: a field added later (as e_V0 of a
    # non-zero initial error would be) is checked for type and finiteness at once.
    @dataclasses.dataclass(frozen=True)
    class Extended(Scenario):
        e_V0: float = 0.0
        label: str = "run"

    assert Extended(e_V0=3).e_V0 == 3.0 and isinstance(Extended(e_V0=3).e_V0, float)
    for change, message in (({"e_V0": "x"}, "e_V0 = 'x' must be a finite number"),
                            ({"e_V0": math.inf}, "e_V0 = inf must be a finite number"),
                            ({"e_V0": True}, "e_V0 = True must be a finite number"),
                            ({"label": 3}, "label = 3 must be a string")):
        with pytest.raises(ScenarioError, match=re.escape(message)):
            Extended(**change)


def _outside(rule):
    """Values just outside a rule's range (or not among its choices)."""
    if rule.choices:
        return ["Euler"]
    values = []
    if rule.low is not None:
        values.append(rule.low if rule.open_low else rule.low - 1)
    if rule.high is not None:
        values.append(rule.high if rule.open_high else rule.high + 1)
    return values


_RANGED = [(name, value) for name, rule in FIELD_RULES.items() for value in _outside(rule)]


@pytest.mark.parametrize("name, value", _RANGED, ids=[f"{n}={v}" for n, v in _RANGED])
def test_every_range_rule_refuses_a_value_outside_it(name, value):
    with pytest.raises(ScenarioError) as info:
        paper_scenario(**{name: value})
    assert str(info.value).startswith(f"{name} = {value!r} must be "
                                      f"{FIELD_RULES[name].describe()}")


@pytest.mark.parametrize("text, message", [
    ("[1, 2]", "the top level is a list; expected a table of scenario fields"),
    ('"k_Q"', "the top level is a str"),
    ('{"scenario": {"k_Q": 3.0}, "runs": 4}', "unknown section(s) or key(s) runs beside"),
    ('{"scenario": [1]}', "scenario = [1] must be a table of fields"),
    ('{"k_Q": 3.0, "wings": 2}', "unknown scenario field(s) wings"),
    ('{"nominal": "false"}', "nominal = 'false' must be true or false"),
    ('{"gamma0_deg": "one"}', "gamma0_deg = 'one' must be a number in (-90, 90)"),
])
def test_scenario_file_shapes_refused(tmp_path, text, message):
    path = tmp_path / "bad.json"
    path.write_text(text)
    with pytest.raises(ScenarioError) as info:
        load_scenario(path)
    assert message in str(info.value) and "bad.json" in str(info.value)


@pytest.mark.parametrize("argv, message", [
    (["--duration", "inf"], f"--duration inf: must be a finite number > 0 and <= "
                            f"{DURATION_MAX_S:g} s"),
    (["--duration", "nan"], "--duration nan: must be a finite number > 0"),
    (["--duration", "1e9"], "--duration 1000000000.0: must be a finite number > 0"),
    (["--duration", "-1"], "--duration -1.0: must be"),
    (["--set", "nominal=maybe"], "--set nominal='maybe': expected true or false"),
    (["--set", "seed=1.5"], "--set seed='1.5': expected an integer"),
    (["--set", "V0=nan"], "--set V0='nan': must be a finite number > 0"),
    (["--set", "n_points=1000000000"], "n_points = 1000000000 must be an integer in"),
    (["--set", "k_Q"], "--set 'k_Q': expected FIELD=VALUE"),
])
def test_cli_values_refused_with_status_2(tmp_path, capsys, monkeypatch, argv, message):
    _no_work(monkeypatch, "reproduce")
    code = main(["reproduce", "--out", str(tmp_path / "o"), "--no-progress"] + argv)
    assert code == status.REFUSED
    assert message in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("argv, message", [
    (["--connect-timeout", "nan"], "--connect-timeout nan: must be a finite number"),
    (["--connect-timeout", "0"], "--connect-timeout 0.0: must be a finite number"),
    (["--resume", "--force"], "--resume and --force: give one"),
    (["--uncertainty", "nan"], "--uncertainty = nan: the percentage must be in (0, 100)"),
    (["--runs", "0"], "runs = 0 must be an integer >= 1"),
    (["--workers", "0"], "workers = 0 must be an integer >= 1"),
    (["--duration", "inf"], "--duration inf: must be a finite number > 0"),
    (["--set", "seed=-4"], "seed = -4 must be a non-negative integer"),
])
def test_montecarlo_flags_refused_before_any_cluster(tmp_path, capsys, monkeypatch, argv,
                                                    message):
    import ahv_analysis.simulation.montecarlo.cluster as mc

    def no_cluster(*args, **kwargs):
        raise AssertionError("a cluster was started or connected")
    monkeypatch.setattr(mc, "_local_cluster", no_cluster)
    monkeypatch.setattr(mc, "_connect", no_cluster)
    out = tmp_path / "mc"
    assert main(["montecarlo", "--out", str(out), "--no-progress"] + argv) == \
        status.REFUSED
    assert message in capsys.readouterr().err
    assert not out.exists()


@pytest.mark.parametrize("text, message", [
    ('[meta]\nextends = "an2020-substitute"\n[extra]\nx = 1\n',
     "unknown section(s) extra; a parameter file has only meta, coefficients"),
    ('[meta]\nextends = "an2020-substitute"\nauthor = "me"\n',
     "unknown key meta.author; known: name, description, extends"),
    ('[meta]\nextends = 5\n', "meta.extends = 5 must be a string"),
    ('meta = 3\n[coefficients.mass]\nvalue = 1.0\n', "meta = 3 must be a table"),
    ('[meta]\nextends = "an2020-substitute"\n[coefficients.mass]\nvalue = 300.0\n'
     'group = 3\n', "coefficient 'mass' has group = 3; it must be a string"),
])
def test_parameter_file_unknown_or_mistyped_entries_refused(tmp_path, text, message):
    path = tmp_path / "p.toml"
    path.write_text(text)
    with pytest.raises(ParameterError) as info:
        load_parameters(path)
    assert message in str(info.value) and str(path) in str(info.value)


def test_trim_outside_the_validated_envelope_is_refused_with_its_bounds(capsys):
    assert main(["trim", "--velocity", "20000", "--altitude", "30000"]) == status.REFUSED
    err = capsys.readouterr().err
    assert "V = 20000 ft/s outside [4500, 10000] ft/s" in err
    assert "h = 30000 ft outside [60000, 110000] ft" in err
    # With --outside-envelope it trims, and says so on stderr.
    assert main(["trim", "--velocity", "9900", "--altitude", "115000",
                 "--outside-envelope", "--json"]) == status.OK
    captured = capsys.readouterr()
    assert "warning: h beyond the model's validated envelope" in captured.err
    assert math.isfinite(json.loads(captured.out)["Phi"])


def test_linearize_outside_the_envelope_warns_as_the_readme_promises(capsys):
    # 115,000 ft is above the validated 110,000 ft (VALIDATED_ENVELOPE).
    assert main(["linearize", "--velocity", "9900", "--altitude", "115000",
                 "--outside-envelope", "--json"]) == status.OK
    captured = capsys.readouterr()
    assert "ahv-analysis linearize: warning: h beyond the model's validated envelope" in \
        captured.err
    assert json.loads(captured.out)["poles"]


@pytest.mark.parametrize("command, has_flag", [("trim", True), ("linearize", True),
                                               ("reproduce", False)])
def test_an_envelope_refusal_names_only_the_commands_own_flags(tmp_path, capsys,
                                                               command, has_flag):
    argv = ["--velocity", "12000"] if has_flag else \
        ["--set", "V0=12000", "--out", str(tmp_path / "r"), "--no-progress"]
    assert main([command, *argv]) == status.REFUSED
    err = capsys.readouterr().err
    assert "V = 12000 ft/s outside [4500, 10000] ft/s: beyond the model's validated" in err
    assert ("--outside-envelope" in err) == has_flag
    assert "outside_envelope=True" not in err
    assert not (tmp_path / "r").exists()


def test_a_parameter_file_extending_itself_through_dotdot_is_found_by_its_path(
        tmp_path, monkeypatch, capsys):
    sub = tmp_path / "sub"
    sub.mkdir()
    body = "\n[coefficients.mass]\nvalue = 300.0\n"
    (sub / "a.toml").write_text('[meta]\nextends = "../sub/a.toml"' + body)
    (sub / "c.toml").write_text('[meta]\nextends = "../b.toml"' + body)
    (tmp_path / "b.toml").write_text('[meta]\nextends = "sub/c.toml"' + body)
    monkeypatch.chdir(sub)
    for name, chain in (("a.toml", "a.toml -> a.toml"),
                        ("c.toml", "c.toml -> b.toml -> c.toml")):
        assert main(["trim", "--params", name]) == status.REFUSED
        err = capsys.readouterr().err.strip()
        assert err == (f"ahv-analysis trim: error: parameter file "
                       f"{str(sub / name)!r} extends itself ({chain})")


def test_a_folder_given_as_a_file_is_refused_as_a_folder(tmp_path, capsys):
    folder = tmp_path / "dir"
    folder.mkdir()
    assert main(["trim", "--params", str(folder)]) == status.REFUSED
    assert f"parameter file {str(folder)!r} is a folder; give a .toml file" in \
        capsys.readouterr().err
    assert main(["reproduce", "--scenario", str(folder), "--out", str(tmp_path / "o"),
                 "--no-progress"]) == status.REFUSED
    assert f"scenario file {str(folder)!r} is a folder; give a TOML or JSON file" in \
        capsys.readouterr().err
    assert not (tmp_path / "o").exists()


def test_leaving_the_validated_envelope_along_a_run_is_flagged_with_its_time():
    """Issue 21: the envelope was checked at the trim only (a loop commanded to
    V_cmd = 1500 ft/s went unflagged until a domain error).  Trimmed at 4700 ft/s and
    commanded down, V crosses the validated 4500 ft/s (VALIDATED_ENVELOPE) mid-run: the
    time reported is where the trajectory's interpolant is 4500 ft/s (to 1e-6 ft/s);
    the paper's own run stays inside (null)."""
    import numpy as np

    from ahv_analysis.reporting.summary import summarize_run
    from ahv_analysis.simulation.fast import simulate_fast

    down = simulate_fast(paper_scenario(V0=4700.0, h0=70000.0, V_cmd=1500.0,
                                        h_cmd=70000.0, duration=60.0, n_points=601,
                                        nominal=True))
    at = summarize_run(down)["left_validated_envelope_at_s"]
    assert 0.0 < at < 60.0
    V = down.trajectory.outputs(np.array([at]))[list(down.trajectory.output_labels).index(
        "V")][0]
    assert V == pytest.approx(4500.0, abs=1e-6)
    assert (down.trajectory.step_outputs[list(down.trajectory.output_labels).index("V")]
            [down.trajectory.step_times < at] > 4500.0).all()
    inside = simulate_fast(paper_scenario(duration=5.0, n_points=51, nominal=True))
    assert summarize_run(inside)["left_validated_envelope_at_s"] is None


def test_a_domain_error_in_the_trim_is_reported_with_the_flight_condition(monkeypatch):
    import ahv_analysis.analysis.trim as trim_mod

    real = trim_mod.plant_equations

    def failing(t, x, u, c, *args, **kwargs):
        # The check on the real plant (Rayleigh choking) fails as math.sqrt would.
        if c["choking"].kind == "rayleigh":
            raise ValueError("math domain error")
        return real(t, x, u, c, *args, **kwargs)

    monkeypatch.setattr(trim_mod, "plant_equations", failing)
    with pytest.raises(trim_mod.TrimError) as info:
        trim_mod.find_trim(6000.0, 80000.0, 0.0, alpha=math.radians(3.5))
    assert str(info.value) == (
        "the model's equations left their domain (ValueError: math domain error) at "
        "V = 6000 ft/s, h = 80000 ft, alpha = 3.5 deg (a point the trim evaluated)")


@pytest.mark.parametrize("V, h, alpha_deg, expected", [
    # 300,000 ft is above the 1976 standard atmosphere's 86 km (282,152 ft).
    (6000.0, 300000.0, 3.0, "altitude h = 300000 ft is outside the standard atmosphere"),
    # 500 ft/s at 80,000 ft (a = 977.6 ft/s, the standard atmosphere) is Mach 0.511.
    (500.0, 80000.0, 3.0, "free-stream Mach = 0.5114 is not supersonic"),
    # ramp 6.2 deg + alpha -10 deg: an expansion, no shock.
    (6000.0, 80000.0, -10.0, "theta = ramp_angle + alpha = -3.8 deg is not > 0"),
    # Mach 3 (gamma 1.4): the largest attached deflection is 34.07 deg (oblique-shock
    # tables, NACA 1135); 36 deg is beyond it, 32 deg is not.
    (3.0 * 977.6, 80000.0, 36.0 - 6.2, "beyond the shock-detachment angle at Mach 3"),
    (3.0 * 977.6, 80000.0, 32.0 - 6.2, None),
])
def test_domain_errors_name_the_quantity_its_value_and_the_condition(V, h, alpha_deg,
                                                                    expected):
    from ahv_analysis.model.domain import domain_violation, explain_domain_error
    from ahv_analysis.model.plant import plant_params

    c = plant_params()
    found = domain_violation(V, h, math.radians(alpha_deg), c)
    if expected is None:
        assert found is None
        return
    assert expected in found
    message = explain_domain_error(ValueError("math domain error"),
                                   [V, h, 0.0, math.radians(alpha_deg)], c, where="here")
    assert message.startswith(found)
    assert f"at V = {V:g} ft/s, h = {h:g} ft" in message and "(here)" in message


# ---------------------------------------------------------------------------------
# 3, 5. Studies killed, resumed; exit statuses
# ---------------------------------------------------------------------------------
def test_sigterm_keeps_the_bookkeeping_and_resume_equals_the_uninterrupted_study(
        tmp_path, uninterrupted):
    out = tmp_path / "mc"
    proc = subprocess.Popen(_cli(*_mc_args(out, "--workers", "1")), env=_env(),
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        _wait_for(lambda: _chunks(out), 90, "the first chunk")
        proc.send_signal(signal.SIGTERM)      # to the command alone, as a batch system
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == status.TERMINATED
    assert "terminated (SIGTERM)" in err and "--resume" in err
    written = len(_chunks(out))
    assert 1 <= written < RUNS
    sessions = read_study(out)["sessions"]
    assert [s["runs_computed"] for s in sessions] == [written]   # bookkeeping kept
    assert main(_mc_args(out, "--resume", "--workers", "1", "--json")) == status.OK
    assert _every_run_once(out)
    pd.testing.assert_frame_equal(_results(read_results(out)), uninterrupted)
    assert sum(s["runs_computed"] for s in read_study(out)["sessions"]) == RUNS


def test_killed_study_with_a_corrupt_chunk_resumes_and_sets_the_chunk_aside(
        tmp_path, uninterrupted, capsys):
    out = tmp_path / "mc"
    proc = subprocess.Popen(_cli(*_mc_args(out, "--workers", "1")), env=_env(),
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            start_new_session=True)
    try:
        _wait_for(lambda: len(_chunks(out)) >= 2, 90, "two chunks")
    finally:
        os.killpg(proc.pid, signal.SIGKILL)   # no handler, no cleanup
        proc.wait(timeout=30)
    victim = _chunks(out)[0]
    data = victim.read_bytes()
    victim.write_bytes(data[: len(data) // 2])          # a truncated chunk
    with pytest.warns(CorruptChunkWarning, match=f"chunk {victim.name} does not match the "
                                                 "SHA-256 recorded in"):
        code = main(_mc_args(out, "--resume", "--workers", "1"))
    assert code == status.OK
    aside = victim.with_name(victim.name + ".corrupt-0")
    assert aside.is_file() and aside.stat().st_size == len(data) // 2
    assert _every_run_once(out)
    pd.testing.assert_frame_equal(_results(read_results(out)), uninterrupted)


@pytest.fixture(scope="module")
def finished_study(tmp_path_factory):
    """A finished study of the CLI (4 chunks of one run), copied by each test."""
    out = tmp_path_factory.mktemp("finished") / "mc"
    assert main(_mc_args(out, "--workers", "1")) == status.OK
    return out


def _sha256(path):
    import hashlib

    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def _rewrite(path, table, *, version="1", checksum=True):
    """Write ``table`` over a chunk with a schema version, and a matching checksum."""
    table = table.replace_schema_metadata({"ahv_analysis.chunk_schema": version})
    pq.write_table(table, path)
    if checksum:
        Path(f"{path}.sha256").write_text(f"{_sha256(path)}  {Path(path).name}\n")


def _corrupt(victim, kind):
    """Damage one chunk file as the issue's probes did; the message it must give."""
    if kind == "bit_flip":                      # one bit of the file, anywhere
        data = bytearray(victim.read_bytes())
        data[len(data) // 2] ^= 0x10
        victim.write_bytes(bytes(data))
        return "does not match the SHA-256 recorded in"
    if kind == "status_rewritten":              # the rows' status made null, no new sum
        table = pq.read_table(victim)
        i = table.schema.get_field_index("status")
        _rewrite(victim, table.set_column(i, "status", pa.nulls(len(table), pa.string())),
                 checksum=False)
        return "does not match the SHA-256 recorded in"
    if kind == "empty":
        victim.write_bytes(b"")
        return "does not match the SHA-256 recorded in"
    if kind == "no_checksum":
        Path(f"{victim}.sha256").unlink()
        return f"has no SHA-256 recorded beside it ({victim.name}.sha256)"
    if kind == "wrong_schema":                  # a sound file, checksum and all
        table = pq.read_table(victim)
        _rewrite(victim, table.drop_columns(["status"]))
        return "does not have the study's columns (missing: status; not the study's: none"
    assert kind == "old_version"
    _rewrite(victim, pq.read_table(victim), version="0")
    return "has chunk schema version '0', not '1'"


_CORRUPTIONS = ["bit_flip", "status_rewritten", "empty", "no_checksum", "wrong_schema",
                "old_version"]


def test_each_chunk_carries_its_schema_version_and_sha256(finished_study):
    files = _chunks(finished_study)
    assert len(files) == RUNS
    for f in files:
        recorded = Path(f"{f}.sha256").read_text()
        assert recorded == f"{_sha256(f)}  {f.name}\n"        # the sha256sum format
        assert pq.read_schema(f).metadata[b"ahv_analysis.chunk_schema"] == b"1"


@pytest.mark.parametrize("kind", _CORRUPTIONS)
def test_a_chunk_failing_its_checksum_or_schema_is_set_aside(finished_study, tmp_path,
                                                             kind):
    """Issue 21, item 3: every damaged chunk is set aside (its runs missing, so a resume
    flies them again), never read: one flipped bit included."""
    import shutil

    out = tmp_path / "mc"
    shutil.copytree(finished_study, out)
    victim = _chunks(out)[1]                     # run 1
    expected = _corrupt(victim, kind)
    with pytest.warns(CorruptChunkWarning, match=re.escape(f"chunk {victim.name} {expected}")):
        table = read_results(out)
    assert list(table["run"]) == [0, 2, 3]
    assert not victim.exists()
    assert victim.with_name(victim.name + ".corrupt-0").is_file()
    assert Path(f"{victim}.corrupt-0.sha256").is_file() == (kind != "no_checksum")


def test_resume_over_a_chunk_of_the_wrong_schema_equals_the_uninterrupted_study(
        finished_study, tmp_path, uninterrupted):
    """The issue's probe: a chunk of another schema made --resume exit 70 (KeyError in
    the report); it is set aside and flown again."""
    import shutil

    out = tmp_path / "mc"
    shutil.copytree(finished_study, out)
    _corrupt(_chunks(out)[2], "wrong_schema")
    with pytest.warns(CorruptChunkWarning, match="does not have the study's columns"):
        code = main(_mc_args(out, "--resume", "--workers", "1"))
    assert code == status.OK
    assert _every_run_once(out)
    pd.testing.assert_frame_equal(_results(read_results(out)), uninterrupted)
    summary = json.loads((out / "summary.json").read_text(), parse_constant=_no_constant)
    assert summary["runs"] == RUNS and summary["missing_values"] == {"count": 0, "keys": []}


def _no_constant(name):
    raise AssertionError(f"{name} in a strict JSON report")


def test_summary_json_is_strict_json_with_the_missing_values_counted(finished_study,
                                                                      tmp_path):
    """Two runs whose status is null (a chunk written so, with its checksum): the
    report says null for them and counts 2 missing values, with no literal NaN."""
    import shutil

    from ahv_analysis.reporting.robustness import write_robustness_report
    from ahv_analysis.simulation.montecarlo import write_chunk

    out = tmp_path / "mc"
    shutil.copytree(finished_study, out)
    for victim in _chunks(out)[:2]:              # runs 0 and 1
        table = pq.read_table(victim)
        i = table.schema.get_field_index("status")
        write_chunk(victim.parent, table.set_column(i, "status",
                                                    pa.nulls(len(table), pa.string())))
    summary = write_robustness_report(out, rerun_worst=False)
    written = json.loads((out / "summary.json").read_text(), parse_constant=_no_constant)
    assert written == summary
    assert summary["missing_values"]["count"] == 2
    assert all(key.endswith(".status") for key in summary["missing_values"]["keys"])


def test_second_study_on_a_locked_folder_and_study_folder_rules(tmp_path, capsys):
    from ahv_analysis.outputs import hold_study_folder

    out = tmp_path / "mc"
    with hold_study_folder(out, "montecarlo"):
        assert main(_mc_args(out)) == status.REFUSED
        assert "is being written by `ahv-analysis montecarlo`" in capsys.readouterr().err
    other = tmp_path / "other"
    other.mkdir()
    (other / "data.csv").write_text("1")
    assert main(_mc_args(other, "--resume")) == status.REFUSED
    assert "holds other files (data.csv), not a `montecarlo` study" in \
        capsys.readouterr().err


def test_stopped_runs_exit_1_for_reproduce_and_0_for_compare(tmp_path):
    # Surfaces limited to 5 deg cannot hold the 12 deg trim elevator: the pitch-rate
    # error reaches its bound (tests/test_closed_loop.py shows the diagnostic).
    # (the zero-error start: no consistent start exists below the trim elevator)
    stop = ["--nominal", "--duration", "5", "--set", "limit_surfaces=true",
            "--set", "surface_limit_deg=5", "--set", "start=zero-error"]
    assert main(["reproduce", "--out", str(tmp_path / "r"), "--no-progress"] + stop) \
        == status.STOPPED
    assert json.loads((tmp_path / "r" / "summary.json").read_text())["completed"] is False
    assert main(["compare", "--out", str(tmp_path / "c"), "--controllers", "tangent",
                 "--engine", "reference", "--no-timing", "--no-figures"] + stop) \
        == status.OK
    data = json.loads((tmp_path / "c" / "compare.json").read_text())
    assert data["controllers"][0]["nominal"]["completed"] is False


@pytest.fixture(scope="module")
def compiled_loop_files():
    """The closed loop of ``CLI_SCENARIO`` compiled (or loaded) in the user's cache: its
    module, the module's machine code files and its cache index entry.  A test copies
    them into a cache folder of its own, so its first compile there is a load (the one
    compile per structure is the suite's, not each test's)."""
    import ahv_analysis.simulation.fast.index as fast_system
    from ahv_analysis.controllers.closedloop import build_closed_loop
    from ahv_analysis.simulation.fast.compiler import machine_code_folder
    from ahv_analysis.simulation.fast.wiring import structure_key

    system = build_closed_loop(CLI_SCENARIO).system
    fast = fast_system.compile_closed_loop(system)
    source = Path(fast.source)
    machine_code = sorted(machine_code_folder(fast.module, source).glob(f"{source.stem}.*"))
    index = fast_system._index_path(system, structure_key(system))
    assert machine_code and index is not None and index.is_file()
    return source, machine_code, index


def _seed_cache(folder, files):
    """Copy ``compiled_loop_files`` into the cache folder ``folder`` (times kept: numba
    checks its machine code against the module's modification time and size)."""
    import shutil

    source, machine_code, index = files
    (folder / "__pycache__").mkdir(parents=True)
    for f in (source, index):
        shutil.copy2(f, folder / f.name)
    for f in machine_code:
        shutil.copy2(f, folder / "__pycache__" / f.name)


@pytest.mark.parametrize("damage", ["truncated", "garbage"])
def test_a_damaged_fast_path_cache_module_is_generated_again(tmp_path, monkeypatch,
                                                             damage, compiled_loop_files):
    """Issue 21: a damaged module in the fast path's cache gave status 70; it is
    written again.  A truncated module fails its SHA-256 seal; garbage without a seal
    (as a module from before seals could become) fails to import.  In a cache folder
    of this test's own (AHV_ANALYSIS_CACHE), holding a copy of the compiled module:
    the shared one is not touched."""
    import ahv_analysis.simulation.fast.cache as cache
    import ahv_analysis.simulation.fast.index as fast_system
    from ahv_analysis.controllers.closedloop import build_closed_loop

    _seed_cache(tmp_path / "fast", compiled_loop_files)
    monkeypatch.setenv("AHV_ANALYSIS_CACHE", str(tmp_path))
    system = build_closed_loop(CLI_SCENARIO).system

    def compiled():
        monkeypatch.setattr(fast_system, "_COMPILED", {})
        for name in [n for n in sys.modules if n.startswith("ahv_fast_")]:
            monkeypatch.delitem(sys.modules, name)
        return fast_system.compile_closed_loop(system)

    first = compiled()
    path = Path(first.source)
    assert path.parent == tmp_path / "fast" and cache.intact(path)
    sound = path.read_text()
    path.write_text(sound[: len(sound) // 2] if damage == "truncated" else "def rhs(:\n")
    for name in [n for n in sys.modules if n.startswith("ahv_fast_")]:
        monkeypatch.delitem(sys.modules, name)
    with pytest.raises(cache.DamagedModule, match="is damaged" if damage == "truncated"
                       else "does not import"):
        cache.import_module(path)
    again = compiled()
    assert Path(again.source) == path and path.read_text() == sound
    assert callable(again.module.rhs)


def test_help_states_the_exit_statuses(capsys):
    with pytest.raises(SystemExit):
        main(["--help"])
    text = capsys.readouterr().out
    assert "exit status:" in text
    for code in (status.OK, status.STOPPED, status.REFUSED, status.RECHECK_FAILED,
                 status.UNFINISHED, status.INTERNAL, status.INTERRUPTED, status.TERMINATED):
        assert re.search(rf"(^|\s){code}\s", text), code


@pytest.mark.parametrize("cause, code, said", [
    (status.Terminated(), status.TERMINATED, "terminated (SIGTERM)"),
    (KeyboardInterrupt(), status.INTERRUPTED, "interrupted"),
    (None, status.INTERNAL, "Traceback"),
])
def test_an_interrupt_inside_compiled_code_is_an_interrupt(cause, code, said, monkeypatch,
                                                           capsys):
    # numba re-raises a signal that arrives while its compiled integrator calls back
    # into Python as a SystemError whose __cause__ is the interrupt (seen on
    # `certify --close --tube --windows-from` under SIGTERM, 2026-12-24): the command
    # must exit as interrupted, not with a traceback and exit 70
    from ahv_analysis.commands import trim as trim_command

    def raising(args):
        error = SystemError("CPUDispatcher(<function integrate>) returned a result with "
                            "an exception set")
        if cause is None:
            raise error
        raise error from cause
    monkeypatch.setattr(trim_command, "run", raising)
    assert main(["trim"]) == code
    assert said in capsys.readouterr().err


# ---------------------------------------------------------------------------------
# 3, 6. Schedulers: none, not Dask, no worker, workers lost; loopback only
# ---------------------------------------------------------------------------------
@pytest.fixture
def bare_listener():
    """A TCP listener on 127.0.0.1 that accepts and never answers."""
    sock = socket.socket()
    sock.bind(("127.0.0.1", 0))
    sock.listen(8)
    accepted = []
    stop = threading.Event()

    def serve():
        sock.settimeout(0.2)
        while not stop.is_set():
            try:
                accepted.append(sock.accept()[0])
            except OSError:
                continue

    thread = threading.Thread(target=serve, daemon=True)
    thread.start()
    yield f"tcp://127.0.0.1:{sock.getsockname()[1]}"
    stop.set()
    thread.join(2)
    for conn in accepted:
        conn.close()
    sock.close()


@pytest.fixture
def http_listener():
    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0),
                                             http.server.BaseHTTPRequestHandler)
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    yield f"tcp://127.0.0.1:{server.server_address[1]}"
    server.shutdown()
    server.server_close()


@pytest.mark.parametrize("listener", ["bare_listener", "http_listener"])
def test_a_listener_that_is_not_dask_fails_within_the_deadline(request, tmp_path,
                                                               listener):
    address = request.getfixturevalue(listener)
    # The subprocess's timeout is the target (connect timeout + 30 s), a guard
    # against a hang only: the outcome is what is asserted.
    done = subprocess.run(_cli(*_mc_args(tmp_path / "x", "--scheduler", address,
                                         "--connect-timeout", "1")),
                          env=_env(), capture_output=True, text=True, timeout=1 + 30)
    assert done.returncode == status.UNFINISHED, done.stderr
    assert f"scheduler = {address!r}: cannot connect within 1.0 s (no Dask answer" in \
        done.stderr
    assert not (tmp_path / "x").exists()


@pytest.fixture(scope="module")
def scheduler(tmp_path_factory):
    """A ``dask scheduler`` process on 127.0.0.1, stopped at the end.

    Its HTTP server gets a loopback address too: with ``--no-dashboard`` alone it
    would listen on every interface.
    """
    folder = tmp_path_factory.mktemp("scheduler")
    info = folder / "scheduler.json"
    proc = subprocess.Popen(
        [sys.executable, "-m", "distributed.cli.dask_scheduler", "--host", "127.0.0.1",
         "--port", "0", "--dashboard-address", "127.0.0.1:0", "--scheduler-file",
         str(info)],
        env=_env(), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
        start_new_session=True)
    try:
        _wait_for(info.is_file, 60, "the scheduler file")
        _wait_for(lambda: "address" in info.read_text(), 10, "the scheduler address")
        address = json.loads(info.read_text())["address"]
        assert address.startswith("tcp://127.0.0.1:")
        yield address
    finally:
        _assert_loopback_only(proc.pid)
        os.killpg(proc.pid, signal.SIGTERM)
        proc.wait(timeout=30)


def _start_worker(address):
    return subprocess.Popen(
        [sys.executable, "-m", "distributed.cli.dask_worker", address, "--nthreads", "1",
         "--nworkers", "1", "--no-nanny", "--host", "127.0.0.1", "--dashboard-address",
         "127.0.0.1:0", "--memory-limit", "0"],
        env=_env(), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
        start_new_session=True)


def _assert_loopback_only(pid):
    """Every listening socket of process ``pid`` (and its children) is on 127.0.0.1."""
    import psutil

    top = psutil.Process(pid)
    listening = [c.laddr.ip for p in [top, *top.children(recursive=True)]
                 for c in p.net_connections(kind="inet") if c.status == psutil.CONN_LISTEN]
    assert listening and set(listening) == {"127.0.0.1"}, listening


def _stop(proc):
    if proc.poll() is None:
        os.killpg(proc.pid, signal.SIGKILL)
    proc.wait(timeout=30)


def _worker_count(address):
    from distributed import Client

    with Client(address, timeout="10s") as client:
        return len(client.scheduler_info()["workers"])


def test_a_scheduler_with_no_worker_ends_within_the_timeout(scheduler, tmp_path):
    assert _worker_count(scheduler) == 0
    done = subprocess.run(_cli(*_mc_args(tmp_path / "x", "--scheduler", scheduler,
                                         "--connect-timeout", "2")),
                          env=_env(), capture_output=True, text=True, timeout=2 + 30)
    assert done.returncode == status.UNFINISHED, done.stderr
    assert "has no worker after 2 s (--connect-timeout)" in done.stderr


def test_a_worker_killed_mid_study_while_another_remains(scheduler, tmp_path,
                                                         uninterrupted):
    out = tmp_path / "mc"
    workers = [_start_worker(scheduler), _start_worker(scheduler)]
    try:
        _wait_for(lambda: _worker_count(scheduler) == 2, 60, "two workers", 0.5)
        for proc in workers:
            _assert_loopback_only(proc.pid)
        # One worker killed after the first chunk: the other finishes the study.
        killer = threading.Thread(target=lambda: (
            _wait_for(lambda: _chunks(out), 120, "a chunk"), _stop(workers[0])))
        killer.start()
        code = main(_mc_args(out, "--scheduler", scheduler, "--connect-timeout", "3"))
        killer.join(10)
        assert code == status.OK and workers[0].poll() is not None
        assert _every_run_once(out)
        pd.testing.assert_frame_equal(_results(read_results(out)), uninterrupted)
        # (The last worker killed: test_only_worker_killed_at_each_point_... below.)
    finally:
        for proc in workers:
            _stop(proc)


def _keys_in_memory(address):
    from distributed import Client

    with Client(address, timeout="10s") as client:
        return {k for keys in client.has_what().values() for k in keys}


def _kill_at(point, worker, address):
    """A hook on the client's chunk writing (or its chunking) that kills ``worker``.

    ``before``: as the client cuts the runs into chunks, connected, nothing submitted.
    ``during``: as the first chunk is written (the worker busy with the next one).
    ``after``: as the first chunk is written, once the worker holds the *next* chunk's
    finished rows that the client has not fetched yet (their only copy dies with it).
    """
    import ahv_analysis.simulation.montecarlo.cluster as mc

    fired = []

    def kill():
        if not fired:
            fired.append(point)
            _stop(worker)

    if point == "before":
        real_chunks = mc._chunks

        def chunks(*args, **kwargs):
            kill()
            return real_chunks(*args, **kwargs)
        return "_chunks", chunks, fired
    real_write = mc._write_chunk

    def write(folder, rows, schema):
        real_write(folder, rows, schema)
        if point == "after" and not fired:
            mine = f"ahv-montecarlo-{rows[0]['run']}-{rows[-1]['run']}-"
            _wait_for(lambda: any(not k.startswith(mine) and k.startswith("ahv-montecarlo")
                                  for k in _keys_in_memory(address)),
                      120, "the next chunk's rows held by the worker", 0.1)
        kill()
    return "_write_chunk", write, fired


@pytest.mark.parametrize("point", ["before", "during", "after"])
def test_only_worker_killed_at_each_point_gives_status_4_then_resume(
        scheduler, tmp_path, uninterrupted, capsys, monkeypatch, point):
    """Issue 21: the only worker ``kill -9``-ed before, during or right after a chunk.

    Right after a chunk, an unbounded ``future.result()`` waited for ever for rows
    that died with the worker; now every fetch is bounded and the watchdog ends the
    study (status 4, its reason), which a resume on a new worker then completes.
    """
    import ahv_analysis.simulation.montecarlo.cluster as mc

    out = tmp_path / "mc"
    _wait_for(lambda: _worker_count(scheduler) == 0, 60, "no worker left", 0.5)
    worker = _start_worker(scheduler)
    try:
        _wait_for(lambda: _worker_count(scheduler) == 1, 60, "the worker", 0.5)
        name, hook, fired = _kill_at(point, worker, scheduler)
        with monkeypatch.context() as patch:
            patch.setattr(mc, name, hook)
            code = main(_mc_args(out, "--scheduler", scheduler, "--connect-timeout", "2"))
        err = capsys.readouterr().err
        assert fired == [point] and worker.poll() is not None
        assert code == status.UNFINISHED, err
        assert "no Dask worker for 2 s (--connect-timeout)" in err and "resume" in err
        written = len(_chunks(out))
        assert (written == 0) if point == "before" else (1 <= written < RUNS)
        assert sum(s["runs_computed"] for s in read_study(out)["sessions"]) == written
        worker = _start_worker(scheduler)
        _wait_for(lambda: _worker_count(scheduler) == 1, 60, "a new worker", 0.5)
        assert main(_mc_args(out, "--resume", "--scheduler", scheduler)) == status.OK
        assert _every_run_once(out)
        pd.testing.assert_frame_equal(_results(read_results(out)), uninterrupted)
    finally:
        _stop(worker)


def test_installing_the_compiled_module_is_a_bounded_wait(monkeypatch):
    """The workers' install of the shipped module (fast path) is waited on with the
    watchdog running and under a ceiling, like every other wait of the client."""
    import ahv_analysis.simulation.montecarlo.cluster as mc
    from ahv_analysis.simulation.errors import SchedulerError

    never = threading.Event()
    monkeypatch.setattr(mc, "_worker_count", lambda client, timeout: 0)
    watchdog = mc._Watchdog(None, 0.5, "out", lambda left: "the module to install")
    with pytest.raises(SchedulerError, match=r"no Dask worker for 0\.5 s \(--connect-"
                                             r"timeout\) with the module to install"):
        mc._bounded_call(never.wait, watchdog, ceiling=600.0, what="installing")
    monkeypatch.setattr(mc, "_worker_count", lambda client, timeout: 1)
    watchdog = mc._Watchdog(None, 0.5, "out", lambda left: "the module to install")
    with pytest.raises(SchedulerError, match=r"installing took more than 0\.5 s"):
        mc._bounded_call(never.wait, watchdog, ceiling=0.5, what="installing")
    assert mc._bounded_call(lambda: 3, watchdog, ceiling=600.0, what="installing") == 3
    with pytest.raises(KeyError, match="raised by the call"):
        mc._bounded_call(lambda: {}["raised by the call"], watchdog, ceiling=600.0,
                         what="installing")
    never.set()


def test_local_cluster_listens_on_loopback_only_without_dashboard(tmp_path, monkeypatch):
    import psutil

    import ahv_analysis.simulation.montecarlo.cluster as mc

    seen = {}

    class Recording(mc.LocalCluster):
        """The study's own LocalCluster, inspected once its workers are up."""

        def __init__(self, *args, **kwargs):
            super().__init__(*args, **kwargs)
            me = psutil.Process()
            seen["listening"] = sorted(
                (c.laddr.ip, proc.pid) for proc in [me, *me.children(recursive=True)]
                for c in proc.net_connections(kind="inet") if c.status == psutil.CONN_LISTEN)
            seen["scheduler"] = self.scheduler_address
            seen["workers"] = list(self.scheduler_info["workers"])
            # The scheduler's HTTP server (health and metrics routes) always runs; the
            # dashboard is the bokeh application on it, absent here: /status is 404.
            port = next(iter(self.scheduler.http_server._sockets.values())).getsockname()[1]
            try:
                urllib.request.urlopen(f"http://127.0.0.1:{port}/status", timeout=5)
                seen["status_page"] = 200
            except urllib.error.HTTPError as exc:
                seen["status_page"] = exc.code

    monkeypatch.setattr(mc, "LocalCluster", Recording)
    assert main(["montecarlo", "--runs", "1", "--duration", DURATION, *TOLERANCES,
                 "--workers", "1", "--engine", "reference", "--no-progress", "--no-rerun",
                 "--out", str(tmp_path / "mc")]) == status.OK
    assert seen["scheduler"].startswith("tcp://127.0.0.1:")
    assert seen["workers"] and all(w.startswith("tcp://127.0.0.1:") for w in seen["workers"])
    # Scheduler, its HTTP server and the worker processes: every socket on loopback.
    assert len(seen["listening"]) >= 3
    assert {ip for ip, _ in seen["listening"]} == {"127.0.0.1"}
    assert seen["status_page"] == 404
