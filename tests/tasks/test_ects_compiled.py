"""The compiled ECTS rows against the Python reference (``engine="python"``) on Talos.

Random states, every mode and random α ∈ [0, 1] with β ∈ {0, 1}, masks, moving references,
ramps and switches in the middle of a closed loop, the continued branch of Log(R₁ᵀR₂) and the
fallbacks near π; the kernel's own drift and velocity (read back through the gains) against
finite differences.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from fdcheck import ECTS_MODE_IDS as IDS
from fdcheck import ECTS_MODES as MODES

import wbc
from tasks import CoMTask, ContactTask, ECTSTask, Mode, PostureTask
from tasks.ects_compiled import kernel_available, write_ects_rows
from wbc.errors import InvalidParameterError

pytestmark = pytest.mark.skipif(not kernel_available(), reason="the kernel is not built")

#: Largest difference of the two engines' rows, relative to the rows' scale.
TOLERANCE = 1e-12


def random_state(robot, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """A random (q, v) near the standing configuration."""
    rng = np.random.default_rng(seed)
    q = pin.integrate(robot.model, robot.q_standing, 0.3 * rng.normal(size=robot.nv))
    return q, 0.5 * rng.normal(size=robot.nv)


@pytest.fixture
def tools(talos):
    talos.update(talos.q_standing, np.zeros(talos.nv))
    R1 = talos.frame_placement("l_hand").rotation
    R2 = talos.frame_placement("r_hand").rotation
    tool_2 = pin.SE3(R2.T @ R1 @ pin.exp3(np.array([0.0, 0.0, 0.5])), np.array([0.0, 0.0, -0.1]))
    return {"tool_1": np.array([0.0, 0.0, -0.1]), "tool_2": tool_2}


def twins(robot, tools, mode, **kwargs) -> tuple[ECTSTask, ECTSTask]:
    """The same task twice: the compiled rows and the Python reference (other tool names)."""
    fast = ECTSTask(robot, "l_hand", "r_hand", mode, **tools, name="fast", **kwargs)
    slow = ECTSTask(
        robot, "l_hand", "r_hand", mode, **tools, name="slow", engine="python", **kwargs
    )
    return fast, slow


def rows_of(task: ECTSTask) -> tuple[np.ndarray, np.ndarray]:
    A, b = np.full((task.dim, task.robot.nv), np.nan), np.full(task.dim, np.nan)
    task.write_rows(A, b)
    return A, b


def assert_same_rows(fast: ECTSTask, slow: ECTSTask) -> None:
    """Both engines' rows agree to TOLERANCE (relative), and so do their fallback flags."""
    A_k, b_k = rows_of(fast)
    A_p, b_p = rows_of(slow)
    scale_A, scale_b = max(1.0, np.abs(A_p).max()), max(1.0, np.abs(b_p).max())
    assert np.abs(A_k - A_p).max() <= TOLERANCE * scale_A
    assert np.abs(b_k - b_p).max() <= TOLERANCE * scale_b, np.abs(b_k - b_p).max()
    assert fast.orientation_fallback == slow.orientation_fallback


def random_reference(task: ECTSTask, rng: np.random.Generator) -> None:
    """References near the current variables, with random twists and accelerations."""
    Ma, Mr = task.absolute_pose(), task.relative_pose()
    for M, setter in ((Ma, task.set_absolute_reference), (Mr, task.set_relative_reference)):
        pose = pin.SE3(
            pin.exp3(rng.uniform(-0.6, 0.6, 3)) @ M.rotation,
            M.translation + rng.uniform(-0.1, 0.1, 3),
        )
        setter(pose, rng.normal(0.0, 1.0, 6), rng.normal(0.0, 3.0, 6))


def random_mode(rng: np.random.Generator) -> Mode:
    """β = 0 (orthogonal, α = 1) or β = 1 with α drawn in [0, 1] (its ends included)."""
    if rng.uniform() < 0.2:
        return Mode.orthogonal()
    return Mode.blended(float(rng.choice([0.0, 1.0, rng.uniform()])))


def test_engine_is_validated(talos, tools):
    with pytest.raises(InvalidParameterError, match="engine"):
        ECTSTask(talos, "l_hand", "r_hand", "parallel", engine="numba")
    assert ECTSTask(talos, "l_hand", "r_hand", "parallel").engine == "kernel"


@pytest.mark.parametrize("mode", MODES, ids=IDS)
def test_kernel_rows_equal_the_python_rows_at_random_states(talos, tools, mode):
    rng = np.random.default_rng(7)
    fast, slow = twins(talos, tools, mode)
    for seed in range(6):
        q, v = random_state(talos, seed)
        talos.update(q, v)
        random_reference(fast, rng)
        slow.set_absolute_reference(*_reference(fast.absolute_reference))
        slow.set_relative_reference(*_reference(fast.relative_reference))
        assert write_ects_rows(fast, *_buffers(fast))  # the kernel ran
        assert_same_rows(fast, slow)


def test_kernel_rows_equal_the_python_rows_for_random_modes_and_masks(talos, tools):
    rng = np.random.default_rng(11)
    masks = [None, "absolute", "relative_orientation", ["position", "absolute_orientation"]]
    for k in range(24):
        mode = random_mode(rng)
        fast, slow = twins(talos, tools, mode, mask=masks[k % len(masks)], kp_relative=50.0)
        q, v = random_state(talos, 100 + k)
        talos.update(q, v)
        random_reference(fast, rng)
        slow.set_absolute_reference(*_reference(fast.absolute_reference))
        slow.set_relative_reference(*_reference(fast.relative_reference))
        assert_same_rows(fast, slow)
        talos.update(q, v)  # the next twins add no frame: the names are reused


def _reference(ref) -> tuple:
    return ref.pose, ref.twist, ref.acceleration


def _buffers(task: ECTSTask) -> tuple[np.ndarray, np.ndarray]:
    return np.empty((task.dim, task.robot.nv)), np.empty(task.dim)


def _loop_stack(robot, task: ECTSTask) -> wbc.Stack:
    return wbc.Stack(
        [
            [ContactTask(robot, "l_sole"), ContactTask(robot, "r_sole")],
            [CoMTask(robot), task],
            [PostureTask(robot)],
        ]
    )


def test_closed_loop_with_switches_and_ramps_gives_the_same_rows_every_tick(talos, tools):
    """The kernel task drives the robot; its Python twin sees the same states, switches and
    ramps (every mode, reseeds, an α ramp) and gives the same rows on every tick."""
    robot = talos
    q, v = robot.q_standing.copy(), np.zeros(robot.nv)
    robot.update(q, v)
    fast, slow = twins(robot, tools, Mode.orthogonal())
    solver = wbc.GaussSolver()
    stack = _loop_stack(robot, fast)
    switches = {
        60: ("parallel", 0.0, "state"),
        120: ("serial:left", 0.0, "goal"),
        180: ("blended:0.3", 0.05, "state"),
        260: ("serial:right", 0.04, "goal"),
        330: ("orthogonal", 0.0, "state"),
    }
    dt = 1e-3
    for k in range(380):
        t = k * dt
        robot.update(q, v)
        for task in (fast, slow):
            task.update_time(t)
        if k in switches:
            name, duration, reseed = switches[k]
            for task in (fast, slow):
                task.set_mode(name, duration=duration, t=t, reseed=reseed)
        if k % 20 == 0:  # a moving reference
            pose = fast.absolute_reference.pose
            goal = pin.SE3(pose.rotation, pose.translation + [0.0, 0.0, 0.01])
            twist = np.array([0.0, 0.0, 0.2, 0.0, 0.1, 0.0])
            for task in (fast, slow):
                task.set_absolute_reference(goal, twist)
        assert write_ects_rows(fast, *_buffers(fast))  # the kernel ran on every tick
        assert_same_rows(fast, slow)
        qdd = solver.solve(robot, stack).qdd
        v_new = v + qdd * dt
        q, v = pin.integrate(robot.model, q, 0.5 * (v + v_new) * dt), v_new
    assert fast.mode.name == "orthogonal"


def _relative_turn(robot, task: ECTSTask, angle: float) -> None:
    """Put frame 2's tool at ``angle`` (rad) of relative rotation from frame 1's, about z."""
    fid = task.frame_indices[1]
    frame = robot.model.frames[fid]
    M1 = robot.frame_placement(task.frame_indices[0])
    M2 = robot.frame_placement(fid)
    want = M1.rotation @ pin.exp3(np.array([0.0, 0.0, angle]))
    frame.placement = frame.placement * pin.SE3(M2.rotation.T @ want, np.zeros(3))
    robot.model.frames[fid] = frame
    robot.data = robot.model.createData()
    robot.update(robot.q, robot.v)


@pytest.mark.parametrize("angle", [0.4, 2.6, 2.9, 3.1])
def test_continued_branch_and_near_pi_fall_back_alike(talos, tools, angle):
    """Relative angles far from π, close to it (the continued branch), beyond the kernel's 18°
    (it hands over to the Python path) and within the margin of π: the same rows and flags."""
    mode = Mode.parallel()
    fast, slow = twins(talos, tools, mode)
    q, v = random_state(talos, 5)
    talos.update(q, v)
    for task in (fast, slow):
        _relative_turn(talos, task, angle)
    for task in (fast, slow):
        task.reset_references()
    phi = pin.log3(_R12(talos, fast))
    theta = float(np.linalg.norm(phi))
    other = phi * (1.0 - 2.0 * np.pi / theta)
    for memory in (None, phi.copy(), other.copy()):  # none, principal, the other branch
        for task in (fast, slow):
            task._branch.reset()
            if memory is not None:
                task._branch.remember(memory.copy())
        assert_same_rows(fast, slow)
        np.testing.assert_allclose(fast._branch.previous, slow._branch.previous, atol=1e-13)
    assert slow.orientation_fallback == ("near_pi" if angle > np.pi - 0.05 else "branch")


def _R12(robot, task: ECTSTask) -> np.ndarray:
    i1, i2 = task.frame_indices
    return robot.frame_placement(i1).rotation.T @ robot.frame_placement(i2).rotation


def test_exact_orientation_takes_the_python_path_when_blended(talos, tools):
    fast, slow = twins(talos, tools, Mode.blended(0.3), exact_orientation=True)
    q, v = random_state(talos, 9)
    talos.update(q, v)
    assert not write_ects_rows(fast, *_buffers(fast))
    assert_same_rows(fast, slow)
    fast.set_mode("serial:left")  # α = 1: the exact map is the paper's, the kernel applies
    slow.set_mode("serial:left")
    assert write_ects_rows(fast, *_buffers(fast))
    assert_same_rows(fast, slow)


def _kernel_terms(task: ECTSTask) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The kernel's drift, ẏ and e read back from its rows with zero reference rates and the
    gains (kp, kd) = (0, 0): b = −drift; (0, 1): b = −ẏ − drift; (1, 0): b = e − drift."""
    A, b = _buffers(task)
    kept = task.kp, task.kd
    out = []
    for kp, kd in ((0.0, 0.0), (0.0, 1.0), (1.0, 0.0)):
        task.kp, task.kd = np.full(12, kp), np.full(12, kd)
        assert write_ects_rows(task, A, b)
        out.append(b.copy())
    task.kp, task.kd = kept
    drift = -out[0]
    return drift, -out[1] - drift, out[2] + drift


@pytest.mark.parametrize("mode", MODES, ids=IDS)
def test_kernel_drift_and_velocity_match_finite_differences(talos, tools, mode):
    """ẏ of the kernel = A q̇ = −ė of its position errors (the linear parts, references fixed);
    its drift = d/dt ẏ along q(t) = q₀ ⊕ t q̇₀ (q̈ = 0), by central differences."""
    task = ECTSTask(talos, "l_hand", "r_hand", mode, **tools)
    h = 1e-6
    for seed in (3, 4):
        q0, v0 = random_state(talos, seed)
        talos.update(q0, v0)
        task.set_absolute_reference(task.absolute_pose())
        task.set_relative_reference(task.relative_pose())
        drift, vel, _ = _kernel_terms(task)
        A, _ = _buffers(task)
        task.write_rows(A, np.empty(12))
        np.testing.assert_allclose(vel, A @ v0, atol=1e-12)
        sampled = {}
        for t in (h, -h):
            talos.update(pin.integrate(talos.model, q0, t * v0), v0)
            sampled[t] = _kernel_terms(task)
        fd_drift = (sampled[h][1] - sampled[-h][1]) / (2 * h)
        fd_vel = -(sampled[h][2] - sampled[-h][2]) / (2 * h)
        for k in (0, 6):  # linear parts: their errors' rates are exactly −ẏ
            err = np.linalg.norm(fd_vel[k : k + 3] - vel[k : k + 3])
            assert err <= 1e-6 * max(1.0, np.linalg.norm(vel[k : k + 3])), (k, err)
        err = np.linalg.norm(fd_drift - drift)
        assert err <= 1e-5 * max(1.0, np.linalg.norm(drift)), err
