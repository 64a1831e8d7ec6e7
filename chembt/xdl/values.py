"""What an XDL attribute may hold, and how its text becomes a typed value.

Each step attribute is declared with a kind (a quantity kind of :mod:`chembt.units`, or
one of the non-quantity kinds below), a default and whether it is mandatory. Conversion
raises :class:`ValueProblem` with the reference implementation's wording
(``Step: Value "v" does not match "prop" prop limit.``) and a hint of the expected form,
so that a chemist learns both what is wrong and what to write instead.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from typing import Any

from chembt.units import STANDARD_UNITS, Quantity, UnitError, example, parse_quantity

# Non-quantity kinds. Quantity kinds are the keys of chembt.units.STANDARD_UNITS.
VESSEL = "vessel"  # id declared in <Hardware>
REAGENT = "reagent"  # name declared in <Reagents>
TEXT = "text"
BOOL = "bool"
INT = "int"  # a whole number >= 0
NUMBER = "number"  # a plain number, e.g. a pump speed or a pH
AMOUNT = "amount"  # mass, volume, moles or equivalents, optionally "per eq"
VOLUME_OR_ALL = "volume_or_all"  # a volume, or "all"
STIR_MODE = "stir_mode"  # a bool, or "solvent" (WashSolid: stir only while solvent is in)
FRACTION = "fraction"  # a relative change: 0.02 or "2 %"

# Lowest physically possible value per quantity kind (None: no bound).
_LOWER_BOUNDS = {
    "volume": 0.0,
    "mass": 0.0,
    "time": 0.0,
    "speed": 0.0,
    "pressure": 0.0,
    "amount": 0.0,
    "equivalents": 0.0,
    "temperature": -273.15,
}

_HINTS = {
    VESSEL: "a vessel id declared in <Hardware>",
    REAGENT: "a reagent name declared in <Reagents>",
    TEXT: "text",
    BOOL: '"true" or "false"',
    INT: 'a whole number such as "3"',
    NUMBER: 'a number such as "2.5"',
    AMOUNT: 'an amount such as "5 g", "10 mL", "2 mmol", "1.5 eq" or "5 mL/eq"',
    VOLUME_OR_ALL: 'a volume such as "10 mL", or "all"',
    STIR_MODE: '"true", "false" or "solvent"',
    FRACTION: 'a relative change such as "0.02" or "2 %"',
}


class ValueProblem(ValueError):
    """An attribute value that does not fit its declared kind; the message is user-facing."""


@dataclass(frozen=True)
class Amount:
    """How much of something: a value in the standard unit of ``kind``.

    ``kind`` is "mass" (g), "volume" (mL), "amount" (mmol) or "equivalents" (eq);
    ``per_equivalent`` is True for blueprint amounts such as "5 mL/eq", which scale
    with the blueprint's equivalence reference.
    """

    value: float
    kind: str
    per_equivalent: bool = False

    def __str__(self) -> str:
        text = f"{self.value:g} {STANDARD_UNITS[self.kind]}"
        return text + "/eq" if self.per_equivalent else text


ALL = "all"  # Transfer volume="all"


def hint(kind: str) -> str:
    """The expected form of a kind, for error messages."""
    if kind in _HINTS:
        return _HINTS[kind]
    return f"a {kind} such as {example(kind)}"


def _limit_problem(step: str, prop: str, text: str, kind: str, extra: str = "") -> ValueProblem:
    message = f'{step}: Value "{text}" does not match "{prop}" prop limit. Expected {hint(kind)}'
    return ValueProblem(message + (f" ({extra})." if extra else "."))


def parse_bool(text: str) -> bool | None:
    lowered = text.strip().lower()
    if lowered in ("true", "1", "yes"):
        return True
    if lowered in ("false", "0", "no"):
        return False
    return None


def _parse_amount(text: str) -> Amount:
    body = text.strip()
    per_eq = False
    match = re.match(r"^(.*?)\s*/\s*(?:eq|equiv|equivalents?)\.?$", body)
    if match:
        body, per_eq = match.group(1), True
    for kind in ("mass", "volume", "amount", "equivalents"):
        try:
            quantity = parse_quantity(body, kind)
        except UnitError:
            continue
        if re.fullmatch(r"\s*[-+]?[\d.eE+-]+\s*", body):
            continue  # a bare number says nothing about what kind of amount it is
        return Amount(quantity.value, kind, per_eq)
    raise UnitError(text)


def convert(step: str, prop: str, text: str, kind: str, choices: tuple[str, ...] = ()) -> Any:
    """The typed value of attribute ``prop`` of ``step`` written as ``text``.

    ``choices``: the only values a text attribute may take (matched ignoring case).
    """
    raw = text.strip()
    if kind in (VESSEL, REAGENT, TEXT):
        if kind != TEXT and not raw:
            raise _limit_problem(step, prop, text, kind)
        if choices:
            folded = {choice.casefold(): choice for choice in choices}
            if raw.casefold() not in folded:
                listed = (
                    ", ".join(f'"{c}"' for c in choices[:-1]) + f' or "{choices[-1]}"'
                    if len(choices) > 1
                    else f'"{choices[0]}"'
                )
                raise ValueProblem(
                    f'{step}: Value "{text}" does not match "{prop}" prop limit. Expecting one of {listed}.'
                )
            return folded[raw.casefold()]
        return raw
    if kind == BOOL:
        value = parse_bool(raw)
        if value is None:
            raise _limit_problem(step, prop, text, kind)
        return value
    if kind == STIR_MODE:
        if raw.lower() == "solvent":
            return "solvent"
        value = parse_bool(raw)
        if value is None:
            raise _limit_problem(step, prop, text, kind)
        return value
    if kind == INT:
        try:
            number = float(raw)
        except ValueError:
            raise _limit_problem(step, prop, text, kind) from None
        if not math.isfinite(number) or number != int(number) or number < 0:
            raise _limit_problem(step, prop, text, kind, "a whole number, not negative")
        return int(number)
    if kind == NUMBER:
        match = re.match(r"^([-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)\s*(?:[A-Za-z/]+)?$", raw)
        if not match or not math.isfinite(float(match.group(1))):
            raise _limit_problem(step, prop, text, kind)
        return float(match.group(1))
    if kind == FRACTION:
        match = re.match(r"^((?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)\s*(%?)$", raw)
        if not match:
            raise _limit_problem(step, prop, text, kind)
        fraction = float(match.group(1)) / (100.0 if match.group(2) else 1.0)
        if not math.isfinite(fraction) or fraction > 1.0:
            raise _limit_problem(step, prop, text, kind, "between 0 and 1, or 0 % and 100 %")
        return fraction
    if kind == VOLUME_OR_ALL:
        if raw.lower() == ALL:
            return ALL
        kind = "volume"
    if kind == AMOUNT:
        try:
            amount = _parse_amount(raw)
        except UnitError:
            raise _limit_problem(step, prop, text, AMOUNT) from None
        if amount.value < 0:
            raise _limit_problem(step, prop, text, AMOUNT, "it cannot be negative")
        return amount
    if kind in STANDARD_UNITS:
        try:
            quantity: Quantity = parse_quantity(raw, kind)
        except UnitError as exc:
            detail = str(exc)
            extra = detail[detail.index("(") + 1 : -1] if "(unit" in detail else ""
            raise _limit_problem(step, prop, text, kind, extra) from None
        bound = _LOWER_BOUNDS.get(kind)
        if bound is not None and quantity.value < bound - 1e-9:
            why = "below absolute zero" if kind == "temperature" else "it cannot be negative"
            raise _limit_problem(step, prop, text, kind, why)
        return quantity.value
    raise KeyError(kind)


def format_value(value: Any, kind: str) -> str:
    """A normalised value as ``describe()`` prints it: standard units, no trailing zeros."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if kind == FRACTION and isinstance(value, float):
        return f"{value * 100:g} %"
    if isinstance(value, float) and kind in STANDARD_UNITS:
        return f"{value:g} {STANDARD_UNITS[kind]}"
    if isinstance(value, float):
        return f"{value:g}"
    if isinstance(value, str) and (" " in value or not value):
        return f'"{value}"'
    return str(value)
