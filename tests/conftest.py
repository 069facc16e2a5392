"""Shared fixtures: robots are loaded once per test module (without meshes)."""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
# the suite checks exactness on a shared machine: no wall-clock budget unless a test sets one
os.environ.setdefault("WBC_QP_TIME_BUDGET", "none")

import pytest

import robots


@pytest.fixture(scope="module")
def talos():
    """A fresh Talos per test module."""
    return robots.load("talos", geometry=False)


@pytest.fixture(scope="module")
def g1():
    """A fresh G1 per test module."""
    return robots.load("g1", geometry=False)


@pytest.fixture(scope="module", params=["talos", "g1"])
def any_robot(request):
    """Talos and G1 in turn."""
    return robots.load(request.param, geometry=False)
