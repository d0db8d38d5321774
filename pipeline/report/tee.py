"""One draw of a figure into a PDF and an SVG renderer at once.

Saving a figure draws it: every artist, tick and text is laid out and transformed in
Python, and that costs the same again for each format (~0.3 s for an overlay's 12
panels). Both vector backends work in points (72 per inch) on the same page, so one
draw can feed both: :class:`TeeRenderer` answers the layout questions (text extents,
canvas size) as the PDF renderer does and forwards every drawing call to the PDF and the
SVG renderer. :func:`pdf_and_svg` sets a figure up as ``savefig`` would for a PDF (its
canvas, 72 dpi, the layout engine measuring with the PDF backend), draws it once and
finishes both files.

The PDF is byte for byte what ``savefig(format="pdf")`` writes (tested). The SVG is laid
out with the PDF backend's text metrics (hinted), where a save as SVG measures unhinted
outlines: text and constrained-layout positions may move by ~0.01-0.05 pt. Rasterized
artists, agg filters and usetex are not supported (:class:`NotImplementedError`; the
caller saves twice then).
"""

from __future__ import annotations

import io
from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

import matplotlib as mpl
from matplotlib import cbook
from matplotlib.backend_bases import RendererBase
from matplotlib.figure import Figure

if TYPE_CHECKING:
    from matplotlib.typing import RcKeyType


class TeeRenderer(RendererBase):
    """Forwards every drawing call to a PDF and an SVG renderer of the same page."""

    def __init__(self, pdf: RendererBase, svg: RendererBase, height_pt: float) -> None:
        super().__init__()
        self._pdf, self._svg, self._height = pdf, svg, height_pt

    # the layout's questions: answered as the PDF renderer does (y up, points)
    def flipy(self) -> bool:
        return False

    def get_canvas_width_height(self) -> tuple[float, float]:
        return self._pdf.get_canvas_width_height()

    def get_text_width_height_descent(self, s: str, prop: Any, ismath: Any
                                      ) -> tuple[float, float, float]:
        return self._pdf.get_text_width_height_descent(s, prop, ismath)

    def points_to_pixels(self, points: Any) -> Any:
        return self._pdf.points_to_pixels(points)

    def new_gc(self) -> Any:
        # the PDF's graphics context; the SVG renderer only reads its properties
        return self._pdf.new_gc()

    def option_image_nocomposite(self) -> bool:
        return self._pdf.option_image_nocomposite()

    def option_scale_image(self) -> bool:
        return self._pdf.option_scale_image()

    def get_image_magnification(self) -> float:
        return self._pdf.get_image_magnification()

    # drawing: both
    def open_group(self, s: str, gid: Any = None) -> None:
        self._pdf.open_group(s, gid)
        self._svg.open_group(s, gid)

    def close_group(self, s: str) -> None:
        self._pdf.close_group(s)
        self._svg.close_group(s)

    def draw_path(self, gc: Any, path: Any, transform: Any, rgbFace: Any = None) -> None:
        self._pdf.draw_path(gc, path, transform, rgbFace)
        self._svg.draw_path(gc, path, transform, rgbFace)

    def draw_markers(self, gc: Any, marker_path: Any, marker_trans: Any, path: Any,
                     trans: Any, rgbFace: Any = None) -> None:
        self._pdf.draw_markers(gc, marker_path, marker_trans, path, trans, rgbFace)
        self._svg.draw_markers(gc, marker_path, marker_trans, path, trans, rgbFace)

    def draw_path_collection(self, *args: Any, **kwargs: Any) -> None:
        self._pdf.draw_path_collection(*args, **kwargs)
        self._svg.draw_path_collection(*args, **kwargs)

    def draw_quad_mesh(self, *args: Any, **kwargs: Any) -> None:
        self._pdf.draw_quad_mesh(*args, **kwargs)
        self._svg.draw_quad_mesh(*args, **kwargs)

    def draw_gouraud_triangles(self, *args: Any, **kwargs: Any) -> None:
        self._pdf.draw_gouraud_triangles(*args, **kwargs)
        self._svg.draw_gouraud_triangles(*args, **kwargs)

    def draw_image(self, gc: Any, x: float, y: float, im: Any, transform: Any = None) -> None:
        self._pdf.draw_image(gc, x, y, im, transform)
        self._svg.draw_image(gc, x, y, im, transform)

    def draw_text(self, gc: Any, x: float, y: float, s: str, prop: Any, angle: float,
                  ismath: Any = False, mtext: Any = None) -> None:
        self._pdf.draw_text(gc, x, y, s, prop, angle, ismath, mtext)
        # the SVG's y axis points down (Text.draw flips y for renderers that say flipy)
        self._svg.draw_text(gc, x, self._height - y, s, prop, angle, ismath, mtext)

    def draw_tex(self, *args: Any, **kwargs: Any) -> None:
        raise NotImplementedError("usetex text")

    def start_rasterizing(self) -> None:
        raise NotImplementedError("rasterized artists")

    def start_filter(self) -> None:
        raise NotImplementedError("agg filters")


def pdf_and_svg(fig: Figure, rc: Mapping[RcKeyType, Any], pdf_metadata: Mapping[str, Any],
                svg_metadata: Mapping[str, Any]) -> tuple[bytes, bytes]:
    """The figure as PDF and SVG from one draw, under the rc parameters ``rc``."""
    from matplotlib.backends.backend_pdf import FigureCanvasPdf, PdfFile, RendererPdf
    from matplotlib.backends.backend_svg import RendererSVG

    pdf_buf, svg_buf = io.BytesIO(), io.StringIO()
    original = fig.canvas
    canvas = FigureCanvasPdf(fig)  # as savefig(format="pdf"): its layout measures in PDF
    try:
        with mpl.rc_context(dict(rc)), \
                cbook._setattr_cm(canvas, _is_saving=True, _device_pixel_ratio=1), \
                cbook._setattr_cm(fig, dpi=72):
            width, height = fig.get_size_inches()
            file = PdfFile(pdf_buf, metadata=dict(pdf_metadata))
            try:
                file.newPage(width, height)
                pdf = RendererPdf(file, 72, height, width)
                svg = RendererSVG(width * 72, height * 72, svg_buf, image_dpi=72,
                                  metadata=dict(svg_metadata))
                fig.draw(TeeRenderer(pdf, svg, height * 72))
                pdf.finalize()
                file.finalize()
                svg.finalize()
            finally:
                file.close()
    finally:
        fig.set_canvas(original)
    return pdf_buf.getvalue(), svg_buf.getvalue().encode("utf-8")
