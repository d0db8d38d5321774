"""The identification page's interval tables (docs/identify.md, "Intervals"): how each fitted
parameter's interval was made, the runs' own estimates of each shared parameter with the
heterogeneity test, and the held parameters' spreads with their effect on the fitted ones.
Each is None for a document written without them."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from pipeline.report.table import Column, Table

METHOD_TEXT = {"sandwich-t": "sandwich, t", "random-effects-hk": "random effects (HK)",
               "profile": "profile likelihood"}


def method_table(doc: Mapping[str, Any]) -> Table | None:
    """Per fitted parameter: the interval's method, degrees of freedom, quantile, the sd
    given the held values and the held spreads' share of it."""
    rows = [(p["name"], METHOD_TEXT.get(p["interval_method"], p["interval_method"]),
             p["dof"], p["quantile"], p["sd_conditional"], p["sd_held"], p["sd"])
            for p in doc["parameters"] if p.get("interval_method")]
    if not rows:
        return None
    runs = "; ".join(f"{r['run']} L = {r['bandwidth_samples']:.0f} samples, nu = "
                     f"{r['dof']:.0f}" for r in doc.get("score_runs", ()))
    return Table("identified-intervals", "How each interval was made",
                 (Column("name", "Parameter", fmt="text"), Column("method", "Method", fmt="text"),
                  Column("dof", "dof", digits=3), Column("t", "t", digits=3),
                  Column("sd_conditional", "sd given held"), Column("sd_held", "sd from held"),
                  Column("sd", "sd")),
                 tuple(rows), notes=(
                     "sandwich, t: estimate +- t sd, sd from the sandwich whose middle is each "
                     "run's score long-run covariance (Parzen kernel, bandwidth L twice the "
                     f"lag where Geyer's sequence of its residuals ends; {runs}), t on "
                     "Satterthwaite's degrees of freedom; random "
                     "effects (HK): the runs disagree on a shared parameter (table below), "
                     "Hartung-Knapp interval on k - 1 dof; profile likelihood: near a bound or "
                     "a cost not quadratic, the calibrated profile's interval. sd from held: "
                     "what the held parameters' spreads add (unconditional sd = "
                     "sqrt(given^2 + held^2), before a random-effects widening).",))


def cluster_table(doc: Mapping[str, Any]) -> Table | None:
    """Per shared parameter and run: the run's own estimate beside the pooled one, with
    Cochran's Q, I^2 and its p-value."""
    het = doc.get("heterogeneity") or []
    if not het:
        return None
    pooled = {p["name"]: p for p in doc["parameters"]}
    rows = []
    for h in het:
        p = pooled[h["name"]]
        rows.append((h["name"], "pooled", p["estimate"], p.get("sd"), h["q"], h["i2"], h["p"],
                     "widened (random effects)" if h["heterogeneous"] else "consistent"))
        for r in h["runs"]:
            rows.append(("", r["run"], r["estimate"], r["sd"], None, None, None, ""))
    return Table("identified-runs", "Shared parameters run by run",
                 (Column("name", "Parameter", fmt="text"), Column("run", "Run", fmt="text"),
                  Column("estimate", "Estimate"), Column("sd", "sd"),
                  Column("q", "Cochran's Q", digits=3), Column("i2", "I²", digits=2),
                  Column("p", "p", digits=2), Column("verdict", "Verdict", fmt="text")),
                 tuple(rows), notes=(
                     "Per run: one Gauss-Newton step from the pooled estimate on that run's "
                     "residuals alone, sd its own sandwich. Q on k - 1 dof; I² = (Q - (k-1)) / "
                     "Q; p < 0.10: the runs disagree beyond their own intervals and the pooled "
                     "interval is the Hartung-Knapp random-effects one on k - 1 dof (never "
                     "narrower than the pooled sandwich's). Per-run parameters are not pooled.",))


def held_table(doc: Mapping[str, Any]) -> Table | None:
    """Per held parameter that moves a training run: its value, spread and the spread's
    source, and the fitted parameter it moves most."""
    held = doc.get("held_spreads") or []
    if not held:
        return None
    sd = {p["name"]: p.get("sd") for p in doc["parameters"]}
    rows = []
    for h in held:
        effect = {n: abs(g) * h["sd"] / sd[n] for n, g in h["sensitivity"].items()
                  if sd.get(n)}
        top = max(effect, key=effect.__getitem__) if effect else None
        rows.append((h["name"], h["value"], h["sd"], h["source"], top or "",
                     effect[top] if top else None))
    return Table("identified-held", "Held parameters' spreads",
                 (Column("name", "Held parameter", fmt="text"), Column("value", "Held at"),
                  Column("sd", "Spread (sd)"), Column("source", "Source", fmt="text"),
                  Column("most", "Moves most", fmt="text"),
                  Column("effect", "Shift per spread / sd", digits=3)),
                 tuple(rows), notes=(
                     "Spread: the prior sd, else the sweep's distribution ([uncertainty."
                     "parameters]: uncertainty), else 10 % of the held value (default; 1 % of "
                     "the bounds' width at 0). Propagated into the fitted intervals as "
                     "G diag(sd²) Gᵀ, G = dx/dθ_held = -A⁻¹ Jᵀ J_held; the last column: how "
                     "far one spread moves that fitted parameter, in its reported sd.",))


def interval_tables(doc: Mapping[str, Any]) -> list[Table]:
    """The page's interval tables that the document has data for."""
    return [t for t in (method_table(doc), cluster_table(doc), held_table(doc)) if t]
