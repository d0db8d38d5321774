"""The identification page and its paper table: the identified parameters beside the vehicle
files' and the paper's values, the correlation matrix as a heat map, the MSE before and
after per run (training and validation apart) and the validation runs' overlays of the
measurement, the nominal and the identified simulation (fitted channels, model frame).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

import model
from pipeline.report import decimate
from pipeline.report.table import Column, Table
from pipeline.report.truth import TruthComparison

#: Values the paper states for a parameter (Tables I and III), by vehicle path; the demo's
#: vehicle files take them from there (model/scenarios/vehicles, synth/lab.toml).
PAPER_VALUES = {
    "linear_damping.K_p": 0.048, "quadratic_damping.K_pp": 0.0082,
    "inertia.xx": 0.13,
}


def identification_path(processed_campaign: Path) -> Path:
    """processed/<campaign>/identify/identification.json."""
    return processed_campaign / "identify" / "identification.json"


def parameter_table(doc: Mapping[str, Any],
                    truth: Mapping[str, TruthComparison] | None = None) -> Table:
    """Vehicle-file value, identified value, 95 % interval, paper value, status; with
    ``truth`` (a generated campaign's, :mod:`pipeline.report.truth`) also the truth, the
    estimate's error in its sd and whether the interval holds it (a dash where a parameter
    has none)."""
    rows = []
    missed = missed_runs(doc)
    for p in doc["parameters"]:
        path = p["name"].split(".", 1)[1] if not p["name"].startswith("runs.") else ""
        paper = PAPER_VALUES.get(path) if p["scope"] == "vehicle" else None
        ci = tuple(p["ci95"]) if p.get("ci95") else None
        status = p["status"] + (f" ({p['note']})" if p.get("note") else "")
        if p.get("ci95") and _from_missed(p, missed):  # the footnote's mark (names stay keys)
            status += f" {MISSED_MARK}"
        row: tuple[Any, ...] = (p["name"], p["unit"], p["nominal"], p["estimate"], ci,
                                p.get("sd"))
        if truth is not None:
            t = truth.get(p["name"])
            row += (None, None, None) if t is None else (t.truth, t.z, t.holds)
        rows.append((*row, paper, status))
    truth_columns = () if truth is None else (
        Column("truth", "Truth"), Column("z", "z", digits=3),
        Column("holds", "Truth in 95 %", fmt="bool"))
    truth_notes = () if truth is None else (
        "Truth: the generated campaign's (the file the manifest's truth key names), shown "
        "here only, never used by the fit; z = (identified - truth) / sd; a dash: no truth "
        "for the parameter (alignment and initial-attitude corrections, thrust scales, "
        "vehicle-wide misalignments) or, for z, a held parameter.",)
    return Table("identified-parameters", "Identified parameters",
                 (Column("name", "Parameter", fmt="text"), Column("unit", "Unit", fmt="text"),
                  Column("nominal", "Vehicle file"), Column("estimate", "Identified"),
                  Column("ci95", "95 % interval", fmt="interval"),
                  Column("sd", "Std. dev."), *truth_columns, Column("paper", "Paper"),
                  Column("status", "Status", fmt="text")),
                 tuple(rows), notes=(
                     "95 % interval: estimate +- t sd (t on the parameter's effective degrees "
                     "of freedom; sd: the sandwich with the held parameters' spreads), a "
                     "random-effects or profile-likelihood interval where stated (Intervals, "
                     "below); a held parameter stays at its prior (else vehicle-file) value.",
                     *truth_notes, *conflict_notes(doc),
                     *missed_notes(missed)))



#: The mark of an estimate fitted on a training run the model does not explain.
MISSED_MARK = "†"


def missed_runs(doc: Mapping[str, Any]) -> dict[str, float]:
    """Training run -> whitened residual level (noise levels) of the runs the adequacy
    verdict says the model misses (none for a document without the verdict)."""
    a = doc.get("adequacy") or {}
    return {r["run"]: r["ratio"] for r in a.get("runs", ()) if not r["adequate"]}


def _from_missed(p: Mapping[str, Any], missed: Mapping[str, float]) -> bool:
    """A run parameter of a missed run, or a vehicle parameter (fitted on every training
    run at once) when any run is missed."""
    if p["scope"] == "run":
        return p["name"].split(".")[1] in missed
    return bool(missed)


def missed_notes(missed: Mapping[str, float]) -> tuple[str, ...]:
    """The footnote of :data:`MISSED_MARK` (none when every run is explained)."""
    if not missed:
        return ()
    runs = "; ".join(f"{r}: residuals {v:.3g} times the noise" for r, v in missed.items())
    return (f"{MISSED_MARK} fitted on a training run the model does not explain to its noise "
            f"level ({runs}): the interval assumes a model it does not have; the "
            "identification page states the widening the residual level implies.",)


def adequacy_table(doc: Mapping[str, Any]) -> Table | None:
    """Per training run, the adequacy verdict (None for a document without it)."""
    a = doc.get("adequacy")
    if not a:
        return None
    rows = tuple((r["run"], r["kind"], "explained" if r["adequate"] else "misses",
                  r["ratio"], r["widening"], sum(c["level_rejected"] or c["whiteness_rejected"]
                                                 for c in r["channels"]),
                  len(r["channels"]), r["sentence"]) for r in a["runs"])
    return Table("identified-adequacy", "Adequacy of the fitted model per training run",
                 (Column("run", "Run", fmt="text"), Column("kind", "Kind", fmt="text"),
                  Column("verdict", "Verdict", fmt="text"),
                  Column("ratio", "Residual / noise", digits=3),
                  Column("widening", "Interval factor", digits=3),
                  Column("rejected", "Channels rejected", fmt="int"),
                  Column("channels", "Channels", fmt="int"),
                  Column("sentence", "Verdict sentence", fmt="text")),
                 rows, notes=(
                     f"{a['method']}; {a['tests']} tests in the family.",
                     "Residual / noise: the rms over the run's channels of the residual over "
                     "each channel's held-segment sd (1: at the noise level). Interval "
                     "factor: the widening that level implies for the intervals of what the "
                     "run tells (1: explained)."))


def residual_table(doc: Mapping[str, Any]) -> Table | None:
    """Per training run and fitted channel: the noise model, the residual against it and
    the autocorrelation the intervals use (None without the adequacy verdict)."""
    a = doc.get("adequacy")
    if not a:
        return None
    sandwich = {r["name"]: r for r in doc.get("residuals", ())}
    level = {(c["run"], c["channel"]): c["noise_level"] for c in doc.get("channels", ())}
    rows = []
    for r in a["runs"]:
        for c in r["channels"]:
            n, s = c["noise"], sandwich.get(f"{r['run']}:{c['channel']}", {})
            source = "held segment" if n["source"] == "held" else "residual differences"
            every = f", every {n['stride']}th sample" if n.get("stride", 1) > 1 else ""
            rows.append((r["run"], c["channel"], c["unit"], level.get((r["run"], c["channel"])),
                         f"AR({n['order']}), {source}{every}, {n['samples']} samples",
                         n["innovation_sd"], s.get("rms_over_noise"), c["ratio"],
                         c["level_p"], c["ljung_box"], c["lags"], c["whiteness_p"],
                         not (c["level_rejected"] or c["whiteness_rejected"]),
                         s.get("autocorrelation_time_samples"), s.get("effective_samples")))
    return Table("identified-residuals", "Residual diagnostics per training run and channel",
                 (Column("run", "Run", fmt="text"), Column("channel", "Channel", fmt="text"),
                  Column("unit", "Unit", fmt="text"),
                  Column("noise_level", "Noise level"),
                  Column("noise_model", "Noise model", fmt="text"),
                  Column("innovation_sd", "Innovation sd"),
                  Column("rms_over_noise", "Residual rms / noise level", digits=3),
                  Column("ratio", "Residual rms / held sd", digits=3),
                  Column("level_p", "Level p", fmt="sci", digits=2),
                  Column("ljung_box", "Ljung-Box Q", digits=3),
                  Column("lags", "Lags", fmt="int"),
                  Column("whiteness_p", "Whiteness p", fmt="sci", digits=2),
                  Column("passes", "Passes (Holm)", fmt="bool"),
                  Column("tau", "Autocorrelation time (samples)", digits=3),
                  Column("n_eff", "Effective samples", digits=3)),
                 tuple(rows), notes=(
                     "Noise level: the channel's sd over the held segment (the weights of the "
                     "fit); noise model: the AR model of the same segment (docs/identify.md, "
                     "Adequacy), of every stride-th sample where a small AR model describes "
                     "it; residual rms / noise level: the fit's weighted residual (all "
                     "channels' samples); residual rms / held sd: the level tested; level p: "
                     "its test against 1; whiteness p: two-sample Ljung-Box of the residual "
                     "and the held segment whitened by the noise model; both p-values against "
                     "their distributions simulated from the noise model; passes: neither "
                     "test rejected after Holm over every channel of every training run; "
                     "autocorrelation time and effective samples: what the sandwich "
                     "covariance uses (Geyer).",))


def adequacy_facts(doc: Mapping[str, Any]) -> list[tuple[str, str]]:
    """(label, text) of the fit's verdict (none for a document without it)."""
    a = doc.get("adequacy")
    return [("Adequacy", a["sentence"])] if a else []


def cost_facts(doc: Mapping[str, Any]) -> list[tuple[str, str]]:
    """(label, text) of the fit's cost, start -> final: the whitened residuals' rms with
    their number n (each residual (measured - simulated) / its channel's noise level, so 1
    is at the noise), the prior rows' rms, and the raw cost (docs/formats.md)."""
    raw = f"{doc.get('start_cost', 0):.6g} → {doc.get('cost', 0):.6g}"
    w = doc.get("whitened_residuals")
    if not w:  # a document written before the cost was split into its terms
        return [("Cost", raw)]
    s, f = w["start"], w["final"]
    out = [("Whitened residual rms",
            f"{s['residual_rms']:.3g} → {f['residual_rms']:.3g} (n = {f['residuals']:,} "
            "residuals: the training runs' compared samples times fitted channels, each "
            "(measured - simulated) / the channel's noise level; 1: at the noise level)")]
    if s["priors"] or f["priors"]:
        out.append(("Prior rows rms",
                    f"{s['prior_rms']:.3g} → {f['prior_rms']:.3g} prior sd (n = {f['priors']}: "
                    "(value - prior mean) / prior sd)"))
    out.append(("Cost", f"{raw} (half the sum of squares of the whitened residuals and "
                        "prior rows)"))
    return out


def conflict_notes(doc: Mapping[str, Any]) -> tuple[str, ...]:
    """One line naming the estimates far from their priors, by run (docs/identify.md,
    "Notes on an estimate"); none when there are none."""
    from pipeline.identify.document import PRIOR_CONFLICT_SD, far_from_prior

    runs: dict[str, int] = {}
    for p in doc["parameters"]:
        if far_from_prior(p):
            key = p["name"].split(".")[1] if p["name"].startswith("runs.") else "vehicles"
            runs[key] = runs.get(key, 0) + 1
    if not runs:
        return ()
    where = ", ".join(f"{k} ({n})" for k, n in runs.items())
    return (f"{sum(runs.values())} estimates are more than {PRIOR_CONFLICT_SD:g} prior sd "
            f"from their priors: "
            f"{where}. A correct model puts one there with probability 6e-5: these runs "
            "show an effect the model lacks, which those estimates absorb.",)


def mse_table(doc: Mapping[str, Any]) -> Table:
    """Primary MSE before and after identification, training runs then validation runs."""
    rows = []
    for role in ("training", "validation"):
        for run, b in doc["mse_before"].items():
            if b["role"] != role:
                continue
            a = doc["mse_after"][run]
            rows.append((run, role, b["unit"], b["primary"], a["primary"],
                         b["primary"] / a["primary"] if a["primary"] > 0 else None))
    return Table("identified-mse", "Primary MSE with the nominal and the identified parameters",
                 (Column("run", "Run", fmt="text"), Column("role", "Role", fmt="text"),
                  Column("unit", "Unit", fmt="text"), Column("before", "Nominal"),
                  Column("after", "Identified"), Column("ratio", "Ratio", digits=3)),
                 tuple(rows), notes=(
                     "primary: a free decay's decay channels (rad^2), a thrust step's "
                     "positions (m^2); after: the run simulated and compared again with the "
                     "identified parameters (event, tilt and alignment redone); for a "
                     "validation run that is with the alignment fitted on the predicted "
                     "motion: its validation MSE is in the 'Validation runs' table.",))


#: The correlation figure's widest (in): the page's figure width (figure img max-width, 60rem).
CORRELATION_MAX_WIDTH_IN = 10.0
#: Up to this many parameters every cell carries its r; above, only |r| >= 0.5 off the diagonal.
ANNOTATE_ALL_UP_TO = 12


def correlation_figure(doc: Mapping[str, Any]) -> Any:
    """The fitted parameters' correlation matrix as a heat map: square cells sized to fit the
    page (0.2-0.42 in), the numbered names beside the rows, a colour bar as tall as the
    matrix; r written in the cells (every cell up to :data:`ANNOTATE_ALL_UP_TO` parameters,
    else where |r| >= 0.5)."""
    from matplotlib.figure import Figure
    from matplotlib.font_manager import FontProperties
    from matplotlib.textpath import TextToPath

    names = list(doc["names"])
    k = len(names)
    n = max(k, 1)
    r = np.array(doc["correlation"], dtype=float).reshape(k, k)
    labels = [f"{i + 1} {s}" for i, s in enumerate(names)]
    label_pt = 7.0
    font = FontProperties(size=label_pt)
    label_in = max((TextToPath().get_text_width_height_descent(s, font, ismath=False)[0]
                    for s in labels), default=0.0) / 72.0
    left, right, top, bottom = label_in + 0.25, 1.05, 0.45, 0.4
    cell = float(np.clip((CORRELATION_MAX_WIDTH_IN - left - right) / n, 0.2, 0.42))
    side = cell * n
    width, height = left + side + right, top + side + bottom
    fig = Figure(figsize=(width, height))
    ax = fig.add_axes((left / width, bottom / height, side / width, side / height))
    cax = fig.add_axes(((left + side + 0.15) / width, bottom / height, 0.15 / width,
                        side / height))
    im = ax.imshow(r, vmin=-1.0, vmax=1.0, cmap="RdBu_r", aspect="equal")
    tick_pt = min(7.0, cell * 72 * 0.45)
    ax.set_xticks(range(k), [str(i + 1) for i in range(k)], fontsize=tick_pt)
    ax.set_yticks(range(k), labels, fontsize=label_pt)
    text_pt = min(6.5, cell * 72 * 0.3)
    every = k <= ANNOTATE_ALL_UP_TO
    for i in range(k):
        for j in range(k):
            if not every and (i == j or abs(r[i, j]) < 0.5):
                continue
            value = f"{r[i, j]:.2f}" if every else f"{r[i, j]:.2f}".replace("0.", ".")
            ax.text(j, i, value, ha="center", va="center", fontsize=text_pt,
                    color="white" if abs(r[i, j]) > 0.6 else "black")
    fig.colorbar(im, cax=cax, label="correlation")
    ax.set_title("Correlation of the fitted parameters", fontsize=9)
    return fig


def overlay_figure(run: str, channels: Sequence[str], units: Sequence[str], tau: np.ndarray,
                   measured: np.ndarray, nominal: np.ndarray, identified: np.ndarray,
                   width_in: float = 6.5, dpi: float = decimate.SCREEN_DPI) -> Any:
    """Measured, nominal and identified fitted channels of one run against sim time, each
    drawn as its envelope at ``dpi`` columns per inch (:mod:`pipeline.report.decimate`)."""
    from matplotlib.figure import Figure

    k = len(channels)
    fig = Figure(figsize=(width_in, 1.8 * k + 0.6))
    axes = fig.subplots(k, 1, sharex=True, squeeze=False)[:, 0]
    tau = np.asarray(tau, float)
    for j, ax in enumerate(axes):
        scale, unit = (np.degrees(1.0), "deg") if units[j] == "rad" else (1.0, "m")
        cols = decimate.columns(ax, dpi)
        for values, style in ((measured, {"color": "0.2", "lw": 1.2, "label": "measured"}),
                              (nominal, {"color": "tab:red", "lw": 1.0, "ls": "--",
                                         "label": "nominal"}),
                              (identified, {"color": "tab:blue", "lw": 1.0,
                                            "label": "identified"})):
            v = np.asarray(values, float)[:, j] * scale
            i = decimate.envelope(v, cols, tau)
            ax.plot(tau[i], v[i], **style)
        ax.set_ylabel(f"{channels[j]} ({unit})", fontsize=8)
    axes[0].legend(fontsize=7, loc="upper right")
    axes[0].set_title(f"{run}: measured, nominal and identified simulation")
    axes[-1].set_xlabel("time after the event (s)")
    fig.tight_layout()
    return fig


def read(path: Path) -> dict[str, Any]:
    """The identification document (its keys checked)."""
    from pipeline.identify.document import read_identification

    return read_identification(path)


def validation_series(campaign: Any, run_name: str, processed: str, identify_dir: Path
                      ) -> tuple[Any, Any, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(channels, units, tau, measured, nominal, identified) of one run: the measured
    fitted channels in the model frame (the nominal comparison's alignment) beside the
    nominal and the identified simulations at the same samples."""
    from pipeline.compare.result import read_comparison
    from pipeline.core.io import read_table
    from pipeline.core.layout import run_paths
    from pipeline.identify.problem import channel_values, prepare

    run = campaign.runs[run_name]
    o = run_paths(campaign, run, processed)
    sim = read_table(o.need("sim"))
    comparison = read_comparison(o.need("comparison"))
    measured = read_table(o.need("mocap_filtered"))
    scenario = model.load_scenario(run.scenario)
    pr = prepare(run_name, run.kind, scenario, sim, measured, comparison)
    ident_sim = read_table(identify_dir / run.slug / "sim.parquet")
    t = ident_sim["t"].to_numpy(dtype=float)
    tau = np.clip(pr.tau, t[0], t[-1])
    nominal = channel_values(sim, pr.channels, pr.tau)
    ident = channel_values(ident_sim, pr.channels, tau)
    # the identified angles on the nominal's branch (whole turns)
    for j, u in enumerate(pr.units):
        if u == "rad":
            ident[:, j] += 2 * np.pi * np.round((nominal[0, j] - ident[0, j]) / (2 * np.pi))
    return pr.channels, pr.units, pr.tau, pr.target, nominal, ident
