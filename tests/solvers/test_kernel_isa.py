"""The compiled kernel's instruction set: its build record and the processor check at import."""

from __future__ import annotations

import sys
import types

import pytest

import wbc._kernel as kernel
from wbc import kernel_isa

CPUINFO_V3 = """processor\t: 0
vendor_id\t: AuthenticAMD
flags\t\t: fpu sse sse2 ssse3 sse4_1 sse4_2 abm avx avx2 bmi1 bmi2 f16c fma movbe xsave popcnt
processor\t: 1
flags\t\t: fpu
"""
CPUINFO_OLD = "processor\t: 0\nflags\t\t: fpu sse sse2 ssse3 sse4_1 sse4_2 avx popcnt xsave\n"


def test_the_build_record_names_the_modules_instruction_set():
    from wbc._kernel_build import ISA

    assert ISA == kernel.ISA
    assert ISA in ("baseline", "x86-64-v3")


def test_cpu_flags_are_the_first_processors():
    flags = kernel_isa.cpu_flags(CPUINFO_V3)
    assert {"avx2", "fma", "bmi2"} <= flags
    assert "fpu" in flags and len(flags) == 16
    assert kernel_isa.cpu_flags("no flags line") == set()


def test_missing_features():
    v3 = kernel_isa.cpu_flags(CPUINFO_V3)
    old = kernel_isa.cpu_flags(CPUINFO_OLD)
    assert kernel_isa.missing_features("x86-64-v3", v3) == []
    assert kernel_isa.missing_features("x86-64-v3", old) == [
        "abm",
        "avx2",
        "bmi1",
        "bmi2",
        "f16c",
        "fma",
        "movbe",
    ]
    assert kernel_isa.missing_features("baseline", old) == []
    assert kernel_isa.missing_features("x86-64-v3", None) == []  # flags unknown: not checked


def _record(monkeypatch, isa: str) -> None:
    record = types.ModuleType("wbc._kernel_build")
    record.ISA = isa  # type: ignore[attr-defined]
    monkeypatch.setitem(sys.modules, "wbc._kernel_build", record)


def test_a_v3_kernel_on_an_older_processor_is_an_import_error(monkeypatch):
    _record(monkeypatch, "x86-64-v3")
    monkeypatch.setattr(kernel_isa, "_this_cpu_flags", lambda: kernel_isa.cpu_flags(CPUINFO_OLD))
    with pytest.raises(
        ImportError, match=r"x86-64-v3.*lacks abm, avx2, bmi1.*WBC_KERNEL_ISA=baseline"
    ):
        kernel_isa.check()


@pytest.mark.parametrize(("isa", "cpuinfo"), [("x86-64-v3", CPUINFO_V3), ("baseline", CPUINFO_OLD)])
def test_a_kernel_the_processor_runs_passes(monkeypatch, isa, cpuinfo):
    _record(monkeypatch, isa)
    monkeypatch.setattr(kernel_isa, "_this_cpu_flags", lambda: kernel_isa.cpu_flags(cpuinfo))
    kernel_isa.check()


def test_a_build_without_a_record_is_not_checked(monkeypatch):
    monkeypatch.setitem(sys.modules, "wbc._kernel_build", None)  # import raises ImportError
    monkeypatch.setattr(kernel_isa, "_this_cpu_flags", lambda: set())
    kernel_isa.check()


def test_this_machine_runs_its_kernel():
    flags = kernel_isa._this_cpu_flags()
    assert kernel_isa.missing_features(kernel.ISA, flags) == []
