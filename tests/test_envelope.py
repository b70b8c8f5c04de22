"""Envelope sweep: one row per point, failures recorded, rules, figures, refusals."""

import math
import re

import matplotlib.figure
import numpy as np
import pytest

from ahv_analysis.analysis.flight_envelope import (
    envelope_columns, plot_rhp_zero_map, plot_unstable_pole_map, sweep_envelope)
from ahv_analysis.analysis.linearize import CHANNELS, linearize_at_trim
from ahv_analysis.analysis.trim import find_trim

VELOCITIES = (5000.0, 6500.0, 8000.0)
ALTITUDES = (75000.0, 90000.0)


@pytest.fixture(scope="module")
def table():
    return sweep_envelope(VELOCITIES, ALTITUDES, progress=False)


def test_one_row_per_point_and_failures_recorded(table):
    assert list(table.columns) == envelope_columns()
    assert len(table) == len(VELOCITIES) * len(ALTITUDES)
    # Velocity varies fastest (documented order).
    np.testing.assert_array_equal(table["V"], np.tile(VELOCITIES, len(ALTITUDES)))
    np.testing.assert_array_equal(table["h"], np.repeat(ALTITUDES, len(VELOCITIES)))
    # 5000 ft/s at 90,000 ft has too little dynamic pressure to trim at delta_c = 0: the
    # trim solved with the FER unsaturated needs more fuel than the choking limit allows
    # (the message carries both numbers; the limit is the Rayleigh model's there).
    failed = table[(table["V"] == 5000.0) & (table["h"] == 90000.0)].iloc[0]
    assert failed["status"] == "trim_failed"
    found = re.search(r"needs Phi = ([0-9.]+), outside the FER limits \[Phi_cool, Phi_choke\] "
                      r"= \[([0-9.]+), ([0-9.]+)\]", failed["error"])
    assert found, failed["error"]
    assert float(found.group(1)) > float(found.group(3))
    assert math.isnan(failed["alpha_deg"]) and failed["n_unstable"] == -1
    ok = table[table["status"] == "ok"]
    assert len(ok) == len(table) - 1
    assert (ok["error"] == "").all()


def test_rows_match_direct_trim_and_linearisation(table):
    # Independent path: the same point trimmed and linearised directly.
    row = table[(table["V"] == 6500.0) & (table["h"] == 75000.0)].iloc[0]
    trim = find_trim(6500.0, 75000.0, 0.0)
    lin = linearize_at_trim(trim)
    summary = trim.to_dict()
    for key in ("alpha_deg", "Phi", "delta_e_deg", "eta1", "eta2", "Mach", "qbar",
                "Phi_choke"):
        assert row[key] == pytest.approx(summary[key], rel=1e-12)
    assert row["delta_c_deg"] == 0.0
    assert row["unstable_pole"] == pytest.approx(lin.unstable_poles.real.max(), rel=1e-12)
    assert row["n_unstable"] == lin.unstable_poles.size == 1
    for channel in CHANNELS:
        rhp = np.abs(lin.rhp_zeros[channel])
        assert row[f"n_rhp:{channel}"] == rhp.size
        if rhp.size:
            assert row[f"rhp_zero_max:{channel}"] == pytest.approx(rhp.max(), rel=1e-12)
            assert row[f"rhp_zero_min:{channel}"] == pytest.approx(rhp.min(), rel=1e-12)
    assert row["nonminimum_phase"] == ";".join(lin.nonminimum_phase)


def test_alpha_rules():
    by_alpha = sweep_envelope([6000.0, 7000.0], [80000.0], alpha_rule={"alpha_deg": 3.0},
                              progress=False)
    np.testing.assert_allclose(by_alpha["alpha_deg"], 3.0, rtol=1e-12)
    by_canard = sweep_envelope([6000.0], [80000.0], alpha_rule={"delta_c_deg": 2.0},
                               progress=False)
    assert by_canard["delta_c_deg"].iloc[0] == pytest.approx(2.0, rel=1e-12)
    # A callable rule gets (V, h) and returns alpha [rad].
    by_call = sweep_envelope([6000.0], [80000.0, 85000.0],
                             alpha_rule=lambda V, h: math.radians(2.0 + h / 1e5),
                             progress=False)
    np.testing.assert_allclose(by_call["alpha_deg"], [2.8, 2.85], rtol=1e-12)
    assert by_call.attrs["gamma"] == 0.0


def test_progress_bar_is_shown(capsys):
    sweep_envelope([6000.0], [80000.0], progress=True)
    assert "envelope" in capsys.readouterr().err


def test_figures(table, tmp_path):
    fig = plot_unstable_pole_map(table)
    assert isinstance(fig, matplotlib.figure.Figure)
    fig.savefig(tmp_path / "poles.png")
    assert (tmp_path / "poles.png").stat().st_size > 0
    fig = plot_rhp_zero_map(table)
    assert len([ax for ax in fig.axes if ax.get_visible() and ax.get_title()]) == len(CHANNELS)
    fig = plot_rhp_zero_map(table, channels=["delta_e->gamma"], which="min")
    assert fig.axes[0].get_title() == "delta_e->gamma"


def test_refusals(table):
    with pytest.raises(ValueError, match=r"velocities = \[-1.0\] ft/s outside \(0, inf\]"):
        sweep_envelope([-1.0, 6000.0], [80000.0])
    with pytest.raises(ValueError, match=r"altitudes = \[300000.0\] ft outside \[0, "):
        sweep_envelope([6000.0], [300000.0])
    with pytest.raises(ValueError, match="velocities must be a non-empty 1-D sequence"):
        sweep_envelope([], [80000.0])
    with pytest.raises(TypeError, match="altitudes must be a sequence of numbers"):
        sweep_envelope([6000.0], ["high"])
    with pytest.raises(ValueError, match="repeats a value"):
        sweep_envelope([6000.0, 6000.0], [80000.0])
    with pytest.raises(ValueError, match=r"gamma = 2.0 rad must be a number with"):
        sweep_envelope([6000.0], [80000.0], gamma=2.0)
    with pytest.raises(ValueError, match="the only string rule is 'delta_c=0'"):
        sweep_envelope([6000.0], [80000.0], alpha_rule="alpha=3")
    with pytest.raises(ValueError, match="must have exactly one key"):
        sweep_envelope([6000.0], [80000.0], alpha_rule={"alpha": 0.05})
    with pytest.raises(ValueError, match=r"\['alpha_deg'\] = nan must be a finite number"):
        sweep_envelope([6000.0], [80000.0], alpha_rule={"alpha_deg": math.nan})
    with pytest.raises(TypeError, match="alpha_rule must be 'delta_c=0', a dict or a"):
        sweep_envelope([6000.0], [80000.0], alpha_rule=3.5)
    with pytest.raises(ValueError, match=r"channels = \['rudder->V'\]: unknown"):
        plot_rhp_zero_map(table, channels=["rudder->V"])
    with pytest.raises(ValueError, match="which = 'mean' must be 'max' or 'min'"):
        plot_rhp_zero_map(table, which="mean")
