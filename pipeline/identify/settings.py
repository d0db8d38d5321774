"""The identification's split of the runs into training and validation (the ``[identify]``
table itself is parsed when the manifest is loaded: :mod:`pipeline.core.settings_identify`)."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

from pipeline.core.settings_identify import IdentifySettings
from pipeline.core.stages import MOTION_KINDS


@dataclass(frozen=True)
class Split:
    """Training and validation runs, in manifest order."""

    training: tuple[str, ...]
    validation: tuple[str, ...]


def split_runs(settings: IdentifySettings, kinds: Mapping[str, str],
               vehicle_sets: Mapping[str, tuple[str, ...]]) -> Split:
    """The runs that train and validate.

    Args:
        kinds: run -> kind, every run of the campaign in manifest order.
        vehicle_sets: run -> the vehicles of its modules (motion runs).

    Default: per run kind and vehicle set, the last run is held out for validation when
    the group has at least two runs; the rest train. The given lists were checked against
    the runs when the manifest was loaded
    (:func:`pipeline.core.settings_identify.check_identify_runs`).
    """
    motion = [r for r, k in kinds.items() if k in MOTION_KINDS]
    if settings.validation is not None:
        validation = list(settings.validation)
    elif settings.training is not None:
        validation = [r for r in motion if r not in settings.training]
    else:
        groups: dict[tuple[str, tuple[str, ...]], list[str]] = {}
        for r in motion:
            groups.setdefault((kinds[r], vehicle_sets.get(r, ())), []).append(r)
        validation = [g[-1] for g in groups.values() if len(g) >= 2]
    training = list(settings.training) if settings.training is not None else \
        [r for r in motion if r not in validation]
    if not training:
        raise settings.fail("training", "no training run: nothing to fit")
    return Split(tuple(r for r in motion if r in training),
                 tuple(r for r in motion if r in validation))

