"""Robot models: ``robots.load(name)``.

Known robots: ``talos`` and ``g1`` from the example-robot-data wheel, and ``hubo2plus``, read from
``robots/data/hubo2plus.urdf`` (generated from the Hubo II+ parameter table).
"""

from __future__ import annotations

from collections.abc import Callable

from robots.collision_capsules import attach_self_collision
from robots.example_robots import load_g1, load_talos
from robots.hubo2plus import load_hubo2plus
from wbc.errors import UnknownRobotError
from wbc.robot import Robot

_REGISTRY: dict[str, tuple[Callable[..., Robot], str]] = {
    "talos": (load_talos, "PAL Robotics Talos, 32 actuated joints (example-robot-data)"),
    "g1": (load_g1, "Unitree G1, 29 actuated joints (example-robot-data)"),
    "talos_full": (
        lambda **kw: load_talos(full=True, **kw),
        "PAL Robotics Talos with hands, 44 actuated joints (example-robot-data talos_full_v2)",
    ),
    "hubo2plus": (load_hubo2plus, "KAIST Hubo II+, 25 actuated joints (URDF in the package)"),
}


def register(name: str, loader: Callable[..., Robot], description: str) -> None:
    """Add a robot loader to the registry under ``name``."""
    _REGISTRY[name] = (loader, description)


def names() -> list[str]:
    """Names ``load`` accepts."""
    return sorted(_REGISTRY)


def describe() -> dict[str, str]:
    """``{name: one-line description}`` of every known robot."""
    return {n: _REGISTRY[n][1] for n in names()}


def load(name: str, **kwargs) -> Robot:
    """Load a robot by name.

    Args:
        name: One of :func:`names`.
        **kwargs: Passed to the loader (e.g. ``geometry=False`` to skip meshes).

    Raises:
        UnknownRobotError: Unknown name; the message lists the known robots.
    """
    if name not in _REGISTRY:
        raise UnknownRobotError(name, names())
    return _REGISTRY[name][0](**kwargs)


__all__ = ["Robot", "attach_self_collision", "describe", "load", "names", "register"]
