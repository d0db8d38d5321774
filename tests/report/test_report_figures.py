"""Figures: the frame and time alignment behind the overlays, decimation, determinism."""

from __future__ import annotations

import math
import re

import numpy as np
import pandas as pd
import pytest
from hypothesis import given
from hypothesis import strategies as st
from matplotlib.figure import Figure

from model import rotation
from pipeline.core.errors import ReportError
from pipeline.core.manifest import load_campaign
from pipeline.report import decimate, figures
from pipeline.report.inputs import load_run


@pytest.fixture(scope="module")
def run1(labweek):
    c = load_campaign(labweek.manifest)
    return load_run(c, c.runs["hydrostatic_1"], labweek.processed)


def test_alignment_undoes_the_injected_tracking_offset(run1):
    """The fixture's measured poses are p^t = R p^n + T (yaw 30 deg) of exact positions."""
    al = figures.align_measured(run1.measured, ["A", "B"], run1.comparison.to_document())
    t = al["t"].to_numpy()
    assert t[0] == pytest.approx(-3.0, abs=1e-12)                  # t_event = 3 s
    after = np.clip(t, 0, None)
    np.testing.assert_allclose(al["A.x"], 0.01 * after, atol=1e-12)
    np.testing.assert_allclose(al["A.y"], 0.0, atol=1e-12)
    np.testing.assert_allclose(al["B.y"], 0.596, atol=1e-12)
    np.testing.assert_allclose(al["A.z"], 1.0, atol=1e-12)
    np.testing.assert_allclose(al["A.yaw"], 0.0, atol=1e-9)         # 30 deg removed
    np.testing.assert_allclose(al["A.pitch"], 0.0, atol=1e-9)
    # roll untouched by a yaw-only frame rotation: equals the stored tracking-frame roll
    np.testing.assert_allclose(al["A.roll"], run1.measured["A.roll"], atol=1e-9)


def test_identity_alignment_keeps_the_stored_euler_angles(run1):
    comp = {"time_alignment": {"t_event": 0.0},
            "frame_alignment": {"quaternion": [1, 0, 0, 0], "translation_m": [0, 0, 0]}}
    al = figures.align_measured(run1.measured, ["A"], comp)
    np.testing.assert_array_equal(al["A.yaw"], run1.measured["A.yaw"])
    np.testing.assert_array_equal(al["A.x"], run1.measured["A.x"])


@given(st.floats(-math.pi, math.pi), st.floats(-1.4, 1.4), st.floats(-math.pi, math.pi))
def test_the_rotations_the_overlays_use_invert_zyx(roll, pitch, yaw):
    def q(axis: int, a: float) -> np.ndarray:
        v = np.zeros(4)
        v[0], v[axis] = math.cos(a / 2), math.sin(a / 2)
        return v
    u = rotation.quat_multiply(rotation.quat_multiply(q(3, yaw), q(2, pitch)), q(1, roll))
    r, p, y = rotation.rpy_from_quat(u[None, :])[0]
    assert (r, p, y) == pytest.approx((roll, pitch, yaw), abs=1e-9) or (
        abs(abs(roll) - math.pi) < 1e-6 or abs(abs(yaw) - math.pi) < 1e-6)
    R = rotation.rotation_matrix(u)
    np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-12)


def test_alignment_with_a_bad_quaternion_names_the_file(run1):
    comp = {"frame_alignment": {"quaternion": [1, 0], "translation_m": [0, 0, 0]}}
    with pytest.raises(ReportError, match=r"c\.json: frame_alignment\.quaternion needs 4"):
        figures.align_measured(run1.measured, ["A"], comp, "c.json")


def test_alignment_of_a_missing_body_names_the_column(run1):
    with pytest.raises(ReportError, match=r"no column 'C\.x'"):
        figures.align_measured(run1.measured, ["C"], run1.comparison.to_document(), "c.json")


def test_overlay_draws_the_extremes_of_a_spiky_measurement(run1):
    """A one-sample spike in the measured roll is still drawn after the reduction."""
    meas = run1.measured.copy()
    k = len(meas) // 2 + 7
    meas.loc[k, "A.roll"] = meas["A.roll"].iloc[k] + 0.5               # rad; identity frame
    comp = {"time_alignment": {"t_event": 3.0},
            "frame_alignment": {"quaternion": [1, 0, 0, 0], "translation_m": [0, 0, 0]}}
    al = figures.align_measured(meas, ["A"], comp)
    fig = figures.overlay_figure(al, run1.sim, "A", (0.0, 30.0))
    roll_ax = next(a for a in fig.axes if a.get_title() == "roll (deg)")
    drawn = roll_ax.lines[0].get_ydata()
    tm = al["t"].to_numpy()
    m = figures._unwrap_deg(al["A.roll"].to_numpy()[(tm >= 0.0) & (tm <= 30.0)])
    assert len(drawn) < len(m)                                        # reduced ...
    assert drawn.max() == pytest.approx(m.max()) and drawn.min() == pytest.approx(m.min())
    x = roll_ax.lines[0].get_xdata()
    assert x[0] == tm[tm >= 0.0][0] and x[-1] == tm[tm <= 30.0][-1]   # ... to the same ends


def test_overlay_svg_is_deterministic_and_salted(run1):
    al = figures.align_measured(run1.measured, ["A"], run1.comparison.to_document())
    a = figures.svg_bytes(figures.overlay_figure(al, run1.sim, "A", (0.0, 30.0)), "s1")
    b = figures.svg_bytes(figures.overlay_figure(al, run1.sim, "A", (0.0, 30.0)), "s1")
    c = figures.svg_bytes(figures.overlay_figure(al, run1.sim, "A", (0.0, 30.0)), "s2")
    assert a == b
    assert a != c
    text = a.decode()
    assert "<dc:date>" not in text
    assert text.count("<g id=\"axes_") == 12                        # 6 channels + residuals
    # reduced: no line holds more than the 4 samples per pixel column of the widest panel
    widest = max(decimate.columns(ax, decimate.SCREEN_DPI) for ax in
                 figures.overlay_figure(al, run1.sim, "A", (0.0, 30.0)).axes)
    for d in re.findall(r'<path d="([^"]+)"', text):
        assert d.count(" L ") < 4 * widest + 10


def test_a_pages_bands_are_an_image_and_the_papers_stay_vector(run1):
    """On a page the 5-95 % and 25-75 % bands are rasterized inside the vector figure (the
    SVG backend writes a polygon vertex by vertex); the paper's figure keeps them vector,
    and both keep the lines vector."""
    al = figures.align_measured(run1.measured, ["A"], run1.comparison.to_document())
    t = run1.sim["t"].to_numpy(float)
    rng = np.random.default_rng(20260115)  # seed used only here
    bands = pd.DataFrame({"t": t, **{f"A.{ch}.q{q:02d}": run1.sim[f"A.{ch}"].to_numpy(float)
                                     + 0.01 * k + 0.001 * rng.normal(size=t.size)
                                     for ch in (*figures.POSITIONS, *figures.ANGLES)
                                     for q, k in ((5, -2), (25, -1), (50, 0), (75, 1),
                                                  (95, 2))}})
    page = figures.svg_bytes(figures.overlay_figure(al, run1.sim, "A", (0.0, 30.0),
                                                    bands=bands), "s").decode()
    assert page.count("<image") == 6 and "data:image/png;base64," in page
    paper = figures.overlay_figure(al, run1.sim, "A", (0.0, 30.0), bands=bands,
                                   dpi=decimate.PRINT_DPI)
    pdf, svg = figures.pdf_and_svg_bytes(paper, "s")
    assert "<image" not in svg.decode() and b"/Subtype /Image" not in pdf
    assert svg.decode().count("FillBetweenPolyCollection") == 12   # 2 bands x 6 panels


def test_overlay_outside_the_window_is_an_error(run1):
    al = figures.align_measured(run1.measured, ["A"], run1.comparison.to_document())
    with pytest.raises(ReportError, match=r"no samples of 'A' in the compared window"):
        figures.overlay_figure(al, run1.sim, "A", (100.0, 200.0))


def test_pdf_is_deterministic_and_sized(run1, labweek):
    def fig():
        return figures.thrust_figure({"standard": labweek.fits["thrust_standard"]})

    assert fig().get_size_inches()[0] == pytest.approx(figures.COLUMN_WIDTH_IN)
    a, b = figures.pdf_bytes(fig()), figures.pdf_bytes(fig())
    assert a.startswith(b"%PDF") and a == b
    assert b"CreationDate" not in a
    box = re.search(rb"/MediaBox \[ *0 0 ([0-9.]+) ([0-9.]+) *\]", a)
    assert float(box.group(1)) == pytest.approx(72 * figures.COLUMN_WIDTH_IN, abs=0.5)


def test_thrust_figure_is_the_thrust_stages_drawing(labweek):
    fig = figures.thrust_figure({"standard": labweek.fits["thrust_standard"],
                                 "small": labweek.fits["thrust_small"]}, 5.0)
    assert fig.get_size_inches()[0] == pytest.approx(5.0)
    main, resid = fig.axes[:2]
    assert resid.get_xlabel() == "PWM (µs)"
    assert len(main.collections) >= 2                  # the two 95 % bands
    labels = [t.get_text() for t in main.get_legend().get_texts()]
    assert any(t.startswith("standard: fit") for t in labels)


def test_thrust_figure_with_a_broken_document_names_the_file(labweek):
    doc = dict(labweek.fits["thrust_standard"])
    doc["K_Q"] = "x"
    with pytest.raises(ReportError, match=r"f\.json: thrust fit 'v': 'K_Q' must be a number"):
        figures.thrust_figure({"v": doc}, source="f.json")
    doc = dict(labweek.fits["thrust_standard"])
    doc["residuals"] = [{"pwm": 1600.0}]
    with pytest.raises(ReportError, match=r"cannot draw the thrust fit \(KeyError"):
        figures.thrust_figure({"v": doc}, source="f.json")


def test_thrust_figure_without_plateaus_is_an_error():
    with pytest.raises(ReportError, match="has no plateaus"):
        figures.thrust_figure({"v": {"K_L": 0.1, "K_Q": 0.0, "neutral_pwm": 1500.0,
                                     "plateaus": []}})


def test_unwrapped_yaw_is_continuous():
    t = np.linspace(0, 10, 500)
    yaw = np.angle(np.exp(1j * (0.5 * t + 3.0)))                     # wraps at +-pi
    deg = figures._unwrap_deg(yaw)
    assert np.max(np.abs(np.diff(deg))) < 1.0
    sim = pd.DataFrame({"t": t})
    assert len(sim) == 500


@pytest.mark.filterwarnings("ignore::scipy.optimize.OptimizeWarning")
def test_overlay_alignment_reproduces_the_compare_stage(run1):
    """The overlay shows what was compared: the channel MSEs of pipeline.compare.compare, computed
    again from the report's aligned measurement, agree to 1e-3 relative."""
    from pipeline.compare.compare import CompareOptions, compare
    from pipeline.runsim.events import EventReport

    event = EventReport("release", 3.0, "given", True, None, 3.0, "rate", None)
    result = compare(run1.sim, run1.measured, ["A", "B"], "hydrostatic", event,
                     options=CompareOptions(alignment="umeyama", rotation="rigid"))
    assert result.frame_alignment.applied.transform.rpy_deg[2] == pytest.approx(30.0, abs=0.1)
    al = figures.align_measured(run1.measured, ["A", "B"], result.to_document())
    ts = run1.sim["t"].to_numpy()
    tm = al["t"].to_numpy()
    k = (tm >= result.window.start_s) & (tm <= result.window.end_s)
    for ch in ("A.x", "B.y", "A.roll", "B.roll"):
        e = al[ch].to_numpy()[k] - np.interp(tm[k], ts, run1.sim[ch].to_numpy())
        if ch.endswith("roll"):
            e = (e + math.pi) % (2 * math.pi) - math.pi
        assert float(np.mean(e * e)) == pytest.approx(result.channels[ch].mse, rel=1e-3,
                                                      abs=1e-10)


def test_a_reused_overlay_figure_draws_what_a_new_one_draws(labweek, run1):
    """overlay_figure(..., reuse=True) refills this process's figure: after drawing another
    run's module into it, it gives the bytes of a figure made anew, in SVG and PDF."""
    from pipeline.report import motion_page

    c = load_campaign(labweek.manifest)
    other = load_run(c, c.runs["hydrodynamic_identical"], labweek.processed)
    fresh = motion_page.overlay_figure(run1, "B")
    svg, pdf = figures.svg_bytes(fresh, "x"), figures.pdf_bytes(fresh)
    first = motion_page.overlay_figure(other, "A", reuse=True)
    figures.svg_bytes(first, "x")
    again = motion_page.overlay_figure(run1, "B", reuse=True)
    assert again is first                                   # the same Figure, refilled
    assert figures.svg_bytes(again, "x") == svg
    assert figures.pdf_bytes(again) == pdf
    assert motion_page.overlay_figure(run1, "B") is not fresh    # without reuse: a new one


def _numbers(svg: bytes) -> tuple[str, np.ndarray]:
    text = re.sub(r'(id="|url\(#|href="#)[a-z]?[0-9a-f]{10}', r"\1ID", svg.decode())
    nums = re.compile(r"-?\d+\.\d+")
    return nums.sub("#", text), np.array([float(x) for x in nums.findall(text)])


@pytest.mark.parametrize("which", ["overlay", "thrust"])
def test_one_draw_gives_the_pdf_and_the_svg_of_two_saves(which, run1, labweek):
    """pdf_and_svg_bytes draws once for both formats: the PDF is byte for byte the one a
    save writes; the SVG has the same elements, styles and text, every coordinate within
    0.05 pt (it is laid out with the PDF backend's text metrics)."""
    def make():
        if which == "overlay":
            al = figures.align_measured(run1.measured, ["A"], run1.comparison.to_document())
            return figures.overlay_figure(al, run1.sim, "A", (0.0, 30.0))
        return figures.thrust_figure({"standard": labweek.fits["thrust_standard"],
                                      "small": labweek.fits["thrust_small"]})

    fig = make()
    pdf, svg = figures.pdf_bytes(fig), figures.svg_bytes(fig, "salt")
    pdf1, svg1 = figures.pdf_and_svg_bytes(make(), "salt")
    assert pdf1 == pdf
    shape, nums = _numbers(svg)
    shape1, nums1 = _numbers(svg1)
    assert shape1 == shape
    assert np.max(np.abs(nums1 - nums)) < 0.05
    assert figures.pdf_and_svg_bytes(make(), "salt") == (pdf1, svg1)      # deterministic


def test_rasterized_artists_fall_back_to_two_saves():
    fig = Figure(figsize=(2, 1))
    ax = fig.add_subplot()
    ax.plot([0, 1], [0, 1], rasterized=True)
    pdf, svg = figures.pdf_and_svg_bytes(fig, "s")
    assert pdf.startswith(b"%PDF") and b"<image" in svg                 # as savefig does


def test_fixed_places_of_the_empty_axis_labels_change_nothing_drawn(run1):
    """The overlay's empty axis labels get a fixed place (no per-draw placement): the
    bytes are those of the figure with matplotlib's automatic placement."""
    al = figures.align_measured(run1.measured, ["B"], run1.comparison.to_document())
    fixed = figures.overlay_figure(al, run1.sim, "B", (0.0, 30.0))
    auto = figures.overlay_figure(al, run1.sim, "B", (0.0, 30.0))
    for ax in auto.axes:
        for axis in (ax.xaxis, ax.yaxis):
            axis._autolabelpos = True                  # matplotlib's default
    assert figures.pdf_and_svg_bytes(fixed, "s") == figures.pdf_and_svg_bytes(auto, "s")
