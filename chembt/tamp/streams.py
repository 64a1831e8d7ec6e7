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

from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

from chembt.errors import Diagnostic, InputError, Location
from chembt.tamp.pddl import Atom, block_line, parse_lisp, pddl_error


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
    """PDDLStream's ``(define (stream NAME) (:stream ...) ...)``, read by Fast Downward's lisp parser."""
    define = parse_lisp(text, source)
    if (
        not define
        or define[0] != "define"
        or len(define) < 2
        or not isinstance(define[1], list)
        or define[1][:1] != ["stream"]
    ):
        raise pddl_error(source, 1, "a stream file holds one (define (stream NAME) ...)")
    out = []
    for section in define[2:]:
        if (
            not isinstance(section, list)
            or section[:1] != [":stream"]
            or len(section) < 2
            or not isinstance(section[1], str)
        ):
            raise pddl_error(
                source,
                None,
                f"expected (:stream NAME :inputs ... :domain ... :outputs ... :certified ...), got {_lisp(section)}",
            )
        name = section[1]
        line = block_line(text, ":stream", name)
        fields: dict[str, Any] = {}
        items = section[2:]
        if len(items) % 2:
            raise pddl_error(source, line, f"stream {name}: every :keyword takes one value")
        for key, value in zip(items[0::2], items[1::2]):
            if not isinstance(key, str) or not key.startswith(":"):
                raise pddl_error(source, line, f"stream {name}: expected a :keyword, got {_lisp(key)}")
            fields[key] = value

        # var_list and conj are called in this iteration only, so the loop's fields, line and name are the current ones
        def var_list(key: str) -> tuple[str, ...]:
            value = fields.get(key, [])  # noqa: B023
            if isinstance(value, str) or any(not isinstance(t, str) or not t.startswith("?") for t in value):
                raise pddl_error(source, line, f"stream {name}: {key} takes a list of ?variables")  # noqa: B023
            return tuple(value)

        def conj(key: str) -> tuple[Atom, ...]:
            value = fields.get(key)  # noqa: B023
            if not value:
                return ()
            atoms = _atoms(value)
            if atoms is None:
                raise pddl_error(source, line, f"stream {name}: {key} must be a conjunction of atoms")  # noqa: B023
            return tuple(atoms)

        decl = StreamDeclaration(
            name, var_list(":inputs"), conj(":domain"), var_list(":outputs"), conj(":certified"), line
        )
        unknown = {a for atom in decl.domain for a in atom.args if a.startswith("?")} - set(decl.inputs)
        if unknown:
            raise pddl_error(source, decl.line, f"stream {name}: domain uses {sorted(unknown)} that are not inputs")
        unknown = (
            {a for atom in decl.certified for a in atom.args if a.startswith("?")}
            - set(decl.inputs)
            - set(decl.outputs)
        )
        if unknown:
            raise pddl_error(
                source,
                decl.line,
                f"stream {name}: certified facts use {sorted(unknown)} that are neither inputs nor outputs",
            )
        out.append(decl)
    return out


def _atoms(value) -> list[Atom] | None:
    """The atoms of ``(pred ?a ...)`` or ``(and (pred ...) ...)``; None when it is anything else."""
    if not isinstance(value, list) or not value or not isinstance(value[0], str):
        return None
    if value[0] == "and":
        atoms: list[Atom] = []
        for part in value[1:]:
            found = _atoms(part)
            if found is None:
                return None
            atoms.extend(found)
        return atoms
    if value[0] in ("or", "not", "imply", "forall", "exists") or not all(isinstance(arg, str) for arg in value[1:]):
        return None
    return [Atom(value[0], tuple(value[1:]))]


def _lisp(item) -> str:
    return "(" + " ".join(_lisp(i) for i in item) + ")" if isinstance(item, list) else str(item)


def load_streams(
    path: str | Path,
    samplers: dict[str, Sampler],
    costs: dict[str, float] | None = None,
    prefixes: dict[str, str] | None = None,
) -> list[Stream]:
    """Stream declarations from a file, each bound to the sampler of the same name."""
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise InputError(
            Diagnostic(Location(file=str(path)), f"cannot read the stream declarations: {exc.strerror}")
        ) from None
    return bind_streams(parse_stream_declarations(text, str(path)), samplers, costs, prefixes, source=str(path))


def bind_streams(
    declarations: list[StreamDeclaration],
    samplers: dict[str, Sampler],
    costs: dict[str, float] | None = None,
    prefixes: dict[str, str] | None = None,
    source: str = "<streams>",
) -> list[Stream]:
    costs = costs or {}
    prefixes = prefixes or {}
    missing = [d for d in declarations if d.name not in samplers]
    if missing:
        raise InputError(
            [
                Diagnostic(Location(file=source, line=d.line), f"stream {d.name} has no sampler bound to it")
                for d in missing
            ]
        )
    return [
        Stream(
            d.name,
            d.inputs,
            d.domain,
            d.outputs,
            d.certified,
            samplers[d.name],
            costs.get(d.name, 1.0),
            prefixes.get(d.name, d.outputs[0][1:2] if d.outputs else "t"),
            d.line,
        )
        for d in declarations
    ]
