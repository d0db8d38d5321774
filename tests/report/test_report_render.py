"""Rendered pages: golden tables, escaping of manifest text, CSV links, provenance, nav.

Golden files live in tests/report/golden/; regenerate them after an intended change with
``REPORT_UPDATE_GOLDEN=1 pytest tests/report/test_report_render.py`` and review the diff.
"""

from __future__ import annotations

import csv
import html
import io
import os
import re
from pathlib import Path
from urllib.parse import unquote

import pytest

from pipeline.core.io import Provenance
from pipeline.core.manifest import load_campaign
from pipeline.report import paper_tables
from pipeline.report.campaign_page import campaign_page, campaign_tables, parameter_tables
from pipeline.report.inputs import load_campaign_data, load_run
from pipeline.report.run_page import run_nav, run_page, run_sections
from pipeline.report.views import provenance_view, table_html

XSS = "<script>alert(1)</script>"
GOLDEN = Path(__file__).parent / "golden"


def _golden(name: str, text: str) -> None:
    path = GOLDEN / name
    if os.environ.get("REPORT_UPDATE_GOLDEN") == "1":
        GOLDEN.mkdir(exist_ok=True)
        path.write_text(text, encoding="utf-8")
    expected = path.read_text(encoding="utf-8")
    assert text == expected, f"{name} differs from the golden file; see the module docstring"


@pytest.fixture(scope="module")
def cdata(labweek):
    return load_campaign_data(load_campaign(labweek.manifest), labweek.processed)


@pytest.fixture(scope="module")
def prov(labweek):
    record = Provenance("report-test", (str(labweek.manifest),), {"k": 1}).record()
    return provenance_view(record, "reconflab report-test")


@pytest.fixture(scope="module")
def run_data(labweek):
    c = load_campaign(labweek.manifest)
    return [load_run(c, r, labweek.processed) for r in c.runs.values()
            if r.kind in ("hydrostatic", "hydrodynamic")]


@pytest.fixture(scope="module")
def index_html(cdata, prov, run_data):
    return campaign_page(cdata, prov, run_data=run_data)


@pytest.fixture(scope="module")
def xss_html(labweek, prov):
    c = load_campaign(labweek.manifest)
    run = c.runs[XSS]
    return run_page(c, load_run(c, run, labweek.processed), prov, run_nav(c, run))


def test_campaign_tables_match_the_golden_file(cdata):
    t = campaign_tables(cdata)
    parts = [table_html(t[k], f"{k}.csv") for k in ("runs", "vehicles", "mse", "mse_wide",
                                                      "thrust")]
    parts += [table_html(p, f"{p.id}.csv") for p in parameter_tables(cdata)]
    _golden("campaign_tables.html", "\n".join(parts))


def test_run_tables_match_the_golden_file(labweek):
    c = load_campaign(labweek.manifest)
    parts = []
    for name in ("hydrostatic_1", "thrust_standard"):
        sections = run_sections(load_run(c, c.runs[name], labweek.processed))
        # (the joint-load peaks are the model's numbers: test_report_joint_loads.py)
        parts += [table_html(t, f"{t.id}.csv") for s in sections for t in s.tables
                  if t.id != "joint-peaks"]
    _golden("run_tables.html", "\n".join(parts))


def test_latex_tables_match_the_golden_file(cdata):
    # the paper exports as laid out for the paper (pipeline.report.paper_tables)
    exports = paper_tables.exports(campaign_tables(cdata), parameter_tables(cdata))
    # (the joint loads are the model's numbers: test_report_joint_loads.py)
    text = "\n".join(e.text for e in exports if e.name != "table_joint_loads.tex")
    _golden("tables.tex", text)


def test_rendering_twice_gives_the_same_page(cdata, prov, run_data, index_html):
    # the opening figures included: same inputs, same bytes
    assert 'id="fig-glance-mse-hydrostatic"' in index_html
    assert campaign_page(cdata, prov, run_data=run_data) == index_html


def _texts(page: str) -> list[str]:
    """Every text node of the page, unescaped (what a browser shows)."""
    return [html.unescape(t) for t in re.findall(r">([^<]+)<", page)]


def test_manifest_text_is_escaped_on_the_campaign_page(index_html):
    page = index_html.lower()
    assert "<script" not in page                       # no script element at all
    assert "<b>not bold" not in page and "<i>release" not in page
    assert "&lt;script&gt;alert(1)&lt;/script&gt;" in index_html
    texts = _texts(index_html)
    assert XSS in texts                                 # shown as text
    assert "lab week & <friends>" in " ".join(texts)
    assert "onerror" not in re.sub(r"&lt;img[^<]*", "", index_html)


def test_manifest_text_is_escaped_on_the_run_page(xss_html):
    assert "<script" not in xss_html.lower()
    assert "<img src=x" not in xss_html
    texts = _texts(xss_html)
    assert XSS in " ".join(texts)
    assert "<script>alert(3)</script>" in texts        # the notes
    assert any("/qualisys/<img src=x onerror=alert(2)>" in t for t in texts)
    assert re.search(r"<title>&lt;script&gt;alert\(1\)&lt;/script&gt; — ", xss_html)


def test_every_table_has_a_csv_download_holding_its_numbers(index_html, labweek):
    links = re.findall(r'<a class="csv" download="([^"]+)" href="([^"]+)"', index_html)
    tables = [t for t in links if not t[0].startswith("glance-")
              and not t[0].endswith(("-glance.csv", "-thrust.csv"))]
    assert len(tables) == 10   # runs, vehicles, 2 MSE, MSE steps, joint loads, thrust, 3 params
    # and every figure has its data beside it
    assert len(links) - len(tables) == index_html.count("<figure") > 0
    by_name = {name: unquote(html.unescape(href).split(",", 1)[1]) for name, href in links}
    rows = list(csv.reader(io.StringIO(by_name["labweek-mse.csv"])))
    assert rows[0][0] == "Run" and rows[0][2] == "MSE (primary) (rad²)"
    got = {r[0]: float(r[2]) for r in rows[1:4]}
    assert got == {n: labweek.comparisons[n]["mse"]["primary"]
                   for n in ("hydrostatic_1", "hydrostatic_2", XSS)}


def test_numeric_cells_carry_the_exact_value(index_html, labweek):
    v = labweek.fits["thrust_small"]["K_L_se"]
    assert f'data-value="{v!r}"' in index_html


def test_provenance_block_lists_inputs_with_hashes(labweek, cdata):
    record = Provenance("report-campaign", tuple(str(p) for p in cdata.files), {}).record()
    page = campaign_page(cdata, provenance_view(record, "reconflab report-campaign x"))
    block = page[page.index('id="provenance"'):]
    for item in record["inputs"]:
        assert item["sha256"] in block
    assert "reconflab report-campaign x" in block
    assert record["version"] in block


def test_navigation_between_pages(index_html, xss_html, labweek):
    c = load_campaign(labweek.manifest)
    hrefs = set(re.findall(r'href="(runs/[^"]+\.html)"', index_html))
    assert hrefs == {f"runs/{r.slug}.html" for r in c.runs.values()}
    assert 'href="../index.html"' in xss_html
    assert 'href="hydrostatic_2.html" rel="prev"' in xss_html
    assert 'href="hydrodynamic_identical.html" rel="next"' in xss_html


def test_figures_are_embedded_and_nothing_is_fetched(index_html, xss_html):
    for page in (index_html, xss_html):
        srcs = re.findall(r'<img src="([^"]+)"', page)
        assert srcs and all(s.startswith("data:image/svg+xml;charset=utf-8,") for s in srcs)
        assert not re.search(r'(src|href)="(https?:)?//', page)
        assert "<link" not in page
    assert len(re.findall(r"<img ", xss_html)) == 3   # one overlay per module, joint loads


def test_thrust_run_page_has_the_fit(labweek, prov):
    c = load_campaign(labweek.manifest)
    run = c.runs["thrust_standard"]
    page = run_page(c, load_run(c, run, labweek.processed), prov, run_nav(c, run))
    assert page.count("<img ") == 1
    for key in ("K_L", "K_Q", "R2"):
        assert f'data-value="{labweek.fits["thrust_standard"][key]!r}"' in page
    assert "PWM plateaus of the load-cell log" in page
    assert "tare from the first 20 s &lt;no thrust&gt;" in page


def test_broken_joint_and_warnings_are_shown_as_text(xss_html):
    assert 'class="badge bad">joint did not hold' in xss_html
    assert "<li>joint rod (A-B) did not hold: &lt;b&gt;broken&lt;/b&gt;</li>" in xss_html
    assert '<td class="bad">NO</td>' in xss_html
