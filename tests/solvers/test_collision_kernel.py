"""The compiled self-collision rows against the numpy reference, coal, and bad input."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from fdcheck import random_state
from hypothesis import given, settings
from hypothesis import strategies as st

import robots
from wbc.errors import InvalidParameterError, NonFiniteError, ShapeError
from wbc.solvers.limits import SelfCollisionModel, collision_rows

#: Kernel vs numpy: the same formulas in a different order of the floating-point operations;
#: 1e-10 relative to each array's largest entry leaves ~10⁵ ulp of rounding room.
REL = 1e-10

#: (margin m, influence m, k_p 1/s², k_d 1/s, a_b m/s²): every pair engaged; the defaults of
#: LimitConfig; the spring without damping (k_d = 0).
PARAMS = [
    (0.0, 100.0, 1.0, 1.0, 10.0),
    (0.02, 0.1, 100.0, 20.0, 10.0),
    (0.02, 0.3, 50.0, 0.0, 10.0),
]


@pytest.fixture(scope="module", params=["talos", "hubo2plus"])
def engines(request):
    """(robot, kernel model, numpy model) with the same bodies and pairs."""
    robot = robots.load(request.param, geometry=False)
    fast = robots.attach_self_collision(robot)
    pairs = [tuple(label.split("|")) for label in fast.labels]
    ref = SelfCollisionModel(robot.model, fast.geometry, pairs=pairs, engine="python")
    assert fast.engine == "kernel" and ref.engine == "python" and fast.segment_bodies
    return robot, fast, ref


def _close(x: np.ndarray, y: np.ndarray, what: str) -> None:
    scale = max(float(np.max(np.abs(y), initial=0.0)), 1e-3)
    err = float(np.max(np.abs(x - y), initial=0.0))
    assert err <= REL * scale, f"{what}: {err:.3e} > {REL:.0e} × {scale:.3e}"


@pytest.mark.parametrize("params", PARAMS)
def test_kernel_rows_match_numpy_on_random_states(engines, params):
    robot, fast, ref = engines
    rng = np.random.default_rng(11)
    rows_seen = 0
    for _ in range(12):
        q, v, _ = random_state(robot, rng, spread=1.2)
        v *= rng.uniform(0.1, 3.0)
        robot.update(q, v)
        a = collision_rows(robot, fast, *params)
        b = collision_rows(robot, ref, *params)
        assert a.labels == b.labels
        assert a.J.shape == b.J.shape == (len(b.labels), robot.nv)
        for what in ("J", "lower", "drift", "distance", "rate"):
            _close(getattr(a, what), getattr(b, what), what)
        assert a.queries == b.queries == 0 and a.candidates == b.candidates == fast.n_pairs
        rows_seen += len(a.labels)
    assert rows_seen >= 12  # the states engage rows (with every parameter set)
    robot.update(robot.q_standing, np.zeros(robot.nv))


def test_kernel_distances_match_coal(engines):
    robot, fast, _ = engines
    rng = np.random.default_rng(4)
    for _ in range(6):
        q, v, _ = random_state(robot, rng, spread=1.2)
        robot.update(q, v)
        rows = collision_rows(robot, fast, *PARAMS[0])
        assert len(rows.labels) == fast.n_pairs  # every pair engaged
        fast.update_placements(robot)
        coal = np.array([fast.distance(k)[0] for k in range(fast.n_pairs)])
        # coal's capsule distance is iterative (GJK): 1e-6 m as in test_self_collision
        np.testing.assert_allclose(rows.distance, coal, atol=1e-6)
    robot.update(robot.q_standing, np.zeros(robot.nv))


def test_crossing_cores_get_a_unit_normal_in_both_engines():
    """Two spheres at the same centre: d = −(r₁ + r₂), finite rows, same in both engines."""
    import coal

    robot = robots.load("talos", geometry=False)
    geom = pin.GeometryModel()
    j = robot.model.getJointId("arm_left_7_joint")
    k = robot.model.getJointId("arm_right_7_joint")
    for name, joint in (("a", j), ("b", k)):
        geom.addGeometryObject(
            pin.GeometryObject(name, joint, pin.SE3.Identity(), coal.Sphere(0.05))
        )
    q = robot.q_standing.copy()
    robot.update(q, np.zeros(robot.nv))
    # put the right wrist's sphere at the left wrist's centre through its placement
    offset = robot.data.oMi[k].actInv(robot.data.oMi[j].translation)
    geom.geometryObjects[1].placement = pin.SE3(np.eye(3), offset)
    out = []
    for engine in ("kernel", "python"):
        scm = SelfCollisionModel(robot.model, geom, engine=engine)
        out.append(collision_rows(robot, scm, *PARAMS[1]))
    for what in ("J", "lower", "drift", "distance", "rate"):
        assert np.all(np.isfinite(getattr(out[0], what)))
        _close(getattr(out[0], what), getattr(out[1], what), what)
    assert out[0].distance[0] == pytest.approx(-0.1, abs=1e-12)


def test_unknown_engine_is_named():
    robot = robots.load("hubo2plus", geometry=False)
    scm = robots.attach_self_collision(robot)
    with pytest.raises(InvalidParameterError, match="engine must be one of"):
        SelfCollisionModel(robot.model, scm.geometry, engine="fortran")


@pytest.fixture(scope="module")
def kernel_call():
    """A callable running the Talos model's kernel on (possibly corrupted) arguments."""
    robot = robots.load("talos", geometry=False)
    scm = robots.attach_self_collision(robot)
    q, v, _ = random_state(robot, np.random.default_rng(0))
    robot.update(q, v)
    placements = np.array(
        [np.concatenate([M.rotation.reshape(-1, order="F"), M.translation]) for M in robot.data.oMi]
    )
    good = {"placements": placements, "J": robot.data.J.copy(), "dJ": robot.data.dJ.copy()}
    good["v"] = v.copy()

    def call(args: dict, params=PARAMS[1]):
        return scm._kernel.rows(
            args["placements"], args["J"], args["dJ"], args["v"], *params,
            scm._keep, scm._Jd, scm._values,
        )  # fmt: skip

    return call, good


@settings(derandomize=True, deadline=None, max_examples=60)
@given(
    which=st.sampled_from(["placements", "J", "dJ", "v"]),
    bad=st.sampled_from([np.nan, np.inf, -np.inf]),
    where=st.floats(0.0, 1.0, exclude_max=True),
)
def test_kernel_rejects_non_finite_input(kernel_call, which, bad, where):
    call, good = kernel_call
    args = {k: x.copy() for k, x in good.items()}
    flat = args[which].reshape(-1)
    flat[int(where * flat.size)] = bad
    args[which] = flat.reshape(good[which].shape)
    with pytest.raises(NonFiniteError, match=which):
        call(args)


@settings(derandomize=True, deadline=None, max_examples=60)
@given(
    which=st.sampled_from(["placements", "J", "dJ", "v"]),
    axis=st.integers(0, 1),
    delta=st.sampled_from([-1, 1, 3]),
)
def test_kernel_rejects_bad_shapes(kernel_call, which, axis, delta):
    call, good = kernel_call
    args = dict(good)
    x = good[which]
    axis = min(axis, x.ndim - 1)
    shape = list(x.shape)
    shape[axis] += delta
    args[which] = np.zeros(shape)
    with pytest.raises(ShapeError, match=which):
        call(args)


@settings(derandomize=True, deadline=None, max_examples=60)
@given(
    index=st.integers(0, 4),
    value=st.sampled_from([np.nan, np.inf, -1.0, 0.0]),
)
def test_kernel_rejects_bad_parameters(kernel_call, index, value):
    call, good = kernel_call
    params = list(PARAMS[1])
    params[index] = value
    # valid: a zero or negative margin, a zero k_p or k_d
    valid = np.isfinite(value) and (index == 0 or (index in (2, 3) and value == 0.0))
    if valid:
        assert call(good, tuple(params)) >= 0
    else:
        with pytest.raises(InvalidParameterError):
            call(good, tuple(params))


def test_kernel_follows_a_new_pinocchio_data():
    """A robot whose data is rebuilt (a frame added) gets rows at its new data's placements."""
    robot = robots.load("hubo2plus", geometry=False)
    fast = robots.attach_self_collision(robot)
    pairs = [tuple(label.split("|")) for label in fast.labels]
    ref = SelfCollisionModel(robot.model, fast.geometry, pairs=pairs, engine="python")
    rng = np.random.default_rng(2)
    q, v, _ = random_state(robot, rng, spread=1.2)
    robot.update(q, v)
    first = collision_rows(robot, fast, *PARAMS[0])
    old_data = robot.data
    robot.add_frame("probe", robot.model.frames[1].name)
    assert robot.data is not old_data
    q, v, _ = random_state(robot, rng, spread=1.2)
    robot.update(q, v)
    a, b = collision_rows(robot, fast, *PARAMS[0]), collision_rows(robot, ref, *PARAMS[0])
    assert a.labels == b.labels
    _close(a.distance, b.distance, "distance")
    _close(a.J, b.J, "J")
    assert not np.allclose(a.distance, first.distance)  # the new state, not the old data's
