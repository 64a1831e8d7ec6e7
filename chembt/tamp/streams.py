"""Streams: conditional samplers declared in the PDDLStream style.

A stream says: given input objects for which its *domain* facts hold, the sampler yields
output objects for which its *certified* facts hold (PDDLStream, Garrett et al. 2020).
A stream with no outputs is a test. The declaration (inputs, domain, outputs, certified)
lives in a ``streams.pddl`` file next to the domain; the sampler is a Python callable
bound to it by name, so the planner stays independent of robots.

A sampler is called with the *values* of its inputs and returns an iterable. Each item it
yields is either a tuple of output values (one tuple per sample; ``()`` for a test that
passes) or a :class:`StreamFailure` with a reason: this attempt found nothing, the next
one may. When the iterable ends, the instance is exhausted.

Samplers are objects with one job each (chembt.tamp.samplers); each says which streams it
serves with ``provides()`` (a list of :class:`Provided`), and :func:`wire` gathers them into
what :func:`load_streams` binds to the declarations.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterable, Protocol

from chembt.errors import Diagnostic, InputError, Location
from chembt.tamp.pddl import Atom, Token, atoms_of, head_of, line_of, parse_formula, parse_sexprs, pddl_error


@dataclass(frozen=True)
class StreamFailure:
    """One sampling attempt that found nothing, and why (shown when no plan is found)."""

    reason: str


Sampler = Callable[..., Iterable[Any]]


@dataclass(frozen=True)
class Provided:
    """One stream a sampler serves: the declaration's name, the callable, the relative cost of
    a call (cheap ones are evaluated first) and the prefix its outputs are named with."""

    name: str
    sampler: Sampler
    cost: float = 1.0
    prefix: str | None = None


class StreamProvider(Protocol):
    def provides(self) -> Iterable[Provided]: ...


def wire(providers: Iterable[StreamProvider]) -> tuple[dict[str, Sampler], dict[str, float], dict[str, str]]:
    """The samplers, costs and prefixes of every stream the providers serve, by stream name
    (what :func:`load_streams` takes); a stream served twice is an error."""
    samplers: dict[str, Sampler] = {}
    costs: dict[str, float] = {}
    prefixes: dict[str, str] = {}
    for provider in providers:
        for item in provider.provides():
            if item.name in samplers:
                raise ValueError(f"stream {item.name} is served twice (second by {type(provider).__name__})")
            samplers[item.name] = item.sampler
            costs[item.name] = item.cost
            if item.prefix is not None:
                prefixes[item.name] = item.prefix
    return samplers, costs, prefixes


@dataclass
class Stream:
    name: str
    inputs: tuple[str, ...]
    domain: tuple[Atom, ...]
    outputs: tuple[str, ...]
    certified: tuple[Atom, ...]
    sampler: Sampler
    # Relative effort of one call: the focused algorithm evaluates cheap streams first,
    # so that a failing grasp or IK is found before a motion is planned for it.
    cost: float = 1.0
    # Values of outputs are named after this prefix (g1, g2, ... for grasps).
    prefix: str = "x"
    line: int | None = None

    @property
    def is_test(self) -> bool:
        return not self.outputs


@dataclass
class StreamDeclaration:
    name: str
    inputs: tuple[str, ...]
    domain: tuple[Atom, ...]
    outputs: tuple[str, ...]
    certified: tuple[Atom, ...]
    line: int | None = None
    extra: dict = field(default_factory=dict)


def parse_stream_declarations(text: str, source: str = "<streams>") -> list[StreamDeclaration]:
    exprs = parse_sexprs(text, source)
    if len(exprs) != 1 or head_of(exprs[0]) != "define":
        raise pddl_error(source, 1, "a stream file holds one (define (stream NAME) ...)")
    out = []
    for section in exprs[0][2:]:
        if head_of(section) != ":stream" or len(section) < 2 or not isinstance(section[1], Token):
            raise pddl_error(source, line_of(section), "expected (:stream NAME :inputs ... :domain ... :outputs ... :certified ...)")
        name = section[1].text
        fields: dict[str, Any] = {}
        items = section[2:]
        for key, value in zip(items[0::2], items[1::2]):
            if not isinstance(key, Token) or not key.text.startswith(":"):
                raise pddl_error(source, line_of(key), f"stream {name}: expected a :keyword")
            fields[key.text] = value

        def var_list(key: str) -> tuple[str, ...]:
            value = fields.get(key, [])
            if isinstance(value, Token) or any(not isinstance(t, Token) or not t.text.startswith("?") for t in value):
                raise pddl_error(source, section[1].line, f"stream {name}: {key} takes a list of ?variables")
            return tuple(t.text for t in value)

        def conj(key: str) -> tuple[Atom, ...]:
            value = fields.get(key)
            if not value:
                return ()
            try:
                return tuple(atoms_of(parse_formula(value, source)))
            except ValueError:
                raise pddl_error(source, line_of(value), f"stream {name}: {key} must be a conjunction of atoms") from None

        decl = StreamDeclaration(name, var_list(":inputs"), conj(":domain"), var_list(":outputs"), conj(":certified"), section[1].line)
        unknown = {a for atom in decl.domain for a in atom.args if a.startswith("?")} - set(decl.inputs)
        if unknown:
            raise pddl_error(source, decl.line, f"stream {name}: domain uses {sorted(unknown)} that are not inputs")
        unknown = {a for atom in decl.certified for a in atom.args if a.startswith("?")} - set(decl.inputs) - set(decl.outputs)
        if unknown:
            raise pddl_error(source, decl.line, f"stream {name}: certified facts use {sorted(unknown)} that are neither inputs nor outputs")
        out.append(decl)
    return out


def load_streams(path: str | Path, samplers: dict[str, Sampler], costs: dict[str, float] | None = None, prefixes: dict[str, str] | None = None) -> list[Stream]:
    """Stream declarations from a file, each bound to the sampler of the same name."""
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise InputError(Diagnostic(Location(file=str(path)), f"cannot read the stream declarations: {exc.strerror}")) from None
    return bind_streams(parse_stream_declarations(text, str(path)), samplers, costs, prefixes, source=str(path))


def bind_streams(declarations: list[StreamDeclaration], samplers: dict[str, Sampler], costs: dict[str, float] | None = None,
                 prefixes: dict[str, str] | None = None, source: str = "<streams>") -> list[Stream]:
    costs = costs or {}
    prefixes = prefixes or {}
    missing = [d for d in declarations if d.name not in samplers]
    if missing:
        raise InputError([Diagnostic(Location(file=source, line=d.line), f"stream {d.name} has no sampler bound to it") for d in missing])
    return [
        Stream(d.name, d.inputs, d.domain, d.outputs, d.certified, samplers[d.name], costs.get(d.name, 1.0), prefixes.get(d.name, d.outputs[0][1:2] if d.outputs else "t"), d.line)
        for d in declarations
    ]
