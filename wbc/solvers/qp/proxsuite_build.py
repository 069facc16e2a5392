"""Which of proxsuite's builds the QP twin runs on: its plain build by default, so that a tick
gives the same answer, bit for bit, in every process.

proxsuite's wheel ships three builds of its solver (plain, AVX2, AVX-512) and, on import, loads
the widest one the CPU supports. The vectorized builds return different last digits (about
1e-9 relative) for bit-identical problems in different processes, most often when several run
at once; the plain build does not. A binding stage's exact optimum is recomputed from the
backend's point by the active-set correction, but the directions the stage does not see keep
the backend's digits and ill-conditioned later levels amplify them, so the build decides
whether two runs of the same controller agree to 1e-12 or only to 1e-9.

``$WBC_PROXSUITE_BUILD`` chooses: ``plain`` (default) or ``native`` (the build proxsuite
picks). The choice only applies when this module imports proxsuite first: a process that
imported proxsuite before keeps the build it loaded (two builds cannot be loaded at once),
and :func:`loaded_build` says which one that is.
"""

from __future__ import annotations

import os
import sys
import types
from typing import Any

from wbc.errors import InvalidParameterError

#: Environment variable that picks the build.
BUILD_ENV = "WBC_PROXSUITE_BUILD"
#: Its values: proxsuite's plain build, or the one proxsuite picks for the CPU.
BUILDS = ("plain", "native")

_PROBE = "proxsuite.instructionset"


def requested_build() -> str:
    """The build ``$WBC_PROXSUITE_BUILD`` asks for (``"plain"`` when unset).

    Raises:
        InvalidParameterError: A value that is not one of :data:`BUILDS`.
    """
    build = os.environ.get(BUILD_ENV, "plain").strip().lower() or "plain"
    if build not in BUILDS:
        raise InvalidParameterError(
            f"${BUILD_ENV} must be one of {BUILDS}, got {os.environ.get(BUILD_ENV)!r}"
        )
    return build


def import_qpsolvers() -> Any:
    """``qpsolvers``, imported after proxsuite's build is chosen (``qpsolvers`` imports
    proxsuite when it is imported)."""
    load_proxsuite()
    import qpsolvers

    return qpsolvers


def load_proxsuite() -> Any:
    """proxsuite's ``proxqp`` module, from the build :func:`requested_build` names when
    proxsuite is not imported yet (else from the build already loaded).

    The plain build is chosen by answering proxsuite's instruction-set probe with "none" while
    it imports (the probe module is put back afterwards).

    Raises:
        InvalidParameterError: A bad ``$WBC_PROXSUITE_BUILD``.
    """
    build = requested_build()
    if "proxsuite" not in sys.modules and build == "plain" and _PROBE not in sys.modules:
        probe = types.ModuleType(_PROBE)
        probe.has_AVX512F = probe.has_AVX2 = lambda: False  # type: ignore[attr-defined]
        sys.modules[_PROBE] = probe
        try:
            import proxsuite
        finally:
            if sys.modules.get(_PROBE) is probe:
                del sys.modules[_PROBE]
    else:
        import proxsuite
    return proxsuite.proxqp


def loaded_build() -> str | None:
    """The proxsuite build this process runs: ``"plain"``, ``"avx2"``, ``"avx512"``, or None
    when proxsuite is not imported (or is a version that does not say)."""
    name = getattr(getattr(sys.modules.get("proxsuite"), "_submodule", None), "__name__", "")
    if not name:
        return None
    tail = name.rsplit(".", 1)[-1]
    return {"proxsuite_pywrap": "plain"}.get(tail, tail.removeprefix("proxsuite_pywrap_"))
