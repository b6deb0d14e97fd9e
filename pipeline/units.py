"""The one shared pint registry and the parsing of quantity strings from configs.

Every physical value in a configuration is a string with units ("1.5 MPa", "10 um").
:func:`parse_quantity` turns it into a :class:`pint.Quantity`, checks its dimension
against the one its key declares and checks its range, raising
:class:`pipeline.errors.ConfigError` with one line naming the key, what was expected and
what was given.
"""

from __future__ import annotations

import math
import re
from typing import Any

import pint

from pipeline.errors import ConfigError

# cache_folder=":auto:" keeps the parsed unit definitions in the user cache directory, which
# cuts the registry build from ~0.5 s to ~0.05 s on every command after the first.
ureg = pint.UnitRegistry(cache_folder=":auto:")
ureg.formatter.default_format = "~P"
Q_ = ureg.Quantity

#: Human-readable names of the dimensions keys declare, for error messages.
DIMENSION_NAMES = {
    "[pressure]": "a pressure / elastic modulus",
    "[length]": "a length",
    "[time]": "a time",
    "1/[time]": "a rate or angular frequency",
    "[force]/[length]": "a surface tension (force per length)",
    "[mass]/[length]**3": "a density",
    "[pressure]*[time]": "a dynamic viscosity",
    "[length]/[time]": "a speed",
    "[length]/[time]**2": "an acceleration",
    "[]": "an angle or dimensionless number",
}

EXAMPLES = {
    "[pressure]": "'1.5 MPa'",
    "[length]": "'10 um'",
    "[time]": "'22.5 ms'",
    "1/[time]": "'4 1/s'",
    "[force]/[length]": "'0.022 N/m'",
    "[mass]/[length]**3": "'786 kg/m^3'",
    "[pressure]*[time]": "'1.96 mPa*s'",
    "[length]/[time]": "'6 um/s'",
    "[length]/[time]**2": "'9.8 m/s^2'",
    "[]": "'30 deg'",
}


#: characters people type for units, and what pint reads (micro sign, Greek mu, degree sign)
_SYMBOLS = {"\u00b5": "u", "\u03bc": "u", "\u00b0": " deg", "\u2212": "-", "\u00d7": "*", "\u22c5": "*",
            "\u00b7": "*", "\u00b2": "**2", "\u00b3": "**3", "\u207b\u00b9": "**-1", "\u2126": "ohm"}

_NUMBER_START = re.compile(r"^[+-]?(\d|\.\d)")
#: an exponent: ``**`` or ``^`` followed by a small integer or decimal (``m**3``, ``s^-2``)
_EXPONENT = re.compile(r"(\*\*|\^)\s*([+-]?\(?[+-]?[0-9.]*\)?)")


def normalise(text: str) -> str:
    """The unit symbols people type (``40 µm``, ``40 μm``, ``10°``) in the spelling pint reads."""
    t = text.strip()
    for sym, rep in _SYMBOLS.items():
        t = t.replace(sym, rep)
    return " ".join(t.split())


def screen(key: str, text: str, want: str, example: str) -> None:
    """Refuse spellings that pint would read as another value, or take forever to evaluate.

    ``1,5 MPa`` (a decimal comma: pint reads 15 MPa), ``MPa`` (a bare unit: pint reads 1 MPa)
    and exponent towers such as ``9**9**9 Pa`` (Python evaluates the integer power exactly,
    which does not end) are ConfigErrors, one line each (issue #15 items 4 and 8).
    """
    if "," in text:
        raise ConfigError(f"{key}: {text!r} has a comma; write the decimal point as '.' and no thousands "
                          f"separator (e.g. {example})")
    if not _NUMBER_START.match(text):
        raise ConfigError(f"{key}: expected {want} with units (e.g. {example}), got {text!r}, which is "
                          f"not a quantity (a number with units; a bare unit is not read as 1 of it)")
    exps = list(_EXPONENT.finditer(text))
    for m in exps:
        digits = m.group(2).strip("()+- ")
        if not digits or len(digits.replace(".", "")) > 3:
            raise ConfigError(f"{key}: the exponent in {text!r} is not a small number; write powers of ten "
                              f"as 1e6 (e.g. {example})")
        rest = text[m.end():].lstrip()
        if rest.startswith(("**", "^")):
            raise ConfigError(f"{key}: {text!r} has a tower of exponents; write powers of ten as 1e6 "
                              f"(e.g. {example})")


def _dimension_label(q: pint.Quantity) -> str:
    dim = str(q.dimensionality)
    return "dimensionless" if dim == "dimensionless" else dim


def parse_quantity(key: str, value: Any, dimension: str) -> pint.Quantity:
    """Parse ``value`` (a string with units) for config key ``key``.

    Parameters
    ----------
    key : str
        Dotted config key, used in the error message (``"material.E"``).
    value : str or number
        The configured value.  Plain numbers are accepted only for ``dimension="[]"``.
    dimension : str
        The pint dimensionality the key declares, e.g. ``"[pressure]"``.

    Returns
    -------
    pint.Quantity

    Raises
    ------
    ConfigError
        If the value cannot be parsed or has the wrong dimension.
    """
    want = DIMENSION_NAMES.get(dimension, dimension)
    example = EXAMPLES.get(dimension, "")
    if isinstance(value, bool) or value is None:
        raise ConfigError(f"{key}: expected {want} with units (e.g. {example}), got {value!r}")
    if isinstance(value, (int, float)):
        if dimension == "[]":
            return Q_(float(value), "dimensionless")
        raise ConfigError(
            f"{key}: expected {want} with units (e.g. {example}), got the bare number {value!r}"
        )
    text = normalise(str(value))
    screen(key, text, want, example)
    try:
        q = Q_(text)
    except Exception:  # pint raises several unrelated exception types on bad strings
        raise ConfigError(
            f"{key}: expected {want} with units (e.g. {example}), got {text!r}, which is not a quantity"
        ) from None
    if not isinstance(q, pint.Quantity):
        q = Q_(float(q), "dimensionless")
    try:
        finite = isinstance(q.magnitude, (int, float)) and math.isfinite(float(q.magnitude))
    except OverflowError:
        finite = False
    if not finite:
        raise ConfigError(f"{key}: expected a finite value ({want}), got {text!r}")
    if not q.check(dimension):
        raise ConfigError(
            f"{key}: expected {want} (e.g. {example}), got {text!r} with dimension {_dimension_label(q)}"
        )
    return q


_BOUND = re.compile(r"^(>=|>|<=|<)\s*([-+0-9.eE]+)$")


def in_range(mag: float, rule: str) -> bool:
    """Whether ``mag`` obeys ``rule``: ``">0"``, ``">=2"``, ``"<1"``, ``"[0,0.5]"``, ``"(0,1.2]"``."""
    m = _BOUND.match(rule)
    if m:
        op, x = m.group(1), float(m.group(2))
        return {">": mag > x, ">=": mag >= x, "<": mag < x, "<=": mag <= x}[op]
    if rule.startswith(("[", "(")) and rule.endswith(("]", ")")):
        lo_inc, hi_inc = rule[0] == "[", rule[-1] == "]"
        lo, hi = (float(x) for x in rule[1:-1].split(","))
        return (mag >= lo if lo_inc else mag > lo) and (mag <= hi if hi_inc else mag < hi)
    raise ValueError(f"unknown range rule {rule!r}")  # pragma: no cover - programming error


def describe_range(rule: str) -> str:
    """``">0"`` -> ``"> 0"``, ``"[0,0.5]"`` -> ``"in [0,0.5]"``."""
    m = _BOUND.match(rule)
    return f"{m.group(1)} {m.group(2)}" if m else f"in {rule}"


def check_range(key: str, q: pint.Quantity | float, rule: str, reason: str) -> None:
    """Check ``q`` against a range rule (``">0"``, ``">=0"``, ``"[0,0.5]"``, ``"[0,90)deg"``).

    Raises
    ------
    ConfigError
        Naming the key, the allowed range and its physical reason.
    """
    unit = None
    if isinstance(q, pint.Quantity):
        if rule.endswith("deg"):
            unit = "deg"
            rule = rule[:-3]
        mag = float(q.to(unit).magnitude) if unit else float(q.to_base_units().magnitude)
        shown = f"{q:~P}"
    else:
        mag, shown = float(q), repr(q)
    if not in_range(mag, rule):
        where = describe_range(rule) + (f" {unit}" if unit else "")
        raise ConfigError(f"{key}: must be {where} ({reason}), got {shown}")
