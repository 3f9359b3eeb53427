"""AI2THOR's kitchen vocabulary: object types, their properties, and where they may go.

Property names and values follow AI2THOR 5.0's object metadata (pickupable, receptacle,
openable, sliceable, toggleable); the placement table is a simplified form of AI2THOR's
receptacle restrictions, so that what succeeds here also succeeds there.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

# Large receptacles: their names and positions are known to the robot from the start.
RECEPTACLE_TYPES: dict[str, bool] = {
    # type: openable
    "CounterTop": False,
    "Cabinet": True,
    "Drawer": True,
    "Fridge": True,
    "SinkBasin": False,
    "StoveBurner": False,
    "Microwave": True,
    "Shelf": False,
    "GarbageCan": False,
    "DiningTable": False,
    "CoffeeMachine": False,
    "Toaster": False,
}


@dataclass(frozen=True)
class ObjectType:
    pickupable: bool = True
    receptacle: bool = False
    openable: bool = False
    sliceable: bool = False
    toggleable: bool = False
    slices_into: str = ""
    """The type a sliced object becomes, as in AI2THOR (Apple -> AppleSliced)."""


OBJECT_TYPES: dict[str, ObjectType] = {
    "Apple": ObjectType(sliceable=True, slices_into="AppleSliced"),
    "Tomato": ObjectType(sliceable=True, slices_into="TomatoSliced"),
    "Lettuce": ObjectType(sliceable=True, slices_into="LettuceSliced"),
    "Potato": ObjectType(sliceable=True, slices_into="PotatoSliced"),
    "Bread": ObjectType(sliceable=True, slices_into="BreadSliced"),
    "Egg": ObjectType(sliceable=True, slices_into="EggCracked"),
    "AppleSliced": ObjectType(),
    "TomatoSliced": ObjectType(),
    "LettuceSliced": ObjectType(),
    "PotatoSliced": ObjectType(),
    "BreadSliced": ObjectType(),
    "EggCracked": ObjectType(),
    "Knife": ObjectType(),
    "ButterKnife": ObjectType(),
    "Fork": ObjectType(),
    "Spoon": ObjectType(),
    "Spatula": ObjectType(),
    "Ladle": ObjectType(),
    "Mug": ObjectType(receptacle=True),
    "Cup": ObjectType(receptacle=True),
    "Bowl": ObjectType(receptacle=True),
    "Plate": ObjectType(receptacle=True),
    "Pan": ObjectType(receptacle=True),
    "Pot": ObjectType(receptacle=True),
    "Kettle": ObjectType(openable=True),
    "SaltShaker": ObjectType(),
    "PepperShaker": ObjectType(),
    "SoapBottle": ObjectType(),
    "DishSponge": ObjectType(),
    "Bottle": ObjectType(),
    "WineBottle": ObjectType(),
    "Faucet": ObjectType(pickupable=False, toggleable=True),
    "StoveKnob": ObjectType(pickupable=False, toggleable=True),
    "LightSwitch": ObjectType(pickupable=False, toggleable=True),
}

KNIFE_TYPES = frozenset({"Knife", "ButterKnife"})
"""What the robot must hold to slice (AI2THOR accepts either)."""

_FOOD = {"Apple", "Tomato", "Lettuce", "Potato", "Bread", "Egg"}
_SLICED = {p.slices_into for p in OBJECT_TYPES.values() if p.sliceable}
_SMALL = {t for t, p in OBJECT_TYPES.items() if p.pickupable}

# Which receptacle types accept which object types. Anything not listed for a
# receptacle type is refused, with an AI2THOR-style message.
ACCEPTS: dict[str, frozenset[str]] = {
    "CounterTop": frozenset(_SMALL),
    "DiningTable": frozenset(_SMALL),
    "Shelf": frozenset(_SMALL - _FOOD - _SLICED),
    "Cabinet": frozenset(_SMALL - _SLICED),
    "Drawer": frozenset(
        _SMALL - {"Pan", "Pot", "Kettle", "Bread", "Lettuce", "WineBottle"} - _SLICED
    ),
    "Fridge": frozenset(
        _FOOD | _SLICED | {"Mug", "Cup", "Bowl", "Plate", "Pot", "Pan", "Bottle", "WineBottle"}
    ),
    "SinkBasin": frozenset(_SMALL),
    "StoveBurner": frozenset({"Pan", "Pot", "Kettle"}),
    "Microwave": frozenset(_FOOD | _SLICED | {"Mug", "Cup", "Bowl", "Plate"}),
    "GarbageCan": frozenset(_FOOD | _SLICED | {"DishSponge", "SoapBottle", "Bottle", "WineBottle"}),
    "CoffeeMachine": frozenset({"Mug"}),
    "Toaster": frozenset({"BreadSliced"}),
    # small receptacles
    "Mug": frozenset({"Spoon", "Fork", "Knife", "ButterKnife", "Spatula", "Ladle"}),
    "Cup": frozenset({"Spoon", "Fork", "Knife", "ButterKnife"}),
    "Bowl": frozenset(_FOOD | _SLICED | {"Spoon", "Fork", "SaltShaker", "PepperShaker"}),
    "Plate": frozenset(_FOOD | _SLICED | {"Fork", "Spoon", "Knife", "ButterKnife"}),
    "Pan": frozenset(_FOOD | _SLICED | {"Spatula"}),
    "Pot": frozenset(_FOOD | _SLICED | {"Ladle", "Spoon"}),
}

# Where the seeded shuffle may start each object: the storage places AI2THOR's
# InitialRandomSpawn uses for kitchens, simplified.
_SPAWN_PLACES = ("CounterTop", "DiningTable", "Cabinet", "Drawer", "Fridge", "SinkBasin", "Shelf")
SPAWN: dict[str, frozenset[str]] = {
    t: frozenset(r for r in _SPAWN_PLACES if t in ACCEPTS[r]) for t in _SMALL
}


def accepts(receptacle_type: str, object_type: str) -> bool:
    return object_type in ACCEPTS.get(receptacle_type, frozenset())


def type_of(object_id: str) -> str:
    """AI2THOR ids start with the type: `Fridge_683c888d` -> `Fridge`."""
    return object_id.split("_", 1)[0].split("|", 1)[0]


@lru_cache(maxsize=1 << 16)
def normalize_type(name: str) -> str:
    """Compare type names as the paper's `name_equal` does: case, spaces and
    underscores do not matter (`sink basin` == `SinkBasin`). Cached: matching and the
    reference policy ask it of the same few thousand names over and over."""
    return "".join(filter(str.isalnum, name.lower()))
