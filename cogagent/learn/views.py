"""What the model reads of a situation, per prompt (`[decide] prompt`): the paper's
sectioned knowledge fields, the compact view, the listed view (the legal options filled
in), and the listed view after the worked examples of the task's family (`examples`).
Every family is treated alike: relevance is what the task's slots and its family's tools
name, and a subtask is left out as achieved only where the agent's own goal rules say so.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Callable
from functools import cache
from typing import Any

from ..backends import Message
from ..engine.agent import DecisionRequest
from ..productions.base import DONE, QUIT, SUBTASK_PREFIX, Situation
from ..sim.actions import MOTOR_PREFIX
from ..sim.catalog import normalize_type
from ..sim.families import task_family, task_variables
from ..sim.types import GRIPPER
from .curriculum import describe_task
from .ids import ShortIds, option_kind
from .prompts import bullet, knowledge_fields, render, system_prompt, template
from .selection import Options

PROMPTS = ("paper", "compact", "listed", "examples")
THINGS_SHOWN = 4
"""Objects listed in the compact prompt: the task's first, then others in view."""
UNEXPLORED_SHOWN = 2
RECEPTACLES_SHOWN = 5
"""Receptacles listed: the current one, the task's that are unexplored or hold things,
the nearest unexplored, the task's others; the rest are counted."""
CONTENTS_SHOWN = 3
HISTORY_COMPACT = 3
EXAMPLE_SITUATION = "=== situation"
EXAMPLE_ANSWER = "=== answer"
"""The markers of prompts/decide_examples.txt (benchmarks/make_examples.py writes it)."""
SHORT_PROMPTS = ("compact", "listed", "examples")
"""The prompts that name things by ShortIds."""
LISTED_PROMPTS = ("listed", "examples")


def same(text: str) -> str:
    """The paper-sized prompt keeps the ids."""
    return text


def namer(request: DecisionRequest, prompt: str) -> Any:
    """How the options and ids read in `prompt` (SHORT_PROMPTS: ShortIds)."""
    return ShortIds(request.situation.env) if prompt in SHORT_PROMPTS else same



def compact_user(request: DecisionRequest, history: list[tuple[str, str]], legal: list[str],
                 descriptions: dict[str, str], listed: bool = False,
                 achieved: Achieved | None = None) -> str:
    """The compact view's text (compact_view)."""
    return compact_view(request, history, legal, descriptions, listed, achieved)[0]


def receptacles_shown(env: Any, named: Callable[[str, str], bool]
                      ) -> tuple[list[Any], list[str], str]:
    """The receptacles the compact view shows (RECEPTACLES_SHOWN: where the robot is, the
    task's unexplored or holding things, the nearest unexplored, the task's others), their
    lines, and the count of all."""
    here = env.location
    by_distance = sorted(env.receptacles.values(),
                         key=lambda r: (round(env.distance_to(r.id), 2), r.id))
    unexplored = [r.id for r in by_distance if not r.explored][:UNEXPLORED_SHOWN]

    def rank(r) -> int:
        if r.id == here:
            return 0
        if named(r.id, r.type) and (not r.explored or r.contents):
            return 1
        return 2 if r.id in unexplored else 3 if named(r.id, r.type) else 9
    picked = sorted((r for r in by_distance if rank(r) < 9), key=rank)[:RECEPTACLES_SHOWN]
    recs = [f" * {r.id} {env.distance_to(r.id):.1f} m, {receptacle_state(r)}"
            for r in by_distance if r in picked]
    n_explored = sum(1 for r in env.receptacles.values() if r.explored)
    rest = (f"{len(env.receptacles)} receptacles known: {n_explored} explored, "
            f"{len(env.receptacles) - n_explored} not explored.")
    return picked, recs, rest


def compact_view(request: DecisionRequest, history: list[tuple[str, str]], legal: list[str],
                 descriptions: dict[str, str], listed: bool = False,
                 achieved: Achieved | None = None) -> tuple[str, list[str]]:
    """The compact, relevance-ordered view (prompts/decide_user.txt): the task's things
    and where they are, the current place and the gripper, a count of the rest with the
    nearest unexplored receptacles, the last few actions, the option kinds (`listed`:
    the legal options filled with what the view shows instead, listed_options); and the
    options it lists ([] where it shows kinds)."""
    sit = request.situation
    env = sit.env
    stack = [f.task for f in request.agent.stack.frames] or [sit.task]
    families = [o[len(SUBTASK_PREFIX):] for o in request.options
                if o.startswith(SUBTASK_PREFIX)] + [k for k in descriptions]

    def named_by(task: str) -> set[str]:
        return {normalize_type(v) for f in families for v in task_variables(task, f).values()}
    named_types = set().union(*map(named_by, stack))
    wanted = named_types | {tool for t in stack if (f := task_family(t)) is not None
                            for tool in f.tools}

    def named(ident: str, type_: str) -> bool:
        return normalize_type(type_) in wanted or normalize_type(ident) in wanted

    def task_thing(o) -> bool:
        """Named by the stack, or, where it names no type (clearing), lying on what
        the task uses: the things the task is about."""
        if named(o.id, o.type):
            return True
        r = env.receptacles.get(o.location) if not named_types else None
        return r is not None and named(r.id, r.type)

    here = env.location
    place = place_of(env)
    held = env.gripper
    gripper = held or "nothing"  # an id begins with its type
    task_things, in_view = [], []
    for o in sorted(env.objects.values(), key=lambda o: (env.distance_to(o.id), o.id)):
        text = (f" * {o.id} {where(o)}" + (", in view" if o.visible else "")
                + (", sliced" if o.is_sliced else ""))
        if task_thing(o):
            task_things.append((o.id, text))
        elif o.visible:
            in_view.append((o.id, text))
    things = task_things[:THINGS_SHOWN] + in_view[:max(0, THINGS_SHOWN - len(task_things))]
    lines = [text for _, text in things]
    hidden = len(task_things) + len(in_view) - len(lines)
    if hidden > 0:
        lines.append(f" * and {hidden} more in view or named by the task")
    picked, recs, rest = receptacles_shown(env, named)
    hist = []
    for rec in request.agent.history[-HISTORY_COMPACT:]:
        hist.append(step_line(rec))
    if not hist and history:
        hist = [f" * {a}" for a, _ in history[-HISTORY_COMPACT:]]
    prev = [f" * {t}: {'done' if ok else 'quit'}" for t, ok in sit.previous_tasks[-1:]]
    desc = describe_task(sit.task, descriptions)
    ids = {here, held, *(r.id for r in picked)}
    for i, _ in things:  # a thing shown, and where it lies
        ids |= {i, env.objects[i].location}
    names, used = named_by(stack[-1]), tools(stack[-1], env)
    about = ([to_get(env, used or names) | not_seen(env, used or names),
              focus(env, names | used) | to_get(env, names),
              focus(env, wanted)] if named_types else
             [focus(env, set(), [i for i, _ in task_things]), focus(env, wanted)])
    listing = (listed_options(request, legal, ids, wanted, bool(named_types), about, achieved)
               if listed else [])
    shown = [f" * {o}" for o in listing] if listed else kinds_shown(request, legal)
    return render("decide_user", task=sit.task + (f" ({desc})" if desc else ""),
                  stack=" > ".join(stack), place=place, gripper=gripper,
                  things=bullet(lines), receptacles=bullet(recs), rest=rest,
                  previous=bullet(prev), history=bullet(hist), options=bullet(shown),
                  blacklisted=blacklisted_lines(request)), listing


def where(o: Any) -> str:
    """Where the view says a thing is."""
    if o.location == "RobotGripper":
        return "in the gripper"
    return f"in/on {o.location}" if o.location else "place unknown"


def place_of(env: Any) -> str:
    """Where the robot stands, as the view says it (with the door of what it faces)."""
    here = env.location
    place = (f"in front of {here}" if here else "at the starting position")
    if here and here in env.receptacles:
        r = env.receptacles[here]
        if r.openable and r.is_open is not None:
            place += " (open)" if r.is_open else " (closed)"
    return place


def receptacle_state(r: Any) -> str:
    """A receptacle's state as the view lists it: explored or not, open or closed, and
    the first few things it holds."""
    state = "explored" if r.explored else "not explored"
    if r.openable and r.is_open is not None:
        state += ", open" if r.is_open else ", closed"
    if r.explored:
        held_here = sorted(r.contents)
        state += (": holds " + ", ".join(held_here[:CONTENTS_SHOWN])
                  + (f" and {len(held_here) - CONTENTS_SHOWN} more"
                     if len(held_here) > CONTENTS_SHOWN else "")) if held_here \
            else ": empty"
    return state


def blacklisted_lines(request: DecisionRequest) -> str:
    """The options the cycle check blacklisted, under their heading ("" for none)."""
    return ("\nBlacklisted options (they lead in a circle):\n"
            + bullet([f" * {b}" for b in request.blacklisted]) if request.blacklisted else "")


def step_line(rec: Any) -> str:
    """One step of the agent's history (engine.agent.StepRecord) and how it went."""
    ok = "ok" if rec.success else f"failed: {rec.error[:50]}"
    return f" * {rec.action} ({ok})"


def kinds_shown(request: DecisionRequest, legal: list[str]) -> list[str]:
    """One line per kind of legal option, in the order of the agent's options."""
    return [f" * {k}" for k in dict.fromkeys(option_kind(o, request)[0] for o in legal)]


def focus(env: Any, types: set[str], things: list[str] = ()) -> set[str]:
    """The ids and types a task is about: its named types (and object tools) and the
    things and receptacles of those types, with `things` (the clearing's) and theirs."""
    out = set(types) | set(things) | {normalize_type(env.objects[i].type) for i in things}
    for x in (*env.objects.values(), *env.receptacles.values()):
        if normalize_type(x.type) in types or normalize_type(x.id) in types:
            out.add(x.id)
    return out


def to_get(env: Any, types: set[str]) -> set[str]:
    """What a task must get hold of first, and where: the things of `types` (its tools
    where it uses some, the knife before the bread; else the things it carries) that the
    gripper does not hold, and where those out of view lie."""
    out = set()
    for o in env.objects.values():
        if normalize_type(o.type) in types and o.location != "RobotGripper":
            out.add(o.id)
            if not o.visible and o.location:
                out.add(o.location)
    return out


def not_seen(env: Any, types: set[str]) -> set[str]:
    """The object types of `types` of which no thing has been seen: to be found before
    anything is done with them, as to_get's things are got first (Qwen, putting away
    bread it had not found, moved between the cabinets for 60 steps with `find a/an
    bread` listed after the moves). Called with to_get's types: a tool before the thing
    it is used on (finding the lettuce first, Qwen picked it up and put it away again
    instead of fetching the knife: slicing failed all six attempts). A thing the task
    names by id (clearing's `pick and place a/an Bread_1 ...`) is no type and counts
    too: the options on it come first (measured so; to_get does not match ids)."""
    seen = {normalize_type(o.type) for o in env.objects.values()}
    return set(types) - place_types(env) - seen


def tools(task: str, env: Any) -> set[str]:
    """The object types a task's family uses (the knife of slicing; not the countertop
    of clearing, a receptacle)."""
    f = task_family(task)
    return set(f.tools) - place_types(env) if f is not None else set()


def place_types(env: Any) -> set[str]:
    """The kitchen's receptacle types, normalised: a task's word of these names a place,
    not a thing to get."""
    return {normalize_type(r.type) for r in env.receptacles.values()}


def listed_options(request: DecisionRequest, legal: list[str], shown: set[str | None],
                   wanted: set[str], names_types: bool = True,
                   about: tuple[set[str], ...] | list[set[str]] = (),
                   achieved: Achieved | None = None) -> list[str]:
    """The legal options to copy rather than fill in (a small model picks among filled
    lines more often than it fills a template right): each whose ids the view shows and
    whose object types the task stack names or uses (`wanted`; where the stack names no
    type, `names_types` false, as in clearing, also the types of the things shown on
    what it uses, of the receptacles shown and the type most receptacles it is not about
    are of: its pick-and-place subtasks), with done and quit, but not a subtask achieved
    already by the agent's goal rules (achieved_already) nor a motor action beside the
    task (beside_the_task); those acting on what the
    current task is about first, then on what the stack's others are about (`about`, in
    that order: Qwen moved to the first receptacle listed on half the explore steps it
    got wrong). The reply is one of these (prompt_view: the grammar offers no other)."""
    env = request.situation.env
    types = set(wanted)
    if not names_types:  # the things on what the task uses, and the receptacles shown
        types |= {normalize_type(env.objects[i].type) for i in shown if i in env.objects
                  and (r := env.receptacles.get(env.objects[i].location)) is not None
                  and normalize_type(r.type) in wanted}
        types |= {normalize_type(env.receptacles[i].type) for i in shown
                  if i in env.receptacles}
        kinds = Counter(normalize_type(r.type) for r in env.receptacles.values()
                        if normalize_type(r.type) not in wanted)
        types |= {k for k, _ in kinds.most_common(1)}  # where most things are kept
    held = env.objects.get(env.gripper) if env.gripper else None
    used = tools(request.situation.task, env)
    free_hand = bool(used) and (held is None or normalize_type(held.type) not in used)
    keep = []
    for o in legal:
        values = option_kind(o, request)[1]  # none: done, quit, a task without slots
        if all(v in shown if v in env.receptacles or v in env.objects
               else normalize_type(v) in types for v in values) \
                and not beside_the_task(o, values, env, types, free_hand) \
                and not achieved_already(o, request.situation, achieved):
            rank = next((k for k, ids in enumerate(about) if any(
                v in ids or normalize_type(v) in ids for v in values)), len(about))
            keep.append((rank, o))
    return [o for _, o in sorted(keep, key=lambda k: k[0])]


def beside_the_task(option: str, values: list[str], env: Any, types: set[str],
                    free_hand: bool = False) -> bool:
    """A motor action on a thing of a type the task neither names nor uses, unless the
    gripper holds it (putting it down frees the gripper); or, unless the task needs the
    gripper for a tool (`free_hand`), carrying a thing the task is about to a place of a
    type it does not name. Qwen picked up what lay in view and put the task's thing down
    where it stood on most of the place steps it got wrong."""
    if not option.startswith(MOTOR_PREFIX) or not values or values[0] not in env.objects:
        return False  # a move, or an action on a receptacle: a step of searching

    def relevant(ident: str) -> bool:
        x = env.objects.get(ident) or env.receptacles.get(ident)
        return normalize_type(ident) in types or (x is not None and normalize_type(x.type) in types)
    if not relevant(values[0]):
        return env.objects[values[0]].location != GRIPPER
    return not free_hand and len(values) > 1 and not relevant(values[-1])


Achieved = Callable[[str, Situation], bool]
"""Whether a task's goal holds in a situation by the agent's own goal rules
(learn.ending.GoalLearner.achieved); the decision prompts never know goals otherwise."""


def achieved_already(option: str, situation: Situation, achieved: Achieved | None) -> bool:
    """A subtask whose goal, as the agent's goal rules state it, holds now: taking it
    would end at once, and listed, a small model takes it (Qwen chose to explore an
    explored cabinet on most of the find items it got wrong). Without goal rules nothing
    is achieved already: the prompt knows no goal the agent does not."""
    if achieved is None or not option.startswith(SUBTASK_PREFIX):
        return False
    return achieved(option[len(SUBTASK_PREFIX):], situation)


def messages_for(request: DecisionRequest, history: list[tuple[str, str]], options: Options,
                 descriptions: dict[str, str], prompt: str, name: Any = None,
                 achieved: Achieved | None = None) -> list[Message]:
    """The messages of a one-option reply (prompt_view)."""
    return prompt_view(request, history, options, descriptions, prompt, name, achieved)[0]


def prompt_view(request: DecisionRequest, history: list[tuple[str, str]], options: Options,
                descriptions: dict[str, str], prompt: str, name: Any = None,
                achieved: Achieved | None = None) -> tuple[list[Message], list[str]]:
    """System prompt (shared by every call) and the user message of a one-option reply
    (`name`: the compact prompt's ShortIds, when the caller has them already); the
    `examples` prompt puts the worked examples of the current task's family between them
    as earlier turns, the same for every decision of that family, so they stay in the
    cached prefix while the agent works at one task. And the options a reply may name:
    on the listed prompts those listed (the grammar offers what the prompt lists: Qwen,
    offered every legal option, took unlisted ones over the listed right one), else every
    legal one."""
    choices = options.legal
    if prompt in SHORT_PROMPTS:
        name = name or ShortIds(request.situation.env)
        text, listing = compact_view(request, history, options.legal, descriptions,
                                     listed=prompt in LISTED_PROMPTS, achieved=achieved)
        user = name(text)
        choices = listing or options.legal
        if prompt == "examples":
            return [Message("system", system_prompt()),
                    *example_turns(request.situation.task, options.legal),
                    Message("user", user)], choices
    else:
        fields = knowledge_fields(request.situation, history,
                                  describe_task(request.situation.task, descriptions))
        user = render("action_user", **fields, options=bullet(options.shown),
                      blacklisted=bullet([f" * {b}" for b in request.blacklisted]),
                      format="the chosen option alone, copied exactly from [Possible "
                      "Options] with every <variable> filled")
    return [Message("system", system_prompt()), Message("user", user)], choices


@cache
def examples() -> dict[str, tuple[tuple[str, str], ...]]:
    """The worked examples of prompts/decide_examples.txt, per task family: (situation,
    answer) pairs under each `=== situation (family)` header."""
    text = template("decide_examples").template
    body = "\n".join(line for line in text.splitlines() if not line.startswith("#"))
    out: dict[str, list[tuple[str, str]]] = {}
    for block in body.split(EXAMPLE_SITUATION)[1:]:
        head, _, rest = block.partition("\n")
        situation, _, answer = rest.partition(EXAMPLE_ANSWER)
        family = head.strip().strip("()")
        out.setdefault(family, []).append((situation.strip() + "\n", answer.strip()))
    return {f: tuple(v) for f, v in out.items()}


def example_turns(task: str, legal: list[str]) -> list[Message]:
    """The examples of the current task's family as chat turns (none for a family without
    examples). Those answering done or quit, and the done and quit lines of the others'
    options, only where done and quit are legal (the learner's steps, once goal rules end
    the tasks, are asked without them: an example would teach an answer the grammar
    refuses)."""
    f = task_family(task)
    ending = {e for e in (DONE, QUIT) if e not in legal}
    hidden = {f" * {e}" for e in ending}
    out = []
    for situation, answer in examples().get(f.name if f is not None else "", ()):
        if answer in ending:
            continue
        shown = "".join(line for line in situation.splitlines(keepends=True)
                        if line.rstrip("\n") not in hidden)
        out += [Message("user", shown), Message("assistant", answer)]
    return out



__all__ = ["LISTED_PROMPTS", "PROMPTS", "SHORT_PROMPTS", "Achieved", "achieved_already",
           "compact_user", "compact_view", "example_turns", "examples", "listed_options",
           "messages_for", "namer", "prompt_view"]
