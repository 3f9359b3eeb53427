"""The critic, after each task family's training: an end condition summarised from the
rules whose effect is `done`, and keep / modify / remove for every rule of the family.

A modified rule's new English goes through rule generation's second step again. There
is no situation to replay it on, so it must only compile, keep its family and keep the
shape of the old rule's action; it starts with the untried utility.
"""

from __future__ import annotations

import json
import re
from dataclasses import dataclass, field, replace

from ..backends import Grammar, Message
from ..grammar_text import section_text_term
from ..productions.base import DONE
from ..productions.memory import ProceduralMemory
from ..productions.rule_lang import RuleProduction
from .caller import ModelCaller
from .edits import MemoryEdits
from .log import RunLog
from .prompts import render, section_tokens, system_prompt
from .rulegen import (
    CODE_SECTIONS,
    code_messages,
    compile_reply,
    rule_constraint,
    rule_tokens,
    scaled,
)

END_MAX = 200
MODIFY_MAX = 300
REASON_MAX = 200
VERDICT_RE = re.compile(r"^([a-z][a-z0-9_]*): (keep|remove: (.+)|modify: (.+))$")
"""A removal names its reason, logged with it: a bare keep or remove let a correct rule
go with nothing said (what happened: benchmarks/RESULTS.md)."""


def _lit(s: str) -> str:
    return json.dumps(s)


def critic_grammar(names: list[str], form: str) -> str:
    """[End Condition] text (a bounded section, as in SectionReply), then one verdict line
    per rule, in the order given."""
    lines = [_lit(f"{n}: ") + (" verdict " if form == "gbnf" else " VERDICT ") + _lit("\n")
             for n in names]
    if form == "lark":
        return "\n".join([
            'start: "[End Condition]\\n" ENDTEXT "[Verdicts]\\n" ' + " ".join(lines)
            + ' "[End]"',
            section_text_term("ENDTEXT", END_MAX, "lark"),
            f'VERDICT: "keep" | /remove: [^\\[\\]\\n]{{1,{REASON_MAX}}}/'
            f' | /modify: [^\\[\\]\\n]{{1,{MODIFY_MAX}}}/']) + "\n"
    return "\n".join([
        'root ::= "[End Condition]\\n" endtext "[Verdicts]\\n" ' + " ".join(lines) + ' "[End]"',
        section_text_term("endtext", END_MAX, "gbnf"),
        f'verdict ::= "keep" | "remove: " [^\\[\\]\\n]{{1,{REASON_MAX}}}'
        f' | "modify: " [^\\[\\]\\n]{{1,{MODIFY_MAX}}}']) + "\n"


@dataclass
class Critique:
    end_condition: str
    verdicts: dict[str, tuple[str, str]] = field(default_factory=dict)
    """rule name -> ('keep', ''), ('remove', the reason) or ('modify', new English)."""


def parse_critique(text: str, names: list[str]) -> Critique:
    t = text.strip()
    if not t.startswith("[End Condition]\n") or "[Verdicts]\n" not in t \
            or not t.endswith("[End]"):
        raise ValueError("expected [End Condition], [Verdicts] and [End]")
    end, rest = t[len("[End Condition]\n"):].split("[Verdicts]\n", 1)
    out = Critique(end.strip())
    for line in rest[:-len("[End]")].strip().splitlines():
        m = VERDICT_RE.match(line.strip())
        if not m:
            raise ValueError(f"bad verdict line {line!r}; write '<rule>: keep', '<rule>: "
                             "remove: <why>' or '<rule>: modify: <English>'")
        kind = "modify" if m.group(4) else "remove" if m.group(3) else "keep"
        # critique_family applies every verdict: one for a rule of another family (or none)
        # would remove that rule, or raise KeyError.
        if m.group(1) not in names or m.group(1) in out.verdicts:
            raise ValueError(f"verdict for {m.group(1)!r}: give one verdict for each of "
                             f"{names} and no other")
        out.verdicts[m.group(1)] = (kind, (m.group(3) or m.group(4) or "").strip())
    missing = [n for n in names if n not in out.verdicts]
    if missing:
        raise ValueError(f"no verdict for rule(s) {missing}")
    if not out.end_condition:
        raise ValueError("the end condition is empty")
    return out


def critic_constraint(names: list[str]) -> Grammar:
    def check(text: str) -> str | None:
        try:
            parse_critique(text, names)
        except ValueError as e:
            return str(e)
        return None
    return Grammar("critic", critic_grammar(names, "lark"), critic_grammar(names, "gbnf"),
                   check)


def _describe(p: RuleProduction) -> str:
    effect = " (effect: done)" if p.rule.action == DONE else ""
    return f" * {p.name}: {p.description or p.rule.action}{effect}"


def critique_family(call: ModelCaller, family: str, families: list[str],
                    memory: ProceduralMemory, log: RunLog, *,
                    scale: float = 1.0) -> Critique | None:
    """Ask the critic about `family` and apply its verdicts to `memory` (saved)."""
    prods = sorted((p for p in memory if p.family == family and isinstance(p, RuleProduction)),
                   key=lambda p: p.name)
    if not prods:
        return None
    names = [p.name for p in prods]
    fmt = "[End Condition]\n<one sentence>\n[Verdicts]\n" + "".join(
        f"{n}: keep | remove: <why it is wrong> | modify: <English rule>\n" for n in names) \
        + "[End]"
    messages = [Message("system", system_prompt()), Message("user", render("critic", family=family,
                                       rules="\n".join(_describe(p) for p in prods),
                                       format=fmt))]
    # each verdict line sized as a section of MODIFY_MAX characters (the longest verdict)
    c = call("critic", family, messages, critic_constraint(names),
             section_tokens([("End Condition", END_MAX), *((n, MODIFY_MAX) for n in names)]))
    if c is None:
        log.event("critic_failed", family=family)
        return None
    crit = parse_critique(c.text, names)
    edits = MemoryEdits(memory)
    for name, (kind, english) in sorted(crit.verdicts.items()):
        if kind == "remove":
            edits.remove(name)
            log.event("rule_removed", family=family, rule=name, reason=english)
        elif kind == "modify":
            new = rewrite_rule(call, memory.productions[name], english, families, memory,
                               scale)
            if new is None:
                log.event("rule_modify_failed", family=family, rule=name, english=english)
                continue
            edits.remove(name)
            edits.add(new, new.provenance)
            log.event("rule_modified", family=family, rule=name, new=new.name,
                      english=english)
    return crit


def rewrite_rule(call: ModelCaller, old: RuleProduction, english: str, families: list[str],
                 memory: ProceduralMemory, scale: float) -> RuleProduction | None:
    """Step 2 of rule generation for a critic's new English (compile check only)."""
    sections = scaled(CODE_SECTIONS, scale)
    messages = code_messages(old.family, old.family, old.rule.action, english,
                             "(see the rule's variables)", "(any situation of the family)",
                             "(not shown: the rule must serve every task)", sections)
    c = call("rule_code", old.family, messages,
             rule_constraint(sections, old.family, families, old.rule.action),
             rule_tokens(sections))
    if c is None:
        return None
    compiled = compile_reply(c.text, old.family)
    if compiled.error or compiled.production is None:
        return None
    rule = compiled.production.rule
    p = RuleProduction(replace(rule, name=memory.unique_name(old.name + "_m")), "llm")
    p.provenance = {"source": "llm", "model": c.model, "modified_from": old.name,
                    "english": english}
    return p
