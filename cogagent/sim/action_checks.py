"""Why a motor action fails, worded once for every simulator adapter.

The robot's rules (one object in the gripper, a knife to slice, no moving to where it
stands) are the same in the kitchen, TextWorld and AI2THOR adapters, and so are the words
of their failures, which the step trace, the logs and the recorded model exchanges hold.
Each function returns the reason, or None when its rule allows the action; the adapters
call them in the order AI2THOR reports failures and add what only their own
world knows (visibility, what a receptacle accepts).
"""

from __future__ import annotations

from collections.abc import Callable, Container

from . import catalog
from .actions import VERB, MotorAction


def unknown_id(a: MotorAction, known: Callable[[str], bool]) -> str | None:
    for ident in (a.target, a.receptacle):
        if ident is not None and not known(ident):
            return f"unknown object id {ident!r}: there is no such object in this kitchen"
    return None


def move_error(a: MotorAction, receptacles: Container[str], location: str | None) -> str | None:
    if a.target not in receptacles:
        return f"{a.target} is not a receptacle the robot can move to"
    if a.target == location:
        return f"robot is already at {a.target}"
    return None


def receptacle_error(a: MotorAction) -> str:
    """A receptacle is the target of an action only objects take."""
    return f"{a.target} is a receptacle; it cannot be {VERB[a.verb].past}"


def _switch_error(a: MotorAction, able: bool, now_on: bool, adjective: str, on_verb: str,
                  states: tuple[str, str]) -> str | None:
    """Opening what is open or closing what is closed (toggling likewise) fails."""
    if not able:
        return f"{a.target} is not {adjective}"
    if (a.verb == on_verb) == now_on:
        return f"{a.target} is already {states[0] if now_on else states[1]}"
    return None


def open_close_error(a: MotorAction, openable: bool, is_open: bool) -> str | None:
    return _switch_error(a, openable, is_open, "openable", "open", ("open", "closed"))


def pickup_error(a: MotorAction, gripper: str | None) -> str | None:
    """The paper's gripper: one object at a time."""
    if gripper == a.target:
        return f"{a.target} is already in the gripper"
    if gripper is not None:
        return f"gripper is not empty: it holds {gripper}"
    return None


def put_error(a: MotorAction, gripper: str | None) -> str | None:
    if gripper is None:
        return "gripper is empty"
    if gripper != a.target:
        return f"{a.target} is not in the gripper"
    return None


def knife_error(a: MotorAction, held_type: str | None) -> str | None:
    """Slicing needs a knife in the gripper (AI2THOR itself would slice bare-handed)."""
    if held_type not in catalog.KNIFE_TYPES:
        return f"a knife must be in the gripper to slice {a.target}"
    return None


def toggle_error(a: MotorAction, toggleable: bool, is_on: bool) -> str | None:
    return _switch_error(a, toggleable, is_on, "toggleable", "toggle_on", ("on", "off"))
