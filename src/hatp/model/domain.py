"""The PDDL domain: types, constants, predicates and primitive action schemas.

Parsed with the ``pddl`` package, then converted into hatp's own small structures. hatp supports
``:strips``, ``:typing`` (with subtypes), ``:negative-preconditions``,
``:disjunctive-preconditions`` and ``:equality``: preconditions built from ``and``, ``or``,
``not`` and ``=``, effects as add and delete lists. Other requirements (conditional effects,
quantifiers, numeric fluents, derived predicates, ...) are refused by name.
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, TypeAlias

from hatp.errors import Issue, ModelError
from hatp.model.conditions import FALSE, TRUE, Atom, Cond, Lit, conj, disj
from hatp.model.yamlio import MAX_DEPTH, read_text

SUPPORTED_REQUIREMENTS = frozenset(
    {"strips", "typing", "negative-preconditions", "disjunctive-preconditions", "equality"}
)


@dataclass(frozen=True)
class LAtom:
    """A lifted atom: predicate applied to variables (``?p``) and constants."""

    predicate: str
    terms: tuple[str, ...]


@dataclass(frozen=True)
class LEq:
    """Lifted equality ``(= a b)``."""

    left: str
    right: str


@dataclass(frozen=True)
class LNot:
    """Lifted negation."""

    part: LCond


@dataclass(frozen=True)
class LAnd:
    """Lifted conjunction."""

    parts: tuple[LCond, ...]


@dataclass(frozen=True)
class LOr:
    """Lifted disjunction."""

    parts: tuple[LCond, ...]


LCond: TypeAlias = LAtom | LEq | LNot | LAnd | LOr
"""A lifted precondition."""


def ground_cond(cond: LCond, binding: Mapping[str, str], positive: bool = True) -> Cond:
    """Substitute ``binding`` (variable -> object) into ``cond``, in negation normal form."""
    if isinstance(cond, LAtom):
        return Lit(ground_atom(cond, binding), positive)
    if isinstance(cond, LEq):
        same = binding.get(cond.left, cond.left) == binding.get(cond.right, cond.right)
        return TRUE if same == positive else FALSE
    if isinstance(cond, LNot):
        return ground_cond(cond.part, binding, not positive)
    parts = tuple(ground_cond(p, binding, positive) for p in cond.parts)
    if isinstance(cond, LAnd) == positive:
        return conj(*parts)
    return disj(*parts)


def ground_atom(atom: LAtom, binding: Mapping[str, str]) -> Atom:
    """Substitute ``binding`` into a lifted atom."""
    return (atom.predicate, *(binding.get(t, t) for t in atom.terms))


@dataclass(frozen=True)
class Parameter:
    """A typed parameter ``?name - type``."""

    name: str
    type: str


@dataclass(frozen=True)
class ActionSchema:
    """A PDDL action: parameters, precondition, add and delete effects.

    Attributes:
        name: Action name (``piece-detection``).
        parameters: Typed parameters, in order.
        precondition: Lifted precondition.
        add: Atoms made true.
        delete: Atoms made false.
        line: Line of ``(:action`` in the domain file.
    """

    name: str
    parameters: tuple[Parameter, ...]
    precondition: LCond
    add: tuple[LAtom, ...]
    delete: tuple[LAtom, ...]
    line: int | None = None


@dataclass(frozen=True)
class Domain:
    """A parsed PDDL domain.

    Attributes:
        name: Domain name.
        path: File it came from.
        types: Type -> parent type (``object`` at the top).
        constants: Constant -> type.
        predicates: Predicate -> parameter types.
        actions: Action name -> schema.
        broken: Actions whose schema has an error (reported by :func:`read_domain`): a cell
            grounds no task of them.
        pddl: False for a cell without ``domain.pddl`` (:func:`scheduling_domain`): no types,
            constants or predicates, and one action per task, without precondition or effects.
    """

    name: str
    path: Path
    types: Mapping[str, str]
    constants: Mapping[str, str]
    predicates: Mapping[str, tuple[str, ...]]
    actions: Mapping[str, ActionSchema]
    broken: frozenset[str] = frozenset()
    pddl: bool = True

    def is_subtype(self, sub: str, sup: str) -> bool:
        """Whether ``sub`` is ``sup`` or a descendant of it."""
        seen = set()
        t: str | None = sub
        while t is not None and t not in seen:
            if t == sup:
                return True
            seen.add(t)
            t = self.types.get(t)
        return sup == "object"


_REFUSED_BEFORE_PARSING = (
    ("durative-actions", "durative actions"),
    ("duration-inequalities", "duration inequalities"),
    ("timed-initial-literals", "timed initial literals"),
)
"""Requirements the ``pddl`` package cannot parse into anything hatp could name: refused by
name before parsing, so the author reads what is unsupported, not a grammar error."""


def _check_nesting(text: str, path: Path) -> None:
    """Refuse parentheses nested deeper than :data:`MAX_DEPTH` (the parser would recurse into a
    RecursionError) before parsing; comments (``;`` to the end of the line) are skipped."""
    depth = 0
    line = 1
    for raw_line in text.split("\n"):
        for ch in raw_line.split(";", 1)[0]:
            if ch == "(":
                depth += 1
                if depth > MAX_DEPTH:
                    raise ModelError(
                        Issue(f"refused: parentheses nested deeper than {MAX_DEPTH}", path, line)
                    )
            elif ch == ")":
                depth -= 1
        line += 1


def _with_preconditions(text: str) -> str:
    """``text`` with ``:precondition ()`` before the ``:effect`` of every action that has none.

    PDDL makes the precondition optional; the ``pddl`` package fails on its absence with
    "'NoneType' object is not subscriptable". The insertion adds no line, so lines stay right."""
    starts = [m.start() for m in re.finditer(r"\(\s*:action\b", text, re.IGNORECASE)]
    out: list[str] = []
    prev = 0
    for k, start in enumerate(starts):
        end = starts[k + 1] if k + 1 < len(starts) else len(text)
        body = text[start:end]
        effect = re.search(r":effect\b", body, re.IGNORECASE)
        if effect is not None and not re.search(r":precondition\b", body, re.IGNORECASE):
            out.append(text[prev : start + effect.start()] + ":precondition () ")
            prev = start + effect.start()
    out.append(text[prev:])
    return "".join(out)


def _line_of_action(text: str, name: str) -> int | None:
    m = re.search(r"\(\s*:action\s+" + re.escape(name) + r"\b", text, re.IGNORECASE)
    return text.count("\n", 0, m.start()) + 1 if m else None


def _type_of(tags: Any) -> str:
    tags = sorted(tags or ())
    return tags[0] if tags else "object"


def load_domain(path: Path) -> Domain:
    """Parse and check a PDDL domain file.

    Raises:
        ModelError: syntax errors (with line), refused requirements, unknown predicates, types or
            variables, wrong arities, unsupported constructs; every issue found.
    """
    from pddl.parser.domain import DomainParser

    text = read_text(path, "PDDL file")
    _check_nesting(text, path)
    for name, what in _REFUSED_BEFORE_PARSING:
        line = _line_of_requirement(text, name)
        if line is not None:
            raise ModelError(
                Issue(f":{name} ({what}) is not supported by hatp", path, line, "requirements")
            )
    try:
        raw = DomainParser()(_with_preconditions(text))
    except Exception as exc:  # the pddl package raises lark errors and plain exceptions
        line = getattr(exc, "line", None)
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise ModelError(Issue(f"PDDL syntax: {first}", path, line if line else None)) from None

    issues: list[Issue] = []
    for req in raw.requirements:
        name = str(req).lstrip(":").lower()
        if name not in SUPPORTED_REQUIREMENTS:
            issues.append(
                Issue(
                    f"requirement :{name} is not supported by hatp "
                    f"(supported: {', '.join(sorted(SUPPORTED_REQUIREMENTS))})",
                    path,
                    _line_of_requirement(text, name),
                    "requirements",
                )
            )
    if getattr(raw, "derived_predicates", None):
        issues.append(Issue("derived predicates are not supported", path, None, "derived"))
    if getattr(raw, "functions", None):
        issues.append(Issue("numeric functions are not supported", path, None, "functions"))

    types: dict[str, str] = {str(k): str(v) if v else "object" for k, v in raw.types.items()}
    types.pop("object", None)
    constants = {str(c.name): _type_of([c.type_tag] if c.type_tag else ()) for c in raw.constants}
    predicates = {
        str(p.name): tuple(_type_of(t.type_tags) for t in p.terms) for p in raw.predicates
    }

    actions: dict[str, ActionSchema] = {}
    for a in sorted(raw.actions, key=lambda a: str(a.name)):
        name = str(a.name)
        line = _line_of_action(text, name)
        params = tuple(Parameter("?" + str(v.name), _type_of(v.type_tags)) for v in a.parameters)
        ctx = _Ctx(path, line, name, {p.name for p in params}, constants, predicates, issues)
        pre = _lift_cond(a.precondition, ctx) if a.precondition is not None else LAnd(())
        add, delete = _lift_effect(a.effect, ctx)
        actions[name] = ActionSchema(name, params, pre, tuple(add), tuple(delete), line)
        for p in params:
            if p.type != "object" and p.type not in types:
                issues.append(
                    Issue(f"unknown type {p.type!r} of parameter {p.name}", path, line, name)
                )
    domain = Domain(str(raw.name), path, types, constants, predicates, actions)
    if issues:
        prefix = "action "
        broken = {f[len(prefix) :] for i in issues if (f := i.field or "").startswith(prefix)}
        raise _Partial(replace(domain, broken=frozenset(broken)), issues)
    return domain


class _Partial(ModelError):
    """Issues in a domain that still parsed: the other files can be checked against it."""

    def __init__(self, domain: Domain, issues: list[Issue]) -> None:
        super().__init__(issues)
        self.domain = domain


def read_domain(path: Path) -> tuple[Domain | None, list[Issue]]:
    """:func:`load_domain` collecting its issues instead of raising, so a cell can check its
    other files in the same round.

    Returns:
        The domain (also when it has issues but parsed: refused constructs, unknown names) or
        None (unreadable, a syntax error, a requirement refused before parsing), and the
        issues.
    """
    try:
        return load_domain(path), []
    except _Partial as exc:
        return exc.domain, exc.issues
    except ModelError as exc:
        return None, exc.issues


def scheduling_domain(name: str, path: Path, tasks: Mapping[str, int | None]) -> Domain:
    """The domain of a cell without ``domain.pddl``: each task (name -> line) is an action of
    its own, with no parameters, no precondition and no effects, so the process's precedence
    alone orders the work."""
    actions = {t: ActionSchema(t, (), LAnd(()), (), (), line) for t, line in tasks.items()}
    return Domain(name, path, {}, {}, {}, actions, pddl=False)


def _line_of_requirement(text: str, name: str) -> int | None:
    m = re.search(r":" + re.escape(name) + r"\b", text, re.IGNORECASE)
    return text.count("\n", 0, m.start()) + 1 if m else None


@dataclass
class _Ctx:
    path: Path
    line: int | None
    action: str
    variables: set[str]
    constants: Mapping[str, str]
    predicates: Mapping[str, tuple[str, ...]]
    issues: list[Issue]

    def error(self, message: str) -> None:
        self.issues.append(Issue(message, self.path, self.line, f"action {self.action}"))


def _term(t: Any, ctx: _Ctx) -> str:
    from pddl.logic.terms import Variable

    if isinstance(t, Variable):
        name = "?" + str(t.name)
        if name not in ctx.variables:
            ctx.error(f"variable {name} is not a parameter")
        return name
    name = str(t.name)
    if name not in ctx.constants:
        ctx.error(f"unknown constant {name!r}")
    return name


def _atom(f: Any, ctx: _Ctx) -> LAtom:
    name = str(f.name)
    terms = tuple(_term(t, ctx) for t in f.terms)
    if name not in ctx.predicates:
        ctx.error(f"unknown predicate {name!r}")
    elif len(ctx.predicates[name]) != len(terms):
        ctx.error(
            f"predicate {name!r} takes {len(ctx.predicates[name])} arguments, got {len(terms)}"
        )
    return LAtom(name, terms)


def _lift_cond(f: Any, ctx: _Ctx) -> LCond:
    from pddl.logic.base import And, Not, Or
    from pddl.logic.predicates import EqualTo, Predicate

    if isinstance(f, Predicate):
        return _atom(f, ctx)
    if isinstance(f, EqualTo):
        return LEq(_term(f.left, ctx), _term(f.right, ctx))
    if isinstance(f, Not):
        return LNot(_lift_cond(f.argument, ctx))
    if isinstance(f, And):
        return LAnd(tuple(_lift_cond(p, ctx) for p in f.operands))
    if isinstance(f, Or):
        # `:precondition ()` parses as an empty disjunction; it means "no precondition".
        if not f.operands:
            return LAnd(())
        return LOr(tuple(_lift_cond(p, ctx) for p in f.operands))
    ctx.error(f"unsupported precondition construct {type(f).__name__.lower()} in {f}")
    return LAnd(())


def _lift_effect(f: Any, ctx: _Ctx) -> tuple[list[LAtom], list[LAtom]]:
    from pddl.logic.base import And, Not
    from pddl.logic.predicates import Predicate

    add: list[LAtom] = []
    delete: list[LAtom] = []
    parts = f.operands if isinstance(f, And) else ([] if f is None else [f])
    for p in parts:
        if isinstance(p, Predicate):
            add.append(_atom(p, ctx))
        elif isinstance(p, Not) and isinstance(p.argument, Predicate):
            delete.append(_atom(p.argument, ctx))
        else:
            ctx.error(f"unsupported effect construct {type(p).__name__.lower()} in {p}")
    return add, delete
