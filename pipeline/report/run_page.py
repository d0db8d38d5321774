"""The page of one run: its facts and the sections of its kind (measurement, thrust or
motion run; a failed build's error instead), with links to the index and its neighbours."""

from __future__ import annotations

from pipeline.core.manifest import Campaign, Run
from pipeline.core.stages import MEASUREMENT, THRUST
from pipeline.report.inputs import RunData
from pipeline.report.measurement_page import quality_sections
from pipeline.report.motion_page import joint_broken, motion_sections
from pipeline.report.thrust_page import thrust_sections
from pipeline.report.views import Link, ProvenanceView, RunNav, Section, environment, show_path


def _facts(run: Run, campaign: Campaign) -> list[tuple[str, str]]:
    facts = [("Kind", run.kind), ("Campaign", campaign.name)]
    facts.append(("Raw files", ", ".join(show_path(f, campaign.root) for f in run.files)))
    if run.bodies:
        facts.append(("Bodies", "; ".join(f"{b}: {t}" for b, t in run.bodies.items())))
    if run.scenario:
        facts.append(("Scenario", show_path(run.scenario, campaign.root)))
    if run.kind != THRUST:
        facts.append(("Time source", run.time_source))
    if run.release_time_s is not None:
        facts.append(("Release time (manifest)", f"{run.release_time_s:g} s"))
    if run.onset_time_s is not None:
        facts.append(("Onset time (manifest)", f"{run.onset_time_s:g} s"))
    if run.pwm_topic:
        facts.append(("PWM topic", f"{run.pwm_topic} ({', '.join(run.pwm_channels)})"))
    if run.thrust_fits:
        facts.append(("Thrust fits", "; ".join(f"{k}: {v}" for k, v in run.thrust_fits.items())))
    if run.vehicle:
        facts.append(("Vehicle", run.vehicle))
    return facts


def failure_section(data: RunData) -> Section:
    """What failed, for a run whose last build failed."""
    st = data.failure
    assert st is not None
    what = ("was not built: an input of it failed" if st.outcome == "skipped"
            else "failed")
    return Section("failed", "Build failed", items=(st.error,), css="warnings",
                   text=f"The {st.stage} stage of this run {what} ({st.output}); the rest of "
                   "the campaign was built without it. Fix the file or manifest key named "
                   "below and run make again.")


def run_sections(data: RunData) -> list[Section]:
    """The sections of a run page (tables and figures), from its processed outputs."""
    if data.failure is not None:
        return [failure_section(data)]
    if data.run.kind == MEASUREMENT:
        return quality_sections(data)
    if data.run.kind == THRUST:
        return thrust_sections(data)
    return motion_sections(data)


def run_page(campaign: Campaign, data: RunData, prov: ProvenanceView,
             nav: RunNav | None = None) -> str:
    """The HTML page of one run."""
    nav = nav or RunNav()
    return environment().get_template("run.html").render(
        campaign=campaign, run=data.run, facts=_facts(data.run, campaign),
        sections=run_sections(data), prov=prov, stem=data.run.slug,
        index_href=nav.index_href, prev=nav.prev, next=nav.next,
        joint_broken=joint_broken(data),
    )


def run_nav(campaign: Campaign, run: Run) -> RunNav:
    """Index and previous/next links for a page in reports/<c>/runs/."""
    names = list(campaign.runs)
    i = names.index(run.name)
    prev = campaign.runs[names[i - 1]] if i > 0 else None
    nxt = campaign.runs[names[i + 1]] if i + 1 < len(names) else None
    return RunNav("../index.html",
                  Link(prev.name, f"{prev.slug}.html") if prev else None,
                  Link(nxt.name, f"{nxt.slug}.html") if nxt else None)

