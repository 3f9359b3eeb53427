"""Fill the prompt templates in `prompts/` from the agent's knowledge.

The system prompts are byte-identical across calls (llama.cpp then reuses their cached
prefix); everything that changes goes into the user message, knowledge first and the
reply format last.
"""

from __future__ import annotations

import re
from functools import cache
from importlib import resources
from string import Template

from ..productions.base import Situation
from ..productions.predicates import PREDICATES
from ..sim.families import task_variables

HISTORY_SHOWN = 8
"""Past actions shown in [Action History]: the most recent ones (the prompt stays short)."""
PURPOSE_SHOWN = 160
"""Characters of each past action's purpose shown."""


@cache
def template(name: str) -> Template:
    text = resources.files("cogagent.prompts").joinpath(f"{name}.txt").read_text(
        encoding="utf-8")
    return Template(text)


def render(name: str, **fields: object) -> str:
    """Fill `prompts/<name>.txt`; a missing field is a KeyError naming it."""
    return template(name).substitute({k: str(v) for k, v in fields.items()}).rstrip() + "\n"


def system_prompt() -> str:
    """The one system prompt of every call: the robot's affordances and the rule language.

    The paper uses one system prompt for action selection and another for rule code. A
    CPU backend keeps only the last prompt's prefix in its cache, so alternating system
    prompts would recompute ~1,000 tokens per call (what that costs on a CPU:
    benchmarks/RESULTS.md); one byte-identical prompt is computed once per run.
    """
    return render("action_system") + "\n" + render("rule_system",
                                                     predicates=predicate_reference())


SECTION_HINTS = {
    "Current Task": "the task in your own words",
    "Common Strategies": "the usual steps for this kind of task",
    "Goal Conditions": "what must be true when the task is achieved",
    "Current Situation Analysis": "what the robot knows now that matters",
    "Task Analysis": "what is still missing to achieve the task",
    "Plan": "the next steps",
    "Option Evaluation": "the few options worth considering, and why",
    "Purpose": "why the chosen option helps",
    "Relevant Information": "the facts that made the choice right",
    "Specific Rule": "IF <conditions on this situation> THEN choose <the option>",
    "Generalizable Constants": "the ids and names that could be other ones",
    "Generalized Rule": "the specific rule with those constants written as <variables>",
    "Correspondence": "which constant each <variable> stands for here",
    "Variable Bindings": "each <variable> and how it is bound",
    "Precondition Relation": "each condition and what knowledge it is about",
    "Precondition Test": "each condition as a predicate of the rule language",
    "Error Interpretation": "what the test result means",
    "Error Attribution": "which part of the rule caused it",
    "Things to Change": "what to change in the rule",
}


def section_hint(sections: list[tuple[str, int]], option_section: str | None = None) -> str:
    """The reply layout with a short description of each section (a small model copies
    a placeholder such as '<text>' literally; a description it paraphrases)."""
    out = []
    for name, limit in sections:
        if name == option_section:
            out.append(f'[{name}]\n"<one option from [Possible Options], copied exactly>"')
        else:
            out.append(f"[{name}]\n({SECTION_HINTS.get(name, 'text')}; at most {limit} "
                       "characters)")
    return "\n".join(out)


def section_tokens(sections: list[tuple[str, int]]) -> int:
    """A max_tokens that fits free-text `sections` at their bounds, with headers: about 2
    characters a token, since ids such as Cabinet_1941c8ae cost a token per 2-3 characters
    (3 characters a token cut replies short: benchmarks/RESULTS.md)."""
    return sum(m for _, m in sections) // 2 + 10 * len(sections)


def situation_line(situation: Situation) -> str:
    """The situation in one line, for the rule-code and revision prompts (the full
    knowledge is in the action-selection exchange; this keeps those prompts short)."""
    env = situation.env
    held = env.gripper or "nothing"
    seen = sorted(o for o, k in env.objects.items() if k.visible)
    # not "at the starting position": a small model writes at(<starting_position>)
    place = f"in front of {env.location}" if env.location else "not at any receptacle yet"
    return (f"the robot is {place}; its gripper holds {held}; in view: "
            + (", ".join(seen) if seen else "nothing"))


SHOWN = {"object": ("holding", "visible", "pickupable", "sliceable", "sliced"),
         "receptacle": ("at", "explored", "openable", "is_open")}
"""The predicates facts_now states for an object and for a receptacle, true or NOT: the
ones the paper's tasks turn on (a longer list is copied whole into over-specific rules)."""
ID_RE = re.compile(r"\b[A-Z][A-Za-z0-9]*_[0-9a-f]{8}\b|\b[A-Z][A-Za-z]*[0-9]+\b")


def lifted_names(situation: Situation, action: str, family: str) -> dict[str, str]:
    """A <variable> for each thing the task or the chosen option names (and the gripper's
    object, the robot's place, where those objects lie): the family's slot for an id the
    task names (<receptacle>), `<slot>_id` for a thing of the type a task slot names
    (<object_id> for an apple in "find a/an apple"), else the thing's type
    (<cabinet>, then <cabinet_2>)."""
    env = situation.env
    task_vars = task_variables(situation.task, family)
    known = {k.lower(): k for k in [*env.receptacles, *env.objects]}
    names: dict[str, str] = {}
    for slot, v in task_vars.items():
        if v.lower() in known:
            names[known[v.lower()]] = f"<{slot}>"
    things = [t for t in ID_RE.findall(action) if t in env.receptacles or t in env.objects]
    things += [x for x in (env.gripper, env.location) if x]
    things += [o.location for t in list(things) if (o := env.objects.get(t)) and o.location]
    by_type = {v.lower(): slot for slot, v in task_vars.items() if v.lower() not in known}
    taken = set(names.values())
    for t in things:
        if t in names:
            continue
        kind = env.type_of(t).lower()
        base = f"<{by_type[kind]}_id" if kind in by_type else f"<{kind}"
        name, n = base + ">", 2
        while name in taken:
            name, n = f"{base}_{n}>", n + 1
        names[t] = name
        taken.add(name)
    return names


def facts_now(situation: Situation, action: str, family: str) -> str:
    """The knowledge about the things the task and the chosen option name, written as
    rule-language atoms that hold now (and a few that do not), each thing already
    written as a <variable> (see lifted_names), and what each variable stands for here.
    This is the knowledge in the rule language's terms, not advice: which atoms matter is
    left to the model; the variables spare a small model the step it fails most, writing
    a general rule from ids."""
    env = situation.env
    task_vars = task_variables(situation.task, family)
    by_type = {v.lower(): f"<{slot}>" for slot, v in task_vars.items()}
    names = lifted_names(situation, action, family)
    lines = ["gripper_empty()" if env.gripper is None else "NOT gripper_empty()"]
    for e, n in names.items():
        kind = env.type_of(e)
        lines.append(f"is_a({n}, {by_type.get(kind.lower(), kind)})")
        for name in SHOWN["object" if e in env.objects else "receptacle"]:
            try:
                holds = bool(PREDICATES[name].test(situation, (e,)))
            except Exception:  # a predicate that cannot judge this thing says nothing
                continue
            lines.append(f"{name}({n})" if holds else f"NOT {name}({n})")
        obj = env.objects.get(e)
        if obj is not None and obj.location in names:
            lines.append(f"located_in({n}, {names[obj.location]})")
    here = [f"{n} is {e}" for e, n in names.items()]
    here += [f"<{k}> is {v}" for k, v in task_vars.items()
             if f"<{k}>" not in names.values()]
    return "\n".join(lines) + ("\nHere " + "; ".join(here) + "." if here else "")


def predicate_reference() -> str:
    """One line per predicate of the live library (the rule system prompt's list)."""
    return "\n".join(f"* {p.signature}: {p.doc}" for _, p in sorted(PREDICATES.items()))


def bullet(lines: list[str], empty: str = " * none") -> str:
    return "\n".join(lines) if lines else empty


def knowledge_fields(situation: Situation, history: list[tuple[str, str]],
                     description: str = "") -> dict[str, str]:
    """[Current Task] ... [Action History] of the paper's action-selection prompt.
    `history` is (action, purpose) pairs, oldest first; only the last few are shown.
    `description` (what the task means, from the curriculum) follows the task."""
    env = situation.env
    prev = [f" * {t}: {ok}" for t, ok in situation.previous_tasks[-5:]]
    start = max(0, len(history) - HISTORY_SHOWN)
    hist = []
    for i, (action, purpose) in enumerate(history[start:], start + 1):
        p = purpose.replace("\n", " ").strip()
        if len(p) > PURPOSE_SHOWN:
            p = p[:PURPOSE_SHOWN - 3] + "..."
        hist.append(f" * (time {i}) {action}" + (f" (purpose: {p})" if p else ""))
    return {
        "task": situation.task + (f" ({description})" if description else ""),
        "location": env.render_location(),
        "spatial": bullet(env.render_spatial()),
        "objects": bullet(env.render_objects()),
        "previous": bullet(prev),
        "history": bullet(hist),
    }
