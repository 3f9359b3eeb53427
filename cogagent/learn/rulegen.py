"""Two-step rule generation (English, then the rule language), validation by replay on
the state the rule came from, and bounded revision — the paper's Method and appendix.

1. Given the whole action-selection exchange, the model writes the rule in English:
   [Relevant Information] ... [Correspondence] (free text, bounded).
2. Given the generalised English rule, a fresh conversation whose system prompt is the
   rule language's reference asks for [Variable Bindings], [Precondition Relation],
   [Precondition Test] and the rule, constrained by the grammar generated from the live
   vocabulary, with the THEN part narrowed to the shape of the chosen option.
The rule is compiled (never executed as code) and must hold on the current situation and
give the chosen option (or, bound to the nearest thing first, the same action, legal
now, on another thing of the same type, provided the chosen one satisfies the rule too).
If not, the model sees the expected and the actual return (the appendix's code revision)
up to `max_revisions` times; a rule that never validates is discarded and logged, and the
caller still takes the chosen action.
"""

from __future__ import annotations

from collections.abc import Collection
from dataclasses import dataclass, field, replace

from ..backends import Grammar, Message, SectionReply
from ..productions.base import MOTOR_PREFIX, Situation
from ..productions.grammar import rule_reply_grammar
from ..productions.memory import ProceduralMemory
from ..productions.rule_lang import RuleError, RuleProduction, compile_rules
from ..sim.actions import parse_action
from ..sim.families import first_family
from .caller import ModelCaller
from .prompts import (
    facts_now,
    render,
    section_hint,
    section_tokens,
    situation_line,
    system_prompt,
)

ENGLISH_SECTIONS = [("Relevant Information", 400), ("Specific Rule", 300),
                    ("Generalizable Constants", 300), ("Generalized Rule", 300),
                    ("Correspondence", 200)]
CODE_SECTIONS = [("Variable Bindings", 300), ("Precondition Relation", 300),
                 ("Precondition Test", 300)]
REVISION_SECTIONS = [("Error Interpretation", 200), ("Error Attribution", 200),
                     ("Things to Change", 200)]
RULE_TOKENS = 260
"""Room for the rule itself after the free-text sections."""
DEFAULT_MAX_REVISIONS = 2


def curriculum_family(task: str, families: list[str]) -> str:
    """The curriculum family a task belongs to (the task itself if none matches)."""
    return first_family(task.strip(), families) or task.strip()


def scaled(sections: list[tuple[str, int]], scale: float) -> list[tuple[str, int]]:
    return [(n, max(40, int(m * scale))) for n, m in sections]


def rule_tokens(sections: list[tuple[str, int]]) -> int:
    """max_tokens for a reply of free-text `sections` and then one rule."""
    return section_tokens(sections) + RULE_TOKENS


def code_messages(task: str, family: str, action: str, english: str, correspondence: str,
                  situation: str, facts: str, sections: list[tuple[str, int]]) -> list[Message]:
    """Step 2's conversation: the shared system prompt and the rule-code request."""
    return [Message("system", system_prompt()),
            Message("user", render("rule_code", task=task, family=family, action=action,
                                   situation=situation, facts=facts, rule=english,
                                   correspondence=correspondence,
                                   format=format_hint(sections)))]


def rule_text(reply: str) -> str:
    """The rule between `[Rule]` and `[End]` of a step-2 or revision reply."""
    head = reply.find("[Rule]\n")
    end = reply.rfind("[End]")
    if head < 0 or end < head:
        raise ValueError("the reply has no [Rule] ... [End] block")
    return reply[head + len("[Rule]\n"):end].strip() + "\n"


def _check_layout(sections: list[tuple[str, int]], reply: str) -> str | None:
    """Structure only; what the rule means is judged by compiling and replaying it."""
    pos = 0
    text = reply.lstrip()
    for name, _ in [*sections, ("Rule", 0)]:
        h = f"[{name}]\n"
        i = text.find(h, pos)
        if i < 0:
            return f"missing section header [{name}] (in this order)"
        pos = i + len(h)
    if not text.rstrip().endswith("[End]"):
        return "the reply must end with [End]"
    return None


def rule_constraint(sections: list[tuple[str, int]], family: str, families: list[str],
                    action: str) -> Grammar:
    return Grammar(
        f"rule_reply:{family}",
        rule_reply_grammar(sections, family, families, form="lark", action=action),
        rule_reply_grammar(sections, family, families, form="gbnf", action=action),
        lambda text: _check_layout(sections, text))


def format_hint(sections: list[tuple[str, int]]) -> str:
    return section_hint(sections) + "\n[Rule]\n(one rule in the rule language: RULE, FAMILY, " \
        "DESCRIPTION, IF, AND ..., THEN)\n[End]"


@dataclass
class Check:
    production: RuleProduction | None
    error: str


def compile_reply(reply: str, family: str) -> Check:
    """The one rule of a reply, compiled (never run), and of the expected family."""
    try:
        prods = compile_rules(rule_text(reply), source="llm")
    except (RuleError, ValueError) as e:
        return Check(None, f"RuleError: {e}")
    if len(prods) != 1:
        return Check(None, f"expected exactly one rule, got {len(prods)}")
    p = prods[0]
    if p.family != family:
        return Check(p, f"the rule's FAMILY is {p.family!r}, expected {family!r}")
    return Check(p, "")


def check_rule(reply: str, family: str, situation: Situation, action: str,
               legal: Collection[str] | None = None) -> Check:
    """Compile the reply's rule and replay it on the situation it was written for, as the
    engine would match it there: `legal` is the options the agent had
    (DecisionRequest.options), and the rule binds the nearest things whose action is one
    of them."""
    compiled = compile_reply(reply, family)
    if compiled.error:
        return compiled
    p = compiled.production
    assert p is not None
    if legal is not None:
        situation = replace(situation, possible=frozenset(
            parse_action(o) for o in legal if o.startswith(MOTOR_PREFIX)))
    ok, reason = p.precondition(situation)
    if not ok and p.impossible:
        # Every binding's action cannot be taken now (`IF at(<r>) THEN move to <r>`): the
        # return is reported as for any other wrong action, expected against actual.
        return Check(p, f"precondition holds, action: {p.impossible}")
    if not ok:
        return Check(p, f"precondition does not hold: {reason}")
    got = p.apply()
    if got == action:
        return Check(p, "")
    # A rule whose conditions hold for the chosen thing, and whose first binding differs
    # from it only by another thing of the same type, explains the choice (ids differ
    # from kitchen to kitchen anyway); one that would first act on a thing of another
    # type does not.
    if same_up_to_type(got, action, situation) and p.can_give(situation, action):
        return Check(p, "")
    return Check(p, f"precondition holds, action: {got}")


def same_up_to_type(a: str, b: str, situation: Situation) -> bool:
    """Whether two actions are equal once every id in them is replaced by its type."""
    def typed(action: str) -> list[str]:
        return [situation.env.type_of(w) or w for w in action.split()]
    return typed(a) == typed(b)


@dataclass
class RuleOutcome:
    status: str
    """'learned', 'duplicate' (an equal rule exists), 'discarded' or 'no_reply'."""
    production: RuleProduction | None = None
    english: str = ""
    errors: list[str] = field(default_factory=list)


def _same_rule(a: RuleProduction, b: RuleProduction) -> bool:
    return (a.family, a.rule.conditions, a.rule.action) == (b.family, b.rule.conditions,
                                                            b.rule.action)


def write_rule(call: ModelCaller, exchange: list[Message], situation: Situation, action: str,
               family: str, families: list[str], memory: ProceduralMemory, *,
               scale: float = 1.0, max_revisions: int = DEFAULT_MAX_REVISIONS,
               provenance: dict | None = None,
               legal: Collection[str] | None = None) -> RuleOutcome:
    """Turn one action-selection exchange into a validated rule, or say why not.
    `legal`: the options the agent had (see check_rule)."""
    task = situation.task
    en_sections = scaled(ENGLISH_SECTIONS, scale)
    en_constraint = SectionReply(en_sections)
    en_messages = [*exchange, Message("user", render(
        "rule_english", family=family, action=action,
        format=section_hint(en_sections) + "\n[End]"))]
    en = call("rule_description", task, en_messages, en_constraint,
              section_tokens(en_sections))
    if en is None:
        return RuleOutcome("no_reply", errors=["the English rule broke its format"])
    parts = en.parsed.sections
    english = parts.get("Generalized Rule") or parts.get("Specific Rule", "")

    code_sections = scaled(CODE_SECTIONS, scale)
    messages = code_messages(task, family, action, english, parts.get("Correspondence", ""),
                             situation_line(situation), facts_now(situation, action, family),
                             code_sections)
    constraint = rule_constraint(code_sections, family, families, action)
    purpose, sections = "rule_code", code_sections
    errors: list[str] = []
    for attempt in range(max_revisions + 1):
        c = call(purpose, task, messages, constraint, rule_tokens(sections))
        if c is None:
            errors.append("the rule reply broke its format")
            break
        check = check_rule(c.text, family, situation, action, legal)
        if not check.error and check.production is not None:
            p = check.production
            for q in memory.productions.values():
                if isinstance(q, RuleProduction) and _same_rule(p, q):
                    return RuleOutcome("duplicate", q, english, errors)
            p = RuleProduction(replace(p.rule, name=memory.unique_name(p.name)), "llm")
            p.provenance = {"source": "llm", "model": c.model, "task": task,
                            "action": action, "english": english, "revisions": attempt,
                            **(provenance or {})}
            return RuleOutcome("learned", p, english, errors)
        errors.append(check.error)
        if attempt == max_revisions:
            break
        sections = scaled(REVISION_SECTIONS, scale)
        constraint = rule_constraint(sections, family, families, action)
        purpose = "revision"
        messages = [*messages, Message("assistant", c.text), Message("user", render(
            "revision", expected=action, got=check.error, situation=situation_line(situation),
            facts=facts_now(situation, action, family),
            format=format_hint(sections)))]
    return RuleOutcome("discarded", None, english, errors)
