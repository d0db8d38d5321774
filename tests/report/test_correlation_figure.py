"""The identification page's correlation heat map: square cells, the names beside the rows
and inside the figure, a colour bar as tall as the matrix, the page's width, r written where
it can be read (every cell for a few parameters; |r| >= 0.5 off the diagonal for many)."""

from __future__ import annotations

import numpy as np
import pytest
from matplotlib.backends.backend_agg import FigureCanvasAgg

from pipeline.report.identified import (
    ANNOTATE_ALL_UP_TO,
    CORRELATION_MAX_WIDTH_IN,
    correlation_figure,
)


def _doc(n: int, seed: int) -> dict:
    rng = np.random.default_rng(seed)
    a = rng.normal(size=(n, n + 2))
    c = a @ a.T
    sd = np.sqrt(np.diag(c))
    names = [f"runs.hydrodynamic_identical_{i}.alignment.tilt_x_deg" if i % 3 else
             f"sphere.linear_damping.K_p{i}" for i in range(n)]
    return {"names": names, "correlation": (c / np.outer(sd, sd)).tolist()}


@pytest.mark.parametrize("n", [2, 5, 12, 29, 60])
def test_the_heat_map_is_square_labelled_and_fits_the_page(n):
    doc = _doc(n, n)
    fig = correlation_figure(doc)
    renderer = FigureCanvasAgg(fig).get_renderer()
    fig.draw(renderer)
    ax, cax = fig.axes
    w_in = fig.get_size_inches()[0]
    box, cbox = ax.get_window_extent(renderer), cax.get_window_extent(renderer)
    assert box.width == pytest.approx(box.height, rel=1e-6)
    assert cbox.height == pytest.approx(box.height, rel=1e-6)
    assert w_in <= CORRELATION_MAX_WIDTH_IN + 1e-9 or box.width / fig.dpi / n == \
        pytest.approx(0.2)  # many parameters: the smallest cell, wider than the page
    assert box.width / fig.dpi / n >= 0.2 - 1e-9
    labels = [t for t in ax.get_yticklabels() if t.get_text()]
    assert len(labels) == n
    for t in labels:
        e = t.get_window_extent(renderer)
        assert e.x0 >= 0 and e.x1 < box.x0  # inside the figure, left of the matrix
    assert cbox.x1 < w_in * fig.dpi
    r = np.array(doc["correlation"])
    texts = [t.get_text() for t in ax.texts]
    if n <= ANNOTATE_ALL_UP_TO:
        assert len(texts) == n * n
    else:
        off = ~np.eye(n, dtype=bool) & (np.abs(r) >= 0.5)
        assert len(texts) == int(off.sum())
        assert all(float(s) and abs(float(s)) >= 0.495 for s in texts)
