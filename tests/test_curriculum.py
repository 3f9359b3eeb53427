"""Curricula: parsing files, descriptions, and filling a family's slots from a scene."""

from __future__ import annotations

import random

import pytest
from learn_helpers import (
    FIND,
    PAPER_CURRICULUM,
)

from cogagent.learn.curriculum import (
    describe_task,
    fill_family,
    load_curriculum,
    load_descriptions,
    parse_curriculum,
)
from cogagent.productions.base import family_regex
from cogagent.sim import catalog
from cogagent.sim.kitchen import KitchenSim
from cogagent.sim.world_state import WorldState


def test_parse_curriculum_skips_comments_and_blanks():
    text = "# a comment\n\nexplore a/an <receptacle>   # trailing\n  \nfind a/an <object>\n"
    assert parse_curriculum(text) == ["explore a/an <receptacle>", "find a/an <object>"]


def test_curriculum_descriptions_explain_tasks_with_slots_filled(tmp_path):
    f = tmp_path / "c.txt"
    f.write_text("# mine\nfind a/an <object> -- see a/an <object>  # comment\n"
                 "clear the countertops\n", encoding="utf-8")
    assert load_curriculum(f) == ["find a/an <object>", "clear the countertops"]
    d = load_descriptions(f)
    assert d == {"find a/an <object>": "see a/an <object>"}
    assert describe_task("find a/an mug", d) == "see a/an mug"
    assert describe_task("clear the countertops", d) == ""
    default = load_descriptions()
    assert set(default) == set(load_curriculum())  # every default family explained
    assert describe_task("explore a/an Cabinet_1941c8ae", default) == (
        "see what is inside Cabinet_1941c8ae")


def test_parse_curriculum_errors():
    with pytest.raises(ValueError, match=r"mine\.txt:3: family 'find a/an <object>' appears "
                                         "twice"):
        parse_curriculum("find a/an <object>\n\nfind a/an <object>\n", "mine.txt")
    with pytest.raises(ValueError, match="no task family"):
        parse_curriculum("# only comments\n\n   \n")


def test_load_curriculum_default_is_the_papers_and_files_load(tmp_path):
    assert load_curriculum() == PAPER_CURRICULUM
    f = tmp_path / "c.txt"
    f.write_text("slice a/an <object>\nclear the countertops\n")
    assert load_curriculum(f) == ["slice a/an <object>", "clear the countertops"]
    f.write_text("# nothing\n")
    with pytest.raises(ValueError, match="c.txt"):
        load_curriculum(f)


@pytest.fixture(scope="module")
def train_world() -> WorldState:
    env = KitchenSim()
    env.reset("train_kitchen", 0)
    return env.world_state()


def _seeds(family, world, n=12):
    return [fill_family(family, world, random.Random(s)) for s in range(n)]


def test_fill_explore_names_a_receptacle_of_the_scene(train_world):
    tasks = _seeds("explore a/an <receptacle>", train_world)
    for t in tasks:
        rid = t.removeprefix("explore a/an ")
        assert rid in train_world.receptacles  # an id, case kept
    assert len(set(tasks)) > 1


def test_fill_slice_and_find_pick_present_types(train_world):
    present = {t for t, _p, sliced in train_world.objects.values() if not sliced}
    for t in _seeds("slice a/an <object>", train_world):
        typ = t.removeprefix("slice a/an ")
        assert typ == typ.lower()
        match = [p for p in present if p.lower() == typ]
        assert match and catalog.OBJECT_TYPES[match[0]].sliceable
    for t in _seeds(FIND, train_world):
        typ = t.removeprefix("find a/an ")
        match = [p for p in present if p.lower() == typ]
        assert match and catalog.OBJECT_TYPES[match[0]].pickupable


def test_fill_pick_and_place_destination_accepts_and_differs(train_world):
    fam = "pick and place a/an <object> in/on a/an <receptacle>"
    tasks = _seeds(fam, train_world, 20)
    assert len(set(tasks)) > 1
    rx = family_regex(fam)
    for t in tasks:
        m = rx.fullmatch(t)
        assert m, t
        obj, rec = m.group("object"), m.group("receptacle")
        assert obj == obj.lower() and rec == rec.lower()
        otype = next(p for p, _q, _s in train_world.objects.values() if p.lower() == obj)
        assert catalog.OBJECT_TYPES[otype].pickupable
        rtypes = [r for r in set(train_world.receptacles.values()) if r.lower() == rec]
        assert rtypes and catalog.accepts(rtypes[0], otype), t
        lies = {train_world.receptacles.get(train_world.top(o))
                for o, (p, _q, _s) in train_world.objects.items() if p == otype}
        assert rtypes[0] not in lies, t


def test_fill_is_deterministic_per_seed(train_world):
    for fam in PAPER_CURRICULUM:
        assert _seeds(fam, train_world, 5) == _seeds(fam, train_world, 5)
    assert fill_family("clear the countertops", train_world, random.Random(1)) \
        == "clear the countertops"


def test_fill_rejects_unknown_slots_and_impossible_tasks(train_world):
    with pytest.raises(ValueError, match="<dish>"):
        fill_family("wash a/an <dish>", train_world, random.Random(0))
    bare = WorldState({"CounterTop_1": "CounterTop"}, {}, None, frozenset())
    with pytest.raises(ValueError, match="no object"):
        fill_family("slice a/an <object>", bare, random.Random(0))


def test_no_shipped_prompt_says_when_a_task_is_achieved():
    """The paper's goal conditions are the evaluation's, never the agent's: no prompt and
    no curriculum the package ships says when a task is achieved or impossible, and none
    holds a family's goal condition as the hand-written rules state it (every condition
    of one done rule, whatever its variables are called)."""
    import re
    from importlib import resources

    texts = {p.name: p.read_text(encoding="utf-8")
             for p in resources.files("cogagent.prompts").iterdir() if p.name.endswith(".txt")}
    assert "curriculum.txt" in texts and "goal.txt" in texts and len(texts) > 8
    for name, text in texts.items():
        assert not re.search(r"\b(achieved|impossible) once\b", text), name
    rules = resources.files("cogagent.rulesets").joinpath("handwritten")
    blocks = [b for p in rules.iterdir() if p.name.endswith(".rule")
              for b in p.read_text(encoding="utf-8").split("\nRULE ")]
    goals = [[re.sub(r"^(IF|AND) ", "", ln) for ln in b.splitlines()
              if ln.startswith(("IF ", "AND "))]
             for b in blocks if "THEN special action: 'done'" in b]
    assert len(goals) == 5 and all(goals)
    for conditions in goals:
        patterns = [re.sub(r"<[a-z_0-9]+>", "<[a-z_0-9]+>", re.escape(c).replace(r"\<", "<")
                           .replace(r"\>", ">")) for c in conditions]
        for name, text in texts.items():
            assert not all(re.search(p, text) for p in patterns), (conditions, name)
