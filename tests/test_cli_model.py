"""The model commands end to end: ``ahv-analysis trim``, ``linearize``, ``envelope``."""

import json
import math
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from ahv_analysis.analysis.flight_envelope import envelope_columns
from ahv_analysis.analysis.linearize import CHANNELS, linearize_at_trim
from ahv_analysis.analysis.trim import find_trim
from ahv_analysis.cli import main
from ahv_analysis.commands.trim import JSON_KEYS
from ahv_analysis.model.parameters import load_parameters

LINEARIZE_KEYS = ["states", "inputs", "outputs", "A", "B", "C", "D", "poles", "modes",
                  "zeros", "rhp_zeros", "nonminimum_phase"]


def _json(capsys, argv):
    assert main(argv) == 0
    return json.loads(capsys.readouterr().out)


def test_trim_json_matches_find_trim(capsys):
    out = _json(capsys, ["trim", "--velocity", "6000", "--altitude", "80000",
                         "--alpha-deg", "3.5", "--json"])
    assert list(out) == list(JSON_KEYS)
    # Independent path: the same trim from the Python API.
    direct = find_trim(6000.0, 80000.0, 0.0, alpha=math.radians(3.5)).to_dict()
    for key in JSON_KEYS:
        assert out[key] == pytest.approx(direct[key], rel=1e-12, abs=1e-15)


def test_trim_defaults_to_delta_c_zero_and_reads_gamma(capsys):
    out = _json(capsys, ["trim", "--velocity", "7000", "--altitude", "85000",
                         "--gamma-deg", "1", "--json"])
    assert out["delta_c_deg"] == 0.0
    direct = find_trim(7000.0, 85000.0, math.radians(1.0)).to_dict()
    assert out["alpha_deg"] == pytest.approx(direct["alpha_deg"], rel=1e-12)
    out = _json(capsys, ["trim", "--delta-c-deg", "2", "--json"])
    assert out["delta_c_deg"] == pytest.approx(2.0, rel=1e-12)


def test_trim_human_readable(capsys):
    assert main(["trim", "--alpha-deg", "3.5"]) == 0
    text = capsys.readouterr().out
    assert "Trim at V = 6000 ft/s, h = 80000 ft" in text
    assert "an2020-substitute" in text and "delta_e" in text and "Phi_choke" in text


def test_trim_with_parameter_file(capsys, tmp_path):
    path = tmp_path / "heavy.toml"
    path.write_text('[meta]\nname = "heavy"\nextends = "an2020-substitute"\n\n'
                    "[coefficients.mass]\nvalue = 330.0\n")
    out = _json(capsys, ["trim", "--alpha-deg", "3.5", "--params", str(path), "--json"])
    direct = find_trim(6000.0, 80000.0, 0.0, alpha=math.radians(3.5),
                       params=load_parameters(path)).to_dict()
    assert out["Phi"] == pytest.approx(direct["Phi"], rel=1e-12)
    # A heavier vehicle needs more lift, hence more elevator/canard work (sanity).
    nominal = find_trim(6000.0, 80000.0, 0.0, alpha=math.radians(3.5)).to_dict()
    assert out["Phi"] != pytest.approx(nominal["Phi"], rel=1e-6)


def test_linearize_json(capsys):
    out = _json(capsys, ["linearize", "--alpha-deg", "3.5", "--json"])
    assert list(out) == LINEARIZE_KEYS
    assert list(out["zeros"]) == list(CHANNELS) == list(out["rhp_zeros"])
    assert all(len(p) == 2 for p in out["poles"])
    assert all(len(z) == 2 for zs in out["zeros"].values() for z in zs)
    # Independent path: the Python API at the same trim.
    lin = linearize_at_trim(find_trim(6000.0, 80000.0, 0.0, alpha=math.radians(3.5)))
    np.testing.assert_allclose(np.array(out["A"]), lin.A, rtol=1e-12, atol=0)
    assert out["nonminimum_phase"] == lin.nonminimum_phase
    assert "delta_e->gamma" in out["nonminimum_phase"]
    assert {m["mode"] for m in out["modes"]} == {"short_period", "phugoid", "altitude",
                                                 "elastic_1", "elastic_2"}


def test_linearize_symbolic_and_human(capsys):
    central = _json(capsys, ["linearize", "--json"])
    exact = _json(capsys, ["linearize", "--method", "symbolic", "--json"])
    # Two Jacobians of one formulation; 1e-6 relative to the largest entry leaves room
    # for the central difference's truncation on the unscaled matrix.
    a_c, a_s = np.array(central["A"]), np.array(exact["A"])
    np.testing.assert_allclose(a_c, a_s, rtol=1e-6, atol=1e-9 * np.abs(a_s).max())
    assert main(["linearize"]) == 0
    text = capsys.readouterr().out
    assert "short_period" in text and "Non-minimum phase:" in text and "MIMO" in text


def test_envelope_writes_csv_and_png(capsys, tmp_path):
    out_dir = tmp_path / "env"
    summary = _json(capsys, ["envelope", "--velocity-min", "5000", "--velocity-max", "8000",
                             "--velocity-points", "3", "--altitude-min", "75000",
                             "--altitude-max", "90000", "--altitude-points", "2",
                             "--out", str(out_dir), "--no-progress", "--json"])
    assert list(summary) == ["csv", "figures", "points", "ok", "failed"]
    table = pd.read_csv(summary["csv"], keep_default_na=False, na_values=[""])
    assert list(table.columns) == envelope_columns()
    assert len(table) == summary["points"] == 6
    # 5000 ft/s at 90,000 ft does not trim at delta_c = 0 (see test_envelope).
    assert summary["failed"] == 1 and summary["ok"] == 5
    for fig in summary["figures"]:
        assert Path(fig).stat().st_size > 1000
    assert main(["envelope", "--velocity-points", "2", "--altitude-points", "1",
                 "--altitude-min", "80000", "--altitude-max", "80000", "--alpha-deg", "3",
                 "--out", str(out_dir), "--no-progress"]) == 0
    assert "2 points" in capsys.readouterr().out


@pytest.mark.parametrize("argv, message", [
    (["trim", "--params", "nope"], "unknown parameter set 'nope'"),
    (["trim", "--velocity", "3000", "--altitude", "100000", "--outside-envelope"],
     "trim did not converge"),
    (["trim", "--velocity", "-5"], "V = -5.0 ft/s must be > 0"),
    (["linearize", "--alpha-deg", "45"], "beyond"),
    (["envelope", "--velocity-min", "9000", "--velocity-max", "5000"],
     "--velocity-min = 9000 must not exceed --velocity-max = 5000"),
    (["envelope", "--altitude-points", "0"], "--altitude-points = 0 must be >= 1"),
])
def test_bad_input_exit_status_2(capsys, argv, message):
    assert main(argv) == 2
    captured = capsys.readouterr()
    assert message in captured.err
    assert captured.err.count("\n") == 1          # one line on stderr
    assert captured.out == ""


def test_alpha_and_delta_c_are_exclusive(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["trim", "--alpha-deg", "3", "--delta-c-deg", "0"])
    assert exc.value.code == 2
    assert "not allowed with argument" in capsys.readouterr().err


def test_console_script_subprocess():
    script = shutil.which("ahv-analysis", path=str(Path(sys.executable).parent))
    assert script is not None, "the ahv-analysis console script is not installed"
    done = subprocess.run([script, "trim", "--alpha-deg", "3.5", "--json"],
                          capture_output=True, text=True, timeout=120, check=False)
    assert done.returncode == 0, done.stderr
    assert list(json.loads(done.stdout)) == list(JSON_KEYS)
