"""Force units and the unit a column name states.

``N``, ``mN``, ``kgf``, ``gf``, ``lbf`` and ``ozf`` (millinewtons; kilogram-, gram-, pound-
and ounce-force, with g = 9.80665 m/s^2). A column name states its unit in brackets or
parentheses (``Thrust (kgf)``, ``Force [N]``, ``weight[g]``, ``Thrust (ozf)``) or as a last
word after ``_``, space or ``-`` (``thrust_N``, ``thrust lbf``, ``cell1_g``, ``load_mN``); a
name that states no unit gives None: the unit is never guessed. Mass units in a force column
(``weight[g]``, ``Thrust (kg)``) are read as the force of that mass (a load-cell scale in
grams shows grams-force). A bracket that holds no force unit (``Torque (N·m)``, ``Current (A)``)
states none.

:func:`unit_contradiction` is the one check every reader of a force column makes: a unit its
name states against the unit the user declared (manifest key or command-line option).
"""

from __future__ import annotations

import re
from collections.abc import Iterable

from model.params import G_STANDARD

G0 = G_STANDARD  #: standard gravity, m/s^2 (defined once, in model.params)
FORCE_UNITS: dict[str, float] = {
    "N": 1.0,
    "mN": 1.0e-3,
    "kgf": G0,
    "gf": G0 / 1000.0,
    "lbf": 0.45359237 * G0,
    "ozf": 0.028349523125 * G0,
}  #: N per unit
#: how a message names each unit
UNIT_WORDS: dict[str, str] = {
    "N": "newtons", "mN": "millinewtons", "kgf": "kilograms-force", "gf": "grams-force",
    "lbf": "pounds-force", "ozf": "ounces-force",
}

# spelling (lower case, no spaces, dots, hyphens or underscores) -> unit
_SPELLINGS = {
    "n": "N", "newton": "N", "newtons": "N",
    "mn": "mN", "millinewton": "mN", "millinewtons": "mN",
    "kgf": "kgf", "kg": "kgf", "kgforce": "kgf", "kilogram": "kgf", "kilograms": "kgf",
    "kilogramforce": "kgf", "kp": "kgf",
    "gf": "gf", "g": "gf", "gram": "gf", "grams": "gf", "gramforce": "gf", "gramsforce": "gf",
    "lbf": "lbf", "lb": "lbf", "lbs": "lbf", "poundforce": "lbf", "pound": "lbf",
    "pounds": "lbf",
    "ozf": "ozf", "oz": "ozf", "ounceforce": "ozf", "ounce": "ozf", "ounces": "ozf",
}


def _norm(text: str) -> str:
    return re.sub(r"[\s._\-]", "", text.lower())


def _spelled(text: str) -> str | None:
    """The unit one part of a name spells, case aside except for the prefix of ``mN``:
    ``MN`` is meganewtons, never a load cell's unit, so it states none."""
    word = _norm(text)
    if word == "mn" and text.strip()[:1] == "M":
        return None
    return _SPELLINGS.get(word)


def force_unit_from_name(column: str) -> str | None:
    """The force unit a column name states (``Force (Kg f)`` -> ``kgf``), or None.

    The unit is taken from the last bracketed or parenthesised part of the name that is a
    force unit (``Thrust [N] (filtered)`` -> ``N``), else from its last word after ``_``,
    space or ``-`` (only when the name has more than one word). A name with brackets none of
    which holds a force unit (``Torque (N·m)``) states none.
    """
    name = str(column).replace("\ufeff", "").strip()
    inside = re.findall(r"[\[(]([^\])]*)[\])]", name)
    if inside:
        units = [_spelled(part) for part in inside]
        return next((u for u in reversed(units) if u is not None), None)
    words = [w for w in re.split(r"[\s_\-]+", name) if w]
    if len(words) == 1:  # a name that is a unit: only the explicit force spellings
        return _SPELLINGS.get(_norm(name)) if _norm(name) in ("kgf", "gf", "lbf", "ozf") \
            else None
    if len(words) > 1:
        if _norm(words[-1]) in ("f", "force"):  # "Kg f", "kg force" in two words
            joined = _SPELLINGS.get(_norm(words[-2]) + "f")
            if joined is not None:
                return joined
        return _spelled(words[-1])
    return None


def unit_contradiction(columns: Iterable[str], declared: str, declared_by: str,
                       remedy: str) -> str | None:
    """The message for the first force column whose name states a unit other than
    ``declared``, or None when every name agrees or states none.

    Args:
        columns: the force columns' names, as in the file.
        declared: the unit the columns are read in (a key of :data:`FORCE_UNITS`; raw
            ``counts`` are scaled by the user's own factor and never contradict a name).
        declared_by: what declared it, as the user wrote it (``loadcell.units = "N"``,
            ``--force-unit N``).
        remedy: what to do, with ``{unit}`` for the unit the name states
            (``set units = "{unit}" or rename the column``).
    """
    if declared not in FORCE_UNITS:
        return None
    for column in columns:
        stated = force_unit_from_name(column)
        if stated is not None and stated != declared:
            return (f"column {str(column)!r} states {UNIT_WORDS[stated]} ({stated}) but "
                    f"{declared_by} declares {UNIT_WORDS[declared]}; "
                    f"{remedy.format(unit=stated)}")
    return None


def unit_note(columns: Iterable[str], unit: str, declare: str) -> str | None:
    """For the provenance when no unit was declared, what the force columns were read in
    and why: ``"column 'weight[g]' read in grams-force (gf), the unit its name states (no
    unit declared)"``, or the default N when no name states a unit (``declare``: the key or
    option that would declare one, ``loadcell.units``); None when the names state another
    unit than ``unit`` or differ (those are errors elsewhere)."""
    names = [str(c) for c in columns]
    if not names or unit not in FORCE_UNITS:
        return None
    stated = {force_unit_from_name(c) for c in names}
    one = len(names) == 1
    which = ("column " if one else "columns ") + ", ".join(repr(c) for c in names)
    if stated == {unit}:
        whose = "its name states" if one else "their names state"
        return f"{which} read in {UNIT_WORDS[unit]} ({unit}), the unit {whose} (no unit declared)"
    if stated == {None}:
        whose = "its name states" if one else "their names state"
        return (f"{which} read in {UNIT_WORDS[unit]} ({unit}), the default: {whose} no unit "
                f"and {declare} is not set")
    return None
