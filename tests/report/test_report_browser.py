"""The report in a real headless browser: Debian's chromium driven through playwright.

Skipped with a reason when /usr/bin/chromium is missing, except under CI=true, where a
missing browser is a failure (the Makefile's ``browser`` target installs it for make test).
Playwright's own browser download is never used.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from urllib.parse import unquote

import pytest

pytestmark = pytest.mark.browser

CHROMIUM = Path("/usr/bin/chromium")
ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
        "--disable-background-networking", "--disable-component-update", "--disable-sync"]
XSS = "<script>alert(1)</script>"


@pytest.fixture(scope="module")
def browser(tmp_path_factory):
    if not CHROMIUM.exists():
        msg = (f"{CHROMIUM} not found: install Debian's chromium (`make browser`, or "
               "`apt-get install -y chromium`) to run the browser tests")
        if os.environ.get("CI") == "true":
            pytest.fail(msg)
        pytest.skip(msg)
    sync_api = pytest.importorskip("playwright.sync_api")
    profile = tmp_path_factory.mktemp("chromium-profile")
    with sync_api.sync_playwright() as p:
        ctx = p.chromium.launch_persistent_context(
            str(profile), executable_path=str(CHROMIUM), args=ARGS, headless=True,
            viewport={"width": 1366, "height": 800}, accept_downloads=True)
        yield ctx
        ctx.close()


class Visit:
    """One page opened from file://, with what it logged and whether a dialog fired."""

    def __init__(self, ctx, path: Path) -> None:
        self.errors: list[str] = []
        self.dialogs: list[str] = []
        self.requests: list[str] = []
        self.page = ctx.new_page()
        self.page.on("console", lambda m: self.errors.append(m.text) if m.type == "error"
                     else None)
        self.page.on("pageerror", lambda e: self.errors.append(str(e)))
        self.page.on("dialog", self._dialog)
        self.page.on("request", lambda r: self.requests.append(r.url))
        self.page.goto(path.resolve().as_uri(), wait_until="load")

    def _dialog(self, dialog) -> None:
        self.dialogs.append(dialog.message)
        dialog.dismiss()

    def images(self) -> list[dict]:
        return self.page.evaluate(
            "() => Array.from(document.images).map(i => ({src: i.src.slice(0, 30), "
            "complete: i.complete, w: i.naturalWidth, h: i.naturalHeight}))")

    def cells(self, table_id: str) -> list[dict]:
        return self.page.evaluate(
            """id => Array.from(document.querySelectorAll(`table[data-table="${id}"] tbody tr`))
                 .map(tr => Array.from(tr.cells).map(td => ({text: td.textContent,
                                                            value: td.dataset.value})))""",
            table_id)


def _check_clean(v: Visit) -> None:
    assert v.errors == []
    assert v.dialogs == []
    assert all(u.startswith(("file://", "data:")) for u in v.requests), v.requests
    imgs = v.images()
    assert imgs, "the page has no figures"
    for img in imgs:
        assert img["complete"] and img["w"] > 0 and img["h"] > 0, img


def test_index_opens_clean_and_holds_the_mse_numbers(browser, built, labweek, tmp_path):
    v = Visit(browser, built / "index.html")
    _check_clean(v)
    rows = v.cells("mse")
    for row in rows[:3]:
        name = row[0]["text"]
        assert float(row[2]["value"]) == labweek.comparisons[name]["mse"]["primary"]
        assert float(row[3]["value"]) == labweek.comparisons[name]["mse"]["position_m2"]
    paper = [float(r[5]["value"]) for r in rows[:3]]
    assert paper == [0.002, 0.0042, 0.0038]
    thrust = v.cells("thrust_fits")
    assert float(thrust[1][2]["value"]) == labweek.fits["thrust_standard"]["K_L"]
    v.page.screenshot(path=str(tmp_path / "index.png"), full_page=True)
    assert (tmp_path / "index.png").stat().st_size > 10_000


def test_run_page_tables_hold_the_comparison(browser, built, labweek):
    v = Visit(browser, built / "runs" / "hydrostatic_1.html")
    _check_clean(v)
    assert len(v.images()) == 3  # two overlays, the joint loads
    comp = labweek.comparisons["hydrostatic_1"]
    rows = v.cells("channels")
    assert len(rows) == len(comp["channels"])
    for row in rows:
        ch = comp["channels"][row[0]["text"]]
        assert float(row[2]["value"]) == ch["mse"]
        assert float(row[3]["value"]) == ch["rmse"]
    metrics = {r[0]["text"]: r[1]["value"] for r in v.cells("metrics")}
    assert float(metrics["primary MSE"]) == comp["mse"]["primary"]


def test_xss_run_name_is_text_and_runs_no_script(browser, built):
    from pipeline.core.manifest import run_slug

    v = Visit(browser, built / "runs" / f"{run_slug(XSS)}.html")
    _check_clean(v)
    assert v.page.evaluate("() => document.scripts.length") == 0
    assert v.page.evaluate("() => document.querySelector('h1').firstChild.textContent"
                           ).strip() == XSS
    assert v.page.title().startswith(XSS)
    assert "<script>alert(3)</script>" in v.page.inner_text("dd.notes")
    index = Visit(browser, built / "index.html")
    link = index.page.get_by_role("link", name=XSS, exact=True).first
    assert link.inner_text() == XSS
    link.click()
    index.page.wait_for_load_state("load")
    assert index.page.url.endswith(f"/runs/{run_slug(XSS)}.html")
    assert index.dialogs == [] and index.errors == []
    index.page.get_by_role("link", name="lab week & <friends>: all runs").click()
    index.page.wait_for_load_state("load")
    assert index.page.url.endswith("/index.html")


def test_csv_download_from_the_page(browser, built, labweek):
    v = Visit(browser, built / "runs" / "hydrostatic_1.html")
    link = v.page.locator("#channels + .tablefoot a.csv")
    assert link.get_attribute("download") == "hydrostatic_1-channels.csv"
    with v.page.expect_download() as info:
        link.click()
    text = Path(info.value.path()).read_text(encoding="utf-8")
    beside = built / "runs" / unquote(link.get_attribute("href"))     # a file beside the page
    assert text == beside.read_text(encoding="utf-8")
    lines = text.strip().splitlines()
    assert lines[0] == "Channel,Unit,MSE,RMSE,RMSE (deg)"
    first = lines[1].split(",")
    assert first[0] == "A.x" and float(first[2]) == labweek.comparisons["hydrostatic_1"][
        "channels"]["A.x"]["mse"]


def test_print_layout_hides_navigation(browser, built):
    v = Visit(browser, built / "runs" / "thrust_standard.html")
    _check_clean(v)
    v.page.emulate_media(media="print")
    assert v.page.evaluate("() => getComputedStyle(document.querySelector('nav.top')).display"
                           ) == "none"
    pdf = v.page.pdf(format="A4")
    assert pdf.startswith(b"%PDF") and len(pdf) > 10_000


def test_paper_svg_opens_in_the_browser(browser, built):
    man = json.loads((built / "paper" / "MANIFEST.json").read_text())
    svg = next(f["name"] for f in man["files"] if f["name"].endswith(".svg"))
    v = Visit(browser, built / "paper" / svg)
    assert v.errors == []
    box = v.page.evaluate("() => { const b = document.documentElement.getBBox(); "
                          "return [b.width, b.height]; }")
    assert box[0] > 100 and box[1] > 100


def _csv_of(v: Visit, selector: str) -> list[list[str]]:
    import csv
    import io

    href = v.page.locator(selector).first.get_attribute("href")
    page = Path(unquote(v.page.url.removeprefix("file://")))
    text = (page.parent / unquote(href)).read_text(encoding="utf-8")
    return list(csv.reader(io.StringIO(text)))


def test_campaign_page_opens_with_figures_and_never_scrolls_sideways(browser, built, labweek):
    v = Visit(browser, built / "index.html")
    _check_clean(v)
    v.page.set_viewport_size({"width": 1280, "height": 800})
    width = v.page.evaluate("() => [document.documentElement.scrollWidth, window.innerWidth]")
    assert width[0] == width[1] == 1280
    wide = v.page.evaluate("""() => Array.from(document.querySelectorAll('.tablewrap, figure'))
        .filter(e => e.scrollWidth > e.clientWidth + 1).map(e => e.id)""")
    assert wide == []  # no table or figure scrolls inside its box either
    # the figures come first: the glance section precedes every table
    order = v.page.evaluate("""() => [document.querySelector('#sec-glance')
        .compareDocumentPosition(document.querySelector('table.data'))]""")
    assert order[0] & 4  # DOCUMENT_POSITION_FOLLOWING
    compared = [n for n, c in labweek.comparisons.items()]
    multiples = v.page.evaluate("""() => Array.from(document.querySelectorAll(
        '.multiples figure')).map(f => [f.id, f.querySelector('a').getAttribute('href'),
        f.querySelector('img').alt, f.querySelector('img').complete])""")
    assert len(multiples) == len(compared)
    for _fig_id, href, alt, complete in multiples:
        assert href.startswith("runs/") and href.endswith(".html") and alt and complete
        assert (built / href).exists()


def test_glance_charts_hold_the_numbers_of_the_comparisons(browser, built, labweek):
    v = Visit(browser, built / "index.html")
    rows = _csv_of(v, "#fig-glance-mse-hydrostatic a.csv")
    assert rows[0] == ["Run", "Source", "Primary MSE (rad²)"]
    ours = {r[0]: float(r[2]) for r in rows[1:] if r[1] == "this campaign"}
    expect = {n: c["mse"]["primary"] for n, c in labweek.comparisons.items()
              if c["kind"] == "hydrostatic"}
    assert ours == expect
    paper = [float(r[2]) for r in rows[1:] if r[1] == "paper, Table II"]
    assert paper == [0.002, 0.0042, 0.0038, 0.0154, 0.0064]
    rows = _csv_of(v, "#fig-glance-decay a.csv")
    for run, ch, pm, ps, lm, ls in (r[:6] for r in rows[1:]):
        d = labweek.comparisons[run]["free_decay"][ch]
        assert float(pm) == d["period_s"]["measured"]
        assert float(ps) == d["period_s"]["simulated"]
        assert float(lm) == d["log_decrement"]["measured"]
        assert float(ls) == d["log_decrement"]["simulated"]
