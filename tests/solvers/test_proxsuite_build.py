"""The proxsuite build the QP twin loads: plain by default, the CPU's with
``WBC_PROXSUITE_BUILD=native``, a clear error for anything else (fresh processes: a build is
chosen once per process)."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

from wbc.solvers.qp.proxsuite_build import BUILD_ENV

_CHILD = (
    "from wbc import QPSolver, LimitConfig\n"
    "from wbc.solvers.qp.proxsuite_build import loaded_build\n"
    "before = loaded_build()\n"
    "QPSolver(LimitConfig())\n"
    "import qpsolvers\n"
    "print(before, loaded_build())\n"
)


def _run(build: str | None, code: str = _CHILD) -> subprocess.CompletedProcess:
    env = {k: v for k, v in os.environ.items() if k != BUILD_ENV}
    if build is not None:
        env[BUILD_ENV] = build
    return subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True)


def cpu_build() -> str:
    """What proxsuite picks by itself on this CPU: ``"avx512"``, ``"avx2"`` or ``"plain"``."""
    out = _run(None, "import proxsuite; print(proxsuite._submodule.__name__)")
    tail = out.stdout.strip().rsplit(".", 1)[-1]
    return {"proxsuite_pywrap": "plain"}.get(tail, tail.removeprefix("proxsuite_pywrap_"))


@pytest.mark.parametrize("build", [None, "plain", "PLAIN"])
def test_the_plain_build_by_default(build):
    """Nothing loaded before the first QP solver; then the plain build, kept when qpsolvers
    (which imports proxsuite) comes after."""
    out = _run(build)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == ["None", "plain"]


def test_native_leaves_the_choice_to_proxsuite():
    out = _run("native")
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == ["None", cpu_build()]


def test_a_build_loaded_before_is_kept_and_reported():
    """A program that imported proxsuite itself keeps what proxsuite picked."""
    out = _run(None, "import proxsuite\n" + _CHILD)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == [cpu_build(), cpu_build()]


def test_a_bad_value_names_the_valid_ones():
    out = _run("avx9000")
    assert out.returncode != 0
    assert "InvalidParameterError" in out.stderr and "'plain', 'native'" in out.stderr
    assert "avx9000" in out.stderr
