"""Fig.-7-style thrust characteristics: several fits (vehicles, voltages) in one figure.

Each fit is a thrust-fit document (docs/formats.md): its used points with 95 % error bars
(1.96 plateau standard errors, when known), the fitted eq. 34 curve with its 95 %
confidence band (from the document's covariance and Student's t with its ``dof``), the
95 % prediction band of a new plateau (dotted: the curve's uncertainty, the rig's
plateau-to-plateau component and a plateau's sensor noise; the document's
``prediction_band``), a held-out level (open diamond, with its prediction interval as a
bar) and, below, the residuals. Points are drawn offset-corrected (curve + residual), so that a
fitted tare offset does not separate them from their curve.
"""

from __future__ import annotations

import io
from collections.abc import Mapping, Sequence
from typing import Any

import matplotlib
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

    result: np.ndarray = float(stdtrit(int(dof), 0.975)) * np.sqrt(np.maximum(var, 0.0))
    return result


def _prediction_band(doc: Mapping[str, Any], branch: Mapping[str, Any]
                     ) -> tuple[np.ndarray, np.ndarray] | None:
    """(PWM grid, half-width N) of the 95 % prediction band of a new plateau on the branch
    (the document's ``prediction_band``), or None when the document has none."""
    bands = doc.get("prediction_band") or {}
    key = "reverse" if branch is not doc else ("forward" if doc.get("reverse") else "both")
    band = bands.get(key)
    if not band or not band.get("pwm"):
        return None
    return np.asarray(band["pwm"], dtype=float), np.asarray(band["half95"], dtype=float)


def held_out_points(doc: Mapping[str, Any]) -> tuple[np.ndarray, ...]:
    """The held-out plateaus (offset-corrected like the drawn points): command, measured N,
    predicted N, 95 % prediction half-width N."""
    held = (doc.get("holdout") or {}).get("points") or []
    off = float(doc.get("offset") or 0.0)
    x = np.array([h["pwm"] for h in held], dtype=float)
    y = np.array([h["measured"] - off for h in held], dtype=float)
    p = np.array([h["predicted"] - off for h in held], dtype=float)
    half = np.array([(h["pi95"][1] - h["pi95"][0]) / 2.0 for h in held], dtype=float)
    return x, y, p, half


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
            pb = _prediction_band(doc, branch)
            if pb is not None:
                fp = curve_from_document(doc, pb[0], branch if doc.get("reverse") else None)
                rows += [(label, "prediction band", float(a), float(b), float(h))
                         for a, b, h in zip(pb[0], fp, pb[1], strict=True)]
        hx, hy, hp, hh = held_out_points(doc)
        rows += [(label, "held out: measured", float(a), float(b), None)
                 for a, b in zip(hx, hy, strict=True)]
        rows += [(label, "held out: predicted", float(a), float(b), float(h))
                 for a, b, h in zip(hx, hp, hh, strict=True)]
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
            pb = _prediction_band(doc, branch) if band else None
            if pb is not None:
                fp = curve_from_document(doc, pb[0], branch if doc.get("reverse") else None)
                ax.plot(pb[0], fp - pb[1], color=color, lw=0.7, ls=":")
                ax.plot(pb[0], fp + pb[1], color=color, lw=0.7, ls=":",
                        label=f"{label}: 95 % prediction band" if not is_reverse else None)
        hx, hy, hp, hh = held_out_points(doc)
        if hx.size:
            ax.errorbar(hx, hp, yerr=hh, fmt="none", color=color, capsize=3, lw=0.8)
            ax.plot(hx, hy, "D", ms=5, mfc="white", mec=color,
                    label=f"{label}: held out (bar: its 95 % prediction interval)")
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
    if fmt not in ("svg", "pdf", "png"):
        raise ValueError(f"figure format must be svg, pdf or png, got {fmt!r}")

    buf = io.BytesIO()
    meta: dict[str, Any] = {"svg": {"Date": None}, "pdf": {"CreationDate": None},
                            "png": {}}[fmt]
    with matplotlib.rc_context({"svg.hashsalt": "reconflab"}):  # stable element ids
        fig.savefig(buf, format=fmt, dpi=150, metadata=meta)
    return buf.getvalue()
