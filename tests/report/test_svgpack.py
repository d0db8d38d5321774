"""A page's SVG packed smaller draws the same (pipeline.report.svgpack), and its data: URI
holds exactly its text."""

from __future__ import annotations

import io
import re
from urllib.parse import unquote

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from matplotlib.figure import Figure
from PIL import Image

from pipeline.report import figures, svgpack

coord = st.floats(-2000, 2000, allow_nan=False, allow_infinity=False)
subpath = st.tuples(st.lists(st.tuples(coord, coord), min_size=1, max_size=40), st.booleans())


def _absolute(d: str) -> list[list[tuple[float, float]]]:
    """The vertices of each subpath of path data written with M, L (absolute), l
    (relative, repeated pairs) and z."""
    out: list[list[tuple[float, float]]] = []
    here = start = (0.0, 0.0)
    tokens = re.findall(r"[MLlz]|-?(?:\d+\.?\d*|\.\d+)", d)
    i, cmd = 0, ""
    while i < len(tokens):
        if tokens[i] in ("M", "L", "l", "z"):
            cmd = tokens[i]
            i += 1
            if cmd == "z":
                here = start
                continue
        x, y = float(tokens[i]), float(tokens[i + 1])
        i += 2
        if cmd == "M":
            here = start = (x, y)
            out.append([here])
            cmd = "L"          # pairs after an M are lines (SVG)
        elif cmd == "L":
            here = (x, y)
            out[-1].append(here)
        else:
            here = (here[0] + x, here[1] + y)
            out[-1].append(here)
    return out


def _matplotlib_d(paths: list[tuple[list[tuple[float, float]], bool]]) -> str:
    """Path data as matplotlib's SVG backend writes it."""
    parts = []
    for vertices, closed in paths:
        parts.append("M {:f} {:f} \n".format(*vertices[0]))
        parts += ["L {:f} {:f} \n".format(*v) for v in vertices[1:]]
        if closed:
            parts.append("z \n")
    return "".join(parts)


@settings(max_examples=200, deadline=None)
@given(st.lists(subpath, min_size=1, max_size=5))
def test_a_compact_path_keeps_every_vertex_within_half_a_hundredth_of_a_point(paths):
    d = _matplotlib_d(paths)
    packed = svgpack.compact_path(d)
    assert len(packed) < len(d)
    got, want = _absolute(packed), _absolute(d)
    assert [len(p) for p in got] == [len(p) for p in want]     # same vertices, same breaks
    err = max(abs(a - b) for p, q in zip(got, want, strict=True)
              for u, v in zip(p, q, strict=True) for a, b in zip(u, v, strict=True))
    assert err <= 0.5 / svgpack.SCALE + 1e-9                    # no error builds up
    assert packed.count("z") == sum(closed for _, closed in paths)


def test_curves_and_foreign_forms_are_left_alone():
    curve = "M 0 0 C 1 1 2 2 3 3 L 4 4"
    assert svgpack.compact_path(curve) == curve
    assert svgpack.compact_path("M 0 0 1 1") == "M 0 0 1 1"       # implicit repeat
    assert svgpack.compact_path("M 1.004 -2.5 L 1.014 -2.5 L 0.5 12") == "M1-2.5l.01 0-.51 14.5"


def test_a_palette_image_keeps_its_colours_and_its_transparency():
    rgba = np.zeros((60, 80, 4), np.uint8)                  # transparent background
    rgba[10:50, 10:40] = (158, 202, 225, 255)               # two flat bands ...
    rgba[20:40, 40:70] = (66, 146, 198, 255)
    for k in range(10):                                    # ... and a blended edge
        rgba[50:60, 10 + k] = (66 + 9 * k, 146 + 5 * k, 198 + 2 * k, 25 * k)
    buf = io.BytesIO()
    Image.fromarray(rgba, "RGBA").save(buf, format="png")
    packed = svgpack.palette_png(buf.getvalue())
    with Image.open(io.BytesIO(packed)) as im:
        assert im.mode == "P" and im.size == (80, 60)
        back = np.asarray(im.convert("RGBA")).astype(int)
    # what is seen: the colour weighted by its opacity, and the opacity
    seen = np.concatenate([back[..., :3] * back[..., 3:] / 255, back[..., 3:]], axis=-1)
    want = np.concatenate([rgba[..., :3] * (rgba[..., 3:] / 255), rgba[..., 3:]], axis=-1)
    err = np.abs(seen - want).max(axis=-1)
    assert err[10:50, 10:40].max() <= 4 and err[20:40, 40:70].max() <= 4   # the bands
    assert err.max() <= 16                            # a blended edge: within 6 %
    assert (back[..., 3] == 0).sum() == (rgba[..., 3] == 0).sum()   # transparent stays so


def test_a_packed_figure_is_smaller_and_draws_the_same_paths():
    t = np.linspace(0, 30, 7500)
    fig = Figure(figsize=(4, 2))
    ax = fig.subplots()
    ax.plot(t, np.sin(t) + 0.05 * np.cos(37 * t), label="<measured> & 'sim'")
    ax.fill_between(t, np.sin(t) - 0.2, np.sin(t) + 0.2, alpha=0.3, rasterized=True)
    ax.set_title("roll (deg) −")
    svg = figures.svg_bytes(fig, "t")
    packed = svgpack.pack(svg)
    assert len(packed) < 0.6 * len(svg)
    text = packed.decode()
    assert "roll (deg) −" in text and text.count("<image") == 1

    def vertices(svg_text: str) -> list[int]:
        return [sum(map(len, _absolute(p))) for p in re.findall(r' d="([^"]*)"', svg_text)
                if "C" not in p]

    assert vertices(svg.decode()) == vertices(text)
    uri = figures.svg_data_uri(packed)
    body = uri.split(",", 1)[1]
    assert uri.startswith("data:image/svg+xml;charset=utf-8,")
    assert not set(body) & set("\"'<>&#\n")          # nothing a URL or an attribute reads
    assert unquote(body) == text


def test_a_text_names_its_font_and_the_generic_family():
    svg = (b"<text style=\"font-size: 6px; font-family: 'DejaVu Sans', 'Bitstream Vera Sans', "
           b"'Arial', Helvetica, sans-serif; text-anchor: end\">5</text>")
    assert svgpack.pack(svg) == (b"<text style=\"font-size: 6px; font-family: 'DejaVu Sans', "
                                 b"sans-serif; text-anchor: end\">5</text>")
