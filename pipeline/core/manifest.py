"""Campaign manifests: raw/<campaign>/campaign.toml parsed into frozen dataclasses.

The format is documented in docs/formats.md. Unknown keys, wrong types and missing files
are :class:`~pipeline.core.errors.ManifestError` naming the key path or the file.
"""

from __future__ import annotations

import math
import re
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Any

from pipeline.core.command import CommandUnit
from pipeline.core.errors import ManifestError, Origin, PipelineError
from pipeline.core.keys import manifest_schema, unknown_keys
from pipeline.core.settings_csv import CsvPoseSpec
from pipeline.core.settings_identify import IdentifySettings, check_identify_runs, parse_identify
from pipeline.core.settings_uncertainty import UncertaintyConfig, parse_uncertainty
from pipeline.core.stages import MEASUREMENT, MOTION_KINDS, RUN_KINDS, THRUST

ORIGIN_STAGES = ("run", "filter", "loadcell", "fit", "pwm_schedule")
# (table, old key) -> new key, for the keys renamed before 1.0 (units in every name)
RENAMED_KEYS = {
    ("loadcell", "neutral_pwm"): "neutral_pwm_us",
    ("pwm_schedule", "start_pwm"): "start_pwm_us",
    ("pwm_schedule", "stop_pwm"): "stop_pwm_us",
    ("pwm_schedule", "step_us"): "step_pwm_us",
    ("pwm_schedule", "levels_us"): "levels_pwm_us",
    ("fit", "deadband"): "deadband_us",
    ("fit", "pwm_range"): "pwm_range_us",
    ("run", "release_time"): "release_time_s",
    ("run", "onset_time"): "onset_time_s",
    ("filter", "mean_window"): "mean_window_s",  # samples -> seconds (2.5 s = 500 at 200 Hz)
}
MANIFEST_NAME = "campaign.toml"


@dataclass(frozen=True)
class FilterSettings:
    """Filter settings (paper section VI-C: 6th-order Butterworth, mean filter of 500
    samples at 200 Hz = 2.5 s).

    Attributes:
        order: Butterworth order (applied zero-phase as second-order sections).
        mocap_cutoff_hz: low-pass cutoff for motion-capture streams, Hz.
        loadcell_cutoff_hz: low-pass cutoff for load-cell streams, Hz.
        mean_window_s: moving-mean window of load-cell streams, s (samples: the window
            times the stream's rate, rounded).
        mocap_mean_window: moving-mean window for motion capture, samples (1 = off).
        max_gap_s: gaps shorter than this are interpolated; longer ones split the record, s.
        resample_hz: uniform output rate, Hz; None keeps the stream's nominal rate.
    """

    order: int = 6
    mocap_cutoff_hz: float = 5.0
    loadcell_cutoff_hz: float = 2.0
    mean_window_s: float = 2.5
    mocap_mean_window: int = 1
    max_gap_s: float = 0.2
    resample_hz: float | None = None

    def __post_init__(self) -> None:
        check_filter_values(vars(self), ManifestError)


def filter_value_problems(values: Mapping[str, Any]) -> dict[str, str]:
    """Setting name -> what is wrong with its value, for the filter settings of the
    manifest (:class:`FilterSettings`) and of the stage
    (:class:`pipeline.filter.filtering.FilterParams`): one set of rules, by name
    (``order``, ``*cutoff_hz``, ``*mean_window``, ``mean_window_s``, ``max_gap_s``,
    ``resample_hz``); other
    names are not checked here."""
    out = {}
    for name, v in values.items():
        if name == "order" and not 1 <= v <= 12:
            out[name] = f"must be between 1 and 12, got {v}"
        elif name.endswith("cutoff_hz") and not v > 0:
            out[name] = f"must be positive, got {v:g} Hz"
        elif name.endswith("mean_window") and not v >= 1:
            out[name] = f"must be at least 1 sample, got {v}"
        elif name.endswith("mean_window_s") and v is not None and not v > 0:
            out[name] = f"must be positive (the moving-mean window), got {v:g} s"
        elif name == "max_gap_s" and not v > 0:
            out[name] = f"must be positive (the longest gap interpolated), got {v:g} s"
        elif name == "resample_hz" and v is not None and not v > 0:
            out[name] = f"must be positive, got {v:g} Hz"
    return out


def check_filter_values(values: Mapping[str, Any], error: type[PipelineError]) -> None:
    """Raise ``error(None, message, key=name)`` for the first bad value (see
    :func:`filter_value_problems`)."""
    for name, message in filter_value_problems(values).items():
        raise error(None, message, key=name)


CELL_UNITS = ("N", "mN", "counts", "kgf", "gf", "lbf", "ozf")  # load-cell channel units


@dataclass(frozen=True)
class LoadCellCalibration:
    """The load-cell rig: columns, calibration and ratings.

    Attributes:
        cells: column names of the k cell channels in the CSV log.
        units: ``"counts"`` (raw ADC counts, scaled by ``scale``) or ``"N"``.
        scale: N per count, one per cell (ignored for ``units = "N"``).
        offset: counts (or N) subtracted before scaling, one per cell.
        sample_rate_hz: nominal rate, Hz; used when the log has no time column.
        time_column: name of the time column (s), or None to use ``sample_rate_hz``.
        pwm_column: name of the PWM command column (us), or None (then a schedule is needed).
        rating_kg: each cell's rated capacity, kg.
        resolution_n: each cell's resolution after scaling, N.
        neutral_pwm_us: PWM of zero thrust, us (``command_unit = "us"``).
        tare_s: length of the no-thrust segment at the start used to tare, s.
        command_unit: unit of the command column (:mod:`pipeline.core.command`): ``us``,
            ``counts``, ``percent`` or ``rpm``.
        command_full_scale: the largest count, for ``command_unit = "counts"`` (65535: 16 bits).
        neutral_command: command of zero thrust in ``command_unit`` (None: ``neutral_pwm_us``
            for us, else the unit's neutral, 0).

    ``units`` may also be a force unit (``mN``, ``kgf``, ``gf``, ``lbf``, ``ozf``): the cells
    are forces in that unit, converted to N (kgf, gf with g = 9.80665 m/s^2).
    """

    cells: tuple[str, ...] = ("cell_1", "cell_2", "cell_3")
    units: str = "N"
    scale: tuple[float, ...] = ()
    offset: tuple[float, ...] = ()
    sample_rate_hz: float = 200.0
    time_column: str | None = "t"
    pwm_column: str | None = "pwm"
    rating_kg: float | None = None
    resolution_n: float | None = None
    neutral_pwm_us: float = 1500.0
    tare_s: float | None = None
    command_unit: str = "us"
    command_full_scale: float | None = None
    neutral_command: float | None = None

    def __post_init__(self) -> None:
        def bad(key: str, message: str) -> ManifestError:
            return ManifestError(None, message, key=key)

        if self.units not in CELL_UNITS:
            raise bad("units", f"must be one of {', '.join(CELL_UNITS)}, got {self.units!r}")
        CommandUnit(self.command_unit, self.command_full_scale)  # checks both keys
        k = len(self.cells)
        for name in ("scale", "offset"):
            values = getattr(self, name)
            if values and len(values) != k:
                raise bad(name, f"needs one value per cell ({k}), got {len(values)}")
        if self.units == "counts" and not self.scale:
            raise bad("scale", "raw counts need a scale (N per count) per cell")
        if not self.sample_rate_hz > 0:
            raise bad("sample_rate_hz", f"must be positive, got {self.sample_rate_hz:g} Hz")
        if self.tare_s is not None and not self.tare_s > 0:
            raise bad("tare_s", f"must be positive, got {self.tare_s:g} s")

    @property
    def command(self) -> CommandUnit:
        """The command unit (:class:`pipeline.core.command.CommandUnit`)."""
        return CommandUnit(self.command_unit, self.command_full_scale)

    @property
    def neutral(self) -> float:
        """The command of zero thrust, in ``command_unit``."""
        if self.neutral_command is not None:
            return self.neutral_command
        return self.neutral_pwm_us if self.command_unit == "us" else self.command.neutral


@dataclass(frozen=True)
class PwmSchedule:
    """A PWM staircase given in the manifest when the log has no PWM channel.

    Attributes:
        start_s: time of the first step, s from the log's start.
        levels_pwm_us: PWM level of each step, us, in order.
        dwell_s: how long each level is held, s.
    """

    start_s: float
    levels_pwm_us: tuple[float, ...]
    dwell_s: float

    def __post_init__(self) -> None:
        if not self.dwell_s > 0:
            raise ManifestError(None, f"must be positive, got {self.dwell_s:g} s", key="dwell_s")
        if not self.levels_pwm_us:
            raise ManifestError(None, "needs at least one level", key="levels_pwm_us")


REVERSE_MODES = ("auto", "joint", "separate")
OFFSET_MODES = ("auto", "fit", "none")
OUTLIER_ACTIONS = ("keep", "exclude")  # what a fit does with an outlying plateau
DEADBAND_FORMS = ("shifted", "zeroed")  # the same forms as model.params.DEADBAND_FORMS


def fit_value_problems(values: Mapping[str, Any]) -> dict[str, str]:
    """Setting name -> what is wrong with its value, for the thrust-fit settings of the
    manifest (:class:`ThrustFitSettings`) and of the stage
    (:class:`pipeline.thrust.fit.FitOptions`): one set of rules, by name; other names are
    not checked here."""
    out = {}
    choices = {"reverse": REVERSE_MODES, "deadband_form": DEADBAND_FORMS,
               "outliers": OUTLIER_ACTIONS}
    if isinstance(values.get("offset"), str):  # the stage's offset is a bool
        choices["offset"] = OFFSET_MODES
    for name, allowed in choices.items():
        if name in values and values[name] not in allowed:
            out[name] = f"must be one of {', '.join(allowed)}, got {values[name]!r}"
    if "deadband_us" in values:
        db = values["deadband_us"]
        if isinstance(db, str):
            if db != "auto":
                out["deadband_us"] = f"expected 'auto' or a half-width in us, got {db!r}"
        elif not (math.isfinite(db) and db >= 0):
            out["deadband_us"] = f"must be >= 0 us, got {db:g}"
    rng = values.get("pwm_range_us")
    if rng is not None and not (math.isfinite(rng[0]) and math.isfinite(rng[1])
                                and rng[0] < rng[1]):
        out["pwm_range_us"] = f"needs lo < hi, got {list(rng)}"
    trim = values.get("trim_s")
    if trim is not None and min(trim) < 0:
        out["trim_s"] = f"must be >= 0 s, got {list(trim)}"
    for name in ("min_dwell_s", "pwm_tolerance_us"):
        if name in values and not values[name] > 0:
            out[name] = f"must be positive, got {values[name]}"
    held = values.get("holdout_pwm_us")
    if held is not None and not math.isfinite(held):
        out["holdout_pwm_us"] = f"must be finite, got {held}"
    if "neutral_pwm_us" in values and not math.isfinite(values["neutral_pwm_us"]):
        out["neutral_pwm_us"] = f"must be finite, got {values['neutral_pwm_us']}"
    return out


@dataclass(frozen=True)
class ThrustFitSettings:
    """How a thrust run's PWM-to-thrust curve is fitted (``[fit]``, ``[runs.X.fit]``; the
    options of ``reconflab thrust`` / ``thrust-run``, which override these).

    Attributes:
        reverse: ``"auto"`` (two curves when the data has both directions and an F-test
            rejects one common curve), ``"joint"`` (one curve) or ``"separate"`` (two).
        deadband_us: half-width of the deadband around neutral, us, or ``"auto"``
            (estimated from the zero-force range).
        deadband_form: ``"shifted"`` (n measured from the deadband edge) or ``"zeroed"``.
        offset: a nuisance force offset: ``"auto"`` (for load-cell records, not for tables
            of points), ``"fit"`` or ``"none"``.
        weighted: weight the points by their standard errors (False: ordinary least squares).
        pwm_range_us: (lo, hi): fit only the points with lo <= PWM <= hi, us (None: all).
        trim_s: (start, end) cut after each PWM step and before the next, s (None: from the
            settling of the filtered force).
        min_dwell_s: shortest PWM plateau, s.
        pwm_tolerance_us: PWM jitter within one plateau, us.
        outliers: a plateau the outlier test flags (pipeline.thrust.outliers): ``"keep"``
            (in the fit, flagged) or ``"exclude"`` (the fit redone without it).
        holdout_pwm_us: a PWM level left out of the fit and predicted with its 95 %
            prediction interval, to check the curve and its band on data it was not fitted
            to (None: every level fitted).
    """

    reverse: str = "auto"
    deadband_us: float | str = 0.0
    deadband_form: str = "shifted"
    offset: str = "auto"
    weighted: bool = True
    pwm_range_us: tuple[float, float] | None = None
    trim_s: tuple[float, float] | None = None
    min_dwell_s: float = 5.0
    pwm_tolerance_us: float = 2.0
    outliers: str = "keep"
    holdout_pwm_us: float | None = None

    def __post_init__(self) -> None:
        for name, message in self.problems().items():
            raise ManifestError(None, message, key=name)

    def problems(self) -> dict[str, str]:
        """Field -> what is wrong with its value (empty when every value is usable)."""
        return fit_value_problems(vars(self))


@dataclass(frozen=True)
class Vehicle:
    """A vehicle (module type) used in the campaign.

    Attributes:
        name: the key under ``[vehicles]``.
        params: the module parameter file (model format), absolute.
        description: free text for the report.
    """

    name: str
    params: Path
    description: str = ""


@dataclass(frozen=True)
class Run:
    """One recorded run.

    Attributes:
        name: the key under ``[runs]``; also the folder name under processed/.
        kind: ``hydrostatic``, ``hydrodynamic``, ``thrust`` or ``measurement``.
        files: the run's raw files, absolute.
        scenario: model scenario used as the template of the run's simulation.
        bodies: body name -> topic (bags), body name (QTM) or column prefix (CSV).
        time_source: ``"header"`` (message header stamp) or ``"record"`` (bag record time).
        release_time_s: free-decay release, s from the run's start (None: detect).
        onset_time_s: thrust-step onset, s from the run's start (None: detect).
        pwm_topic: topic carrying the thruster PWM commands (hydrodynamic runs).
        pwm_channels: the thruster (``MODULE.THRUSTER``) of each element of the PWM message.
        thrust_fits: thruster (``MODULE.THRUSTER``) -> name of the thrust run whose fit it uses.
        vehicle: the vehicle a thrust run measured.
        pwm_schedule: PWM staircase when the load-cell log has no PWM channel.
        loadcell: the rig calibration (campaign default merged with the run's overrides).
        filter: filter settings (campaign default merged with the run's overrides).
        fit: thrust-curve fit settings of a thrust run (campaign default merged with the
            run's overrides).
        csv: the column mapping and units of a plain-CSV mocap file (``[runs.X.csv]``,
            checked: :mod:`pipeline.core.settings_csv`); None: no table (a ``.csv`` file is
            then read with ``time_column = "t"`` and the prefix columns).
        format: the mocap file's format (``pipeline.ingest.dispatch.FORMATS``; None: by
            the file's suffix and first line).
        frozen_repeats: held-sample policy, ``"drop"`` or ``"keep"`` for every body, or
            body -> policy; None: the default of the source kind (pipeline/ingest/held.py).
        notes: free text for the report.
        origins: stage -> setting name -> :class:`Origin` (see :meth:`Campaign.origins`).
    """

    name: str
    kind: str
    files: tuple[Path, ...]
    scenario: Path | None = None
    bodies: Mapping[str, str] = field(default_factory=dict)
    time_source: str = "header"
    release_time_s: float | None = None
    onset_time_s: float | None = None
    pwm_topic: str | None = None
    pwm_channels: tuple[str, ...] = ()
    thrust_fits: Mapping[str, str] = field(default_factory=dict)
    vehicle: str | None = None
    pwm_schedule: PwmSchedule | None = None
    loadcell: LoadCellCalibration = field(default_factory=LoadCellCalibration)
    filter: FilterSettings = field(default_factory=FilterSettings)
    fit: ThrustFitSettings = field(default_factory=ThrustFitSettings)
    # no table is what the manifest wrote: the settings stamps record an empty one
    csv: CsvPoseSpec | None = field(default=None, metadata={"stamped_absent": {}})
    format: str | None = None  # mocap format (readers branch); None: by the file
    frozen_repeats: str | Mapping[str, str] | None = None
    notes: str = ""
    origins: Mapping[str, Mapping[str, Origin]] = field(default_factory=dict, repr=False,
                                                         compare=False)

    @property
    def slug(self) -> str:
        """The run's folder name under processed/ and reports/ (safe for make and URLs)."""
        return run_slug(self.name)


def run_slug(name: str) -> str:
    """A file-system and make-safe name for a run: the name itself when it is already safe,
    else its safe characters plus a short hash (so distinct names stay distinct)."""
    if re.fullmatch(r"[A-Za-z0-9][A-Za-z0-9_.-]*", name):
        return name
    import hashlib

    stem = re.sub(r"[^A-Za-z0-9_.-]+", "_", name).strip("_.-") or "run"
    return f"{stem[:40]}-{hashlib.sha256(name.encode()).hexdigest()[:8]}"


@dataclass(frozen=True)
class Campaign:
    """A parsed campaign manifest.

    Attributes:
        name: campaign name (defaults to the folder name).
        root: the campaign folder, absolute.
        manifest: the manifest file, absolute.
        description: free text.
        synthetic: True for generated campaigns (the demo).
        vehicles: vehicle name -> Vehicle.
        runs: run name -> Run, in manifest order.
        uncertainty: the ``[uncertainty]`` table, checked
            (:mod:`pipeline.core.settings_uncertainty`); None: no table, no sweep.
        identify: the ``[identify]`` table, checked (:mod:`pipeline.core.settings_identify`);
            None: no table, no identification.
        truth: a generated campaign's truth file (top-level ``truth``), or None; read only
            by the identification page, beside the estimates.
    """

    name: str
    root: Path
    manifest: Path
    description: str = ""
    synthetic: bool = False
    vehicles: Mapping[str, Vehicle] = field(default_factory=dict)
    runs: Mapping[str, Run] = field(default_factory=dict)
    uncertainty: UncertaintyConfig | None = field(default=None, compare=False)
    identify: IdentifySettings | None = None
    truth: Path | None = None

    def runs_of_kind(self, *kinds: str) -> list[Run]:
        """The runs of the given kinds, in manifest order."""
        return [r for r in self.runs.values() if r.kind in kinds]

    def origins(self, run_name: str, stage: str) -> dict[str, Origin]:
        """Where the run's settings of one stage came from, for
        :func:`pipeline.core.errors.located`.

        Args:
            run_name: the run's name (its key under ``[runs]``).
            stage: ``"filter"``, ``"loadcell"``, ``"fit"``, ``"pwm_schedule"`` (the settings
                tables) or ``"run"`` (the run's own top-level keys: ``release_time_s``, ...).

        Returns:
            setting name (the dataclass field, e.g. ``"mocap_cutoff_hz"``) -> :class:`Origin`
            (the manifest as named by the caller, the full dotted key, the TOML value): the
            run's own table (``runs.X.filter.mocap_cutoff_hz``) where it sets the value, else
            the campaign-wide default table (``filter.mocap_cutoff_hz``). Settings left at
            their built-in default have no origin.
        """
        if stage not in ORIGIN_STAGES:
            raise ValueError(f"stage must be one of {', '.join(ORIGIN_STAGES)}, got {stage!r}")
        return dict(self.run(run_name).origins.get(stage, {}))

    def run(self, name: str) -> Run:
        """The run called ``name``; a ManifestError listing the runs otherwise."""
        try:
            return self.runs[name]
        except KeyError:
            known = ", ".join(self.runs) or "none"
            raise ManifestError(self.manifest, f"no run named {name!r} (runs: {known})") from None


# --- strict TOML checking ---------------------------------------------------------------


class _Table:
    """A TOML table read strictly: every key must be consumed or it is an error."""

    def __init__(self, data: Any, where: str, manifest: Path) -> None:
        if not isinstance(data, Mapping):
            raise ManifestError(manifest, f"{where}: expected a table, got {type(data).__name__}")
        self.data = dict(data)
        self.where = where
        self.manifest = manifest
        self.used: set[str] = set()
        self.origins: dict[str, Origin] = {}

    def key(self, k: str) -> str:
        return f"{self.where}.{k}" if self.where else k

    def fail(self, k: str, message: str) -> ManifestError:
        return ManifestError(self.manifest, f"{self.key(k)}: {message}")

    def get(self, k: str, types: type | tuple[type, ...], default: Any = ..., *,
            required: bool = False) -> Any:
        self.used.add(k)
        if k not in self.data:
            self.check_renamed()
            if required or default is ...:
                raise ManifestError(self.manifest, f"missing key {self.key(k)}")
            return default
        value = self.data[k]
        self.origins[k] = Origin(self.manifest, self.key(k), value)
        tt = types if isinstance(types, tuple) else (types,)
        if float in tt and isinstance(value, int) and not isinstance(value, bool):
            value = float(value)
        if isinstance(value, bool) and bool not in tt:
            raise self.fail(k, f"expected {_names(tt)}, got a boolean")
        if not isinstance(value, tt):
            raise self.fail(k, f"expected {_names(tt)}, got {type(value).__name__}")
        return value

    def sub(self, k: str) -> _Table | None:
        self.used.add(k)
        if k not in self.data:
            return None
        return _Table(self.data[k], self.key(k), self.manifest)

    def check_renamed(self) -> None:
        """A key renamed before 1.0 (:data:`RENAMED_KEYS`) is an error naming the new key."""
        parts = self.where.split(".")
        table = "run" if len(parts) == 2 and parts[0] == "runs" else parts[-1]
        for k in sorted(self.data):
            if (table, k) in RENAMED_KEYS:
                raise self.fail(k, f"renamed to {RENAMED_KEYS[table, k]} (units in the name; "
                                   "see docs/formats.md)")

    def finish(self) -> None:
        unknown = sorted(set(self.data) - self.used)
        self.check_renamed()
        if unknown:
            raise ManifestError(
                self.manifest,
                f"unknown key {self.key(unknown[0])}"
                + (f" (and {len(unknown) - 1} more)" if len(unknown) > 1 else "")
                + "; see docs/formats.md for the manifest keys",
            )


def _names(types: tuple[type, ...]) -> str:
    return " or ".join(t.__name__ for t in types)


def _float_list(t: _Table, k: str, default: tuple[float, ...] = ()) -> tuple[float, ...]:
    values = t.get(k, list, None)
    if values is None:
        return default
    out = []
    for v in values:
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise t.fail(k, "expected a list of numbers")
        out.append(float(v))
    return tuple(out)


def _str_list(t: _Table, k: str) -> tuple[str, ...]:
    values = t.get(k, list, [])
    if not all(isinstance(v, str) for v in values):
        raise t.fail(k, "expected a list of strings")
    return tuple(values)


def _str_map(t: _Table, k: str) -> dict[str, str]:
    sub = t.sub(k)
    if sub is None:
        return {}
    out = {}
    for name in sub.data:
        out[name] = sub.get(name, str)
    sub.finish()
    return out


def shown_file(path: Path, root: Path, manifest: str | Path) -> Path:
    """``path`` (absolute) as the user names it: beside the manifest as the caller named
    that (``raw/c/run.bag`` for ``raw/c/campaign.toml``) when it lies in the campaign
    folder ``root``, else as it is. Errors name files the way make's lines name them."""
    try:
        return Path(manifest).parent / path.relative_to(root)
    except ValueError:
        return path


def _file(t: _Table, k: str, root: Path, value: str,
          missing: dict[Path, str] | None = None) -> Path:
    path = (root / value).resolve()
    if not path.exists():
        if missing is None:
            raise ManifestError(shown_file(path, root, t.manifest),
                                f"file not found (named by {t.key(k)} in {t.manifest})")
        missing.setdefault(path, t.key(k))
    return path


def _settings(t: _Table, build: Any, origins: Mapping[str, Origin]) -> Any:
    """``build()`` (a settings dataclass, checked by its ``__post_init__``); a setting it
    refuses becomes a ManifestError on the key and value that set it."""
    try:
        return build()
    except PipelineError as err:
        origin = origins.get(err.key) if err.key else None
        if origin is not None:
            raise ManifestError(t.manifest, f"{origin.describe()}: {err.message}") from err
        if err.key:
            raise t.fail(err.key, err.message) from err
        raise ManifestError(t.manifest, f"{t.where}: {err.message}") from err


Parsed = tuple[Any, dict[str, Origin]]


def _filter_settings(t: _Table | None, base: Parsed) -> Parsed:
    settings, origins = base
    if t is None:
        return base
    values = {
        "order": t.get("order", int, settings.order),
        "mocap_cutoff_hz": t.get("mocap_cutoff_hz", float, settings.mocap_cutoff_hz),
        "loadcell_cutoff_hz": t.get("loadcell_cutoff_hz", float, settings.loadcell_cutoff_hz),
        "mean_window_s": t.get("mean_window_s", float, settings.mean_window_s),
        "mocap_mean_window": t.get("mocap_mean_window", int, settings.mocap_mean_window),
        "max_gap_s": t.get("max_gap_s", float, settings.max_gap_s),
        "resample_hz": t.get("resample_hz", float, settings.resample_hz),
    }
    t.finish()
    origins = {**origins, **t.origins}
    return _settings(t, lambda: replace(settings, **values), origins), origins


def _loadcell(t: _Table | None, base: Parsed) -> Parsed:
    cal, origins = base
    if t is None:
        return base
    time_column = t.get("time_column", (str, bool), cal.time_column)
    pwm_column = t.get("pwm_column", (str, bool), cal.pwm_column)
    values = {
        "cells": _str_list(t, "cells") or cal.cells,
        "units": t.get("units", str, cal.units),
        "scale": _float_list(t, "scale", cal.scale),
        "offset": _float_list(t, "offset", cal.offset),
        "sample_rate_hz": t.get("sample_rate_hz", float, cal.sample_rate_hz),
        "time_column": None if time_column is False else time_column,
        "pwm_column": None if pwm_column is False else pwm_column,
        "rating_kg": t.get("rating_kg", float, cal.rating_kg),
        "resolution_n": t.get("resolution_n", float, cal.resolution_n),
        "neutral_pwm_us": t.get("neutral_pwm_us", float, cal.neutral_pwm_us),
        "tare_s": t.get("tare_s", float, cal.tare_s),
        # command units (docs/formats.md, "Thrust commands and force units")
        "command_unit": t.get("command_unit", str, cal.command_unit),
        "command_full_scale": t.get("command_full_scale", float, cal.command_full_scale),
        "neutral_command": t.get("neutral_command", float, cal.neutral_command),
    }
    # the unit the cells' names state, when no table (this one or the campaign's) sets one;
    # new cells drop the unit the campaign's cells stated (else N, the default)
    if "units" not in t.data and "units" not in origins and "cells" in t.data:
        from pipeline.core.forceunits import force_unit_from_name

        stated = {force_unit_from_name(c) for c in values["cells"]}
        values["units"] = (stated.pop() if len(stated) == 1 and None not in stated
                           else LoadCellCalibration().units)
    if values["command_unit"] != "us" and "neutral_pwm_us" in t.data:
        raise t.fail("neutral_pwm_us", f"is in us; with command_unit = "
                                       f"{values['command_unit']!r} give neutral_command")
    t.finish()
    origins = {**origins, **t.origins}
    return _settings(t, lambda: replace(cal, **values), origins), origins


def _pair(t: _Table, k: str, default: tuple[float, float] | None, sizes: tuple[int, ...]
          ) -> tuple[float, float] | None:
    values = _float_list(t, k)
    if not values:
        return default
    if len(values) not in sizes:
        raise t.fail(k, f"expected {' or '.join(map(str, sizes))} numbers, got {len(values)}")
    return values[0], values[-1]


def _fit_settings(t: _Table | None, base: Parsed) -> Parsed:
    fit, origins = base
    if t is None:
        return base
    values = {
        "reverse": t.get("reverse", str, fit.reverse),
        "deadband_us": t.get("deadband_us", (float, str), fit.deadband_us),
        "deadband_form": t.get("deadband_form", str, fit.deadband_form),
        "offset": t.get("offset", str, fit.offset),
        "weighted": t.get("weighted", bool, fit.weighted),
        "pwm_range_us": _pair(t, "pwm_range_us", fit.pwm_range_us, (2,)),
        "trim_s": _pair(t, "trim_s", fit.trim_s, (1, 2)),
        "min_dwell_s": t.get("min_dwell_s", float, fit.min_dwell_s),
        "pwm_tolerance_us": t.get("pwm_tolerance_us", float, fit.pwm_tolerance_us),
        "outliers": t.get("outliers", str, fit.outliers),
        "holdout_pwm_us": t.get("holdout_pwm_us", float, fit.holdout_pwm_us),
    }
    t.finish()
    origins = {**origins, **t.origins}
    return _settings(t, lambda: replace(fit, **values), origins), origins


def _schedule(t: _Table | None) -> Parsed:
    if t is None:
        return None, {}
    levels = _float_list(t, "levels_pwm_us")
    if not levels:
        start = t.get("start_pwm_us", float, required=True)
        stop = t.get("stop_pwm_us", float, required=True)
        step = t.get("step_pwm_us", float, required=True)
        if step == 0 or (stop - start) / step < 0:
            raise t.fail("step_pwm_us", f"cannot step from {start:g} to {stop:g} us by {step:g}")
        n = round((stop - start) / step)
        up = [start + i * step for i in range(n + 1)]
        down = t.get("return", bool, False)
        levels = tuple(up + (up[-2::-1] if down else []))
    start_s = t.get("start_s", float, 0.0)
    dwell_s = t.get("dwell_s", float, required=True)
    t.finish()
    origins = dict(t.origins)
    sched = _settings(t, lambda: PwmSchedule(start_s=start_s, levels_pwm_us=levels,
                                             dwell_s=dwell_s), origins)
    return sched, origins


RUN_ORIGIN_KEYS = ("kind", "files", "scenario", "time_source", "release_time_s", "onset_time_s",
                   "pwm_topic", "pwm_channels", "vehicle", "bodies", "thrust_fits", "csv",
                   "format", "frozen_repeats")


# --- held samples (frozen repeats): runs.X.frozen_repeats -------------------------------
FROZEN_POLICIES = ("drop", "keep")
"""``frozen_repeats`` values: drop exact repeats as held samples, or keep them."""


def _frozen_repeats(t: _Table, bodies: Mapping[str, str]) -> str | dict[str, str] | None:
    """``runs.X.frozen_repeats``: one policy, or a table body -> policy (run's bodies only)."""
    value = t.get("frozen_repeats", (str, dict), None)
    if value is None:
        return None
    allowed = ", ".join(FROZEN_POLICIES)
    if isinstance(value, str):
        if value not in FROZEN_POLICIES:
            raise t.fail("frozen_repeats", f"must be one of {allowed} (or a table body -> "
                                           f"policy), got {value!r}")
        return value
    for name, policy in value.items():
        if policy not in FROZEN_POLICIES:
            raise t.fail(f"frozen_repeats.{name}", f"must be one of {allowed}, got {policy!r}")
        if bodies and name not in bodies:
            raise t.fail(f"frozen_repeats.{name}",
                         f"not one of the run's bodies ({', '.join(bodies)})")
    return dict(value)
# --- end of held samples ----------------------------------------------------------------


# --- unknown keys: every one of the manifest in one error --------------------------------
MANIFEST_KEYS = manifest_schema(*(tuple(f.name for f in fields(settings)) for settings in
                                  (FilterSettings, LoadCellCalibration, ThrustFitSettings)))
"""What each table of a manifest takes (:mod:`pipeline.core.keys`)."""


def check_keys(data: Mapping[str, Any], manifest: Path) -> None:
    """Raise one ManifestError naming every unknown key of a manifest (its full dotted path,
    the closest known key of its table, or the new name of a key renamed before 1.0)."""
    found = unknown_keys(data, MANIFEST_KEYS, renamed=RENAMED_KEYS)
    if not found:
        return
    if len(found) == 1:  # key first, as every other error of a manifest
        one = found[0]
        if one.renamed is not None:
            raise ManifestError(manifest, f"{one.path}: renamed to {one.renamed} "
                                          "(units in the name; see docs/formats.md)")
        hint = f" (did you mean `{one.closest}`?)" if one.closest else ""
        raise ManifestError(manifest, f"{one.path}: unknown key{hint}; see docs/formats.md "
                                      "for the manifest keys")
    raise ManifestError(manifest, f"{len(found)} unknown keys: "
                        + ", ".join(u.describe() for u in found)
                        + "; see docs/formats.md for the manifest keys")


def _csv(t: _Table, kind: str, bodies: Mapping[str, str]) -> CsvPoseSpec | None:
    """``runs.X.csv``: the column mapping of a plain-CSV mocap file, checked against the
    run's bodies (None: no table)."""
    table = t.get("csv", dict, None)
    if table is None:
        return None
    if kind == THRUST:
        raise t.fail("csv", "maps the columns of a plain-CSV mocap file; a thrust run's "
                            "load-cell log is described by its loadcell table")
    return CsvPoseSpec.from_mapping(table, bodies, t.key("csv"), t.manifest)


def _run(name: str, t: _Table, root: Path, defaults: Mapping[str, Parsed],
         vehicles: Mapping[str, Vehicle], missing: dict[Path, str] | None) -> Run:
    kind = t.get("kind", str, required=True)
    if kind not in RUN_KINDS:
        raise t.fail("kind", f"must be one of {', '.join(RUN_KINDS)}, got {kind!r}")
    names = _str_list(t, "files")
    if not names:
        raise t.fail("files", "a run needs at least one raw file")
    files = tuple(_file(t, "files", root, n, missing) for n in names)
    scenario = t.get("scenario", str, None)
    time_source = t.get("time_source", str, "header")
    if time_source not in ("header", "record"):
        raise t.fail("time_source", f"must be 'header' or 'record', got {time_source!r}")
    fit_table = t.sub("fit")
    if fit_table is not None and kind != THRUST:
        raise t.fail("fit", f"only thrust runs fit a thrust curve; this is a {kind} run")
    vehicle = t.get("vehicle", str, None)
    if vehicle is not None and vehicle not in vehicles:
        known = ", ".join(vehicles) or "none"
        raise t.fail("vehicle", f"no vehicle {vehicle!r} under [vehicles] (known: {known})")
    schedule, schedule_origins = _schedule(t.sub("pwm_schedule"))
    loadcell, loadcell_origins = _loadcell(t.sub("loadcell"), defaults["loadcell"])
    filt, filter_origins = _filter_settings(t.sub("filter"), defaults["filter"])
    fit, fit_origins = _fit_settings(fit_table, defaults["fit"])
    bodies = _str_map(t, "bodies")
    # one source tracked as two bodies is a mistake, not a pair
    seen: dict[str, str] = {}
    for body, source in bodies.items():
        if source in seen:
            raise t.fail("bodies", f"{seen[source]} and {body} both name {source!r}; each "
                                   "body needs its own topic, QTM body or column prefix")
        seen[source] = body
    thrust_fits = _str_map(t, "thrust_fits")
    run = Run(
        name=name,
        kind=kind,
        files=files,
        scenario=_file(t, "scenario", root, scenario, missing) if scenario else None,
        bodies=bodies,
        time_source=time_source,
        release_time_s=t.get("release_time_s", float, None),
        onset_time_s=t.get("onset_time_s", float, None),
        pwm_topic=t.get("pwm_topic", str, None),
        pwm_channels=_str_list(t, "pwm_channels"),
        thrust_fits=thrust_fits,
        vehicle=vehicle,
        pwm_schedule=schedule,
        loadcell=loadcell,
        filter=filt,
        fit=fit,
        csv=_csv(t, kind, bodies),
        format=t.get("format", str, None),
        frozen_repeats=_frozen_repeats(t, bodies),
        notes=t.get("notes", str, ""),
        origins={
            "run": {k: Origin(t.manifest, t.key(k), t.data[k])
                    for k in RUN_ORIGIN_KEYS if k in t.data},
            "filter": filter_origins,
            "loadcell": loadcell_origins,
            "fit": fit_origins,
            "pwm_schedule": schedule_origins,
        },
    )
    t.finish()
    if kind in MOTION_KINDS:
        if run.scenario is None:
            raise t.fail("scenario", f"a {kind} run needs a scenario file to simulate")
        if not run.bodies:
            raise t.fail("bodies", "name the tracked bodies, e.g. bodies = { A = '/A/pose' }")
    if kind == MEASUREMENT:
        if run.scenario is not None:
            raise t.fail("scenario", "a measurement run is not simulated; to compare it with "
                                     "a model set kind = 'hydrostatic' or 'hydrodynamic'")
        if not run.bodies:
            raise t.fail("bodies", "name the tracked bodies, e.g. bodies = { A = '/A/pose' }")
    return run


def load_campaign(path: str | Path, missing: dict[Path, str] | None = None) -> Campaign:
    """Parse and check a campaign manifest.

    Args:
        path: the manifest file, or the campaign folder holding ``campaign.toml``.
        missing: when given, a named file that does not exist is recorded here (absolute
            path -> the manifest key naming it, e.g. ``runs.X.files``) instead of being an
            error (the make-rule generator makes such files fail their own targets).

    Raises:
        ManifestError: on unknown keys, wrong types, missing files or bad references.
    """
    shown = Path(path)  # as the caller named it: errors and origins name this path
    if shown.is_dir():
        shown = shown / MANIFEST_NAME
    p = shown.resolve()
    try:
        data = tomllib.loads(p.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ManifestError(
            shown, "manifest not found; each campaign folder needs a campaign.toml"
        ) from None
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as err:
        raise ManifestError(shown, f"not valid TOML ({err})") from err
    check_keys(data, shown)
    root = p.parent
    top = _Table(data, "", shown)
    head = top.sub("campaign")
    name, description, synthetic = root.name, "", False
    if head is not None:
        name = head.get("name", str, root.name)
        description = head.get("description", str, "")
        synthetic = head.get("synthetic", bool, False)
        head.finish()
    defaults = {
        "filter": _filter_settings(top.sub("filter"), (FilterSettings(), {})),
        "loadcell": _loadcell(top.sub("loadcell"), (LoadCellCalibration(), {})),
        "fit": _fit_settings(top.sub("fit"), (ThrustFitSettings(), {})),
    }
    vehicles: dict[str, Vehicle] = {}
    vt = top.sub("vehicles")
    if vt is not None:
        for vname in vt.data:
            v = vt.sub(vname)
            assert v is not None
            vehicles[vname] = Vehicle(
                name=vname,
                params=_file(v, "params", root, v.get("params", str, required=True), missing),
                description=v.get("description", str, ""),
            )
            v.finish()
        vt.finish()
    runs: dict[str, Run] = {}
    rt = top.sub("runs")
    if rt is None or not rt.data:
        raise ManifestError(shown, "no [runs.NAME] tables; a campaign needs at least one run")
    for rname in rt.data:
        if not rname.strip() or any(ord(c) < 32 for c in rname) or rname.startswith("-"):
            raise ManifestError(shown, f"runs.{rname!r}: a run name must be non-empty printable "
                                   "text not starting with '-'")
        sub = rt.sub(rname)
        assert sub is not None
        runs[rname] = _run(rname, sub, root, defaults, vehicles, missing)
    rt.finish()
    kinds = {r.name: r.kind for r in runs.values()}
    ut = top.sub("uncertainty")
    uncertainty = None if ut is None else parse_uncertainty(ut.data, shown, kinds)
    top.used.add("identify")
    identify = None
    if "identify" in top.data:
        if not isinstance(top.data["identify"], Mapping):
            raise ManifestError(shown, "identify: expected a table ([identify])")
        identify = parse_identify(top.data["identify"], shown)
        check_identify_runs(identify, kinds)
    truth = _truth_file(top, root)
    top.finish()
    # two runs must not write the same files (their slugs)
    slugs: dict[str, str] = {}
    for rname in runs:
        slug = run_slug(rname)
        if slug.casefold() in slugs:
            raise ManifestError(shown, f"runs.{rname}: its files would go to the folder "
                                       f"{slug!r}, as those of runs.{slugs[slug.casefold()]}; "
                                       "rename one of the runs")
        slugs[slug.casefold()] = rname
    for run in runs.values():
        for thruster, fit_run in run.thrust_fits.items():
            if fit_run not in runs or runs[fit_run].kind != THRUST:
                raise ManifestError(shown, f"runs.{run.name}.thrust_fits.{thruster}: "
                                           f"{fit_run!r} is not a thrust run")
    return Campaign(
        name=name, root=root, manifest=p, description=description, synthetic=synthetic,
        vehicles=vehicles, runs=runs, uncertainty=uncertainty, identify=identify, truth=truth,
    )


def _truth_file(top: _Table, root: Path) -> Path | None:
    """Top-level ``truth``: a generated campaign's truth file. Only the identification page
    reads it (pipeline.report.truth), so that page alone checks that it exists and parses:
    a missing or broken truth never stops a computation."""
    name = top.get("truth", str, None)
    return None if name is None else (root / name).resolve()


def load_run_campaign(path: str | Path, run_name: str) -> tuple[Campaign, Run]:
    """The campaign and one of its runs, for a command that works on that run alone.

    A file named for another run that does not exist is that run's problem (its own stages
    fail on it), not this one's: it is not an error here. A missing file of this run, or
    the parameter file of the vehicle it names, is (a vehicle no run of it names is shown
    as missing on the campaign page; the scenarios name their own module files).

    Raises:
        ManifestError: as :func:`load_campaign`, for this run; no run ``run_name``.
    """
    missing: dict[Path, str] = {}
    campaign = load_campaign(path, missing)
    run = campaign.run(run_name)
    own = f"runs.{run_name}."
    mine = f"vehicles.{run.vehicle}.params" if run.vehicle else own
    shown = Path(path) / MANIFEST_NAME if Path(path).is_dir() else Path(path)
    for file, key in missing.items():
        if key.startswith(own) or key == mine or not key.startswith(("runs.", "vehicles.")):
            raise ManifestError(shown_file(file, campaign.root, shown),
                                f"file not found (named by {key} in {shown})")
    return campaign, run
