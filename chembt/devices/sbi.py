"""The Sartorius SBI wire format, shared by the Entris driver and its emulator.

A command is ESC and a letter (``ESC P`` print, ``ESC T`` tare and zero, ``ESC U`` tare,
``ESC V`` zero, ``ESC S`` restart, ``ESC O`` / ``ESC R`` lock / unlock the keys,
``ESC x1_`` / ``x2_`` / ``x3_`` model, serial number, software version); CR LF after it is
optional. A reading is 16 characters (sign, space, 8-character value right justified,
space, 3-character unit that is blank while the balance is unstable, CR, LF) or 22 with a
6-character identifier first (``N`` net, ``G`` gross, ``Stat`` for a state line). The value
field may read High, Low, Cal, Err or ``--`` instead of a number.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from chembt.devices.settings import SerialSettings

ESC = b"\x1b"
CRLF = b"\r\n"
# Factory settings were not confirmed (facts.md); 9600 7O1 is what the Entris manual's
# table lists first. Every layout can override them.
SETTINGS = SerialSettings(baudrate=9600, bytesize=7, parity="O", stopbits=1, timeout_s=1.0)

COMMANDS = {
    "print": b"P",
    "tare_zero": b"T",
    "tare": b"U",
    "zero": b"V",
    "restart": b"S",
    "lock": b"O",
    "unlock": b"R",
    "model": b"x1_",
    "serial": b"x2_",
    "software": b"x3_",
}
REPLYING = {"print", "model", "serial", "software"}
# value field word -> Reading.status
STATES = {"High": "overload", "Low": "underload", "Err": "error", "Cal": "calibrating", "--": "no_value"}
WORDS = {status: word for word, status in STATES.items()}


def command(name: str, crlf: bool = True) -> bytes:
    """``command("print")`` -> ``b"\\x1bP\\r\\n"``."""
    return ESC + COMMANDS[name] + (CRLF if crlf else b"")


@dataclass(frozen=True)
class BalanceLine:
    """One parsed reading line."""

    value: float  # NaN when the value field holds a state word
    unit: str  # "" while unstable
    stable: bool
    status: str  # "ok" or one of STATES' values
    identifier: str = ""


def format_reading(
    value: float,
    unit: str = "g",
    stable: bool = True,
    status: str = "ok",
    decimals: int = 2,
    identifier: str | None = None,
) -> bytes:
    """The balance's print line: 16 characters, or 22 with ``identifier`` (e.g. "N")."""
    if status != "ok":
        sign, field, unit_field = " ", WORDS.get(status, "Err"), "   "
        if identifier is not None:
            identifier = "Stat"
    else:
        sign = "-" if value < 0 else "+"
        field = f"{abs(value):.{decimals}f}"
        unit_field = f"{unit:<3}" if stable else "   "
    if len(field) > 8:
        raise ValueError(f"value {value!r} does not fit the 8-character field")
    line = f"{sign} {field:>8} {unit_field}".encode("ascii") + CRLF
    if identifier is not None:
        line = f"{identifier:<6}".encode("ascii") + line
    return line


def parse_reading(raw: bytes) -> BalanceLine:
    """Parse a 16- or 22-character print line; anything else is a ValueError."""
    text = raw.decode("ascii")
    if len(text) not in (16, 22) or not text.endswith("\r\n"):
        raise ValueError(f"a reading has 16 or 22 characters ending in CR LF, got {len(text)}")
    identifier = ""
    if len(text) == 22:
        identifier, text = text[:6].strip(), text[6:]
    sign, gap1, field, gap2, unit = text[0], text[1], text[2:10].strip(), text[10], text[11:14].strip()
    if sign not in "+- " or gap1 != " " or gap2 != " ":
        raise ValueError("sign or separators out of place")
    if field in STATES:
        return BalanceLine(math.nan, "", False, STATES[field], identifier)
    if not field or any(c not in "0123456789." for c in field) or field.count(".") > 1:
        raise ValueError(f"value field {field!r} is not a number")
    if unit and not unit.isalpha() and unit not in ("%", "o"):
        raise ValueError(f"unit field {unit!r} is not a unit")
    value = float(field) * (-1.0 if sign == "-" else 1.0)
    return BalanceLine(value, unit, bool(unit), "ok", identifier)


def format_text(text: str) -> bytes:
    """An identity reply (model, serial number, software version)."""
    return text.encode("ascii") + CRLF


def parse_text(raw: bytes) -> str:
    text = raw.decode("ascii")
    if not text.endswith("\r\n"):
        raise ValueError("reply does not end with CR LF")
    text = text[:-2].strip()
    if not text or not text.isprintable():
        raise ValueError("empty or unprintable text")
    return text


def split_commands(buffer: bytearray) -> list[str]:
    """Take every complete command off the front of ``buffer`` (what the balance reads).

    Bytes outside a command (CR, LF, noise) are skipped; an incomplete command stays in the
    buffer for the next read.
    """
    by_code = {code: name for name, code in COMMANDS.items()}
    found: list[str] = []
    while buffer:
        start = buffer.find(ESC)
        if start < 0:
            buffer.clear()
            break
        del buffer[:start]
        if len(buffer) < 2:
            break
        if buffer[1:2] == b"x":
            if len(buffer) < 4:
                break
            code = bytes(buffer[1:4])
            del buffer[:4]
        else:
            code = bytes(buffer[1:2])
            del buffer[:2]
        if code in by_code:
            found.append(by_code[code])
    return found
