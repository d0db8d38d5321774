"""A thrust run's page: the checks before use, the thrust characteristic (Fig. 7) with its
fit, variance and hold-out tables and plateaus, and the models, hysteresis and outliers."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from pipeline.report import figures, tables, thrust_checks, thrust_tables
from pipeline.report.inputs import RunData
from pipeline.report.views import Section, figure_view


def thrust_curve_figure(fits: Mapping[str, Mapping[str, Any]],
                        width: float = figures.COLUMN_WIDTH_IN, source: str = "thrust_fit.json"
                        ) -> Any:
    """Fig. 7 for the given fits (label -> thrust_fit.json)."""
    return figures.thrust_figure(fits, width, source)


def thrust_sections(data: RunData) -> list[Section]:
    """The sections of a thrust run's page, from its thrust fit."""
    assert data.fit is not None
    src = str(data.files.get("fit", "thrust_fit.json"))
    label = str(data.fit.get("vehicle") or data.run.name)
    fig = thrust_curve_figure({label: data.fit}, figures.COLUMN_WIDTH_IN, src)
    view = figure_view(fig, "fig-thrust", f"Thrust against PWM for {label}",
                       "Plateau means with 95 % error bars, the fitted curve of eq. 34 "
                       "with its 95 % band, the 95 % prediction band of a new plateau "
                       "(dotted; with the rig's plateau-to-plateau variance), a held-out "
                       "level (open diamond) and the residuals (cf. Fig. 7).", "narrow",
                       data=thrust_tables.figure_table({label: data.fit}),
                       data_name=f"{data.run.slug}-thrust.csv")
    fit_tables = [tables.thrust_fit_table({data.run.name: data.fit}, {data.run.name: src}),
                  *(t for t in (thrust_tables.variance_table(data.fit),
                                thrust_tables.holdout_table(data.fit)) if t is not None),
                  tables.plateau_table(data.fit, src)]
    extra = [t for t in (tables.alternatives_table(data.fit),
                         thrust_checks.levels_table(data.fit, src),
                         thrust_checks.outlier_table(data.fit)) if t is not None]
    notes = tuple(str(n) for n in data.fit.get("notes") or [] if isinstance(n, str))
    model = data.fit.get("model")
    checks = thrust_checks.check_items(data.fit)
    return [*([Section("checks", "Check before use", items=checks, css="warnings")]
              if checks else []),
            Section("thrust", "Thrust characteristic", tuple(fit_tables), (view,),
                    text=f"Model: {model}" if isinstance(model, str) else "",
                    items=notes),
            Section("models", "Models, hysteresis and outliers", tuple(extra),
                    text=thrust_checks.updown_text(data.fit)
                    or ("" if extra else "The fit compared no other models."))]
