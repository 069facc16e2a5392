"""Shared fixtures: robots (a fresh copy for every test) and the hypothesis profile.

Tests move robots (``Robot.update``) and extend their models (``Robot.add_frame``, tool frames of
ECTS tasks), so no robot is shared between tests: each fixture returns a deep copy of a model
loaded once per session (without meshes; Hubo II+ with its drawing primitives). Hypothesis runs
derandomized, so a failure replays.
"""

from __future__ import annotations

import copy
import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
# the suite checks exactness on a shared machine: no wall-clock budget unless a test sets one
os.environ.setdefault("WBC_QP_TIME_BUDGET", "none")

import pytest
from hypothesis import settings

import robots
from wbc.robot import Robot
from wbc.solvers.qp.proxsuite_build import load_proxsuite

# proxsuite's build as the product loads it (the plain one unless $WBC_PROXSUITE_BUILD says
# otherwise), before any test module imports qpsolvers (which would import the native build):
# the suite's exactness checks then see the same last digits in every run
load_proxsuite()

settings.register_profile("repeatable", derandomize=True, print_blob=True)
settings.load_profile("repeatable")

_LOADED: dict[tuple[str, bool], Robot] = {}


def fresh_robot(name: str, geometry: bool = False) -> Robot:
    """A private copy of robot ``name``, loaded once per session (meshes only with ``geometry``)."""
    if (name, geometry) not in _LOADED:
        _LOADED[name, geometry] = robots.load(name, geometry=geometry)
    return copy.deepcopy(_LOADED[name, geometry])


@pytest.fixture
def talos() -> Robot:
    """Talos (32 actuated joints), a fresh copy per test."""
    return fresh_robot("talos")


@pytest.fixture
def g1() -> Robot:
    """Unitree G1 (29 actuated joints), a fresh copy per test."""
    return fresh_robot("g1")


@pytest.fixture
def hubo() -> Robot:
    """Hubo II+ (25 actuated joints) with its drawing primitives, a fresh copy per test."""
    return fresh_robot("hubo2plus", geometry=True)


@pytest.fixture(params=["talos", "g1", "hubo2plus"])
def any_robot(request: pytest.FixtureRequest) -> Robot:
    """Talos, G1 and Hubo II+ in turn, a fresh copy per test."""
    return fresh_robot(request.param)
