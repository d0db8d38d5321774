"""The checks of a thrust fit on its page: every plateau by level and approach (with its
flags), the outlier test per plateau, and the sentences of the warnings, the excluded
plateaus and a systematic up/down difference (from the document's ``plateaus``,
``outliers``, ``updown`` and ``warnings``; older documents without them still show all
plateaus)."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from pipeline.core.errors import ReportError
from pipeline.report.table import Column, Table
from pipeline.report.thrust_tables import command_symbol

LEVEL_TOL = 2.0  #: plateaus within this of a level's first command share the level (the stage's)


def _number(v: Any) -> float | None:
    return float(v) if isinstance(v, (int, float)) and not isinstance(v, bool) else None


def _plateaus(fit: Mapping[str, Any], source: str) -> list[Mapping[str, Any]]:
    plateaus = fit.get("plateaus") or []
    if not isinstance(plateaus, list):
        raise ReportError(source, "'plateaus' must be a list of objects")
    out = []
    for i, p in enumerate(plateaus):
        if not isinstance(p, Mapping) or _number(p.get("pwm")) is None \
                or _number(p.get("mean")) is None:
            raise ReportError(source, f"plateaus[{i}] needs numbers 'pwm' and 'mean'")
        out.append(p)
    return out


def _tests(fit: Mapping[str, Any]) -> dict[int, Mapping[str, Any]]:
    """Plateau index -> its outlier-test row of largest |z| (a plateau may be on 2 curves)."""
    out: dict[int, Mapping[str, Any]] = {}
    block = fit.get("outliers")
    rows = block.get("plateaus") if isinstance(block, Mapping) else None
    for r in rows if isinstance(rows, list) else []:
        if isinstance(r, Mapping) and isinstance(r.get("index"), int) \
                and _number(r.get("z")) is not None:
            old = out.get(r["index"])
            if old is None or abs(r["z"]) > abs(old["z"]):
                out[r["index"]] = r
    return out


def _excluded(fit: Mapping[str, Any]) -> set[int]:
    block = fit.get("outliers")
    rows = block.get("excluded") if isinstance(block, Mapping) else None
    return {r["index"] for r in rows if isinstance(r, Mapping)
            and isinstance(r.get("index"), int)} if isinstance(rows, list) else set()


def _mean(ps: list[Mapping[str, Any]]) -> float | None:
    """Inverse-variance mean of the plateaus' means (plain mean without se)."""
    if not ps:
        return None
    means = np.array([float(p["mean"]) for p in ps])
    se = [_number(p.get("se")) for p in ps]
    if all(s is not None and s > 0 for s in se):
        w = 1.0 / np.square(np.array(se, dtype=float))
        return float(np.sum(w * means) / np.sum(w))
    return float(means.mean())


def _flag(p: Mapping[str, Any], tests: Mapping[int, Mapping[str, Any]],
          excluded: set[int]) -> str:
    idx = p.get("index")
    test = tests.get(idx) if isinstance(idx, int) else None
    parts = []
    if test is not None and test.get("outlier"):
        how = "excluded" if idx in excluded else "kept"
        parts.append(f"{idx}: outlier, |z| = {abs(float(test['z'])):.2f} > "
                     f"{float(test.get('threshold') or 0.0):.2f}, {how}")
    elif not p.get("used", True) and idx not in excluded:
        parts.append(f"{idx}: not fitted")
    return "; ".join(parts)


def levels_table(fit: Mapping[str, Any], source: str) -> Table | None:
    """Every plateau, by level and approach: the start (first plateau), up and down means,
    down minus up where both exist, and the flags (outlier kept or excluded, not fitted);
    None when the fit has no plateaus (a table of points) or visits no level twice."""
    plateaus = _plateaus(fit, source)
    if not any(isinstance(p.get("direction"), str) for p in plateaus):
        return None  # a table of points: no approach to show
    tests, excluded = _tests(fit), _excluded(fit)
    groups: list[list[Mapping[str, Any]]] = []
    for p in sorted(plateaus, key=lambda p: float(p["pwm"])):
        if groups and float(p["pwm"]) - float(groups[-1][0]["pwm"]) <= LEVEL_TOL:
            groups[-1].append(p)
        else:
            groups.append([p])
    if all(len(g) == 1 for g in groups):
        return None  # no level visited twice: the plateau table shows them all
    rows = []
    for g in groups:
        way = {d: [p for p in g if p.get("direction") == d] for d in ("start", "up", "down")}
        up, down = _mean(way["up"]), _mean(way["down"])
        order = sorted(g, key=lambda p: i if isinstance(i := p.get("index"), int) else 0)
        which = ", ".join(f"{p.get('index')} {p.get('direction')}" for p in order)
        flags = "; ".join(f for f in (_flag(p, tests, excluded)
                                      for p in order) if f)
        rows.append((float(np.mean([float(p["pwm"]) for p in g])), _mean(way["start"]), up,
                     down, None if up is None or down is None else down - up, which, flags))
    sym = command_symbol(fit)
    cols = (Column("pwm", "PWM", sym, fmt="fixed", digits=1),
            Column("start", "Start", "N"), Column("up", "Up", "N"), Column("down", "Down", "N"),
            Column("difference", "Down − up", "N", digits=3),
            Column("plateaus", "Plateaus (index, approach)", fmt="text"),
            Column("flags", "Flags", fmt="text"))
    return Table("hysteresis", "Every plateau by level and approach (hysteresis)", cols,
                 tuple(rows),
                 ("Start: the first plateau of the log, approached from neither side; Up / "
                  "Down: reached from a lower / higher command (means combined by inverse "
                  "variance). Flags: the outlier test of the fit (see the outlier table) and "
                  "plateaus outside the fitted range.",))


def outlier_table(fit: Mapping[str, Any]) -> Table | None:
    """The outlier test per plateau (residual, total sd, z, threshold), or None."""
    block = fit.get("outliers")
    if not isinstance(block, Mapping) or not isinstance(block.get("plateaus"), list):
        return None
    excluded = _excluded(fit)
    direction = {p.get("index"): p.get("direction") for p in fit.get("plateaus") or []
                 if isinstance(p, Mapping)}
    rows = []
    for r in block["plateaus"]:
        if not isinstance(r, Mapping):
            continue
        idx = r.get("index")
        state = ("excluded" if idx in excluded else "kept") if r.get("outlier") else ""
        rows.append((idx, _number(r.get("pwm")), direction.get(idx), r.get("curve"),
                     _number(r.get("residual")), _number(r.get("se")), _number(r.get("sd")),
                     _number(r.get("z")), _number(r.get("threshold")), state))
    cols = (Column("index", "Plateau", fmt="int"),
            Column("pwm", "PWM", command_symbol(fit), fmt="fixed", digits=1),
            Column("direction", "Approach", fmt="text"), Column("curve", "Curve", fmt="text"),
            Column("residual", "Residual", "N", digits=3), Column("se", "SE", "N", digits=3),
            Column("sd", "Total sd", "N", digits=3), Column("z", "z", fmt="fixed", digits=2),
            Column("threshold", "Threshold", fmt="fixed", digits=2),
            Column("outlier", "Outlier", fmt="text"))
    method = block.get("method")
    return Table("outliers", "Outlier test of the plateaus", cols, tuple(rows),
                 (str(method),) if isinstance(method, str) else ())


def check_items(fit: Mapping[str, Any]) -> tuple[str, ...]:
    """The sentences of the checks: the warnings (outliers kept or excluded, too few
    plateaus or tare samples) and the systematic up/down difference when its interval
    excludes 0."""
    items = [str(w) for w in fit.get("warnings") or () if isinstance(w, str)]
    updown = fit.get("updown")
    if isinstance(updown, Mapping) and updown.get("excludes_zero") \
            and isinstance(updown.get("sentence"), str):
        items.append(updown["sentence"])
    return tuple(items)


def updown_text(fit: Mapping[str, Any]) -> str:
    """The up/down sentence of the document, whichever way its interval lies ('' if none)."""
    updown = fit.get("updown")
    if isinstance(updown, Mapping) and isinstance(updown.get("sentence"), str):
        return str(updown["sentence"])  # a str (checked): str() only tells the checker
    return ""
