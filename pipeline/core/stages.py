"""The stage registry: every stage of the flow, once, with what it reads and writes.

The run kinds are named here, and each stage says which kinds it applies to, which
processed files it reads and writes (the fields of :class:`pipeline.core.layout.RunPaths`
for a run's stages, of :class:`pipeline.core.layout.CampaignPaths` for the campaign's),
the CLI subcommands that run it and the CLI module whose imports are its sources. The CLI
(which commands leave a status record), the make-rule generator (each rule's stage, its
sources and whether make goes on when it fails), ``reconflab status`` and the report's
input lists read these entries; a new stage or run kind starts here.

Standard library only, and no other project module: the manifest reads the kinds from here.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Final, Literal

#: A run's kind (``runs.NAME.kind`` in campaign.toml).
RunKind = Literal["hydrostatic", "hydrodynamic", "thrust", "measurement"]

HYDROSTATIC: Final = "hydrostatic"
"""A free decay: released by hand, simulated from the release (paper Table I)."""
HYDRODYNAMIC: Final = "hydrodynamic"
"""Thruster steps: simulated from the onset with the logged PWM commands (Table III)."""
THRUST: Final = "thrust"
"""A load-cell log of one thruster: the PWM-to-thrust fit."""
MEASUREMENT: Final = "measurement"
"""Motion capture only: ingested, filtered and its data quality checked, never simulated."""

#: Every run kind, in the order the manifest's error message lists them.
RUN_KINDS: Final[tuple[RunKind, ...]] = (HYDROSTATIC, HYDRODYNAMIC, THRUST, MEASUREMENT)
#: The kinds that are simulated and compared (the model's runs).
MOTION_KINDS: Final[tuple[RunKind, ...]] = (HYDROSTATIC, HYDRODYNAMIC)
#: The kinds recorded by motion capture.
TRACKED_KINDS: Final[tuple[RunKind, ...]] = (HYDROSTATIC, HYDRODYNAMIC, MEASUREMENT)


def _by_kind(kinds: tuple[RunKind, ...], roles: tuple[str, ...]) -> dict[str, tuple[str, ...]]:
    return dict.fromkeys(kinds, roles)


@dataclass(frozen=True, eq=False)  # compared by identity: the registry holds each once
class Stage:
    """One stage of the flow.

    Attributes:
        name: the stage's name: its status records' ``stage``, its sources' make variable
            (``SRC_<NAME>``) and its provenance's stage.
        commands: the CLI subcommands that run it; the first is the one make calls per run
            (for a run's stage) or per campaign.
        module: the CLI module, relative to the project root; its imports, followed, are
            the stage's sources (a rule depends on them).
        reads: run kind -> the processed files of a run it reads, as
            :class:`~pipeline.core.layout.RunPaths` fields (an input a run of that kind
            does not have, e.g. ``pwm`` without a PWM topic, is left out); a campaign-wide
            stage reads them of every run of the kind.
        writes: run kind -> the run's files it writes (RunPaths fields), or, for a
            campaign-wide stage, ``{}`` and :attr:`campaign_writes`.
        campaign_writes: the CampaignPaths fields a campaign-wide stage writes.
        campaign_reads: the CampaignPaths fields it reads (those the campaign has).
        arguments: the arguments of :attr:`commands`'s first command naming the processed
            inputs it reads (the CLI checks them for failed upstream stages).
        recorded: its attempts leave a status record (:mod:`pipeline.core.status`) and make
            goes on when it fails; ``reconflab status`` and the pages list its failures.
        about: what it does, one line (docs/architecture.md's stage table).
    """

    name: str
    commands: tuple[str, ...]
    module: str
    # keyed by a run's kind as the manifest gives it (Run.kind, one of RUN_KINDS)
    reads: Mapping[str, tuple[str, ...]] = field(default_factory=dict)
    writes: Mapping[str, tuple[str, ...]] = field(default_factory=dict)
    campaign_writes: tuple[str, ...] = ()
    campaign_reads: tuple[str, ...] = ()
    arguments: tuple[str, ...] = ()
    recorded: bool = False
    about: str = ""

    def __post_init__(self) -> None:
        # read-only views: a registry entry is shared by every caller
        object.__setattr__(self, "reads", MappingProxyType(dict(self.reads)))
        object.__setattr__(self, "writes", MappingProxyType(dict(self.writes)))

    @property
    def command(self) -> str:
        """The subcommand make calls for the stage."""
        return self.commands[0]

    @property
    def kinds(self) -> tuple[RunKind, ...]:
        """The run kinds the stage applies to; () for a campaign-wide stage."""
        return tuple(k for k in RUN_KINDS if k in self.writes)

    @property
    def per_run(self) -> bool:
        """Whether the stage runs once per run (else once per campaign)."""
        return bool(self.writes)


INGEST = Stage(
    "ingest", ("ingest-run",), "pipeline/commands/ingest.py",
    reads=_by_kind(RUN_KINDS, ()),  # the run's raw files
    writes={HYDROSTATIC: ("mocap",), HYDRODYNAMIC: ("mocap", "pwm"),
            MEASUREMENT: ("mocap",), THRUST: ("loadcell",)},
    recorded=True,
    about="the run's raw files (bags, QTM or CSV exports, load-cell logs) to tables, one per "
          "stream")
FILTER = Stage(
    "filter", ("filter-run",), "pipeline/commands/filter.py",
    reads={**_by_kind(TRACKED_KINDS, ("mocap",)), THRUST: ("loadcell",)},
    writes={**_by_kind(TRACKED_KINDS, ("mocap_filtered",)), THRUST: ("loadcell_filtered",)},
    arguments=("input",), recorded=True,
    about="low-pass and mean filter on a uniform time base, gaps marked")
QUALITY = Stage(
    "quality", ("quality-run",), "pipeline/commands/quality.py",
    reads=_by_kind(TRACKED_KINDS, ("mocap", "mocap_filtered")),
    writes=_by_kind(TRACKED_KINDS, ("quality",)),
    arguments=("raw", "filtered"), recorded=True,
    about="the data quality of each tracked body: rate, jitter, lost intervals, noise floor")
THRUST_FIT = Stage(
    "thrust", ("thrust-run",), "pipeline/commands/thrust.py",
    reads={THRUST: ("loadcell_filtered",)}, writes={THRUST: ("fit",)},
    arguments=("input",), recorded=True,
    about="PWM plateaus and the thrust curve with its intervals and checks (and the "
          "vehicle's parameter file, for its weight)")
SIMULATE = Stage(
    "simulate", ("simulate-run",), "pipeline/commands/runsim.py",
    reads=_by_kind(MOTION_KINDS, ("mocap_filtered", "pwm")),
    writes=_by_kind(MOTION_KINDS, ("sim",)),
    arguments=("measured", "pwm", "fit"), recorded=True,
    about="the run-matched simulation from the event (release or onset); also reads the "
          "scenario, its module files and the thrust fits of the runs its thrust_fits name")
COMPARE = Stage(
    "compare", ("compare-run",), "pipeline/commands/compare.py",
    reads=_by_kind(MOTION_KINDS, ("sim", "mocap_filtered")),
    writes=_by_kind(MOTION_KINDS, ("comparison",)),
    arguments=("sim", "measured"), recorded=True,
    about="simulation against measurement: alignment, MSE per channel, decay metrics, "
          "joint check")
SUMMARY = Stage(
    "summary", ("summarize",), "pipeline/commands/summary.py",
    reads={**_by_kind(MOTION_KINDS, ("comparison",)), MEASUREMENT: ("quality",),
           THRUST: ("fit",)},
    campaign_writes=("summary",),
    about="every run's comparison, thrust fit or data quality in one campaign document")
IDENTIFY = Stage(
    "identify", ("identify",), "pipeline/commands/identify.py",
    # and the thrust fits the motion runs name
    reads=_by_kind(MOTION_KINDS, ("mocap_filtered", "pwm", "sim", "comparison")),
    campaign_writes=("identification",), recorded=True,
    about="the module parameters fitted over the training runs, each motion run redone "
          "with them (with an [identify] table)")
UNCERTAINTY = Stage(
    "uncertainty", ("uncertainty",), "pipeline/commands/uncertainty.py",
    reads=_by_kind(MOTION_KINDS, ("mocap_filtered", "pwm", "sim", "comparison")),
    campaign_writes=("uncertainty",), campaign_reads=("identification",), recorded=True,
    about="the parameter sweep of the compared runs: prediction bands, Sobol' and Morris "
          "indices (with an [uncertainty] table)")
#: The run pages read, by kind, what their make rules depend on (and nothing else of the
#: run); the campaign's pages read the summary and every run's page inputs.
REPORT = Stage(
    "report", ("report-run", "report-campaign", "report-paper", "report-identify"),
    "pipeline/commands/report.py",
    reads={**_by_kind(MOTION_KINDS, ("comparison", "sim", "mocap_filtered")),
           MEASUREMENT: ("quality", "mocap", "mocap_filtered"),
           THRUST: ("fit", "loadcell_filtered")},
    campaign_reads=("summary", "identification", "uncertainty"),
    about="the HTML pages (a page per run, the campaign's, the identification's) and the "
          "paper exports, under reports/")
SENSITIVITY = Stage(
    "sensitivity", ("report-uncertainty",), "pipeline/commands/report_uncertainty.py",
    campaign_reads=("uncertainty",),
    about="the sensitivity page from the uncertainty document")

#: Every stage, in flow order.
STAGES: Final[tuple[Stage, ...]] = (INGEST, FILTER, QUALITY, THRUST_FIT, SIMULATE, COMPARE,
                                    SUMMARY, IDENTIFY, UNCERTAINTY, REPORT, SENSITIVITY)
#: The stages that record their attempts (make goes on when one fails).
RECORDED: Final[tuple[Stage, ...]] = tuple(s for s in STAGES if s.recorded)
#: ... those that run once per campaign: their failures are the campaign's, not a run's.
CAMPAIGN_RECORDED: Final[tuple[Stage, ...]] = tuple(s for s in RECORDED if not s.per_run)


def stage(name: str) -> Stage:
    """The stage called ``name``; KeyError for a name the registry does not hold."""
    for s in STAGES:
        if s.name == name:
            return s
    raise KeyError(name)


def stage_of_command(command: str) -> Stage | None:
    """The stage a CLI subcommand runs, None for a command that is no stage (a tool)."""
    for s in STAGES:
        if command in s.commands:
            return s
    return None
