"""SI unit strings of core/ports.py as FMI 2.0 unit definitions (modelDescription.xml `<UnitDefinitions>`).

Unit strings follow the FMI/Modelica syntax used by core/ports.py: factors joined by ".", one optional "/"
for a denominator, an exponent written after the symbol ("m2", "s-2", "kg0.5"); "1" is dimensionless.

    unit string  ->  exponents of the SI base units (kg, m, s, A, K, mol, cd) and of rad

FMI 2.0 declares BaseUnit exponents as integers; a unit with a fractional exponent (the modal coordinate's
kg0.5.m) is declared by name only, without a BaseUnit element (allowed by the standard).
"""
from __future__ import annotations

import re
from fractions import Fraction
from xml.etree.ElementTree import Element, SubElement

BASE = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")

# Derived SI units as exponents of BASE.
_SYMBOLS: dict[str, dict[str, int]] = {
    "kg": {"kg": 1}, "m": {"m": 1}, "s": {"s": 1}, "A": {"A": 1}, "K": {"K": 1}, "mol": {"mol": 1},
    "cd": {"cd": 1}, "rad": {"rad": 1},
    "N": {"kg": 1, "m": 1, "s": -2},
    "Pa": {"kg": 1, "m": -1, "s": -2},
    "J": {"kg": 1, "m": 2, "s": -2},
    "W": {"kg": 1, "m": 2, "s": -3},
    "C": {"s": 1, "A": 1},
    "V": {"kg": 1, "m": 2, "s": -3, "A": -1},
    "F": {"kg": -1, "m": -2, "s": 4, "A": 2},
    "Hz": {"s": -1},
}

_FACTOR = re.compile(r"([A-Za-z]+)(-?\d+(?:\.\d+)?)?(\.(?=.)|$)")


class UnitError(ValueError):
    """A unit string that this module cannot read; the message names it."""


def base_exponents(unit: str) -> dict[str, Fraction]:
    """Exponents of the SI base units (and rad) of `unit`, e.g. "N.m" -> {kg: 1, m: 2, s: -2}."""
    if unit == "1":
        return {}
    parts = unit.split("/")
    if len(parts) > 2 or not all(parts):
        raise UnitError(f"unit {unit!r}: expected 'a.b/c.d' with at most one '/'")
    total: dict[str, Fraction] = {}
    for sign, part in zip((1, -1), parts):
        pos = 0
        while pos < len(part):
            match = _FACTOR.match(part, pos)
            if match is None or match.group(1) not in _SYMBOLS:
                raise UnitError(f"unit {unit!r}: cannot read {part[pos:]!r} (known symbols: {sorted(_SYMBOLS)})")
            power = Fraction(match.group(2) or "1") * sign
            for base, k in _SYMBOLS[match.group(1)].items():
                total[base] = total.get(base, Fraction(0)) + power * k
            pos = match.end()
    return {b: e for b, e in total.items() if e != 0}


def unit_definitions(units) -> Element:
    """`<UnitDefinitions>` with one `<Unit>` per distinct unit string (sorted), BaseUnit where exponents are integers."""
    root = Element("UnitDefinitions")
    for unit in sorted(set(units)):
        node = SubElement(root, "Unit", name=unit)
        exponents = base_exponents(unit)
        if all(e.denominator == 1 for e in exponents.values()):
            SubElement(node, "BaseUnit", {b: str(int(e)) for b, e in exponents.items()})
    return root
