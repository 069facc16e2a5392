"""Whether this processor runs the instruction set the compiled kernel was built for.

A build from source targets the building machine (x86-64-v3: AVX2, FMA, BMI2, when it runs
them; the CMake option ``WBC_KERNEL_ISA`` chooses, see "How it is built" in docs/kernel.md).
A kernel built that way and then run on an older processor would stop the interpreter with an
illegal instruction on its first call; importing this module (``wbc`` does it first) runs
:func:`check`, which turns that into an ``ImportError`` naming the missing features and how to
rebuild.
"""

from __future__ import annotations

import platform
from pathlib import Path

#: The processor features (Linux ``/proc/cpuinfo`` flag names) that x86-64-v3 adds to the
#: baseline and the compiler may use under ``-march=x86-64-v3`` (``abm``: LZCNT).
X86_64_V3_FLAGS = ("abm", "avx", "avx2", "bmi1", "bmi2", "f16c", "fma", "movbe", "xsave")

REBUILD = (
    "python -m pip install --force-reinstall --no-deps "
    '-C cmake.define.WBC_KERNEL_ISA=baseline -e "."'
)


def cpu_flags(cpuinfo: str) -> set[str]:
    """The feature flags of the first processor listed in a ``/proc/cpuinfo`` text."""
    for line in cpuinfo.splitlines():
        key, _, value = line.partition(":")
        if key.strip() == "flags":
            return set(value.split())
    return set()


def missing_features(isa: str, flags: set[str] | None) -> list[str]:
    """The features ``isa`` needs that the processor's ``flags`` lack (empty when it runs it,
    or when the flags are unknown: ``None``)."""
    if isa != "x86-64-v3" or flags is None:
        return []
    return [f for f in X86_64_V3_FLAGS if f not in flags]


def _this_cpu_flags() -> set[str] | None:
    """This processor's flags, or None where they cannot be read (not Linux on x86-64)."""
    if platform.machine().lower() not in ("x86_64", "amd64"):
        return None
    try:
        return cpu_flags(Path("/proc/cpuinfo").read_text())
    except OSError:
        return None


def check() -> None:
    """Raise ``ImportError`` when the kernel's instruction set is not this processor's.

    A kernel whose build left no record (an older build) is not checked.
    """
    try:
        from wbc._kernel_build import ISA
    except ImportError:
        return
    if ISA == "baseline":
        return  # nothing to check: /proc/cpuinfo is not read
    missing = missing_features(ISA, _this_cpu_flags())
    if missing:
        raise ImportError(
            f"the compiled kernel was built for {ISA}, but this processor lacks "
            f"{', '.join(missing)}; rebuild it for any x86-64 processor: {REBUILD}"
        )


check()
