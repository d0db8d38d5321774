"""Force units and the unit a column name states.

``N``, ``kgf``, ``gf``, ``lbf`` and ``ozf`` (kilogram-, gram-, pound- and ounce-force, with
g = 9.80665 m/s^2). A column name states its unit in brackets or parentheses (``Thrust
(kgf)``, ``Force [N]``, ``weight[g]``, ``Thrust (ozf)``) or as a last word after ``_``, space
or ``-`` (``thrust_N``, ``thrust lbf``); a name that states no unit gives None: the unit is
never guessed. Mass units in a force column (``weight[g]``, ``Thrust (kg)``) are read as the
force of that mass (a load-cell scale in grams shows grams-force).
"""

from __future__ import annotations

import re

from model.params import G_STANDARD

G0 = G_STANDARD  #: standard gravity, m/s^2 (defined once, in model.params)
FORCE_UNITS: dict[str, float] = {
    "N": 1.0,
    "kgf": G0,
    "gf": G0 / 1000.0,
    "lbf": 0.45359237 * G0,
    "ozf": 0.028349523125 * G0,
}  #: N per unit

# spelling (lower case, no spaces, dots, hyphens or underscores) -> unit
_SPELLINGS = {
    "n": "N", "newton": "N", "newtons": "N",
    "kgf": "kgf", "kg": "kgf", "kgforce": "kgf", "kilogram": "kgf", "kilograms": "kgf",
    "kilogramforce": "kgf", "kp": "kgf",
    "gf": "gf", "g": "gf", "gram": "gf", "grams": "gf", "gramforce": "gf", "gramsforce": "gf",
    "lbf": "lbf", "lb": "lbf", "lbs": "lbf", "poundforce": "lbf", "pound": "lbf",
    "pounds": "lbf",
    "ozf": "ozf", "oz": "ozf", "ounceforce": "ozf", "ounce": "ozf", "ounces": "ozf",
}


def _norm(text: str) -> str:
    return re.sub(r"[\s._\-]", "", text.lower())


def force_unit_from_name(column: str) -> str | None:
    """The force unit a column name states (``Force (Kg f)`` -> ``kgf``), or None.

    The unit is taken from the last bracketed or parenthesised part of the name, else from
    its last word after ``_``, space or ``-`` (only when the name has more than one word).
    """
    name = str(column).strip()
    inside = re.findall(r"[\[(]([^\])]*)[\])]", name)
    if inside:
        return _SPELLINGS.get(_norm(inside[-1]))
    words = [w for w in re.split(r"[\s_\-]+", name) if w]
    if len(words) == 1:  # a name that is a unit: only the explicit force spellings
        return _SPELLINGS.get(_norm(name)) if _norm(name) in ("kgf", "gf", "lbf", "ozf") \
            else None
    if len(words) > 1:
        if _norm(words[-1]) in ("f", "force"):  # "Kg f", "kg force" in two words
            joined = _SPELLINGS.get(_norm(words[-2]) + "f")
            if joined is not None:
                return joined
        return _SPELLINGS.get(_norm(words[-1]))
    return None
