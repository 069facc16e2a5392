"""The machine a benchmark ran on: the one description shared by ``wbc bench`` and the peers.

The peers' case scripts run as plain scripts under another library's interpreter, where this
package is not importable, so this module uses only the standard library; ``case_common.py`` loads
it next to itself and :mod:`wbc.app.bench` imports it as ``wbc.app.peers.machine``.
"""

from __future__ import annotations

import os
import platform


def _cpu_model() -> str:
    """The processor's model name from ``/proc/cpuinfo``, else what ``platform`` reports."""
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as fh:
            for line in fh:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def machine_info() -> dict[str, object]:
    """The machine: processor model, logical core count, operating system, Python version.

    Returns:
        ``{"cpu": str, "cores": int | None, "system": str, "python": str}``.
    """
    return {
        "cpu": _cpu_model(),
        "cores": os.cpu_count(),
        "system": platform.platform(),
        "python": platform.python_version(),
    }
