"""Fault injection for the emulators: dropped replies, garbled bytes, late replies, a disconnect,
and commands lost on the way (the device never acts on them).

Faults are rules on the stream of commands the emulator receives: each rule matches a
command name (or every command), skips the first ``after`` matches and then hits
``count`` of them. Random rates (seeded) cover soak tests. Rules are deterministic so a
test can say exactly which reply is lost.
"""

from __future__ import annotations

import random
from dataclasses import dataclass, field

KINDS = ("drop", "garble", "late", "disconnect", "lose")  # lose: the command never arrives


@dataclass
class Fault:
    """``Fault("drop", "IN_PV_2", after=1)``: the second IN_PV_2 gets no reply."""

    kind: str
    command: str | None = None  # a command name ("IN_PV_2", "print"); None matches every command
    after: int = 0
    count: int = 1
    delay_s: float = 2.0  # for "late"
    seen: int = field(default=0, repr=False)

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ValueError(f"fault kind {self.kind!r} is not one of {', '.join(KINDS)}")

    def hits(self, command: str) -> bool:
        if self.command is not None and self.command != command:
            return False
        self.seen += 1
        return self.after < self.seen <= self.after + self.count


@dataclass
class Decision:
    """What happens to one reply: sent (maybe garbled, maybe late), dropped, or the line cut."""

    reply: bytes | None
    delay_s: float = 0.0
    disconnect: bool = False
    fault: str | None = None


class FaultInjector:
    """Applies the rules and rates to each command's reply."""

    def __init__(
        self,
        faults: list[Fault] | None = None,
        rates: dict[str, float] | None = None,
        seed: int = 0,
        late_s: float = 2.0,
    ):
        self.faults = list(faults or [])
        self.rates = dict(rates or {})
        for kind in self.rates:
            if kind not in ("drop", "garble", "late"):
                raise ValueError(f"a rate is for drop, garble or late, not {kind!r}")
        self.late_s = late_s
        self.random = random.Random(seed)
        self.log: list[tuple[str, str]] = []  # (command, fault) for every fault applied

    def arrives(self, command: str) -> bool:
        """False when a "lose" rule swallows this command before the device sees it."""
        lost = False
        for rule in self.faults:
            if rule.kind == "lose" and rule.hits(command):
                lost = True
        if lost:
            self.log.append((command, "lose"))
        return not lost

    def decide(self, command: str, reply: bytes | None) -> Decision:
        kind, delay = None, 0.0
        for rule in self.faults:
            if rule.kind != "lose" and rule.hits(command) and kind is None:
                kind, delay = rule.kind, rule.delay_s
        if kind is None and reply is not None:
            for rate_kind, rate in self.rates.items():
                if self.random.random() < rate:
                    kind, delay = rate_kind, self.late_s
                    break
        if kind is None:
            return Decision(reply)
        self.log.append((command, kind))
        if kind == "disconnect":
            return Decision(None, disconnect=True, fault=kind)
        if reply is None:
            return Decision(None)  # nothing to drop, garble or delay
        if kind == "drop":
            return Decision(None, fault=kind)
        if kind == "late":
            return Decision(reply, delay_s=delay, fault=kind)
        return Decision(self.garble(reply), fault=kind)

    def garble(self, reply: bytes) -> bytes:
        """Line noise: a few bytes of the body replaced, the line end kept (so it is read, then rejected)."""
        body, end = bytearray(reply[:-2]), reply[-2:]
        if not body:
            return bytes([0xFF]) + end
        for _ in range(max(1, len(body) // 4)):
            body[self.random.randrange(len(body))] = self.random.choice(b"\x80\xa3\xfe?#\x00")
        return bytes(body) + end


def parse_fault_spec(text: str) -> Fault:
    """``KIND[:COMMAND][:after=N][:count=N][:delay=S]`` (the ``--fault`` option of ``chembt emulate``)."""
    parts = text.split(":")
    options: dict[str, str] = {}
    command = None
    for part in parts[1:]:
        if "=" in part:
            key, _, value = part.partition("=")
            options[key] = value
        elif part:
            command = part
    unknown = set(options) - {"after", "count", "delay"}
    if unknown:
        raise ValueError(f"fault {text!r}: unknown option {sorted(unknown)[0]!r} (after, count, delay)")
    try:
        return Fault(
            parts[0],
            command,
            after=int(options.get("after", 0)),
            count=int(options.get("count", 1)),
            delay_s=float(options.get("delay", 2.0)),
        )
    except ValueError as exc:
        raise ValueError(f"fault {text!r}: {exc}") from None
