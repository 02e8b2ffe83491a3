"""Quantities with units in text: '40um', '2.5 kN/mm', '20deg', '3000rpm' -> the parameter's SI value.

A parameter declares its SI unit (`jaxgear.params`: 'm', 'N/m', 'rad', 'N m/rad', 'kg m^2',
...). A value written with a unit is accepted when that unit has the same dimension as the
declared one: each factor is a base symbol (m, g, s, N, rad) with an optional SI prefix
(n, u or µ, m, c, k, M, G) and an optional integer power (`^2`), factors are separated by
spaces, `*` or `·`, and everything after one `/` divides. Two named units convert besides the
prefixes: deg (pi/180 rad) and rpm (2 pi / 60 rad/s). Any other unit is refused.
"""

from __future__ import annotations

import math
import re
from decimal import Decimal, InvalidOperation

__all__ = ["UnitError", "split_quantity", "to_si"]

# base symbol -> (power of ten to SI, other factor to SI, dimension exponents over (m, kg, s, N, rad)); the
# powers of ten are kept apart and applied in decimal, so that '40um' is the float 40e-6 exactly.
_BASES = {
    "m": (0, 1.0, (1, 0, 0, 0, 0)),
    "g": (-3, 1.0, (0, 1, 0, 0, 0)),
    "s": (0, 1.0, (0, 0, 1, 0, 0)),
    "N": (0, 1.0, (0, 0, 0, 1, 0)),
    "rad": (0, 1.0, (0, 0, 0, 0, 1)),
    "deg": (0, math.pi / 180.0, (0, 0, 0, 0, 1)),
    "rpm": (0, 2.0 * math.pi / 60.0, (0, 0, -1, 0, 1)),
}
_PREFIXES = {"n": -9, "u": -6, "µ": -6, "μ": -6, "m": -3, "c": -2, "k": 3, "M": 6, "G": 9}
_NUMBER = re.compile(r"\s*([+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?|[+-]?inf(?:inity)?|nan)\s*(.*)$", re.IGNORECASE)
_FACTOR = re.compile(r"^(.+?)(?:\^([+-]?\d+))?$")


class UnitError(ValueError):
    """A unit that is not one, or not of the declared dimension (the message says which)."""


def split_quantity(text: str) -> tuple[str, str]:
    """'40 um' -> ('40', 'um'); a text that does not start with a number -> ('', text)."""
    match = _NUMBER.match(text)
    if match is None or (match.group(2) and not match.group(2)[0].isalpha()):  # '4,5e-5' is no number with a unit
        return "", text.strip()
    return match.group(1), match.group(2).strip()


def _symbol(token: str) -> tuple[int, float, tuple[int, ...]]:
    if token in _BASES:
        return _BASES[token]
    if len(token) > 1 and token[0] in _PREFIXES and token[1:] in _BASES and token[1:] not in ("deg", "rpm"):
        ten, factor, dim = _BASES[token[1:]]
        return _PREFIXES[token[0]] + ten, factor, dim
    raise UnitError(f"'{token}' is not a unit")


def _parse(unit: str) -> tuple[int, float, tuple[int, ...]]:
    """(power of ten, other factor, dimension) of a unit expression; '', '-' and '1' are a pure number."""
    unit = unit.strip()
    ten, factor, dim = 0, 1.0, [0, 0, 0, 0, 0]
    if unit in ("", "-", "1"):
        return ten, factor, tuple(dim)
    head, _, tail = unit.partition("/")
    if "/" in tail:
        raise UnitError(f"'{unit}' has more than one '/'")
    for part, sign in ((head, 1), (tail, -1)):
        tokens = [t for t in re.split(r"[\s*·]+", part) if t]
        if sign == -1 and "/" in unit and not tokens:
            raise UnitError(f"'{unit}' divides by nothing")
        if tokens == ["1"] and sign == 1:  # '1/s'
            continue
        for token in tokens:
            match = _FACTOR.match(token)
            t, f, d = _symbol(match.group(1))
            power = int(match.group(2) or 1) * sign
            ten += t * power
            factor *= f ** power
            dim = [a + power * b for a, b in zip(dim, d)]
    return ten, factor, tuple(dim)


def to_si(number: str, unit: str, declared: str) -> float:
    """The number `number` (text) given in `unit`, in the `declared` SI unit of its parameter.

    `UnitError` (one line) for a unit that is not one or whose dimension is not the declared one's.
    """
    ten, factor, dim = _parse(unit)
    ten0, factor0, want = _parse(declared)
    if dim != want:
        raise UnitError(f"'{unit}' is not a unit of {declared if declared not in ('', '-', '1') else 'a pure number'}")
    try:
        value = float(Decimal(number).scaleb(ten - ten0))
    except InvalidOperation:
        raise UnitError(f"'{number}' is not a number") from None
    ratio = factor / factor0
    return value if ratio == 1.0 else value * ratio
