"""The contact rows as one block (``RowBlocks.contact``): the same rows as the cone definitions
applied to each contact's local wrench, and as the per-contact blocks they are views of."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from tasks import ContactTask
from wbc.solvers.gauss import contact_jacobian
from wbc.solvers.limits import (
    ContactForceBounds,
    Inequalities,
    LimitBuilder,
    LimitConfig,
    contact_infos,
    contact_wrench_cone,
    friction_pyramid,
)
from wbc.stack import Stack

#: Relative agreement of two evaluations of the same rows (round-off of 40-term sums: ~1e-15).
REL = 1e-10


def _setup(robot, kind: str, seed: int):
    from fdcheck import random_state

    rng = np.random.default_rng(seed)
    q, v, _ = random_state(robot, rng)
    robot.update(q, v)
    stack = Stack(
        [[ContactTask(robot, "l_sole", kind=kind), ContactTask(robot, "r_sole", kind=kind)]]
    )
    rows = [r for level in stack.rows() for r in level]
    Jc = contact_jacobian(rows, robot.nv)
    return rng, contact_infos(stack, rows), Jc


def _local_reference(robot, config: LimitConfig, infos, x: np.ndarray) -> dict[str, np.ndarray]:
    """Per contact: [normal force; cone rows] evaluated on the local wrench (Rᵀ f, Rᵀ τ)."""
    out = {}
    nv = robot.nv
    for c in infos:
        R = robot.frame_placement(c.frame_index).rotation
        f = x[nv + c.offset : nv + c.offset + c.dim]
        w = np.concatenate([R.T @ f[:3], R.T @ f[3:]]) if c.dim == 6 else R.T @ f
        mu = config.mu_for(c.mu)
        if c.kind == "6d":
            G = contact_wrench_cone(mu, c.half_length, c.half_width)
        else:
            G = friction_pyramid(mu, config.facets)
        out[c.name] = np.concatenate([[w[2]], G @ w])
    return out


@pytest.mark.parametrize("kind", ["6d", "point"])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_contact_block_is_the_local_cone(talos, kind, seed):
    """Each contact's rows of C x are its cone rows on the local wrench; the bounds are the
    normal-force bounds and 0 on the cone rows."""
    rng, infos, Jc = _setup(talos, kind, seed)
    config = LimitConfig(torque=True, friction=True, f_min=2.0, joint_limits=True)
    ineq = LimitBuilder(config).build(talos, infos, Jc)
    x = rng.normal(scale=50.0, size=talos.nv + Jc.shape[0])
    cx = ineq.times(x)
    for name, ref in _local_reference(talos, config, infos, x).items():
        sl = ineq.groups[f"contact[{name}]"]
        assert np.linalg.norm(cx[sl] - ref) <= REL * max(1.0, np.linalg.norm(ref))
        assert ineq.lower[sl.start] == 2.0 and ineq.upper[sl.start] == np.inf
        assert np.all(ineq.upper[sl.start + 1 : sl.stop] == 0.0)
        assert np.all(ineq.lower[sl.start + 1 : sl.stop] == -np.inf)


@pytest.mark.parametrize("kind", ["6d", "point"])
@pytest.mark.parametrize("friction", [True, False])
def test_contact_block_is_the_per_contact_blocks(talos, kind, friction):
    """C x, C and the row norms from the contact block equal those of its per-contact views
    (the normals and cones, evaluated one by one), with friction or with ramp bounds only."""
    rng, infos, Jc = _setup(talos, kind, 5)
    config = LimitConfig(torque=True, friction=friction, joint_limits=True)
    bounds = {"r_sole": ContactForceBounds(f_min=0.0, f_max=80.0, scale=0.5)}
    ineq = LimitBuilder(config).build(talos, infos, Jc, bounds)
    blocks = ineq._blocks
    assert blocks is not None and blocks.contact is not None
    per_contact = dataclasses.replace(blocks, contact=None)
    other = Inequalities(lower=ineq.lower, upper=ineq.upper, blocks=per_contact)
    x = rng.normal(scale=50.0, size=talos.nv + Jc.shape[0])
    a, b = ineq.times(x), other.times(x)
    assert np.linalg.norm(a - b) <= REL * max(1.0, np.linalg.norm(b))
    assert np.array_equal(ineq.C, other.C)
    np.testing.assert_allclose(ineq.row_norm, other.row_norm, rtol=1e-14)
    np.testing.assert_allclose(ineq.row_norm, np.linalg.norm(ineq.C, axis=1), rtol=1e-12)
    assert ineq.row_norm_bound() >= float(ineq.row_norm.max())


def test_rows_of_one_tick_keep_their_values(talos):
    """The contact block is fresh every tick: rows kept from a tick do not move with the robot."""
    rng, infos, Jc = _setup(talos, "6d", 3)
    builder = LimitBuilder(LimitConfig(torque=True, friction=True))
    first = builder.build(talos, infos, Jc)
    x = rng.normal(size=talos.nv + Jc.shape[0])
    before = first.times(x)
    _setup(talos, "6d", 4)
    builder.build(talos, infos, Jc)
    assert np.array_equal(first.times(x), before)
