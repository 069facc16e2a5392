"""Optional dependencies: which extra of ``ects-wbc`` provides a module, and a clear message.

The extras are read from the installed package's metadata (the ``[project.optional-dependencies]``
of ``pyproject.toml``), so the message names the extra that really provides the module.
"""

from __future__ import annotations

import importlib.util
import re
from importlib import metadata

from wbc.errors import WBCError

#: The distribution whose extras are searched.
DISTRIBUTION = "ects-wbc"

#: Extras that only gather others (the test tools); named only when nothing else provides it.
_FALLBACK_EXTRAS = ("test",)


class MissingExtraError(WBCError, ImportError):
    """An optional dependency is not installed; the message names the extra to install."""


def _normalize(name: str) -> str:
    return re.sub(r"[-_.]+", "-", name).lower()


def extra_for(module: str) -> str | None:
    """The extra of ``ects-wbc`` that installs the top-level ``module``, or ``None``."""
    top = _normalize(module.split(".")[0])
    try:
        requirements = metadata.requires(DISTRIBUTION) or []
    except metadata.PackageNotFoundError:
        return None
    found: list[str] = []
    for line in requirements:
        match = re.match(r"\s*([A-Za-z0-9_.\-]+).*;\s*extra\s*==\s*['\"]([^'\"]+)['\"]", line)
        if match and _normalize(match.group(1)) == top:
            found.append(match.group(2))
    preferred = [e for e in found if e not in _FALLBACK_EXTRAS]
    choices = preferred or found
    return choices[0] if choices else None


def missing_message(module: str, purpose: str) -> str:
    """One line: what needs ``module`` and the command that installs it."""
    extra = extra_for(module)
    install = f"pip install 'ects-wbc[{extra}]'" if extra else f"pip install {module.split('.')[0]}"
    return f"{purpose} needs the Python package {module.split('.')[0]!r}: {install}"


def require(module: str, purpose: str) -> None:
    """Raise :class:`MissingExtraError` now if ``module`` cannot be imported.

    Args:
        module: Importable module name, e.g. ``"mujoco"``.
        purpose: What needs it, for the message (e.g. ``"--sim mujoco"``).
    """
    try:
        found = importlib.util.find_spec(module) is not None
    except (ImportError, ValueError):
        found = False
    if not found:
        raise MissingExtraError(missing_message(module, purpose))
