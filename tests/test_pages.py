"""Every page the toolkit writes is rendered from its template with every value escaped
(issue 22, item 4), and the verdicts read alike on the page and on the terminal
(item 3).

A page is parsed with the standard library's ``html.parser`` with character
references left as they are (``convert_charrefs=False``): a ``<`` or ``>`` that reaches
the parser's text is markup the page did not escape (``<td>< 0.15 ft/s</td>`` before
the templates).
"""

import html.parser
import json

import pytest

from ahv_analysis.cli import main
from ahv_analysis.reporting.map_report import write_map_report
from ahv_analysis.reporting.pages import TEMPLATES, verdict_cells, verdict_table_text
from ahv_analysis.reporting.verdicts import VERDICT_KEYS

HOSTILE = "<script>alert(1)</script> & <b>"


class _Text(html.parser.HTMLParser):
    """Collects the text between tags (entities kept as written) and the tags."""

    def __init__(self):
        super().__init__(convert_charrefs=False)
        self.text, self.tags, self.entities = [], [], []

    def handle_starttag(self, tag, attrs):
        self.tags.append(tag)

    def handle_data(self, data):
        self.text.append(data)

    def handle_entityref(self, name):
        self.entities.append(name)


def _parse(page):
    parser = _Text()
    parser.feed(page)
    parser.close()
    return parser


def _unescaped(parser):
    return [t for t in parser.text if "<" in t or ">" in t]


@pytest.fixture(scope="module")
def reproduce_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("page") / "run"
    code = main(["reproduce", "--out", str(out), "--duration", "1", "--no-progress",
                 "--set", "n_points=11"])
    assert code == 0
    return out


def test_the_reproduce_page_escapes_every_value(reproduce_run):
    parsed = _parse((reproduce_run / "index.html").read_text())
    assert _unescaped(parsed) == []
    # the rules "< 0.15 ft/s" and "> 0 deg" are written as entities, and shown
    assert parsed.entities.count("lt") >= 2 and parsed.entities.count("gt") >= 1
    assert parsed.tags.count("tr") > len(VERDICT_KEYS)


def test_the_robustness_map_page_escapes_every_value(tmp_path):
    cell = {"id": f"{HOSTILE}-ideal-20-30", "controller": HOSTILE, "actuators": "ideal",
            "uncertainty_pct": 20.0, "surface_limit_deg": 30.0, "runs": 4,
            "fraction_held": 0.5, "fraction_bounds_held": 0.75, "fraction_diverged": 0.0,
            "worst_bound_margin": 0.12, "worst_max_abs_delta_e_deg": 21.5,
            "max_time_at_position_limit_s": None, "max_time_at_rate_limit_s": 0.0}
    corner = {"controller": HOSTILE, "uncertainty_pct": 20.0, "evaluations": 10,
              "score": 1.5, "confirmed": True, "reference": None,
              "fast": {"completed": False, "bound_margin": -0.01,
                       "max_abs_delta_e_deg": 30.0}}
    result = {"engine": "fast", "cells": [cell], "worst_corner": [corner],
              "settings": {"controllers": [HOSTILE], "actuators": ["ideal"],
                           "uncertainty_pct": [20.0], "limits_deg": [30.0],
                           "runs_per_cell": 4, "seed": 2020}}
    # the heat map's file name carries the controller's name: a plain folder name here
    result_files = dict(result, settings=dict(result["settings"], controllers=["tangent"]),
                        cells=[dict(cell, controller="tangent")])
    write_map_report(tmp_path, result_files, {"sessions": [12.3]})
    parsed = _parse((tmp_path / "index.html").read_text())
    assert _unescaped(parsed) == []
    assert "±30 deg" in " ".join(parsed.text) and "12 s" in " ".join(parsed.text)
    # a hostile name is text, not markup
    from ahv_analysis.reporting.pages import render

    page = render("robustness_map", result=result, s=result["settings"], sessions=[])
    parsed = _parse(page)
    assert _unescaped(parsed) == [] and "script" not in parsed.tags
    assert "b" not in parsed.tags


def test_one_template_per_page_kind_ships_with_the_package():
    from importlib import resources

    folder = resources.files("ahv_analysis.reporting") / "templates"
    assert sorted(p.name for p in folder.iterdir() if p.name.endswith(".j2")) == \
        sorted(TEMPLATES.values())


BOUND = {"claim": "final |e_V| below the paper's value", "figure": None, "unit": "ft/s",
         "paper": 0.15, "run": 0.302, "rule": "below", "met": False, "margin": -0.152,
         "attribution": None}


def test_a_verdict_without_status_reads_from_met():
    cells = verdict_cells(BOUND)
    assert cells["cls"] == "missed" and cells["status"] == "missed"
    assert cells["paper"] == "< 0.15 ft/s" and cells["run"] == "0.302 ft/s"
    assert cells["verdict"] == "missed, by 0.152 ft/s"
    met = verdict_cells(dict(BOUND, run=0.1, met=True, margin=0.05), ascii=True)
    assert met["verdict"] == "met, by 0.05 ft/s" and met["cls"] == "met"


def test_a_verdict_with_status_reads_from_status():
    # the keys the reworked verdicts add: kind, status, deviation, tolerance
    reported = dict(BOUND, kind="reported_value", status="not_reproduced",
                    deviation=(0.302 - 0.15) / 0.15, tolerance=0.2)
    cells = verdict_cells(reported)
    assert cells["cls"] == "missed" and cells["status"] == "not_reproduced"
    assert cells["verdict"] == "not reproduced, +101.3% of the paper's value " \
                               "(tolerance ±20%)"
    assert cells["paper"].startswith("≈ 0.15")
    quiet = verdict_cells(dict(BOUND, kind="bound", status="not_exercised",
                               deviation=None, tolerance=None))
    assert quiet["cls"] == "unknown" and quiet["verdict"] == "not exercised"
    assert verdict_cells(dict(BOUND, met=None, margin=None, run=None))["verdict"] == \
        "no value"


def test_the_terminal_table_is_plain_on_a_pipe_and_coloured_on_a_terminal(
        reproduce_run, capsys):
    summary = json.loads((reproduce_run / "summary.json").read_text())
    plain = verdict_table_text(summary["verdicts"])
    lines = plain.splitlines()
    assert lines[0].split() == ["claim", "paper", "this", "run", "verdict"]
    assert len(lines) == 2 + len(VERDICT_KEYS) and "\033" not in plain
    for key, line in zip(VERDICT_KEYS, lines[2:]):
        v = summary["verdicts"][key]
        assert line.startswith(v["claim"]) and verdict_cells(v)["verdict"] in line
    coloured = verdict_table_text(summary["verdicts"], colour=True)
    assert "\033[3" in coloured
    # what reproduce printed (stdout captured: not a terminal) is the plain table
    code = main(["reproduce", "--out", str(reproduce_run), "--duration", "1",
                 "--no-progress", "--set", "n_points=11"])
    assert code == 0
    printed = capsys.readouterr().out
    assert plain.splitlines()[0] in printed and "\033" not in printed
