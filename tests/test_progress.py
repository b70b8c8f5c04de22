"""Progress bars: a bar on a terminal, one final line when redirected, none in Jupyter."""

import io
import re

import pytest

from ahv_analysis.progress import FinalLineBar, progress_bar, progress_mode


class _Stream(io.StringIO):
    def __init__(self, tty):
        super().__init__()
        self.tty = tty

    def isatty(self):
        return self.tty


@pytest.fixture(autouse=True)
def _no_override(monkeypatch):
    monkeypatch.delenv("AHV_ANALYSIS_PROGRESS", raising=False)


def test_mode_follows_the_stream():
    assert progress_mode(_Stream(True)) == "bar"
    assert progress_mode(_Stream(False)) == "final"


def test_redirected_output_gets_one_final_line():
    stream = _Stream(False)
    with progress_bar(total=100, desc="montecarlo", unit="run", file=stream) as bar:
        for _ in range(100):
            bar.update(1)
        bar.set_postfix_str("gap 0.9%")
    text = stream.getvalue()
    assert "\r" not in text
    assert text.count("\n") == 1
    assert text.startswith("montecarlo: 100% 100/100") and "gap 0.9%" in text


def test_final_line_wraps_an_iterable():
    stream = _Stream(False)
    assert list(progress_bar(range(7), desc="sweep", file=stream)) == list(range(7))
    assert stream.getvalue().startswith("sweep: 100% 7/7")


def test_terminal_gets_a_live_bar():
    stream = _Stream(True)
    with progress_bar(total=3, desc="sim", file=stream, mininterval=0) as bar:
        for _ in range(3):
            bar.update(1)
    assert "\r" in stream.getvalue()          # tqdm redraws the line in place


def test_disabled_and_off_write_nothing():
    for kwargs in ({"enabled": False, "mode": "final"}, {"mode": "off"},
                   {"disable": True, "mode": "bar"}):
        stream = _Stream(True)
        with progress_bar(total=3, file=stream, **kwargs) as bar:
            bar.update(3)
        assert stream.getvalue() == "", kwargs


def test_jupyter_without_widgets_is_off(monkeypatch):
    import ahv_analysis.progress as progress

    monkeypatch.setattr(progress, "_in_jupyter", lambda: True)
    monkeypatch.setattr(progress, "_has_ipywidgets", lambda: False)
    assert progress_mode() == "off"
    monkeypatch.setattr(progress, "_has_ipywidgets", lambda: True)
    assert progress_mode() == "widget"


def test_environment_override_and_its_refusal(monkeypatch):
    monkeypatch.setenv("AHV_ANALYSIS_PROGRESS", "off")
    assert progress_mode(_Stream(True)) == "off"
    monkeypatch.setenv("AHV_ANALYSIS_PROGRESS", "loud")
    with pytest.raises(ValueError, match="AHV_ANALYSIS_PROGRESS='loud'"):
        progress_mode()
    with pytest.raises(ValueError, match="mode='loud'"):
        progress_bar(mode="loud")


def test_final_line_bar_closes_once():
    stream = _Stream(False)
    bar = FinalLineBar(total=2, desc="x", file=stream)
    bar.update(2)
    bar.close()
    bar.close()
    assert stream.getvalue().count("\n") == 1


def test_a_bar_closed_before_any_update_is_silent():
    stream = _Stream(False)
    progress_bar(total=250.0, desc="simulating", file=stream).close()
    assert stream.getvalue() == ""


def test_every_bar_goes_through_the_progress_module():
    # One place creates bars (ahv_analysis/progress.py): a module importing tqdm
    # itself would redraw carriage returns into a redirected stderr.
    from pathlib import Path

    root = Path(__file__).resolve().parents[1] / "ahv_analysis"
    direct = [str(p.relative_to(root)) for p in root.rglob("*.py")
              if p.name != "progress.py"
              and re.search(r"^\s*(from tqdm|import tqdm)", p.read_text(), re.MULTILINE)]
    assert direct == []
