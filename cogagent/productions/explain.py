"""Rules as decision trees and the task hierarchy, for people (paper, Explainability).

Each family's rules become a decision list read as a tree: the inner node tests one
rule's conditions, its "yes" branch is that rule's effect, its "no" branch the next
rule; rules with higher utility stand nearer the root, as in the paper's appendix
figures. Leading conditions that consecutive rules share are merged into one node.
"""

from __future__ import annotations

import re
from collections.abc import Callable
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


Shown = list[tuple[str, str, str, str]]
"""A drawing's parts in order: ("node", name, label, "leaf" or "") and ("edge", from,
to, label)."""


def _drawn(memory: ProceduralMemory) -> tuple[list[tuple[int, str, Shown]], Shown]:
    """What both drawings show, in the order they show it: each family (its index, its
    name, its tree depth first, node names numbered across the drawing), then the task
    hierarchy (a node where first met, "leaf" for a built-in, then its family's calls)."""
    n = 0

    def tree(node: Node, prefix: str) -> Shown:
        nonlocal n
        n += 1
        name = f"{prefix}{n}"
        out: Shown = [("node", name, node.label, "leaf" if node.leaf else "")]
        for branch, label in ((node.yes, "yes"), (node.no, "no")):
            if branch is not None:
                sub = tree(branch, prefix)
                out += [*sub, ("edge", name, sub[0][1], label)]
        return out

    families = []
    for i, fam in enumerate(memory.families()):
        root = family_tree([p for p in memory if p.family == fam])
        families.append((i, fam, tree(root, f"f{i}_") if root is not None else []))
    ids: dict[str, str] = {}
    shown: Shown = []
    for fam, called in hierarchy(memory).items():
        for x in [fam, *called]:
            if x not in ids:
                ids[x] = f"h{len(ids)}"
                shown.append(("node", ids[x], x, "leaf" if x.startswith("built-in") else ""))
        shown += [("edge", ids[fam], ids[c], "") for c in called]
    return families, shown


Format = Callable[[str, str, str], str]


def _lines(shown: Shown, node: Format, edge: Format) -> list[str]:
    return [(node if kind == "node" else edge)(a, b, c) for kind, a, b, c in shown]


def to_dot(memory: ProceduralMemory) -> str:
    families, calls = _drawn(memory)
    gray = ", style=filled, fillcolor=gray85"

    def node(indent: str) -> Format:
        return lambda a, b, c: f'{indent}{a} [label="{_q(b)}"{gray if c else ""}];'

    lines = ["digraph rules {", "  node [shape=box, fontname=Helvetica];"]
    for i, fam, tree in families:
        lines.append(f'  subgraph cluster_{i} {{ label="{_q(fam)}";')
        lines += _lines(tree, node("  "), lambda a, b, c: f'  {a} -> {b} [label="{c}"];')
        lines.append("  }")
    lines.append('  subgraph cluster_hierarchy { label="task hierarchy";')
    lines += _lines(calls, node("    "), lambda a, b, c: f"    {a} -> {b};")
    lines += ["  }", "}"]
    return "\n".join(lines) + "\n"


def _m(text: str) -> str:
    return text.replace('"', "#quot;").replace("<", "#lt;").replace(">", "#gt;")


def to_mermaid(memory: ProceduralMemory) -> str:
    families, calls = _drawn(memory)
    lines = ["flowchart TD"]
    for i, fam, tree in families:
        lines.append(f'  subgraph F{i}["{_m(fam)}"]')
        lines += _lines(tree, lambda a, b, c: f'  {a}{"([" if c else "["}"{_m(b)}"'
                        f'{"])" if c else "]"}', lambda a, b, c: f"  {a} -->|{c}| {b}")
        lines.append("  end")
    lines.append('  subgraph H["task hierarchy"]')
    lines += _lines(calls, lambda a, b, c: f'  {a}["{_m(b)}"]', lambda a, b, c: f"  {a} --> {b}")
    lines.append("  end")
    return "\n".join(lines) + "\n"
