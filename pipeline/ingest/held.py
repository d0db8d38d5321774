"""Which bodies have their frozen repeats dropped as held samples, and why.

A motion-capture system that loses a body, and a fixed-rate export (QTM, Motive, Vicon),
write the last pose again until the next update: those copies are *held* samples, not
measurements. Wheel odometry, tf and a localisation estimate of a robot at rest repeat
because nothing moved: those copies are measurements. The policy per body is

- ``"drop"``: a pose followed by ``min_repeats`` or more bit-identical copies has the copies
  marked invalid and counted as ``held`` (not ``lost``);
- ``"keep"``: the copies stay in the signal (their number is still reported).

The default follows the source kind (:data:`DEFAULT_POLICY`); the manifest's
``runs.X.frozen_repeats`` (one policy for every body, or a table body -> policy) and the
command line's ``--frozen-repeats`` override it (docs/formats.md).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

from pipeline.core.manifest import FROZEN_POLICIES as POLICIES

DEFAULT_POLICY: dict[str, str] = {
    "geometry_msgs/msg/PoseStamped": "drop",        # mocap drivers (vrpn, qualisys, optitrack)
    "geometry_msgs/msg/TransformStamped": "drop",   # vicon_bridge and friends
    "geometry_msgs/msg/PoseWithCovarianceStamped": "keep",  # estimators (amcl, EKF)
    "nav_msgs/msg/Odometry": "keep",                # wheel / visual odometry
    "tf2_msgs/msg/TFMessage": "keep",               # /tf of a robot
}
"""Default policy by source kind: a ROS message type, or a file format (``qtm``, ``csv``,
and any other export: ``drop``)."""


@dataclass(frozen=True)
class HeldRule:
    """The policy of one body and where it came from.

    Attributes:
        policy: ``"drop"`` or ``"keep"``.
        reason: why, e.g. ``"default for nav_msgs/msg/Odometry"`` or
            ``"runs.X.frozen_repeats.A"``.
    """

    policy: str = "drop"
    reason: str = "default for motion capture"

    def __post_init__(self) -> None:
        if self.policy not in POLICIES:
            msg = f"frozen_repeats policy must be one of {', '.join(POLICIES)}, got {self.policy!r}"
            raise ValueError(msg)

    @property
    def drop(self) -> bool:
        return self.policy == "drop"


def held_rule(choice: str | Mapping[str, str] | None, body: str, kind: str,
              where: str = "frozen_repeats") -> HeldRule:
    """The rule of ``body`` from a source of kind ``kind`` (a message type or a format).

    Args:
        choice: None (the default by kind), one policy for every body, or body -> policy
            (bodies not named take the default).
        body: the body's name.
        kind: the source kind, a key of :data:`DEFAULT_POLICY` or a format name.
        where: how the choice is named in the reason (a manifest key or an option).
    """
    if isinstance(choice, str):
        return HeldRule(choice, where)
    if choice is not None and body in choice:
        return HeldRule(choice[body], f"{where}.{body}")
    return HeldRule(DEFAULT_POLICY.get(kind, "drop"), f"default for {kind}")
