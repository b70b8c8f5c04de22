"""The HTML pages the toolkit writes, rendered from Jinja2 templates.

One template per page kind, shipped as package data in
``ahv_analysis/reporting/templates/``:

``reproduce.html.j2``
    ``index.html`` of ``ahv-analysis reproduce`` (:func:`ahv_analysis.reporting.report.write_run`;
    ``docs/reproduce-page.md``).
``robustness_map.html.j2``
    ``index.html`` of ``ahv-analysis robustness-map``
    (:func:`ahv_analysis.reporting.map_report.write_map_report`).
``design.html.j2``
    ``index.html`` of ``ahv-analysis design``
    (:func:`ahv_analysis.comparison.design.run_design`).

The environment escapes every value put into a page (``autoescape=True``): a verdict's
``<`` or a user's scenario text is written as ``&lt;``, never as markup.  Numbers are
formatted by the filter ``fmt`` (:func:`fmt`; ``fmt_g``, ``fmt_pm`` and ``fmt_s`` write
``%g``, ``±%g`` and whole seconds).

:func:`verdict_cells` is the one wording of a verdict, read by the page and by the
terminal table of ``reproduce`` (:func:`verdict_table_text`).  A verdict with a
``status`` key (``met``, ``missed``, ``reproduced``, ``not_reproduced``,
``not_exercised``) is shown by its status; one without it by ``met``.
"""

import math

__all__ = ["render", "fmt", "verdict_cells", "verdict_table_text", "TEMPLATES",
           "STATUS_WORDS"]

#: The page kinds and their templates.
TEMPLATES = {"reproduce": "reproduce.html.j2", "robustness_map": "robustness_map.html.j2",
             "design": "design.html.j2"}

#: The word of each verdict status, and whether it is on the claim's side.
STATUS_WORDS = {"met": ("met", True), "missed": ("missed", False),
                "reproduced": ("reproduced", True),
                "not_reproduced": ("not reproduced", False),
                "not_exercised": ("not exercised", None)}

_OPERATORS = {"at_most": ("≤", "<="), "below": ("<", "<"), "above": (">", ">"),
              "within": ("≈", "~"), "true": ("", "")}

_ENVIRONMENT = None


def _environment():
    global _ENVIRONMENT
    if _ENVIRONMENT is None:
        import jinja2

        _ENVIRONMENT = jinja2.Environment(
            loader=jinja2.PackageLoader("ahv_analysis.reporting", "templates"),
            autoescape=True, undefined=jinja2.StrictUndefined, trim_blocks=True,
            lstrip_blocks=True, keep_trailing_newline=True)
        _ENVIRONMENT.filters.update(fmt=fmt, fmt_g=lambda v: f"{v:g}",
                                    fmt_pm=lambda v: f"±{v:g}", fmt_s=lambda v: f"{v:.0f} s")
    return _ENVIRONMENT


def render(kind, **context):
    """The page of ``kind`` (a key of :data:`TEMPLATES`) as text."""
    if kind not in TEMPLATES:
        raise ValueError(f"page kind {kind!r}: must be one of {', '.join(TEMPLATES)}")
    return _environment().get_template(TEMPLATES[kind]).render(**context)


def fmt(value, digits=4):
    """A value as a page shows it: ``–`` for none, yes/no, ``digits`` significant digits."""
    if value is None:
        return "–"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, float):
        return f"{value:.{digits}g}" if math.isfinite(value) else str(value)
    return str(value)


def verdict_cells(verdict, *, ascii=False):
    """How one verdict reads: ``{"cls", "status", "paper", "run", "verdict"}`` (text).

    ``cls`` is ``met``, ``missed`` or ``unknown`` (the claim's side, for the page's
    colour); ``status`` the verdict's status (``met``/``missed`` from ``met`` when the
    verdict has no ``status`` key, ``None`` without a value); ``paper`` the rule and
    the paper's value with its unit; ``verdict`` the status with its margin or
    relative deviation.  ``ascii`` writes the rule's operator in ASCII (``<=``).
    """
    v = verdict
    unit = f" {v['unit']}" if v.get("unit") else ""
    status = v.get("status")
    if status is None and v.get("met") is not None:
        status = "met" if v["met"] else "missed"
    if status is None:
        cls, text = "unknown", "no value"
    else:
        word, good = STATUS_WORDS.get(status, (str(status).replace("_", " "), None))
        cls = "unknown" if good is None else "met" if good else "missed"
        text = word
        deviation, tolerance = v.get("deviation"), v.get("tolerance")
        if deviation is not None:
            text += f", {deviation:+.1%} of the paper's value"
            if tolerance is not None:
                text += f" (tolerance ±{tolerance:.0%})"
        elif v.get("margin") is not None and good is not None:
            margin = v["margin"] if good else -v["margin"]
            text += f", by {margin:.3g}{unit}"
        if v.get("note") and (deviation is None):
            text += f": {v['note']}"
    op = _OPERATORS.get(v.get("rule"), ("≈", "~"))[1 if ascii else 0]
    if v.get("kind") == "reported_value":
        op = "~" if ascii else "≈"
    return {"cls": cls, "status": status, "paper": f"{op} {fmt(v.get('paper'))}{unit}",
            "run": f"{fmt(v.get('run'))}{unit}", "verdict": text}


_COLOURS = {"met": "\033[32m", "missed": "\033[31m", "unknown": ""}


def verdict_table_text(verdicts, *, colour=False):
    """The claims table as text (claim, paper, this run, verdict), one row a line.

    Plain text by default (what ``reproduce`` prints on a pipe); ``colour`` paints the
    verdict green or red with ANSI codes (on a terminal).
    """
    rows = [("claim", "paper", "this run", "verdict", "unknown")]
    for v in verdicts.values():
        cells = verdict_cells(v, ascii=True)
        rows.append((v["claim"], cells["paper"], cells["run"], cells["verdict"],
                     cells["cls"]))
    widths = [max(len(r[i]) for r in rows) for i in range(3)]
    lines = []
    for k, row in enumerate(rows):
        verdict = row[3]
        if colour and _COLOURS[row[4]]:
            verdict = f"{_COLOURS[row[4]]}{verdict}\033[0m"
        lines.append("  ".join(c.ljust(w) for c, w in zip(row[:3], widths)) + "  " + verdict)
        if k == 0:
            lines.append("  ".join("-" * w for w in widths) + "  " + "-" * len(row[3]))
    return "\n".join(lines)
