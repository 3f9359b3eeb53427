"""LLM action selection: the paper's prompt sections in, one legal option out.

The reply's chain-of-thought sections are a SectionReply constraint whose option
section enumerates every legal option of this step, parameterised subtasks filled with
the ids and types the robot knows; so a constrained reply always names one of them.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

from ..backends import Message, SectionReply
from ..engine.agent import DecisionRequest
from ..productions.base import (
    DONE,
    MOTOR_PREFIX,
    QUIT,
    SUBTASK_PREFIX,
    Situation,
)
from ..sim.catalog import RECEPTACLE_TYPES, normalize_type
from ..sim.families import slot_of, task_family, task_variables
from .caller import ModelCaller
from .curriculum import describe_task, named_by_id
from .prompts import (
    bullet,
    knowledge_fields,
    render,
    section_hint,
    section_tokens,
    system_prompt,
)
from .rulegen import scaled

SECTIONS: tuple[tuple[str, int], ...] = (
    ("Current Task", 120), ("Common Strategies", 400), ("Goal Conditions", 200),
    ("Current Situation Analysis", 400), ("Task Analysis", 300), ("Plan", 300),
    ("Option Evaluation", 500), ("Option Suggestion", 1), ("Purpose", 200),
)
"""The paper's reply sections with the character bound of each free-text one."""
OPTION_SECTION = "Option Suggestion"
SLOT_RE = re.compile(r"<([a-z_][a-z0-9_]*)>")
MAX_FILLS = 400
"""Most filled-in subtask options per family in the constraint (two slots of ~20)."""
RECEPTACLES = frozenset(normalize_type(t) for t in RECEPTACLE_TYPES)
"""The catalog's receptacle types: a family's tool of these (clearing's countertops) is
no object to find before one is seen."""
DEFAULT_SCALE = 0.5
"""Section bounds are the paper-sized ones times this: small local models write less,
and a CPU decodes about 10 tokens a second."""


def scaled_sections(scale: float) -> list[tuple[str, int]]:
    """The section bounds times `scale` (smaller for slow models), at least 40 each."""
    return [(n, 1) if n == OPTION_SECTION else (n, m) for n, m in scaled(list(SECTIONS), scale)]


def reply_tokens(sections: list[tuple[str, int]]) -> int:
    """A max_tokens that fits every section at its bound, the option line included."""
    return section_tokens([s for s in sections if s[0] != OPTION_SECTION]) + 120


def fills(family: str, situation: Situation, extra_types: tuple[str, ...] = (),
          able: bool = False) -> list[str]:
    """A parameterised subtask with every slot filled the way the curriculum poses the
    family's tasks (so its learned rules serve it): known receptacles for the receptacle
    slots (`sim.families.slot_of`), known objects otherwise; by id or by lower-case type as
    curriculum.named_by_id says. `extra_types` are object types offered though none has
    been seen yet (finding an apple is the first step of slicing one). `able`: an object
    slot takes only things the agent has seen to have its slot's property (`Slot.want`:
    a stove knob, seen not to be pickupable, is no thing to pick and place)."""
    env = situation.env
    out = [family]
    for slot in SLOT_RE.findall(family):
        spec = slot_of(family, slot)
        receptacle_slot = spec.kind == "receptacle"
        things = env.receptacles if receptacle_slot else env.objects
        seen = {t.type.lower() for t in things.values()}
        if able and not receptacle_slot:
            things = {i: o for i, o in things.items() if getattr(o, spec.want, True)}
        extra = set() if receptacle_slot else {t.lower() for t in extra_types}
        if able:  # an unseen type only where nothing of it has been seen
            extra -= seen
        values = (sorted(things) if named_by_id(family, slot)
                  else sorted({t.type.lower() for t in things.values()} | extra))
        out = [t.replace(f"<{slot}>", v, 1) for t in out for v in values][:MAX_FILLS]
    return [t for t in out if not SLOT_RE.search(t)]


@dataclass
class Options:
    """What [Possible Options] shows, and the concrete options the constraint allows."""

    shown: list[str]
    legal: list[str]


def unseen_types(request: DecisionRequest) -> tuple[str, ...]:
    """Object types an object slot may name before one has been seen: those the tasks on
    the stack name (slice a/an apple -> apple) and the object tools their families use
    (the knife of slicing)."""
    families = [o[len(SUBTASK_PREFIX):] for o in request.options
                if o.startswith(SUBTASK_PREFIX)]
    env = request.situation.env
    out = {t for frame in request.agent.stack.frames
           if (f := task_family(frame.task)) is not None for t in f.tools
           if t not in RECEPTACLES}
    for frame in request.agent.stack.frames:
        for family in families:
            for slot, value in task_variables(frame.task, family).items():
                if slot_of(family, slot).kind == "object":  # a thing named by id: its type
                    out.add(env.objects[value].type.lower() if value in env.objects
                            else value.lower())
    return tuple(sorted(out))


def build_options(request: DecisionRequest, end_conditions: dict[str, str], *,
                  fixed: bool = True) -> Options:
    """The options shown and the legal ones. `fixed`: a filled subtask that is the current
    task or one below it is not legal (attending to it again is a loop the stack refuses),
    and an object slot may name a type not seen yet (unseen_types). select_action passes
    False by default: its recorded exchanges (tests/data) were made with the old options,
    and the options are part of each recorded request's key."""
    shown: list[str] = []
    legal: list[str] = []
    moves = [o for o in request.options if o.startswith(MOTOR_PREFIX + "move to ")]
    if moves:
        shown.append(f" * {MOTOR_PREFIX}move to <receptacle> (any receptacle in [Spatial "
                     "Knowledge])")
    for o in request.options:
        if o.startswith(SUBTASK_PREFIX):
            family = o[len(SUBTASK_PREFIX):]
            # Shown even before anything is known to fill it with (then not legal): the
            # recorded test exchanges were made so; hiding it is a prompt change.
            if fixed:
                filled = [f for f in fills(family, request.situation, unseen_types(request),
                                           able=True)
                          if not request.agent.stack.blacklisted_subtask(f)]
            else:
                filled = fills(family, request.situation)
            end = end_conditions.get(family, "")
            shown.append(f" * {o} (Apply anytime." + (f" End condition: {end})" if end
                                                      else ")"))
            legal += [SUBTASK_PREFIX + f for f in filled]
        elif o in (DONE, QUIT):
            shown.append(f" * {o}")
            legal.append(o)
        else:
            if o not in moves:
                shown.append(f" * {o}")
            legal.append(o)
    blocked = set(request.blacklisted) | set(request.left_out)
    legal = list(dict.fromkeys(o for o in legal if o not in blocked))
    return Options(shown, legal)


@dataclass
class ActionChoice:
    option: str
    purpose: str
    messages: list[Message]
    """The whole exchange: system, user prompt and the model's reply."""


def action_messages(request: DecisionRequest, history: list[tuple[str, str]],
                    options: Options, constraint: SectionReply,
                    descriptions: dict[str, str]) -> list[Message]:
    fields = knowledge_fields(request.situation, history,
                              describe_task(request.situation.task, descriptions))
    user = render("action_user", **fields, options=bullet(options.shown),
                  blacklisted=bullet([f" * {b}" for b in request.blacklisted]),
                  format=section_hint(constraint.sections, OPTION_SECTION) + "\n[End]")
    return [Message("system", system_prompt()), Message("user", user)]


def select_action(call: ModelCaller, request: DecisionRequest, history: list[tuple[str, str]],
                  end_conditions: dict[str, str], descriptions: dict[str, str], *,
                  scale: float = 1.0, purpose: str = "action_selection",
                  fixed_options: bool = False) -> ActionChoice | None:
    """Ask for one option; None when the reply broke its constraint every time.
    `descriptions` (family -> meaning, from the curriculum) explain [Current Task].
    `fixed_options`: see build_options."""
    options = build_options(request, end_conditions, fixed=fixed_options)
    sections = scaled_sections(scale)
    constraint = SectionReply(sections, OPTION_SECTION, options.legal)
    messages = action_messages(request, history, options, constraint, descriptions)
    c = call(purpose, request.situation.task, messages, constraint, reply_tokens(sections))
    if c is None:
        return None
    parsed = c.parsed
    return ActionChoice(parsed.option, parsed.sections.get("Purpose", ""),
                        [*messages, Message("assistant", c.text)])
