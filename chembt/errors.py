"""Errors that users see, each naming the place it comes from.

Every error a user can cause is a :class:`ChembtError`; the command line turns it into a
message and an exit code (2 bad input, 3 no plan, 4 aborted safely) and never prints a
traceback for it.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Location:
    """Where a problem is: a file with line and column, or a key path in a layout."""

    file: str | None = None
    line: int | None = None
    column: int | None = None
    key: str | None = None

    def __str__(self) -> str:
        parts = [self.file or "<input>"]
        if self.line is not None:
            parts.append(str(self.line))
            if self.column is not None:
                parts.append(str(self.column))
        text = ":".join(parts)
        if self.key:
            text += f": {self.key}"
        return text


@dataclass(frozen=True)
class Diagnostic:
    """One problem found in an input, printed as ``file:line: message``."""

    location: Location
    message: str

    def __str__(self) -> str:
        return f"{self.location}: {self.message}"


class ChembtError(Exception):
    """Base of every error caused by the user's input or the lab, not by a bug."""

    exit_code = 2


class InputError(ChembtError):
    """Bad input: one or more diagnostics, all collected before raising."""

    def __init__(self, diagnostics: list[Diagnostic] | Diagnostic | str):
        if isinstance(diagnostics, str):
            diagnostics = [Diagnostic(Location(), diagnostics)]
        elif isinstance(diagnostics, Diagnostic):
            diagnostics = [diagnostics]
        self.diagnostics: list[Diagnostic] = list(diagnostics)
        super().__init__("\n".join(str(d) for d in self.diagnostics))


class NoPlanError(ChembtError):
    """The planner found no plan; the message names the goal and the last reasons."""

    exit_code = 3
    goal: str  # set by the focused planner: the goal's description
    reasons: dict[str, str]  # and the streams' last reasons, by stream


class AbortedError(ChembtError):
    """A run stopped safely (fault, Ctrl-C): heaters and stirrers off, arm halted."""

    exit_code = 4


class DeviceError(ChembtError):
    """A device did not answer or answered nonsense; names the device, port and command."""

    exit_code = 4
