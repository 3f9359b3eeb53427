"""Rules as decision trees and the task hierarchy, for people (paper, Explainability).

Each family's rules become a decision list read as a tree: the inner node tests one
rule's conditions, its "yes" branch is that rule's effect, its "no" branch the next
rule; rules with higher utility stand nearer the root, as in the paper's appendix
figures. Leading conditions that consecutive rules share are merged into one node.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field

from ..sim.actions import VERBS
from ..sim.families import family_regex
from .base import DONE, MOTOR_PREFIX, QUIT, SUBTASK_PREFIX, Production
from .memory import ProceduralMemory
from .rule_lang import RuleProduction

SOURCES = {"rule": "hand-written", "llm": "learned from a model", "induce": "induced",
           "python": "Python", "goal": "goals from a model"}
"""A rule's provenance `source` as people are told it."""


def provenance_label(p: Production) -> str:
    """Where a rule came from, in a few words: who wrote it and, for an induced rule,
    whose decisions it was induced from (a model's, a teacher's, the look-ahead's)."""
    prov = p.provenance
    src = str(prov.get("source", "rule"))
    if src == "llm" and prov.get("model"):
        return f"learned from {prov['model']}"
    if src == "goal" and prov.get("model"):
        return f"goals from {prov['model']}"
    if src == "induce" and prov.get("decided_by"):
        return f"induced from {prov['decided_by']}'s decisions"
    return SOURCES.get(src, src)


def features(p: Production) -> list[str]:
    if isinstance(p, RuleProduction):
        return [c.text() for c in p.rule.conditions]
    return [p.description or p.name]


def effect(p: Production) -> str:
    if isinstance(p, RuleProduction):
        return p.rule.action
    return p.name


@dataclass
class Node:
    label: str
    leaf: bool = False
    yes: Node | None = None
    no: Node | None = None
    children: list[Node] = field(default_factory=list)


def family_tree(prods: list[Production]) -> Node | None:
    """A decision list over the family's rules, highest utility first."""
    ordered = sorted(prods, key=lambda p: (-p.utility, p.name))
    root: Node | None = None
    tail: Node | None = None
    for p in ordered:
        feats = features(p) or ["(always)"]
        node = Node(" AND ".join(feats))
        node.yes = Node(f"{effect(p)}  [{p.name} U={p.utility:.2f} N={p.count}]", leaf=True)
        if tail is None:
            root = node
        else:
            tail.no = node
        tail = node
    if tail is not None:
        tail.no = Node("(no rule: ask the LLM)", leaf=True)
    return root


def _called(p: Production, families: list[str]) -> list[str]:
    a = effect(p)
    if a.startswith(SUBTASK_PREFIX):
        task = a[len(SUBTASK_PREFIX):]
        generic = re.sub(r"<[a-z_0-9]+(?::type)?>", "X", task)
        for fam in families:
            if family_regex(fam).fullmatch(generic) or family_regex(fam).fullmatch(task):
                return [fam]
        return [task]
    if a.startswith(MOTOR_PREFIX):
        body = a[len(MOTOR_PREFIX):]
        verb = next((v.words for v in VERBS if body.startswith(v.words + " ")),
                    body.split()[0])
        return [f"built-in: {verb}"]
    if a in (DONE, QUIT):
        return []
    return [a]


def hierarchy(memory: ProceduralMemory) -> dict[str, list[str]]:
    """family -> the families and built-in actions its rules use."""
    fams = memory.families()
    out: dict[str, list[str]] = {f: [] for f in fams}
    for p in memory:
        for c in _called(p, fams):
            if c not in out[p.family]:
                out[p.family].append(c)
    return {k: sorted(v) for k, v in out.items()}


def _q(text: str) -> str:
    return text.replace("\\", "\\\\").replace('"', "'")


def to_dot(memory: ProceduralMemory) -> str:
    lines = ["digraph rules {", "  node [shape=box, fontname=Helvetica];"]
    n = 0

    def emit(node: Node | None, prefix: str) -> str | None:
        nonlocal n
        if node is None:
            return None
        n += 1
        name = f"{prefix}{n}"
        style = ", style=filled, fillcolor=gray85" if node.leaf else ""
        lines.append(f'  {name} [label="{_q(node.label)}"{style}];')
        for branch, label in ((node.yes, "yes"), (node.no, "no")):
            child = emit(branch, prefix)
            if child:
                lines.append(f'  {name} -> {child} [label="{label}"];')
        return name

    for i, fam in enumerate(memory.families()):
        lines.append(f'  subgraph cluster_{i} {{ label="{_q(fam)}";')
        emit(family_tree([p for p in memory if p.family == fam]), f"f{i}_")
        lines.append("  }")
    lines.append('  subgraph cluster_hierarchy { label="task hierarchy";')
    ids: dict[str, str] = {}
    for fam, called in hierarchy(memory).items():
        for x in [fam, *called]:
            if x not in ids:
                ids[x] = f"h{len(ids)}"
                fill = ", style=filled, fillcolor=gray85" if x.startswith("built-in") else ""
                lines.append(f'    {ids[x]} [label="{_q(x)}"{fill}];')
        for c in called:
            lines.append(f"    {ids[fam]} -> {ids[c]};")
    lines += ["  }", "}"]
    return "\n".join(lines) + "\n"


def _m(text: str) -> str:
    return text.replace('"', "#quot;").replace("<", "#lt;").replace(">", "#gt;")


def to_mermaid(memory: ProceduralMemory) -> str:
    lines = ["flowchart TD"]
    n = 0

    def emit(node: Node | None, prefix: str) -> str | None:
        nonlocal n
        if node is None:
            return None
        n += 1
        name = f"{prefix}{n}"
        lines.append(f'  {name}{"([" if node.leaf else "["}"{_m(node.label)}"'
                     f'{"])" if node.leaf else "]"}')
        for branch, label in ((node.yes, "yes"), (node.no, "no")):
            child = emit(branch, prefix)
            if child:
                lines.append(f"  {name} -->|{label}| {child}")
        return name

    for i, fam in enumerate(memory.families()):
        lines.append(f'  subgraph F{i}["{_m(fam)}"]')
        emit(family_tree([p for p in memory if p.family == fam]), f"f{i}_")
        lines.append("  end")
    lines.append('  subgraph H["task hierarchy"]')
    ids: dict[str, str] = {}
    for fam, called in hierarchy(memory).items():
        for x in [fam, *called]:
            if x not in ids:
                ids[x] = f"h{len(ids)}"
                lines.append(f'  {ids[x]}["{_m(x)}"]')
        for c in called:
            lines.append(f"  {ids[fam]} --> {ids[c]}")
    lines.append("  end")
    return "\n".join(lines) + "\n"
