"""The demo campaign generator: a synthetic lab week whose truth is known.

``generate_campaign(path, seed, config=None)`` writes raw/<campaign> as the paper's lab
would have recorded it (ROS1/ROS2 bags, load-cell CSV logs, campaign.toml, the model's
vehicle and scenario files), plus truth.toml (every truth parameter and injected
artifact; no computation reads it, the identification page shows it beside the
estimates) and README.md. See ``reconflab synth``.
"""

from __future__ import annotations

from pipeline.synth.campaign import GeneratedCampaign, generate_campaign
from pipeline.synth.config import SynthConfig, SynthError

__all__ = ["GeneratedCampaign", "SynthConfig", "SynthError", "generate_campaign"]
