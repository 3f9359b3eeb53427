"""Look-ahead in the training kitchen: a teacher for the steps that needs no model.

Soar, when it cannot choose, searches in a selection space: it tries each option on a
copy of its state and chunks what the search found. At a decision in a task whose family
has a goal rule (learn.ending), the options about the task's things (candidate_ids: what
its slots name, the family's tools, where those lie, the unexplored receptacles where it
names no receptacle) are simulated on copies of the training kitchen and of the agent's
knowledge, breadth-first; the answer is the first option of a shortest sequence after
which the goal rule holds. A subtask of a family with rules runs on those rules. Where
nothing reaches the goal, options that show what the robot has not seen are the answer;
where the goal is beyond the bounds (a goal that says what must not be, as clearing's),
a sequence that undoes one of its violations is (a subgoal).

The search sees the kitchen's hidden state (which cabinet holds the fork), so it is a
teacher, never the default learner, and a set it taught says so. Its acceptable options
are every first option of a shortest sequence and every option the agent's own knowledge
cannot tell apart from one of those (signature), so that induction does not specialise a
rule to what only the search could see.
"""

from __future__ import annotations

from collections.abc import Callable
from copy import deepcopy
from dataclasses import dataclass, field

from ..engine.agent import Agent, Decision, DecisionRequest, Supervisor
from ..knowledge.environment import EnvironmentKnowledge
from ..knowledge.world import WorldKnowledge
from ..productions.base import DONE, MOTOR_PREFIX, SUBTASK_PREFIX, Situation
from ..productions.memory import ProceduralMemory
from ..productions.rule_lang import RuleProduction
from ..sim.actions import strip_prefix
from ..sim.catalog import normalize_type
from ..sim.families import slot_of, task_family, task_variables
from ..sim.types import GRIPPER, CopyUnsupported, Environment
from .deciders import Answer, as_answer
from .ending import _named_types, holds
from .rulegen import curriculum_family
from .selection import RECEPTACLES, fills

MAX_DEPTH = 5
"""Options in a sequence: pick and place into a closed cabinet takes five (find, pick up,
move, open, put)."""
MAX_NODES = 1000
"""Options simulated per decision, at most (a few ms each in the training kitchen)."""
SUBTASK_STEPS = 40
"""Steps a simulated subtask may take (it is pruned unless it ends `done`)."""


@dataclass
class _Node:
    env: Environment
    knowledge: EnvironmentKnowledge
    firsts: list[str] = field(default_factory=list)
    """The first options of the sequences found to this state, in the order found."""
    path: list[str] = field(default_factory=list)
    """The first sequence found to it."""


def task_words(task: str, family: str, k: EnvironmentKnowledge | None = None
               ) -> tuple[set[str], set[str]]:
    """(the ids the task names, the types it names or its family needs: tools, and the
    types a family without slots names), types as normalize_type writes them. A value
    that is a known thing's id (in `k`) is an id though its slot takes a type word: a
    rule may put away this very cup (`pick and place a/an Cup_1 in/on a/an cabinet`)."""
    values = task_variables(task, family)
    known = {i.lower() for i in [*k.receptacles, *k.objects]} if k is not None else set()
    by_id = {s for s, v in values.items() if slot_of(family, s).by_id or v.lower() in known}
    ids = {v for s, v in values.items() if s in by_id}
    words = {normalize_type(v) for s, v in values.items() if s not in by_id}
    tf = task_family(family)
    words |= {normalize_type(t) for t in (tf.tools if tf else ())}
    if not values:
        words |= {normalize_type(t) for t in _named_types(family)}
    return ids, words


def candidate_ids(k: EnvironmentKnowledge, task: str, family: str, *,
                  explore: bool) -> set[str]:
    """The things options may be about: those the task names by id or type (and the
    family's tools), where those lie, the thing held, what lies on a receptacle the task
    names when it names no object, and (`explore`, where the task names no receptacle)
    the unexplored receptacles."""
    named, words = task_words(task, family, k)
    lower = {i.lower(): i for i in [*k.receptacles, *k.objects]}
    ids = {lower[n.lower()] for n in named if n.lower() in lower}
    ids |= {i for i, r in k.receptacles.items() if normalize_type(r.type) in words}
    ids |= {i for i, o in k.objects.items() if normalize_type(o.type) in words}
    typed = set(ids)
    ids |= {o.location for o in k.objects.values()
            if o.id in typed and o.location not in (None, GRIPPER)}
    if not words - RECEPTACLES:  # about receptacles only: what is in/on them
        ids |= {o.id for o in k.objects.values() if o.location in typed}
    if k.gripper:
        ids.add(k.gripper)
    if explore and not any(i in k.receptacles for i in typed):
        ids |= {i for i, r in k.receptacles.items() if not r.explored}
    return ids


def about(option: str, ids: set[str], words: set[str]) -> bool:
    """Whether an option names one of the things `ids` or a type of `words`."""
    return any(t in ids or normalize_type(t) in words for t in option.split())


def names_only(subtask: str, family: str, ids: set[str], words: set[str]) -> bool:
    """Whether every thing a filled subtask names is one of the task's (`ids`, `words`):
    a subtask is a step of the task when all it is about is (slicing an apple does not
    take putting the apple in a cabinet)."""
    values = task_variables(subtask, family).values()
    return bool(values) and all(v in ids or normalize_type(v) in words for v in values)


def puts_away(subtask: str, family: str, k: EnvironmentKnowledge, words: set[str]
              ) -> bool:
    """Whether a filled subtask puts a thing lying on a receptacle of the task's types
    (`words`) in/on a receptacle of a known type the task does not name: what clearing
    the countertops is made of (`pick and place a/an apple in/on a/an cabinet`), though
    its task names neither the apple nor the cabinet."""
    values = task_variables(subtask, family)
    kinds = {slot_of(family, s).kind for s in values}
    if len(values) != 2 or kinds != {"object", "receptacle"}:
        return False
    lying = {normalize_type(o.type) for o in k.objects.values()
             if o.location in k.receptacles
             and normalize_type(k.receptacles[o.location].type) in words}
    away = {normalize_type(r.type) for r in k.receptacles.values()} - words
    return all(normalize_type(v) in (away if slot_of(family, s).kind == "receptacle"
                                     else lying) for s, v in values.items())


def signature(option: str, k: EnvironmentKnowledge, words: set[str],
              named: set[str] = frozenset(), tools: set[str] = frozenset()) -> tuple:
    """The option as the agent's knowledge tells it apart from others: each thing it
    names as what is known of it (a receptacle: how far it is explored, whether it is
    known to hold a thing of the task's types, whether the robot is at it; an object:
    its type, whether it is in view or held; a type the task names: whether a thing of
    it has been seen, is in view, is held), its id, place and receptacle type left out:
    finding the knife or the apple first is alike while neither has been seen. A thing
    the task names by id (`named`, lower case) is told apart by its id, and a receptacle
    of a type the family needs (`tools`: clearing's countertops) by that: exploring a
    countertop is a step of clearing, exploring a cabinet is not. With `tools`, a type
    word the task does not name is told apart only by what is known of things of that
    type: an object type by whether one lies on a receptacle of those types and whether
    more than one is known (putting away the apple or the knife on a countertop is
    alike), a receptacle type by whether it is one of them (into a cabinet or a drawer
    is alike: neither is a countertop)."""
    out: list[object] = []
    for t in option.split():
        if t.lower() in named:  # the very thing the task names (explore a/an Cabinet_1)
            out.append(t.lower())
            continue
        r = k.receptacles.get(t)
        o = k.objects.get(t)
        if r is not None:
            tool = normalize_type(r.type) in tools
            holds_one = any(normalize_type(k.objects[c].type) in words
                            or (tool and k.objects[c].pickupable)
                            for c in r.contents if c in k.objects)
            out.append(("R", r.explored, holds_one, k.location == t)
                       + ((tool,) if tools else ()))
        elif o is not None:
            out.append(("O", o.type, o.visible, k.gripper == t))
        elif normalize_type(t) in words:
            of = [x for x in k.objects.values() if normalize_type(x.type) == normalize_type(t)]
            out.append(("T", bool(of), any(x.visible for x in of),
                        any(k.gripper == x.id for x in of)))
        elif tools and (of := [x for x in k.objects.values()
                               if normalize_type(x.type) == normalize_type(t)]):
            out.append(("OT", any(x.location in k.receptacles and normalize_type(
                k.receptacles[x.location].type) in tools for x in of), len(of) > 1))
        elif tools and any(normalize_type(r.type) == normalize_type(t)
                           for r in k.receptacles.values()):
            out.append(("RT", normalize_type(t) in tools))
        else:
            out.append(t)
    return tuple(out)


def _revealed(before: EnvironmentKnowledge, after: EnvironmentKnowledge) -> bool:
    """Whether `after` knows what is in a receptacle, or a thing, `before` did not."""
    was = {i for i, r in before.receptacles.items() if r.explored}
    return (any(r.explored and i not in was for i, r in after.receptacles.items())
            or bool(set(after.objects) - set(before.objects)))


def family_tools(family: str) -> set[str]:
    """The receptacle types a family needs beside its slots' (clearing's countertops),
    as normalize_type writes them."""
    tf = task_family(family)
    return {normalize_type(t) for t in (tf.tools if tf else ())} & RECEPTACLES


def violations(goal: RuleProduction, task: str, k: EnvironmentKnowledge,
               world: WorldKnowledge) -> set[tuple] | None:
    """For a goal that says only what must not be (every condition a NOT: `NOT
    (is_a(<c>, CounterTop) AND NOT explored(<c>))`), the bindings that make one of its
    conditions false (RuleProduction.violations); None for any other goal. The goal
    holds where there are none."""
    return goal.violations(Situation(task, k, world))


def progressed(before: set[tuple], after: set[tuple], known: set[str]) -> bool:
    """Whether `after` violates the goal less than `before` (violations): a binding that
    violated it no longer does, and no binding of things known before (`known`: their
    ids) violates it anew. A binding of a thing first seen after (what a countertop's
    exploration shows on it) is what the robot learned, not what it undid."""
    return bool(before - after) and all(
        any(x not in known for _n, x in v[1]) for v in after - before)


def has_rules(memory: ProceduralMemory, family: str) -> bool:
    """Whether `family` has a rule that takes a step (not only its goal's ending rules)."""
    return any(p.family == family and p.provenance.get("source") != "goal"
               for p in memory.productions.values())


def _record(node: _Node, option: str, child: _Node, seen: set[tuple],
            nxt: dict[tuple, _Node]) -> None:
    """`child`, the state after `option` at `node`, among the next level's states `nxt`
    (one a state, with every first option of a sequence found to it), unless seen."""
    key = child.knowledge.state_key()
    if key in seen:
        return
    firsts = node.firsts or [option]
    if key in nxt:
        nxt[key].firsts += [f for f in firsts if f not in nxt[key].firsts]
    else:
        child.firsts, child.path = list(firsts), [*node.path, option]
        nxt[key] = child


class LookAhead:
    """The look-ahead teacher (a Decider, learn.deciders). `env`: the training kitchen the
    episode runs in (its current state is copied, never stepped); `goal_of`: a family's
    goal rule, or None while it has none."""

    name = "lookahead"
    free = True
    chunks_contents = True

    def __init__(self, env: Environment,
                 goal_of: Callable[[str], RuleProduction | None], families: list[str], *,
                 max_depth: int = MAX_DEPTH, max_nodes: int = MAX_NODES,
                 subtask_steps: int = SUBTASK_STEPS):
        if not env.copyable:  # the search tries options on copies of the world
            raise CopyUnsupported(f"the look-ahead teacher needs copies of the world, and "
                                  f"{type(env).__name__} cannot be copied: "
                                  f"{env.COPY_UNSUPPORTED or 'it declares no copy()'}")
        self.env = env
        self.goal_of = goal_of
        self.families = families
        self.max_depth = max_depth
        self.max_nodes = max_nodes
        self.subtask_steps = subtask_steps
        self.simulated = 0
        """Options simulated so far (all decisions)."""

    @staticmethod
    def _copy_env(env: Environment) -> Environment:
        return env.copy()

    def choose(self, request: DecisionRequest) -> tuple[str, str, list[str]] | None:
        """(option, why, the acceptable options) or None: see the module's docstring."""
        sit = request.situation
        family = curriculum_family(sit.task, self.families)
        goal = self.goal_of(family)
        if goal is None:
            return None
        agent = request.agent
        if self.ending(request):
            return None  # ending is the goal rule's to say, not a step to induce from
        offered = [f for f in self._before(family) if has_rules(agent.memory, f)
                   and SUBTASK_PREFIX + f in request.options]
        closing = "is_open(" in goal.source_text()
        root = _Node(self._copy_env(self.env), deepcopy(sit.env))
        seen = {root.knowledge.state_key()}
        level = [root]
        budget = self.max_nodes
        tried: list[tuple[str, _Node]] = []
        before = violations(goal, sit.task, root.knowledge, agent.world)
        known = {*root.knowledge.receptacles, *root.knowledge.objects}
        held = root.knowledge.gripper
        named, words = task_words(sit.task, family, sit.env)
        named, tools = {n.lower() for n in named}, family_tools(family)
        pruned = before is not None
        """Of the options at a node that the robot cannot tell apart (signature; `kinds`)
        one is tried: the first whose simulation succeeds (one that fails, a put-away
        its rules cannot finish from here, does not hide the others). Below the first
        option this keeps the search small: which of them a later step uses is not the
        robot's to know. The first options are all tried, except under a goal of what
        must not be (`before`; `pruned`), which is met, or nearer, only by a sequence
        that lets go of what it takes: a thing held is not yet put anywhere (picking up
        the last thing on a countertop is not clearing it; the kitchen says so). There
        a kind is done with once one of it undoes a violation with the gripper as it
        was: every put-away of every thing on the countertops into every receptacle
        type would each run a subtask, and the acceptable options are widened by
        signature all the same (_acceptable)."""
        for _depth in range(self.max_depth):
            nxt: dict[tuple, _Node] = {}
            for node in level:
                first = node is root and pruned
                one_of_a_kind = first or node is not root
                kinds: set[tuple] = set()
                for option in self._options(node, sit.task, family, offered, agent,
                                            set(request.blacklisted) if node is root
                                            else set(), closing):
                    if budget <= 0:
                        break
                    sig = signature(option, node.knowledge, words, named, tools) \
                        if one_of_a_kind else ()
                    if sig in kinds:
                        continue
                    budget -= 1
                    child = self._simulate(node, option, agent.memory, agent.world,
                                           settle=before is not None)
                    if child is None:
                        continue
                    if one_of_a_kind and (not first or (
                            child.knowledge.gripper == held and progressed(
                                before, violations(goal, sit.task, child.knowledge,
                                                   agent.world), known))):
                        kinds.add(sig)
                    if node is root:
                        tried.append((option, child))
                    _record(node, option, child, seen, nxt)
            ended = {key for key, n in nxt.items()
                     if holds(goal, sit.task, n.knowledge, agent.world)}
            found = self._reached(nxt, ended, goal, before, held, known, request, family,
                                  tried)
            if found is not None:
                return found
            seen.update(nxt)
            level = [n for key, n in nxt.items() if key not in ended]  # the done rule ends
            # the task where its goal holds: nothing follows (a thing still held)
            if not level or budget <= 0:
                break
        return self._revealing(root, tried, request, family)

    def _revealing(self, root: _Node, tried: list[tuple[str, _Node]],
                   request: DecisionRequest, family: str) -> tuple[str, str, list[str]] | None:
        """Where nothing reaches the goal: the first options that show what the robot has
        not seen (None where none does)."""
        reveal = [o for o, n in tried if _revealed(root.knowledge, n.knowledge)]
        if not reveal:
            return None
        why = (f"look-ahead: no sequence of {self.max_depth} options reaches the goal of "
               f"{request.situation.task!r}; {reveal[0]} shows what the robot has not seen")
        return reveal[0], why, self._acceptable(reveal, request, family)

    def _reached(self, nxt: dict[tuple, _Node], ended: set[tuple], goal: RuleProduction,
                 before: set[tuple] | None, held: str | None, known: set[str],
                 request: DecisionRequest, family: str, tried: list[tuple[str, _Node]]
                 ) -> tuple[str, str, list[str]] | None:
        """The answer at a depth of the search: the states where the goal holds (`ended`;
        under a goal of what must not be, with the gripper as it was), else, where the
        goal is out of reach (`before`, its violations at the root), the states nearer
        it; None where neither is found at this depth."""
        task, world = request.situation.task, request.agent.world
        goals = [n for key, n in nxt.items() if key in ended
                 and (before is None or n.knowledge.gripper == held)]
        if goals:
            plan = goals[0].path
            return self._answer(goals, f"look-ahead: after {' ; '.join(plan)} the goal "
                                f"of {task!r} holds ({len(plan)} option"
                                f"{'s' * (len(plan) > 1)})", request, family, tried)
        if before:  # out of reach: a shortest sequence that undoes a violation
            ahead = [n for n in nxt.values() if n.knowledge.gripper == held
                     and progressed(before, violations(goal, task, n.knowledge, world),
                                    known)]
            if ahead:
                return self._answer(ahead, f"look-ahead: the goal of {task!r} is out "
                                    f"of reach; after {' ; '.join(ahead[0].path)} less "
                                    "of the world violates it", request, family, tried)
        return None

    def decide(self, request: DecisionRequest) -> Answer | None:
        return as_answer(self.choose(request))

    def _answer(self, reached: list[_Node], why: str, request: DecisionRequest,
                family: str, tried: list[tuple[str, _Node]]
                ) -> tuple[str, str, list[str]]:
        """The first option of the first of the shortest sequences that reach `reached`,
        and the first options of them all as acceptable (_acceptable). Where that option
        is a subtask and a motor option of them leads to the very state it does (`tried`:
        the first options simulated, and where each led), the motor option: the subtask
        amounted to that step (exploring a receptacle explored from afar is moving to
        it), and a rule for the step does not hang on what the subtask's goal says of the
        state (exploring it again once it is fully explored does nothing; moving to it
        still takes the robot back to what lies there)."""
        best = list(dict.fromkeys(f for n in reached for f in n.firsts))
        answer = reached[0].path[0]
        after = {o: n.knowledge.state_key() for o, n in tried}
        if answer.startswith(SUBTASK_PREFIX) and answer in after:
            answer = next((o for o in best if o.startswith(MOTOR_PREFIX)
                           and after.get(o) == after[answer]), answer)
        return answer, why, self._acceptable(best, request, family)

    def _before(self, family: str) -> list[str]:
        """The families taught before `family`: the skills its steps may use (a family
        is not a step of itself, nor of one taught before it)."""
        return self.families[:self.families.index(family)] if family in self.families \
            else []

    def ending(self, request: DecisionRequest) -> bool:
        """Whether the goal of the request's task holds now (its family's done rule's
        to say)."""
        sit = request.situation
        goal = self.goal_of(curriculum_family(sit.task, self.families))
        return goal is not None and holds(goal, sit.task, sit.env, request.agent.world)

    def supervisor(self, learned: Supervisor) -> Supervisor:
        """`learned` (LearningSource.supervise: a rule's action checked against the
        look-ahead's answer, learned from where it differs), except where the goal holds:
        then the step is `done`, taken and not learned from (the goal rule says it, and
        an induced copy would lose what the robot sees)."""
        def supervise(request: DecisionRequest, action: str) -> Decision | None:
            if self.ending(request):
                return None if action == DONE else Decision(
                    action=DONE, purpose=f"look-ahead: the goal of "
                    f"{request.situation.task!r} holds")
            return learned(request, action)
        return supervise

    def _options(self, node: _Node, task: str, family: str, offered: list[str],
                 agent: Agent, blocked: set[str], closing: bool) -> list[str]:
        """The candidates at a node, subtasks first (a rule that attends to a learned
        subtask serves every state the subtask's rules do); choose tries one of each kind
        the robot tells apart. Closing is offered only where the goal says whether
        something is open (`closing`): it only hides what a receptacle holds."""
        k = node.knowledge
        _named, words = task_words(task, family, k)
        sit = Situation(task, k, agent.world)
        subtasks = []
        fam_of: dict[str, str] = {}
        for fam in offered:
            for filled in fills(fam, sit, tuple(sorted(words - RECEPTACLES))):
                if not agent.stack.blacklisted_subtask(filled) \
                        and filled.lower() != task.strip().lower():
                    subtasks.append(filled)
                    fam_of[filled] = fam
        ids = candidate_ids(k, task, family, explore=True)
        unexplored = {i for i, r in k.receptacles.items() if not r.explored}
        served = any(names_only(s, fam_of[s], ids - unexplored, words) for s in subtasks)
        if served:  # a learned subtask looks for the task's things
            ids = candidate_ids(k, task, family, explore=False)
        clearing = not task_variables(task, family) and bool(words) \
            and not words - RECEPTACLES  # a task about receptacles only
        out = [SUBTASK_PREFIX + s for s in subtasks if names_only(s, fam_of[s], ids, words)
               or (clearing and puts_away(s, fam_of[s], k, words))]
        out += [MOTOR_PREFIX + a for a in node.env.legal_actions()
                if about(a, ids, set()) and (closing or not a.startswith("close "))]
        return [o for o in out if o not in blocked]

    def _simulate(self, node: _Node, option: str, memory: ProceduralMemory,
                  world: WorldKnowledge, settle: bool = False) -> _Node | None:
        """The state after `option` on copies of the node's kitchen and knowledge; None
        where the action fails or the subtask does not end `done`. `settle`: a subtask
        whose goal holds already changes nothing (the supervisor ends it at once; its
        rules alone may take a step first: exploring an explored countertop moves to
        it). Used for goals of what must not be, where such a step looks like progress."""
        self.simulated += 1
        env, k = self._copy_env(node.env), deepcopy(node.knowledge)
        if option.startswith(SUBTASK_PREFIX):
            task = option[len(SUBTASK_PREFIX):]
            goal = self.goal_of(curriculum_family(task, self.families))
            if settle and goal is not None and holds(goal, task, k, world):
                return _Node(env, k)  # done at once, as the supervisor ends it
            sub = Agent(memory, world, source=None, learn_utilities=False)
            sub.env_knowledge = k
            result = sub.run(env, task, max_steps=self.subtask_steps)
            if result.ended_by != "done":
                return None
        else:
            step = env.step(strip_prefix(option))
            if not step.success:
                return None
            k.update(step.observation)
        return _Node(env, k)

    def _acceptable(self, best: list[str], request: DecisionRequest, family: str
                    ) -> list[str]:
        """`best` and every option on offer the agent cannot tell apart from one of them
        (the same signature in its knowledge), in the order offered."""
        k = request.situation.env
        named, words = task_words(request.situation.task, family, k)
        named = {n.lower() for n in named}
        tools = family_tools(family)
        offered = list(dict.fromkeys([*best, *self._offered(request)]))
        sigs = {signature(b, k, words, named, tools) for b in best}
        return [o for o in offered
                if o in best or signature(o, k, words, named, tools) in sigs]

    def _offered(self, request: DecisionRequest) -> list[str]:
        """Every option of the decision, subtasks filled as the model is offered them."""
        from .selection import build_options

        return build_options(request, {}, fixed=True).legal
