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
