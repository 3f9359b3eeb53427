"""The rule language's grammar, generated from the live vocabulary (predicates, motor
actions, task families), in the forms the backends need: Lark (outlines, llguidance)
and GBNF (llama.cpp). A constrained backend therefore cannot produce a rule that calls
a predicate that does not exist or attends to a subtask nobody knows."""

from __future__ import annotations

import json
import re
from importlib import resources
from string import Template

from ..grammar_text import section_text_term
from ..sim.actions import VERBS
from ..sim.families import family_regex
from .predicates import PREDICATES

_ARG = {"R": "ent", "O": "ent", "E": "ent", "T": "val", "S": "string", "B": "bool"}
_TEXT_MAX = 300


def _lit(text: str) -> str:
    """A double-quoted literal valid in both Lark and GBNF."""
    return json.dumps(text)


def _atoms(upper_terminals: bool) -> str:
    alts = []
    for name, p in sorted(PREDICATES.items()):
        if not p.kinds:
            alts.append(_lit(f"{name}()"))
            continue
        args = ' ", " '.join(_ARG[k].upper() if upper_terminals and _ARG[k] in
                             ("string", "bool") else _ARG[k] for k in p.kinds)
        alts.append(f'{_lit(name + "(")} {args} ")"')
    return ("\n    | " if upper_terminals else " | ").join(alts)


def _subtask(families: list[str], var: str, upper: bool) -> str:
    """A subtask is a known family with each <slot> filled by a variable, a constant,
    or a single lower/upper-case word."""
    if not families:
        return _lit("none")  # nothing learned yet: no subtask can be named
    alts = []
    for fam in sorted(set(families)):
        parts = re.split(r"(<[a-z_][a-z0-9_]*>)", fam)
        pieces = [(_lit(x) if not x.startswith("<") else var) for x in parts if x]
        alts.append(" ".join(pieces))
    # llama.cpp's GBNF parser ends a rule at a newline, so GBNF alternatives stay on one line.
    return ("\n    | " if upper else " | ").join(alts)


SUBTASK_SLOT = {True: "(VAR | CONST | WORD)", False: "(var | const | word)"}
"""A subtask's <slot> holds a variable or a type (Cabinet, or lower-case as the
curriculum poses tasks: apple), in Lark (True) and GBNF (False)."""



def _motor(upper: bool) -> str:
    """The motor actions, from sim.actions.VERBS, every argument an `ent`."""
    prep = "PREP" if upper else '(" in " | " on ")'
    return " | ".join(_lit(v.words + " ") + " " + f" {prep} ".join(["ent"] * len(v.args))
                      for v in VERBS)


def action_shape(action: str, families: list[str], *, form: str) -> str:
    """A grammar body for THEN actions of the same shape as `action` (the option the
    model chose): same kind, verb and preposition, each argument a <variable> (a motor
    action acts on one thing, which a type cannot name). Validation then checks the
    bound values; the shape keeps a small model from writing a rule that could never
    reproduce its own choice."""
    upper = form == "lark"
    ent = "VAR" if upper else "var"
    if action.startswith(("special action:", "attend to subtask: ")) is False and \
            not action.startswith("motor action: "):
        raise ValueError(f"not an option: {action!r}")
    if action.startswith("special action:"):
        return _lit(action)
    if action.startswith("attend to subtask: "):
        sub = action[len("attend to subtask: "):]
        fams = [f for f in families if family_regex(f).fullmatch(sub)] or families
        slot = SUBTASK_SLOT[upper]
        return f'{_lit("attend to subtask: ")} ({_subtask(fams, slot, upper)})'
    motor = action[len("motor action: "):]
    for verb in sorted((v.words for v in VERBS), key=len, reverse=True):
        if motor.startswith(verb + " "):
            break
    else:
        raise ValueError(f"unknown motor action {motor!r}")
    if verb == "put":
        prep = " in " if " in " in motor else " on "
        return f'{_lit("motor action: put ")} {ent} {_lit(prep)} {ent}'
    return f'{_lit(f"motor action: {verb} ")} {ent}'


def rule_grammar(family: str, families: list[str], *, form: str,
                 action: str | None = None) -> str:
    """The grammar of one rule for `family`, naming `families` as possible subtasks.
    `form` is "lark" or "gbnf". With `action`, the THEN part is narrowed to its shape
    (see action_shape)."""
    if form not in ("lark", "gbnf"):
        raise ValueError(f"unknown grammar form {form!r}")
    upper = form == "lark"
    tmpl = resources.files("cogagent.grammars").joinpath(f"rule.{form}.tmpl").read_text(
        encoding="utf-8")
    slot = SUBTASK_SLOT[upper]
    text = Template(tmpl).substitute(
        atoms=_atoms(upper),
        motor=_motor(upper),
        subtasks=_subtask(families, slot, upper),
        family=_lit(family),
        max_text=_TEXT_MAX,
    )
    if action is not None:
        head = "action:" if upper else "action ::="
        lines = [f"{head} {action_shape(action, families, form=form)}"
                 if ln.startswith(head) else ln for ln in text.splitlines()]
        text = "\n".join(lines) + "\n"
    return text + ("WORD: /[a-z][a-z]{0,20}/\n" if upper else "word ::= [a-z] [a-z]{0,20}\n")


def rule_reply_grammar(sections: list[tuple[str, int]], family: str, families: list[str],
                       *, form: str, action: str | None = None) -> str:
    """Bounded free-text `[Section]` blocks (not opening with "(", as SectionReply), then
    `[Rule]` holding one rule, then `[End]`: the second rule-generation step's whole
    reply as one grammar."""
    upper = form == "lark"
    rule = rule_grammar(family, families, form=form, action=action)
    rule = rule.replace("start:", "rule:", 1) if upper else rule.replace("root ::=", "rule ::=", 1)
    body, terms = [], []
    for i, (name, m) in enumerate(sections):
        body.append(_lit(f"[{name}]\n"))
        if upper:
            body.append(f"SECT{i}")
            terms.append(section_text_term(f"SECT{i}", m, "lark"))
        else:
            body.append(f"sect{i}")
            terms.append(section_text_term(f"sect{i}", m, "gbnf"))
    body += [_lit("[Rule]\n"), "rule", _lit("\n[End]")]
    start = ("start: " if upper else "root ::= ") + " ".join(body)
    return "\n".join([start, *terms]) + "\n" + rule


def conditions_grammar(*, form: str, most: int = 4) -> str:
    """`IF <condition>` then at most `most` - 1 `AND <condition>` lines, nothing else: a
    goal condition (learn.ending), in the rule language's own condition syntax. The bound
    ends a reply that repeats itself (SmolLM2 wrote one condition until its token limit)."""
    text = rule_grammar("goal", [], form=form)
    head = "start:" if form == "lark" else "root ::="
    more = f"~ 0..{most - 1}" if form == "lark" else f"{{0,{most - 1}}}"
    lines = []
    for ln in text.splitlines():
        if ln.startswith(head):
            ln = f"{head} conditions"
        elif ln.startswith(("conditions:", "conditions ::=")):
            assert ln.endswith(")*"), ln
            ln = ln[:-1] + more
        lines.append(ln)
    return "\n".join(lines) + "\n"
