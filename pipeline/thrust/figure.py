"""Fig.-7-style thrust characteristics: several fits (vehicles, voltages) in one figure.

Each fit is a thrust-fit document (docs/formats.md): its used points with 95 % error bars
(1.96 plateau standard errors, when known), the fitted eq. 34 curve with its 95 %
confidence band (from the document's covariance and Student's t with its ``dof``) and,
below, the residuals. Points are drawn offset-corrected (curve + residual), so that a
fitted tare offset does not separate them from their curve.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from matplotlib.figure import Figure

from pipeline.core.command import SYMBOLS
from pipeline.thrust.document import curve_from_document
from pipeline.thrust.fit import effective_n

#: Okabe & Ito's colour-blind-safe palette, one colour per curve.
PALETTE = ("#0072B2", "#D55E00", "#009E73", "#CC79A7", "#E69F00", "#56B4E9", "#000000")


def _band(doc: Mapping[str, Any], branch: Mapping[str, Any], pwm: np.ndarray) -> np.ndarray | None:
    """Half-width of the 95 % confidence band of the curve of ``branch`` at ``pwm``, N."""
    cov = branch.get("covariance")
    dof = branch.get("dof")
    if not cov or not dof:
        return None
    names = list(cov["params"])
    c = np.asarray(cov["matrix"], dtype=float)
    idx = [names.index("K_L"), names.index("K_Q")]
    c = c[np.ix_(idx, idx)]
    m = effective_n(pwm, float(doc["neutral_pwm"]), float(doc.get("deadband") or 0.0),
                    str(doc.get("deadband_form", "zeroed")))
    g = np.column_stack([m, np.abs(m) * m])
    var = np.einsum("ij,jk,ik->i", g, c, g)
    # Student's t quantile: scipy.special.stdtrit is what scipy.stats.t.ppf evaluates
    # (the same number), without loading scipy.stats (~1 s) for a figure
    from scipy.special import stdtrit

    return float(stdtrit(int(dof), 0.975)) * np.sqrt(np.maximum(var, 0.0))


def _branches(doc: Mapping[str, Any], lo: float, hi: float
              ) -> list[tuple[Mapping[str, Any], np.ndarray]]:
    """(coefficients, PWM grid) of each fitted branch over [lo, hi]."""
    neutral = float(doc["neutral_pwm"])
    rev = doc.get("reverse")
    if not rev:
        return [(doc, np.linspace(lo, hi, 400))]
    out = []
    if hi > neutral:
        out.append((doc, np.linspace(max(lo, neutral), hi, 300)))
    if lo < neutral:
        out.append((rev, np.linspace(lo, min(hi, neutral), 300)))
    return out


def plateau_points(doc: Mapping[str, Any]) -> tuple[np.ndarray, ...]:
    """The plateau means a fit document draws: command, thrust (N, the curve plus the
    residual), residual (N) and the plateau's standard error (N, NaN when unknown)."""
    plateaus = {int(p["index"]): p for p in doc.get("plateaus", [])}
    res = doc.get("residuals", [])
    x = np.array([r["pwm"] for r in res], dtype=float)
    r = np.array([r["residual"] for r in res], dtype=float)
    se = np.array([(plateaus.get(int(q["point"])) or {}).get("se") or np.nan
                   for q in res], dtype=float)
    y = curve_from_document(doc, x) + r if x.size else x
    return x, y, r, se


def figure_data(fits: Mapping[str, Mapping[str, Any]] | Sequence[tuple[str, Mapping[str, Any]]]
                ) -> list[tuple[str, str, float, float, float | None]]:
    """What :func:`thrust_figure` draws, as rows (label, ``plateau`` | ``fit`` |
    ``reverse fit``, command, thrust N, 95 % half-width N or None): the plateau means with
    their error bars, then each fitted curve on its grid with its band."""
    items = list(fits.items()) if isinstance(fits, Mapping) else list(fits)
    rows: list[tuple[str, str, float, float, float | None]] = []
    for label, doc in items:
        x, y, _, se = plateau_points(doc)
        rows += [(label, "plateau", float(a), float(b), float(1.96 * s) if np.isfinite(s)
                  else None) for a, b, s in zip(x, y, se, strict=True)]
        lo, hi = (float(x.min()), float(x.max())) if x.size else tuple(doc["pwm_range"])
        for branch, grid in _branches(doc, lo, hi):
            kind = "reverse fit" if branch is not doc else "fit"
            f = curve_from_document(doc, grid, branch if doc.get("reverse") else None)
            half = _band(doc, branch, grid)
            step = max(1, grid.size // 50)
            rows += [(label, kind, float(grid[i]), float(f[i]),
                      float(half[i]) if half is not None else None)
                     for i in range(0, grid.size, step)]
    return rows


def thrust_figure(
    fits: Mapping[str, Mapping[str, Any]] | Sequence[tuple[str, Mapping[str, Any]]],
    *,
    title: str | None = None,
    band: bool = True,
    residuals: bool = True,
    figsize: tuple[float, float] = (7.0, 5.5),
) -> Figure:
    """Compare thrust fits in one figure (see the module docstring).

    Args:
        fits: label -> thrust-fit document (e.g. ``{"standard": doc, "small": doc2}``), or
            a sequence of (label, document) pairs; drawn in order.
        title: figure title.
        band: draw the 95 % confidence bands.
        residuals: add the residual panel below.
        figsize: inches.

    Returns:
        a matplotlib Figure (not attached to pyplot; save it with ``fig.savefig``).
    """
    items = list(fits.items()) if isinstance(fits, Mapping) else list(fits)
    if not items:
        raise ValueError("thrust_figure needs at least one fit document")
    fig = Figure(figsize=figsize, layout="constrained")
    if residuals:
        gs = fig.add_gridspec(2, 1, height_ratios=(3, 1))
        ax = fig.add_subplot(gs[0])
        axr = fig.add_subplot(gs[1], sharex=ax)
    else:
        ax, axr = fig.add_subplot(1, 1, 1), None
    colors = [PALETTE[i % len(PALETTE)] for i in range(len(items))]
    units = {str((doc.get("command") or {}).get("unit") or "us") for _, doc in items}
    xlabel = ("PWM (µs)" if units == {"us"} else
              f"command ({SYMBOLS.get(next(iter(units)), 'unit')})" if len(units) == 1 else
              "command (units differ)")
    for (label, doc), color in zip(items, colors, strict=True):
        x, y, r, se = plateau_points(doc)
        err = 1.96 * se if np.isfinite(se).any() else None
        ax.errorbar(x, y, yerr=err, fmt="o", ms=4, color=color, capsize=2, lw=1,
                    label=f"{label}: measured")
        lo, hi = (float(x.min()), float(x.max())) if x.size else tuple(doc["pwm_range"])
        for branch, grid in _branches(doc, lo, hi):
            is_reverse = branch is not doc
            f = curve_from_document(doc, grid, branch if doc.get("reverse") else None)
            kind = "reverse fit" if is_reverse else "fit"
            ax.plot(grid, f, color=color, lw=1.5, ls="--" if is_reverse else "-",
                    label=f"{label}: {kind} K_L={float(branch['K_L']):.3g}, "
                          f"K_Q={float(branch['K_Q']):.3g}")
            half = _band(doc, branch, grid) if band else None
            if half is not None:
                ax.fill_between(grid, f - half, f + half, color=color, alpha=0.2, lw=0)
        if axr is not None and x.size:
            axr.errorbar(x, r, yerr=err, fmt="o", ms=3, color=color, capsize=2, lw=1)
    ax.set_ylabel("thrust (N)")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize="small")
    if title:
        ax.set_title(title)
    if axr is not None:
        axr.axhline(0.0, color="0.3", lw=0.8)
        axr.set_ylabel("residual (N)")
        axr.set_xlabel(xlabel)
        axr.grid(True, alpha=0.3)
        ax.tick_params(labelbottom=False)
    else:
        ax.set_xlabel(xlabel)
    return fig


def figure_bytes(fig: Figure, fmt: str) -> bytes:
    """The figure rendered as ``svg``, ``pdf`` or ``png`` (150 dpi), deterministic metadata."""
    import io

    if fmt not in ("svg", "pdf", "png"):
        raise ValueError(f"figure format must be svg, pdf or png, got {fmt!r}")
    import matplotlib

    buf = io.BytesIO()
    meta: dict[str, Any] = {"svg": {"Date": None}, "pdf": {"CreationDate": None},
                            "png": {}}[fmt]
    with matplotlib.rc_context({"svg.hashsalt": "reconflab"}):  # stable element ids
        fig.savefig(buf, format=fmt, dpi=150, metadata=meta)
    return buf.getvalue()
