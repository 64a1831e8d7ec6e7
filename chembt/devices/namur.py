"""The NAMUR wire format of IKA devices, byte by byte, shared by the driver and the emulator.

Commands are upper case, a space separates a parameter, and a command ends with space,
CR, LF. Reads answer ``<value> <channel>`` (``23.5 1``); real devices end the reply with
or without the space before CR LF, so both are accepted. Watchdog commands carry their
value after an ``@`` with no space (``OUT_WD1@30``). Set, START and STOP commands get no
reply and unknown commands are silent. Link settings: 9600 baud, 7 data bits, even
parity, 1 stop bit.
"""

from __future__ import annotations

from chembt.devices.settings import SerialSettings

TERMINATOR = b" \r\n"
LINE_END = b"\n"
SETTINGS = SerialSettings(baudrate=9600, bytesize=7, parity="E", stopbits=1, timeout_s=1.0)

# channel numbers of the process values (IN_PV_n) and setpoints (IN_SP_n, OUT_SP_n)
PROBE, PLATE, SAFETY, SPEED, VISCOSITY, WEIGHT = 1, 2, 3, 4, 5, 90
HEATER, MOTOR = 1, 4
TEMPERATURE_RANGE_C = (0.0, 340.0)
SPEED_RANGE_RPM = (50.0, 1700.0)  # a speed setpoint; 0 is allowed only as a watchdog safe value
WATCHDOG_RANGE_S = (20, 1500)

# STATUS_90 bits of the built-in scale
STATUS_STABLE, STATUS_TARE_DONE, STATUS_SCALE_ON, STATUS_OVERLOAD, STATUS_POWER_ON = 0, 3, 4, 9, 10
MAX_LINE = 80


def format_number(value: float) -> str:
    """A parameter as the device reads it: decimal point, no exponent, no needless zeros."""
    text = f"{float(value):.1f}"
    return text[:-2] if text.endswith(".0") else text


def command(name: str, *params: float | str) -> bytes:
    """``command("OUT_SP_1", 60)`` -> ``b"OUT_SP_1 60 \\r\\n"``; ``@`` commands keep their value attached."""
    if name.endswith("@"):
        text = name + "".join(format_number(p) if not isinstance(p, str) else p for p in params)
    else:
        text = " ".join([name, *(format_number(p) if not isinstance(p, str) else p for p in params)])
    data = text.encode("ascii") + TERMINATOR
    if len(data) > MAX_LINE:
        raise ValueError(f"NAMUR command longer than {MAX_LINE} characters: {text!r}")
    return data


def _text(raw: bytes) -> str:
    """The reply without its line end; non-ASCII bytes are an unreadable reply (ValueError)."""
    text = raw.decode("ascii")
    if not text.endswith("\n"):
        raise ValueError("reply does not end with CR LF")
    return text.rstrip("\r\n").rstrip(" ")


def parse_value(raw: bytes, channel: int) -> float:
    """``b"23.5 1 \\r\\n"`` or ``b"23.5 1\\r\\n"`` -> 23.5, checking that it answers ``channel``."""
    parts = _text(raw).split(" ")
    if len(parts) != 2:
        raise ValueError(f"expected '<value> {channel}'")
    if parts[1] != str(channel):
        raise ValueError(f"reply is for channel {parts[1]}, not {channel}")
    return float(parts[0])


def parse_echo(raw: bytes) -> float:
    """The echo of a watchdog safe value: ``b"50.0\\r\\n"`` (some firmware adds the channel)."""
    parts = _text(raw).split(" ")
    if not 1 <= len(parts) <= 2:
        raise ValueError("expected '<value>'")
    return float(parts[0])


def parse_text(raw: bytes, command: str | None = None) -> str:
    """A name or version reply such as ``b"IKARET\\r\\n"``; the command itself coming back
    (a port looped back, or a modem echoing) is not an answer."""
    text = _text(raw)
    if not text or not text.isprintable():
        raise ValueError("empty or unprintable text")
    if command is not None and text == command:
        raise ValueError("the port echoed the command back")
    return text


def parse_status(raw: bytes) -> int:
    """``b"1041 90\\r\\n"`` -> 1041 (the scale's status word)."""
    value = parse_value(raw, WEIGHT)
    if value != int(value) or value < 0:
        raise ValueError("status word is not a non-negative integer")
    return int(value)


def split_command(line: bytes) -> tuple[str, list[str]] | None:
    """What a device makes of one received line: (name, parameters), or None if unreadable."""
    try:
        text = line.decode("ascii").strip()
    except UnicodeDecodeError:
        return None
    if not text:
        return None
    words = text.split()
    name, params = words[0], words[1:]
    if "@" in name:
        at = name.index("@")
        name, attached = name[: at + 1], name[at + 1 :]
        params = ([attached] if attached else []) + params
    return name, params


def value_reply(value: float, channel: int, space_before_crlf: bool = True) -> bytes:
    """A device's answer to ``IN_PV_n`` / ``IN_SP_n``."""
    return f"{float(value):.1f} {channel}".encode("ascii") + (TERMINATOR if space_before_crlf else b"\r\n")


def text_reply(text: str, space_before_crlf: bool = True) -> bytes:
    return text.encode("ascii") + (TERMINATOR if space_before_crlf else b"\r\n")


def status_reply(word: int, space_before_crlf: bool = True) -> bytes:
    """The scale's answer to ``STATUS_90``: ``b"1041 90 \\r\\n"``."""
    return f"{int(word)} {WEIGHT}".encode("ascii") + (TERMINATOR if space_before_crlf else b"\r\n")
