"""Test-wide settings.

Subprocesses the tests start (`python -m cogagent.cli ...`, `python -c "import cogagent"`)
must import the installed cogagent, as a user's shell does. Python would otherwise put the
current directory first on their sys.path, and from the repository root that is the
source tree, whose `backends/`, `prompts/`, `grammars/` and `models/` become subpackages
of `cogagent` only through installation (setuptools package-dir): CI's non-editable
install then failed with "No module named 'cogagent.backends'". PYTHONSAFEPATH (Python
3.11+) stops that prepending; subprocesses inherit it.
"""

import os

os.environ["PYTHONSAFEPATH"] = "1"


import pytest  # noqa: E402


@pytest.fixture
def scripted_backend():
    """The tests' one fake backend (tests/scripted.py): call it with the replies."""
    from scripted import ScriptedBackend

    return ScriptedBackend


@pytest.fixture(scope="module")
def kitchen():
    """The training kitchen at a countertop with an apple (learn_helpers.kitchen_situation)."""
    from learn_helpers import kitchen_situation

    return kitchen_situation()


@pytest.fixture
def env():
    """The testing kitchen, just reset (test_textworld.py's `env` is a TextWorld game)."""
    from cogagent.sim.kitchen import KitchenSim

    e = KitchenSim()
    e.reset("test_kitchen")
    return e


@pytest.fixture(scope="module")
def items():
    """The decision benchmark's dev set (benchmarks/data/decisions.jsonl), its items."""
    from learn_helpers import DECISION_SETS

    from cogagent.learn.decision_set import load_items

    return load_items(DECISION_SETS["dev"])


@pytest.fixture(scope="module")
def smol():
    """The real SmolLM2-135M GGUF on llama.cpp, loaded once a module (`model` tests)."""
    from cogagent.backends import load_backend

    return load_backend("smollm2-135m")
