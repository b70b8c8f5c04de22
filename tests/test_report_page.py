"""The ``index.html`` of a ``reproduce`` run, loaded in a real headless browser.

Chromium (Debian's ``chromium`` package; ``.ci/run`` installs it when missing) is driven
by playwright with that executable: playwright never downloads a browser of its own.
The browser test is skipped, with the reason, only where no Chromium executable exists.
The page's content (verdicts, captions, links) is also checked without a browser.
"""

import json
import shutil

import pytest

from ahv_analysis.cli import main
from ahv_analysis.reporting.figures import FIGURES
from ahv_analysis.reporting.pages import STATUS_WORDS
from ahv_analysis.reporting.verdicts import VERDICT_KEYS

LAUNCH_ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic",
               "--no-first-run", "--disable-background-networking",
               "--disable-component-update", "--disable-sync"]


def _chromium():
    for name in ("chromium", "chromium-browser", "google-chrome", "google-chrome-stable"):
        path = shutil.which(name)
        if path:
            return path
    return None


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("page")
    status = main(["reproduce", "--out", str(out), "--duration", "3", "--seed", "11",
                   "--no-progress", "--set", "n_points=31"])
    assert status == 0
    return out


def test_summary_has_the_verdicts(run_dir):
    summary = json.loads((run_dir / "summary.json").read_text())
    assert tuple(summary["verdicts"]) == VERDICT_KEYS
    assert summary["verdicts"]["precision_time_V"]["paper"] == 0.71   # paper, Sect. 4
    assert summary["verdicts"]["fer_saturation_end"]["paper"] == 113.0
    for key in ("paper", "scenario", "parameter_set", "perturbation"):
        assert key in summary          # the existing keys are kept


def test_page_text_without_a_browser(run_dir):
    page = (run_dir / "index.html").read_text()
    assert page.count("<figcaption>") == len(FIGURES)
    for n in range(2, 10):
        assert f"(Fig. {n} of the paper)" in page
    assert "href='timeseries.csv'" in page and "href='summary.json'" in page
    assert page.count("data-claim=") == len(VERDICT_KEYS)


def test_page_in_headless_chromium(run_dir):
    executable = _chromium()
    if executable is None:
        pytest.skip("no Chromium executable on PATH (install Debian's chromium package; "
                    ".ci/run does)")
    sync_api = pytest.importorskip("playwright.sync_api",
                                   reason="playwright is not installed (test extra)")
    with sync_api.sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=executable, args=LAUNCH_ARGS)
        try:
            page = browser.new_page(viewport={"width": 1400, "height": 900})
            failed = []
            page.on("requestfailed", lambda request: failed.append(request.url))
            page.goto((run_dir / "index.html").as_uri(), wait_until="load")
            images = page.eval_on_selector_all(
                "img", "els => els.map(e => ({src: e.getAttribute('src'), "
                "w: e.naturalWidth, shown: e.getBoundingClientRect().width, "
                "top: e.getBoundingClientRect().top}))")
            verdicts = page.eval_on_selector_all(
                "#verdicts tr[data-claim]", "rows => rows.map(r => ({claim: "
                "r.dataset.claim, cls: r.className, text: r.innerText}))")
            links = page.eval_on_selector_all("a[href$='.csv'], a[href$='.json']",
                                              "els => els.map(e => e.getAttribute('href'))")
            settings = page.locator("#settings tr").count()
        finally:
            browser.close()
    assert not failed, failed
    assert len(images) == len(FIGURES)
    assert all(img["w"] > 0 for img in images), [i["src"] for i in images if not i["w"]]
    # Readable size: at 1400 px the grid has two columns of at least 600 px...
    assert min(img["shown"] for img in images) >= 600
    # ...and the figures of one row are top-aligned (same top edge).
    assert images[0]["top"] == pytest.approx(images[1]["top"], abs=0.5)
    assert [v["claim"] for v in verdicts] == list(VERDICT_KEYS)
    assert all(v["cls"] in ("met", "missed", "unknown") for v in verdicts)
    words = [w for w, _ in STATUS_WORDS.values()] + ["no value"]
    assert all(any(w in v["text"] for w in words) for v in verdicts)
    assert set(links) >= {"timeseries.csv", "summary.json"}
    assert settings > 20                    # every scenario field is listed
