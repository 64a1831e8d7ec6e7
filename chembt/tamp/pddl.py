"""A small PDDL model: read a domain, write a problem, evaluate and apply ground actions.

Fast Downward does the search; this module only needs enough of PDDL to (1) write the
problems the planner hands to it and (2) replay the plan it returns, so that the focused
algorithm can see which (optimistic) facts each step relied on. Supported: untyped
STRIPS with negative preconditions, equality, ``and``/``or``/``not``/``imply``,
``exists``/``forall`` in preconditions and goals, and ``and``/``not`` effects.
"""

from __future__ import annotations

import itertools
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterable, Union

from chembt.errors import Diagnostic, InputError, Location

# ---------------------------------------------------------------- s-expressions


@dataclass(frozen=True)
class Token:
    text: str
    line: int


SExpr = Union[Token, list]

_TOKEN = re.compile(r"\(|\)|[^\s()]+")


def parse_sexprs(text: str, source: str = "<pddl>") -> list[SExpr]:
    """Every top-level s-expression in ``text``; ``;`` starts a comment."""
    stack: list[list] = [[]]
    opened: list[int] = []
    for lineno, raw in enumerate(text.splitlines(), start=1):
        line = raw.split(";", 1)[0]
        for match in _TOKEN.finditer(line):
            tok = match.group(0)
            if tok == "(":
                stack.append([])
                opened.append(lineno)
            elif tok == ")":
                if len(stack) == 1:
                    raise pddl_error(source, lineno, "unbalanced ')'")
                done = stack.pop()
                opened.pop()
                stack[-1].append(done)
            else:
                stack[-1].append(Token(tok.lower(), lineno))
    if len(stack) != 1:
        raise pddl_error(source, opened[-1], "'(' is never closed")
    return stack[0]


def pddl_error(source: str, line: int | None, message: str) -> InputError:
    """An InputError at ``source:line`` (the domain or stream file)."""
    return InputError(Diagnostic(Location(file=source, line=line), message))


def line_of(expr: SExpr) -> int | None:
    if isinstance(expr, Token):
        return expr.line
    for item in expr:
        found = line_of(item)
        if found is not None:
            return found
    return None


# ---------------------------------------------------------------- formulas


@dataclass(frozen=True)
class Atom:
    """A predicate applied to arguments: variables (``?x``) or object names."""

    predicate: str
    args: tuple[str, ...] = ()

    def substitute(self, binding: dict[str, str]) -> "Atom":
        return Atom(self.predicate, tuple(binding.get(a, a) for a in self.args))

    def pddl(self) -> str:
        return f"({' '.join((self.predicate,) + self.args)})"

    def __str__(self) -> str:
        return self.pddl()


@dataclass(frozen=True)
class Not:
    formula: "Formula"


@dataclass(frozen=True)
class And:
    parts: tuple["Formula", ...]


@dataclass(frozen=True)
class Or:
    parts: tuple["Formula", ...]


@dataclass(frozen=True)
class Imply:
    condition: "Formula"
    consequence: "Formula"


@dataclass(frozen=True)
class Quantified:
    kind: str  # "forall" or "exists"
    variables: tuple[str, ...]
    body: "Formula"


Formula = Union[Atom, Not, And, Or, Imply, Quantified]


def parse_formula(expr: SExpr, source: str = "<pddl>") -> Formula:
    if isinstance(expr, Token) or not expr:
        raise pddl_error(source, line_of(expr) if expr else None, "expected a formula in parentheses")
    head = expr[0]
    if not isinstance(head, Token):
        raise pddl_error(source, line_of(expr), "a formula starts with a predicate or connective")
    name = head.text
    if name == "and":
        return And(tuple(parse_formula(e, source) for e in expr[1:]))
    if name == "or":
        return Or(tuple(parse_formula(e, source) for e in expr[1:]))
    if name == "not":
        if len(expr) != 2:
            raise pddl_error(source, head.line, "'not' takes exactly one formula")
        return Not(parse_formula(expr[1], source))
    if name == "imply":
        if len(expr) != 3:
            raise pddl_error(source, head.line, "'imply' takes a condition and a consequence")
        return Imply(parse_formula(expr[1], source), parse_formula(expr[2], source))
    if name in ("forall", "exists"):
        if len(expr) != 3 or isinstance(expr[1], Token):
            raise pddl_error(source, head.line, f"'{name}' takes a variable list and a formula")
        variables = tuple(t.text for t in expr[1])
        if any(not v.startswith("?") for v in variables) or "-" in variables:
            raise pddl_error(source, head.line, f"'{name}' variables must be untyped ?names")
        return Quantified(name, variables, parse_formula(expr[2], source))
    args = []
    for item in expr[1:]:
        if not isinstance(item, Token):
            raise pddl_error(source, line_of(item), f"argument of ({name} ...) must be a name or ?variable")
        args.append(item.text)
    return Atom(name, tuple(args))


def atoms_of(formula: Formula) -> list[Atom]:
    """The atoms of a conjunction of atoms (what stream domains and certified facts are)."""
    if isinstance(formula, Atom):
        return [formula]
    if isinstance(formula, And) and all(isinstance(p, (Atom, And)) for p in formula.parts):
        return [a for p in formula.parts for a in atoms_of(p)]
    raise ValueError("expected a conjunction of atoms")


def formula_pddl(formula: Formula) -> str:
    if isinstance(formula, Atom):
        return formula.pddl()
    if isinstance(formula, Not):
        return f"(not {formula_pddl(formula.formula)})"
    if isinstance(formula, And):
        return "(and " + " ".join(formula_pddl(p) for p in formula.parts) + ")"
    if isinstance(formula, Or):
        return "(or " + " ".join(formula_pddl(p) for p in formula.parts) + ")"
    if isinstance(formula, Imply):
        return f"(imply {formula_pddl(formula.condition)} {formula_pddl(formula.consequence)})"
    return f"({formula.kind} ({' '.join(formula.variables)}) {formula_pddl(formula.body)})"


def substitute(formula: Formula, binding: dict[str, str]) -> Formula:
    if isinstance(formula, Atom):
        return formula.substitute(binding)
    if isinstance(formula, Not):
        return Not(substitute(formula.formula, binding))
    if isinstance(formula, (And, Or)):
        return type(formula)(tuple(substitute(p, binding) for p in formula.parts))
    if isinstance(formula, Imply):
        return Imply(substitute(formula.condition, binding), substitute(formula.consequence, binding))
    inner = {k: v for k, v in binding.items() if k not in formula.variables}
    return Quantified(formula.kind, formula.variables, substitute(formula.body, inner))


# ---------------------------------------------------------------- evaluation


class State:
    """A set of ground atoms with an index by predicate, for quantifier evaluation."""

    def __init__(self, atoms: Iterable[Atom] = ()):
        self.atoms: set[Atom] = set(atoms)
        self._index: dict[str, list[Atom]] | None = None

    def by_predicate(self, predicate: str) -> list[Atom]:
        if self._index is None:
            self._index = {}
            for atom in self.atoms:
                self._index.setdefault(atom.predicate, []).append(atom)
        return self._index.get(predicate, [])

    def __contains__(self, atom: Atom) -> bool:
        return atom in self.atoms

    def copy(self) -> "State":
        return State(self.atoms)


def holds(formula: Formula, state: State, objects: list[str]) -> tuple[bool, set[Atom]]:
    """Whether a ground formula holds, and the positive atoms that made it hold.

    The support set is what the focused algorithm needs: the optimistic facts a plan step
    depends on are exactly the supporting atoms that came from optimistic stream instances.
    """
    if isinstance(formula, Atom):
        if formula.predicate == "=":
            return formula.args[0] == formula.args[1], set()
        return (formula in state), ({formula} if formula in state else set())
    if isinstance(formula, Not):
        ok, _ = holds(formula.formula, state, objects)
        return (not ok), set()
    if isinstance(formula, And):
        support: set[Atom] = set()
        for part in formula.parts:
            ok, sup = holds(part, state, objects)
            if not ok:
                return False, set()
            support |= sup
        return True, support
    if isinstance(formula, Or):
        for part in formula.parts:
            ok, sup = holds(part, state, objects)
            if ok:
                return True, sup
        return False, set()
    if isinstance(formula, Imply):
        ok, _ = holds(formula.condition, state, objects)
        if not ok:
            return True, set()
        return holds(formula.consequence, state, objects)
    support = set()
    for values in _candidate_values(formula, state, objects):
        ok, sup = holds(substitute(formula.body, dict(zip(formula.variables, values))), state, objects)
        if formula.kind == "exists" and ok:
            return True, sup
        if formula.kind == "forall":
            if not ok:
                return False, set()
            support |= sup
    return formula.kind == "forall", support


def _candidate_values(formula: Quantified, state: State, objects: list[str]) -> Iterable[tuple[str, ...]]:
    """Values for the quantified variables worth trying.

    When the body is guarded by an atom over all the variables (``forall`` with an
    ``imply`` whose condition is such an atom, or ``exists`` with it as a conjunct), only
    the state's matching atoms can matter; otherwise every tuple of objects is tried.
    """
    body = formula.body
    guards: list[Formula] = []
    if formula.kind == "forall" and isinstance(body, Imply):
        guards = conjuncts(body.condition)
    elif formula.kind == "exists":
        guards = conjuncts(body)
    for guard in guards:
        if isinstance(guard, Atom) and guard.predicate != "=" and set(formula.variables) <= set(guard.args):
            seen = set()
            for atom in state.by_predicate(guard.predicate):
                binding: dict[str, str] = {}
                ok = True
                for pattern, value in zip(guard.args, atom.args):
                    if pattern in formula.variables:
                        if binding.setdefault(pattern, value) != value:
                            ok = False
                            break
                    elif pattern.startswith("?") is False and pattern != value:
                        ok = False
                        break
                if ok:
                    values = tuple(binding[v] for v in formula.variables)
                    if values not in seen:
                        seen.add(values)
                        yield values
            return
    yield from itertools.product(objects, repeat=len(formula.variables))


# ---------------------------------------------------------------- domain


@dataclass
class ActionSchema:
    name: str
    parameters: tuple[str, ...]
    precondition: Formula
    add: tuple[Atom, ...]
    delete: tuple[Atom, ...]
    line: int | None = None

    def ground(self, args: tuple[str, ...]) -> "GroundAction":
        if len(args) != len(self.parameters):
            raise ValueError(f"action {self.name} takes {len(self.parameters)} arguments, got {len(args)}")
        binding = dict(zip(self.parameters, args))
        return GroundAction(
            self.name,
            tuple(args),
            substitute(self.precondition, binding),
            tuple(a.substitute(binding) for a in self.add),
            tuple(a.substitute(binding) for a in self.delete),
        )


@dataclass
class GroundAction:
    name: str
    args: tuple[str, ...]
    precondition: Formula
    add: tuple[Atom, ...]
    delete: tuple[Atom, ...]

    def apply(self, state: State) -> State:
        new = State(state.atoms - set(self.delete))
        new.atoms |= set(self.add)
        return new

    def __str__(self) -> str:
        return f"({' '.join((self.name,) + self.args)})"


@dataclass
class Domain:
    name: str
    text: str
    predicates: dict[str, int]
    actions: dict[str, ActionSchema]
    constants: tuple[str, ...] = ()
    source: str = "<domain>"

    def fluents(self) -> set[str]:
        """Predicates some action adds or deletes (the rest are static)."""
        return {a.predicate for act in self.actions.values() for a in act.add + act.delete}


def load_domain(path: str | Path) -> Domain:
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise InputError(Diagnostic(Location(file=str(path)), f"cannot read the PDDL domain: {exc.strerror}")) from None
    return parse_domain(text, str(path))


def parse_domain(text: str, source: str = "<domain>") -> Domain:
    exprs = parse_sexprs(text, source)
    if len(exprs) != 1 or isinstance(exprs[0], Token) or len(exprs[0]) < 2 or head_of(exprs[0]) != "define":
        raise pddl_error(source, 1, "a domain file holds one (define (domain NAME) ...)")
    define = exprs[0]
    header = define[1]
    if isinstance(header, Token) or len(header) != 2 or head_of(header) != "domain":
        raise pddl_error(source, line_of(define), "expected (domain NAME) after define")
    name = header[1].text
    predicates: dict[str, int] = {}
    actions: dict[str, ActionSchema] = {}
    constants: list[str] = []
    for section in define[2:]:
        key = head_of(section)
        if key == ":requirements":
            continue
        if key == ":predicates":
            for pred in section[1:]:
                if isinstance(pred, Token) or not pred:
                    raise pddl_error(source, line_of(section), "predicates are written (name ?arg ...)")
                if any(t.text == "-" for t in pred[1:] if isinstance(t, Token)):
                    raise pddl_error(source, pred[0].line, "typed predicates are not supported: use type predicates")
                predicates[pred[0].text] = len(pred) - 1
        elif key == ":constants":
            constants.extend(t.text for t in section[1:])
        elif key == ":action":
            action = _parse_action(section, source)
            actions[action.name] = action
        elif key in (":types", ":derived", ":functions"):
            raise pddl_error(source, line_of(section), f"{key} is not supported by chembt's PDDL model")
        else:
            raise pddl_error(source, line_of(section), f"unknown domain section {key!r}")
    domain = Domain(name, text, predicates, actions, tuple(constants), source)
    _check_domain(domain)
    return domain


def head_of(expr: SExpr) -> str | None:
    if isinstance(expr, list) and expr and isinstance(expr[0], Token):
        return expr[0].text
    return None


def _parse_action(section: list, source: str) -> ActionSchema:
    if len(section) < 2 or not isinstance(section[1], Token):
        raise pddl_error(source, line_of(section), "(:action NAME ...) needs a name")
    name = section[1].text
    fields = {}
    items = section[2:]
    for key, value in zip(items[0::2], items[1::2]):
        if not isinstance(key, Token):
            raise pddl_error(source, line_of(key), f"action {name}: expected :parameters, :precondition or :effect")
        fields[key.text] = value
    params = fields.get(":parameters", [])
    if isinstance(params, Token):
        raise pddl_error(source, params.line, f"action {name}: :parameters takes a list")
    parameters = tuple(t.text for t in params)
    if "-" in parameters:
        raise pddl_error(source, section[1].line, f"action {name}: typed parameters are not supported")
    pre = parse_formula(fields[":precondition"], source) if ":precondition" in fields and fields[":precondition"] else And(())
    add, delete = [], []
    effect = fields.get(":effect")
    if effect:
        for part in conjuncts(parse_formula(effect, source)):
            if isinstance(part, Atom):
                add.append(part)
            elif isinstance(part, Not) and isinstance(part.formula, Atom):
                delete.append(part.formula)
            else:
                raise pddl_error(source, line_of(effect), f"action {name}: effects must be atoms or (not atom)")
    return ActionSchema(name, parameters, pre, tuple(add), tuple(delete), section[1].line)


def conjuncts(formula: Formula) -> list[Formula]:
    if isinstance(formula, And):
        return [c for p in formula.parts for c in conjuncts(p)]
    return [formula]


def _formula_atoms(formula: Formula) -> list[Atom]:
    if isinstance(formula, Atom):
        return [formula]
    if isinstance(formula, Not):
        return _formula_atoms(formula.formula)
    if isinstance(formula, (And, Or)):
        return [a for p in formula.parts for a in _formula_atoms(p)]
    if isinstance(formula, Imply):
        return _formula_atoms(formula.condition) + _formula_atoms(formula.consequence)
    return _formula_atoms(formula.body)


def _check_domain(domain: Domain) -> None:
    problems = []
    for action in domain.actions.values():
        for atom in _formula_atoms(action.precondition) + list(action.add) + list(action.delete):
            if atom.predicate == "=":
                continue
            arity = domain.predicates.get(atom.predicate)
            if arity is None:
                problems.append(Diagnostic(Location(domain.source, action.line), f"action {action.name} uses undeclared predicate {atom.predicate}"))
            elif arity != len(atom.args):
                problems.append(Diagnostic(Location(domain.source, action.line), f"action {action.name}: {atom.predicate} takes {arity} arguments, got {len(atom.args)}"))
    if problems:
        raise InputError(problems)


# ---------------------------------------------------------------- problems and plans

_NAME = re.compile(r"^[a-z][a-z0-9_-]*$")


def is_valid_name(name: str) -> bool:
    return bool(_NAME.match(name))


@dataclass
class Problem:
    name: str
    domain: Domain
    objects: list[str]
    init: set[Atom]
    goal: Formula

    def pddl(self) -> str:
        bad = [o for o in self.objects if not is_valid_name(o)]
        if bad:
            raise ValueError(f"invalid PDDL object names: {bad[:5]}")
        objects = [o for o in self.objects if o not in self.domain.constants]
        init = "\n    ".join(sorted(a.pddl() for a in self.init))
        return (
            f"(define (problem {self.name}) (:domain {self.domain.name})\n"
            f"  (:objects {' '.join(objects)})\n"
            f"  (:init\n    {init})\n"
            f"  (:goal {formula_pddl(self.goal)}))\n"
        )


@dataclass
class PlanStep:
    """One step of a classical plan with the state it was applied in."""

    action: GroundAction
    support: set[Atom] = field(default_factory=set)


def replay(domain: Domain, init: State, plan: list[tuple[str, tuple[str, ...]]], objects: list[str]) -> tuple[list[PlanStep], State]:
    """Apply a plan from ``init``; raise ValueError at the first step whose precondition fails."""
    state = init
    steps = []
    for index, (name, args) in enumerate(plan):
        schema = domain.actions.get(name)
        if schema is None:
            raise ValueError(f"plan step {index}: unknown action {name}")
        ground = schema.ground(args)
        ok, support = holds(ground.precondition, state, objects)
        if not ok:
            raise ValueError(f"plan step {index}: precondition of {ground} does not hold")
        steps.append(PlanStep(ground, support))
        state = ground.apply(state)
    return steps, state
