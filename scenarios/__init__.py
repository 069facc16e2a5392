"""Scenarios: a robot, an initial posture and a timeline of phases, by name.

``scenarios.names()`` is what ``wbc list`` shows (with :func:`describe`: a one-line description
and the mode sequence); ``scenarios.get(name)`` returns the scenario's factory.
"""

from __future__ import annotations

from collections.abc import Callable

from wbc.errors import UnknownScenarioError

_REGISTRY: dict[str, tuple[Callable, str]] = {}


def register(name: str, factory: Callable, description: str, modes: str = "") -> None:
    """Add a scenario factory to the registry under ``name``.

    Args:
        name: Scenario name (``wbc run NAME``).
        factory: ``factory(robot_name, phase2=None)`` returning a ``ScenarioSetup``.
        description: One line saying what the scenario shows.
        modes: Its ECTS mode sequence, e.g. ``"orthogonal → serial(left)"``.
    """
    text = f"{description}; modes: {modes}" if modes else description
    _REGISTRY[name] = (factory, text)


def names() -> list[str]:
    """Registered scenario names."""
    _load_builtin()
    return sorted(_REGISTRY)


def describe() -> dict[str, str]:
    """``{name: one-line description; modes: the mode sequence}`` of every scenario."""
    _load_builtin()
    return {n: _REGISTRY[n][1] for n in sorted(_REGISTRY)}


def get(name: str) -> Callable:
    """The factory of a scenario.

    Raises:
        UnknownScenarioError: Unknown name; the message lists the known scenarios.
    """
    _load_builtin()
    if name not in _REGISTRY:
        raise UnknownScenarioError(name, sorted(_REGISTRY))
    return _REGISTRY[name][0]


_BUILTIN_MODULES: tuple[str, ...] = (
    "scenarios.scissors",
    "scenarios.hands_cross",
    "scenarios.cutter",
    "scenarios.wheel",
    "scenarios.bottle_open",
    "scenarios.pour",
    "scenarios.box_carry",
)
_loaded = False


def _load_builtin() -> None:
    """Import the built-in scenario modules once (each registers itself)."""
    global _loaded
    if _loaded:
        return
    _loaded = True
    import importlib

    for mod in _BUILTIN_MODULES:
        importlib.import_module(mod)
