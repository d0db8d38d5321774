"""A page's SVG figure written smaller, drawing the same: path data in relative steps of
0.01 pt, embedded images as palette PNGs, one font per text.

Matplotlib writes every vertex as ``L 52.338881 157.309507`` (a millionth of a point, about
24 bytes); a page shows 1 pt as 1.33 CSS px, so a hundredth of a point is far below what a
screen resolves. :func:`compact_path` rounds each vertex to 0.01 pt (so the error never
grows along a path: every step is between rounded points) and writes the steps relative
(``l.67-.3``, about 7 bytes). A text names its font and the generic family, not
matplotlib's list of eleven fallbacks. The rasterized bands
(:mod:`pipeline.report.decimate`) are a few flat colours and their antialiased edges:
:func:`palette_png` stores them with a palette of at most :data:`PALETTE` colours. The
paper's figures are not packed (full precision).
"""

from __future__ import annotations

import base64
import io
import re

#: Most colours a packed image keeps (its bands' few colours and their edges' blends).
PALETTE = 64
#: Units per point a packed path is rounded to.
SCALE = 100

_TOKEN = re.compile(r"[A-Za-z]|[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?")
_D = re.compile(rb' d="([^"]*)"')
# matplotlib's indentation: a line break and spaces between two tags (never inside a text)
_BETWEEN = re.compile(rb">\n\s*<")
# a text's font list: its first family (the one measured), the rest, the generic family
_FONTS = re.compile(rb"font-family: ('[^']+'|[\w-]+)(?:, (?:'[^']+'|[\w-]+))*?, "
                    rb"(sans-serif|serif|monospace|cursive|fantasy)\b")
_PNG = re.compile(rb"data:image/png;base64,([A-Za-z0-9+/=\s]+)")


def _num(n: int) -> str:
    """``n`` hundredths as the shortest decimal: 67 -> ".67", -30 -> "-.3", 1200 -> "12"."""
    text = f"{abs(n) / SCALE:.2f}".rstrip("0").rstrip(".")
    if text.startswith("0."):
        text = text[1:]
    return ("-" + text if n < 0 else text) or "0"


def _join(numbers: list[int]) -> str:
    out = ""
    for n in numbers:
        s = _num(n)
        out += s if not out or s.startswith("-") else " " + s
    return out


def compact_path(d: str) -> str:
    """The SVG path data ``d`` (absolute ``M``, ``L``, ``z``, as matplotlib writes lines and
    polygons) with every vertex rounded to 1 / :data:`SCALE` pt, each ``L`` run written as
    one relative ``l``. Paths with other commands (curves) come back unchanged."""
    tokens = _TOKEN.findall(d)
    if not tokens or any(t.isalpha() and t not in "MLz" for t in tokens):
        return d
    out: list[str] = []
    steps: list[int] = []
    here = start = (0, 0)
    i = 0
    while i < len(tokens):
        cmd = tokens[i]
        if cmd == "z":
            if steps:
                out.append("l" + _join(steps))
                steps = []
            out.append("z")
            here = start
            i += 1
            continue
        args = tokens[i + 1:i + 3]
        if not cmd.isalpha() or len(args) < 2 or any(a.isalpha() for a in args):
            return d  # implicit repeats or a short command: not matplotlib's form
        x, y = (round(float(v) * SCALE) for v in args)
        if cmd == "M":
            if steps:
                out.append("l" + _join(steps))
                steps = []
            out.append("M" + _join([x, y]))
            start = (x, y)
        else:
            steps += [x - here[0], y - here[1]]
        here = (x, y)
        i += 3
    if steps:
        out.append("l" + _join(steps))
    return "".join(out)


def palette_png(png: bytes) -> bytes:
    """The PNG image ``png`` with at most :data:`PALETTE` colours (alpha kept)."""
    from PIL import Image

    with Image.open(io.BytesIO(png)) as im:
        rgba = im.convert("RGBA")
    out = io.BytesIO()
    rgba.quantize(colors=PALETTE, method=Image.Quantize.FASTOCTREE).save(
        out, format="png", optimize=True)
    return out.getvalue()


def pack(svg: bytes) -> bytes:
    """The SVG ``svg`` (a matplotlib figure) with compact paths and palette images, without
    the indentation between its elements, each text naming only the font it was laid out
    with (matplotlib's first, which it ships) and the generic family."""
    svg = _BETWEEN.sub(b"><", svg)
    svg = _FONTS.sub(rb"font-family: \1, \2", svg)
    svg = _D.sub(lambda m: b' d="' + compact_path(m.group(1).decode("ascii")).encode("ascii")
                 + b'"', svg)
    return _PNG.sub(lambda m: b"data:image/png;base64," + base64.b64encode(
        palette_png(base64.b64decode(m.group(1)))), svg)
