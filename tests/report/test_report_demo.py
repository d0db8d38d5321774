"""End to end on a generated demo campaign: every stage through the CLI, then the report,
opened in headless chromium.

The campaign is the synth generator's reduced lab week (``SynthConfig.small()``) with the
thrust staircases held 8 s from 1300 us, so that the thrust stage finds enough plateaus on
both sides; every run goes through ingest, filter, thrust-run or simulate-run and
compare-run, then summarize, report-run, report-campaign.
"""

from __future__ import annotations

import dataclasses
import os
import re
from pathlib import Path

import pytest

from pipeline.cli import main
from pipeline.core.io import read_json
from pipeline.core.layout import run_paths
from pipeline.core.manifest import load_campaign

pytestmark = pytest.mark.slow


def _ok(*argv) -> None:
    assert main([str(a) for a in argv]) == 0, argv


@pytest.fixture(scope="module")
def demo_report(tmp_path_factory):
    from pipeline.synth.campaign import generate_campaign
    from pipeline.synth.config import SynthConfig

    root = tmp_path_factory.mktemp("demo-report")
    config = dataclasses.replace(SynthConfig.small(), thrust_dwell_s=8.0, thrust_min_pwm=1300.0)
    generate_campaign(root / "demo", 1, config=config)
    man = root / "demo" / "campaign.toml"
    c = load_campaign(man)
    proc = root / "processed"
    for name, r in c.runs.items():
        if r.kind == "thrust":
            o = run_paths(c, r, str(proc))
            _ok("ingest-run", man, name, "--stream", "loadcell", "--out", o.loadcell)
            _ok("filter-run", man, name, "--stream", "loadcell", "--in", o.loadcell,
                "--out", o.loadcell_filtered)
            _ok("thrust-run", man, name, "--in", o.loadcell_filtered, "--out", o.fit)
    for name, r in c.runs.items():
        if r.kind == "thrust":
            continue
        o = run_paths(c, r, str(proc))
        _ok("ingest-run", man, name, "--stream", "mocap", "--out", o.mocap)
        _ok("filter-run", man, name, "--stream", "mocap", "--in", o.mocap, "--out",
            o.mocap_filtered)
        extra = []
        if o.pwm is not None:
            _ok("ingest-run", man, name, "--stream", "pwm", "--out", o.pwm)
            extra = ["--pwm", o.pwm]
        for thruster, fit_run in sorted(r.thrust_fits.items()):
            extra += ["--fit", f"{thruster}={run_paths(c, c.runs[fit_run], proc).fit}"]
        _ok("simulate-run", man, name, "--measured", o.mocap_filtered, *extra,
            "--out", o.sim)
        _ok("compare-run", man, name, "--sim", o.sim, "--measured", o.mocap_filtered,
            "--out", o.comparison)
    _ok("summarize", man, "--processed", proc, "--out", proc / "demo" / "summary.json")
    reports = root / "reports" / "demo"
    for name, r in c.runs.items():
        _ok("report-run", man, name, "--processed", proc, "--out",
            reports / "runs" / f"{r.slug}.html")
    _ok("report-campaign", man, "--processed", proc, "--out", reports / "index.html")
    return c, proc, reports


def _values(page: str, table: str) -> list[list[str]]:
    """data-value of the numeric cells of one table, row by row ('' for text cells)."""
    body = page[page.index(f'data-table="{table}"'):]
    body = body[:body.index("</table>")]
    rows = re.findall(r"<tr[^>]*>(.*?)</tr>", body[body.index("<tbody>"):], re.S)
    return [[m or "" for m in re.findall(r'<td(?: class="num" data-value="([^"]*)")?[^>]*>',
                                         r)] for r in rows]


def test_demo_pages_hold_the_processed_numbers(demo_report):
    c, proc, reports = demo_report
    summary = read_json(proc / "demo" / "summary.json")
    index = (reports / "index.html").read_text()
    mse_rows = _values(index, "mse")
    runs = summary["mse_table"]["runs"]
    assert [float(r[2]) for r in mse_rows[:len(runs)]] == [runs[n] for n in c.runs if n in runs]
    for r in c.runs.values():
        page = (reports / "runs" / f"{r.slug}.html").read_text()
        o = run_paths(c, r, str(proc))
        if r.kind == "thrust":
            fit = read_json(o.fit)
            assert f'data-value="{fit["K_L"]!r}"' in page
            assert f'data-value="{fit["K_Q"]!r}"' in page
            continue
        comp = read_json(o.comparison)
        got = [float(row[2]) for row in _values(page, "channels")]
        assert sorted(got) == sorted(ch["mse"] for ch in comp["channels"].values())
        assert page.count("<img ") == len(comp["bodies"]) + 1  # overlays, joint loads


@pytest.mark.browser
def test_demo_report_in_the_browser(demo_report):
    """Every page: no console error or dialog, every image decoded, every page link found."""
    c, _proc, reports = demo_report
    _browse_all(reports, [r.slug for r in c.runs.values()])


def _browse_all(reports: Path, slugs: list[str]) -> None:
    chromium = Path("/usr/bin/chromium")
    if not chromium.exists():
        msg = f"{chromium} not found: install Debian's chromium to run the browser tests"
        if os.environ.get("CI") == "true":
            pytest.fail(msg)
        pytest.skip(msg)
    sync_api = pytest.importorskip("playwright.sync_api")
    args = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
            "--disable-background-networking", "--disable-component-update", "--disable-sync"]
    with sync_api.sync_playwright() as p:
        browser = p.chromium.launch(executable_path=str(chromium), args=args)
        page = browser.new_page(viewport={"width": 1366, "height": 800})
        errors: list[str] = []
        page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
        page.on("pageerror", lambda e: errors.append(str(e)))
        page.on("dialog", lambda d: (errors.append(f"dialog {d.message}"), d.dismiss()))
        for path in [reports / "index.html", *(reports / "runs" / f"{s}.html" for s in slugs)]:
            page.goto(path.resolve().as_uri(), wait_until="load")
            imgs = page.evaluate("() => Array.from(document.images).map(i => i.naturalWidth)")
            assert imgs and all(w > 0 for w in imgs), (path.name, imgs)
            links = page.evaluate("() => Array.from(document.querySelectorAll('a[href]'))"
                                  ".map(a => a.getAttribute('href'))")
            for href in links:
                if href.endswith(".html") and not href.startswith("#"):
                    assert (path.parent / href).resolve().exists(), (path.name, href)
        browser.close()
        assert errors == []
