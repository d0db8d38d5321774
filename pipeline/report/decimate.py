"""Dense series reduced to what a figure can show: the M4 envelope of each pixel column.

A line of n samples drawn into a panel w columns wide covers, in each column, the span from
the column's smallest to its largest value, entering at the column's first sample and
leaving at its last. Keeping those four samples of each column, in their order, draws the
same columns (Jugel et al. 2014, "M4: a visualization-oriented time series data
aggregation", PVLDB 7(10)): every peak survives, and a 250 Hz run of a minute costs a few
hundred vertices instead of 15 000. This is for drawing only: no metric comes from a plot.

The columns are those of the figure's width at the resolution it is shown at: a page's
figures at :data:`SCREEN_DPI` (CSS pixels), the paper's at :data:`PRINT_DPI`. A filled band
is a polygon the SVG backend writes vertex by vertex, unsimplified: a page's figure draws its
bands as an image inside the vector figure (:func:`raster`, at :data:`RASTER_DPI`), the
paper's keeps them vector.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

#: Pixels per inch of a page's figures (CSS px: pipeline.report.views shows a figure w in
#: wide as w * 96 px).
SCREEN_DPI = 96
#: Dots per inch of a printed figure (the paper exports): a 300 dpi print shows no more.
PRINT_DPI = 300
#: Dots per inch of the layers a page's figure rasterizes (its shaded bands, soft by nature;
#: the lines over them stay vector): one pixel per CSS pixel.
RASTER_DPI = SCREEN_DPI


def raster(dpi: float) -> bool:
    """Whether a figure shown at ``dpi`` draws its filled bands as an image (a screen's
    figure) rather than as vector polygons (a print's, :data:`PRINT_DPI`)."""
    return dpi < PRINT_DPI


def columns(ax: Any, dpi: float) -> int:
    """How many columns of ``dpi`` per inch the axes ``ax`` spans (at least 1)."""
    fig = ax.get_figure()
    width_in = ax.get_position().width * fig.get_figwidth()
    return max(1, math.ceil(width_in * dpi))


def envelope(y: Any, buckets: int, x: Any = None) -> np.ndarray:
    """Indices (ascending) of the samples of ``y`` that draw the same line at ``buckets``
    columns: of each column its first, smallest, largest and last sample.

    Args:
        y: the series (any unit).
        buckets: the number of columns (pixel columns of the panel).
        x: the abscissa (e.g. t in s) the columns split evenly between its smallest and
            largest finite value; None: the sample index.

    A sample whose y or x is not finite is a gap: the first sample of every run of gaps is
    kept, and the samples between two gaps form a stretch of their own within a column,
    so a gap stays a break in the line. At most ``4 * buckets + 5 * gaps`` indices
    (``gaps``: the runs of non-finite samples); a series of at most ``4 * buckets``
    samples is kept whole.
    """
    yv = np.asarray(y, float)
    n = yv.size
    buckets = max(int(buckets), 1)
    if n <= 4 * buckets:
        return np.arange(n)
    xv = np.arange(n, dtype=float) if x is None else np.asarray(x, float)
    if xv.shape != yv.shape:
        raise ValueError(f"x has {xv.size} samples and y {n}")
    gap = ~(np.isfinite(yv) & np.isfinite(xv))
    gap_starts = np.flatnonzero(gap & ~np.r_[False, gap[:-1]])
    good = np.flatnonzero(~gap)
    if good.size == 0:
        return gap_starts
    xg, yg = xv[good], yv[good]
    lo, span = float(xg.min()), float(xg.max() - xg.min())
    if span > 0:
        column = np.minimum(((xg - lo) * (buckets / span)).astype(np.int64), buckets - 1)
    else:
        column = np.zeros(good.size, np.int64)
    stretch = np.cumsum(gap)[good]  # which stretch between gaps a sample belongs to
    key = column * (int(stretch.max()) + 1) + stretch
    keys, first = np.unique(key, return_index=True)
    _, last_reversed = np.unique(key[::-1], return_index=True)
    last = good.size - 1 - last_reversed
    by_min = np.lexsort((yg, key))      # stable: the first of equal values wins
    by_max = np.lexsort((-yg, key))
    smallest = by_min[np.searchsorted(key[by_min], keys)]
    largest = by_max[np.searchsorted(key[by_max], keys)]
    kept = good[np.concatenate([first, last, smallest, largest])]
    return np.unique(np.concatenate([kept, gap_starts]))


def union(series: Any, buckets: int, x: Any = None) -> np.ndarray:
    """The union of the :func:`envelope` of each series of ``series`` (same length, same
    ``x``): the indices that draw all of them, e.g. both edges of a band or x and y of a
    path."""
    parts = [envelope(s, buckets, x) for s in series]
    return np.unique(np.concatenate(parts)) if parts else np.arange(0)
