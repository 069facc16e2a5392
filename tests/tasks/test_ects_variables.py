"""ECTS variables: position-level maps, their inverses, and finite differences of every rate.

Motions are synthetic: R_i(t) = Exp(t ω_i + ½ t² ω̇_i) R_i(0), p_i(t) = p_i(0) + t ṗ_i + ½ t² p̈_i,
so the world-axes angular velocity at t = 0 is ω_i. Rates are compared with central differences
(step 1e-6 for first derivatives) at a relative tolerance of 1e-6.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from fdcheck import ECTS_MODE_IDS as IDS
from fdcheck import ECTS_MODES as MODES

from tasks import Mode
from tasks import ects_variables as ev

H = 1e-6
RTOL = 1e-6


class Motion:
    """Two end-effector poses along a smooth random motion."""

    def __init__(self, rng, relative_axis: np.ndarray | None = None):
        self.R10 = pin.exp3(rng.normal(size=3))
        self.w1, self.dw1 = rng.normal(size=3), rng.normal(size=3)
        self.p10, self.p20 = rng.normal(size=3), rng.normal(size=3)
        self.v1, self.v2 = rng.normal(size=3), rng.normal(size=3)
        self.a1, self.a2 = rng.normal(size=3), rng.normal(size=3)
        self.axis = relative_axis
        if relative_axis is None:
            self.R20 = pin.exp3(rng.uniform(0.3, 1.5) * _unit(rng)) @ self.R10
            self.w2, self.dw2 = rng.normal(size=3), rng.normal(size=3)
        else:  # R₂ = R₁ Exp(θ(t) u): the relative rotation keeps its axis u (frame 1)
            self.theta0, self.theta_d, self.theta_dd = 0.9, 0.7, -0.4

    def R1(self, t: float) -> np.ndarray:
        return pin.exp3(t * self.w1 + 0.5 * t * t * self.dw1) @ self.R10

    def R2(self, t: float) -> np.ndarray:
        if self.axis is None:
            return pin.exp3(t * self.w2 + 0.5 * t * t * self.dw2) @ self.R20
        th = self.theta0 + t * self.theta_d + 0.5 * t * t * self.theta_dd
        return self.R1(t) @ pin.exp3(th * self.axis)

    def M1(self, t: float) -> pin.SE3:
        return pin.SE3(self.R1(t), self.p10 + t * self.v1 + 0.5 * t * t * self.a1)

    def M2(self, t: float) -> pin.SE3:
        return pin.SE3(self.R2(t), self.p20 + t * self.v2 + 0.5 * t * t * self.a2)

    def twists(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """World-axes twists at t (angular parts by central difference at step 1e-7)."""
        h = 1e-7
        w1 = pin.log3(self.R1(t + h) @ self.R1(t - h).T) / (2 * h)
        w2 = pin.log3(self.R2(t + h) @ self.R2(t - h).T) / (2 * h)
        return (
            np.concatenate([self.v1 + t * self.a1, w1]),
            np.concatenate([self.v2 + t * self.a2, w2]),
        )


def _unit(rng) -> np.ndarray:
    x = rng.normal(size=3)
    return x / np.linalg.norm(x)


def _exact_twists(motion: Motion) -> tuple[np.ndarray, np.ndarray]:
    """Twists at t = 0 in closed form (ω_i exactly; fixed-axis: ω₂ = ω₁ + R₁ u θ̇)."""
    x1 = np.concatenate([motion.v1, motion.w1])
    if motion.axis is None:
        return x1, np.concatenate([motion.v2, motion.w2])
    w2 = motion.w1 + motion.R10 @ motion.axis * motion.theta_d
    return x1, np.concatenate([motion.v2, w2])


def _fd_rates(motion: Motion, mode: Mode) -> np.ndarray:
    """Central differences of (p_a, R_a, p_r, R_r) at t = 0 (12,), world axes."""
    Map, Mrp = ev.ects_poses(motion.M1(H), motion.M2(H), mode)
    Mam, Mrm = ev.ects_poses(motion.M1(-H), motion.M2(-H), mode)
    E = ev.relative_error_axes(motion.R1(0.0), mode)
    return np.concatenate(
        [
            (Map.translation - Mam.translation) / (2 * H),
            pin.log3(Map.rotation @ Mam.rotation.T) / (2 * H),
            (Mrp.translation - Mrm.translation) / (2 * H),
            E @ pin.log3(Mrp.rotation @ Mrm.rotation.T) / (2 * H),
        ]
    )


def _rel_err(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.linalg.norm(a - b) / max(np.linalg.norm(b), 1e-12))


# ---------------------------------------------------------------------- position level
@pytest.mark.parametrize("mode", MODES, ids=IDS)
def test_position_level_variables_follow_their_definitions(mode):
    rng = np.random.default_rng(1)
    m = Motion(rng)
    M1, M2 = m.M1(0.0), m.M2(0.0)
    Ma, Mr = ev.ects_poses(M1, M2, mode)
    a = mode.alpha
    np.testing.assert_allclose(Ma.translation, a * M1.translation + (1 - a) * M2.translation)
    np.testing.assert_allclose(Mr.translation, M2.translation - mode.beta * M1.translation)
    Rr = M1.rotation.T @ M2.rotation if mode.beta == 1 else M2.rotation
    np.testing.assert_allclose(Mr.rotation, Rr, atol=1e-14)
    # R_a is the slerp: R₁ᵀR_a = Exp((1−α) φ) and R_aᵀR₂ = Exp(α φ), φ = Log(R₁ᵀR₂)
    phi = pin.log3(M1.rotation.T @ M2.rotation)
    np.testing.assert_allclose(pin.log3(M1.rotation.T @ Ma.rotation), (1 - a) * phi, atol=1e-12)
    np.testing.assert_allclose(pin.log3(Ma.rotation.T @ M2.rotation), a * phi, atol=1e-12)


@pytest.mark.parametrize("mode", MODES, ids=IDS)
def test_hand_poses_invert_ects_poses(mode):
    rng = np.random.default_rng(2)
    for _ in range(10):
        m = Motion(rng)
        M1, M2 = m.M1(0.0), m.M2(0.0)
        N1, N2 = ev.hand_poses(*ev.ects_poses(M1, M2, mode), mode)
        assert N1.isApprox(M1, 1e-12) and N2.isApprox(M2, 1e-12)


@pytest.mark.parametrize("mode", MODES, ids=IDS)
def test_hand_twists_invert_ects_twists_with_the_exact_map(mode):
    rng = np.random.default_rng(4)
    m = Motion(rng)
    G = ev.exact_absolute_angular_map(m.R1(0.0), m.R2(0.0), mode).G
    x1, x2 = rng.normal(size=6), rng.normal(size=6)
    v1, v2 = ev.hand_twists(*ev.ects_twists(x1, x2, mode, G), mode, G)
    np.testing.assert_allclose(v1, x1, atol=1e-13)
    np.testing.assert_allclose(v2, x2, atol=1e-13)


# ---------------------------------------------------------------------- rates
@pytest.mark.parametrize("mode", MODES, ids=IDS)
def test_rates_match_finite_differences_in_every_mode(mode):
    """Linear parts and relative orientation exactly (paper form); absolute orientation with G."""
    rng = np.random.default_rng(5)
    for _ in range(5):
        m = Motion(rng)
        fd = _fd_rates(m, mode)
        x1, x2 = _exact_twists(m)
        xa, xr = ev.ects_twists(x1, x2, mode)
        assert _rel_err(xa[:3], fd[0:3]) <= RTOL
        assert _rel_err(xr[:3], fd[6:9]) <= RTOL
        assert _rel_err(xr[3:], fd[9:12]) <= RTOL
        G = ev.exact_absolute_angular_map(m.R1(0.0), m.R2(0.0), mode).G
        xa_exact, _ = ev.ects_twists(x1, x2, mode, G)
        assert _rel_err(xa_exact[3:], fd[3:6]) <= RTOL
        if mode.alpha in (0.0, 1.0):  # the paper's form is exact for the serial/orthogonal modes
            assert _rel_err(xa[3:], fd[3:6]) <= RTOL


@pytest.mark.parametrize("mode", [Mode.parallel(), Mode.blended(0.3)], ids=["parallel", "0.3"])
def test_paper_absolute_rate_is_exact_iff_the_relative_axis_is_fixed(mode):
    rng = np.random.default_rng(6)
    for _ in range(5):
        fixed = Motion(rng, relative_axis=_unit(rng))
        fd = _fd_rates(fixed, mode)
        xa, _ = ev.ects_twists(*_exact_twists(fixed), mode)
        assert _rel_err(xa[3:], fd[3:6]) <= RTOL
        free = Motion(rng)
        fd = _fd_rates(free, mode)
        xa, _ = ev.ects_twists(*_exact_twists(free), mode)
        assert _rel_err(xa[3:], fd[3:6]) > 1e-3  # the paper's approximation, visibly


@pytest.mark.parametrize("mode", MODES, ids=IDS)
def test_rate_of_the_exact_map_matches_finite_differences(mode):
    rng = np.random.default_rng(7)
    for _ in range(5):
        m = Motion(rng)
        w1, w2 = m.twists(0.0)[0][3:], m.twists(0.0)[1][3:]
        amap = ev.exact_absolute_angular_map(m.R1(0.0), m.R2(0.0), mode, w1, w2)
        h = 1e-5
        Gp = ev.exact_absolute_angular_map(m.R1(h), m.R2(h), mode).G
        Gm = ev.exact_absolute_angular_map(m.R1(-h), m.R2(-h), mode).G
        fd = (Gp - Gm) / (2 * h) @ (w2 - w1)
        if mode.alpha in (0.0, 1.0):
            np.testing.assert_array_equal(amap.G_dot_dw, np.zeros(3))
            np.testing.assert_array_equal(Gp, Gm)
        else:
            assert _rel_err(amap.G_dot_dw, fd) <= RTOL


def test_exact_angular_acceleration_matches_finite_differences():
    """d/dt ω_a = ω̇₁ + G (ω̇₂ − ω̇₁) + Ġ Δω, with ω_a(t) by differences of R_a(t)."""
    rng = np.random.default_rng(8)
    mode = Mode.blended(0.7)
    m = Motion(rng)

    def w_a(t: float) -> np.ndarray:
        h = 1e-6
        Rp = ev.absolute_rotation(m.R1(t + h), m.R2(t + h), mode)
        Rm = ev.absolute_rotation(m.R1(t - h), m.R2(t - h), mode)
        return pin.log3(Rp @ Rm.T) / (2 * h)

    h = 1e-4
    fd = (w_a(h) - w_a(-h)) / (2 * h)
    # ω̇ of R(t) = Exp(t ω + ½ t² ω̇) R₀ at t = 0 is ω̇ (world axes)
    amap = ev.exact_absolute_angular_map(m.R1(0.0), m.R2(0.0), mode, m.w1, m.w2)
    analytic = m.dw1 + amap.G @ (m.dw2 - m.dw1) + amap.G_dot_dw
    assert _rel_err(analytic, fd) <= 1e-5  # second differences: looser by the step's noise


@pytest.mark.parametrize("angle", [1e-8, 1e-2, 0.1, 0.199, 0.201, 1.0, 2.5, 3.0])
def test_left_jacobian_rate_matches_differences_of_pinocchio_jexp3(angle):
    rng = np.random.default_rng(9)
    for _ in range(3):
        x = angle * _unit(rng)
        xd = rng.normal(size=3)
        h = 1e-5
        fd = (pin.Jexp3(x + h * xd).T - pin.Jexp3(x - h * xd).T) / (2 * h)
        np.testing.assert_allclose(ev.left_jacobian_rate(x, xd), fd, rtol=0, atol=1e-8)


@pytest.mark.parametrize("angle", [1e-8, 0.1, 0.25, 2.0])
def test_left_jacobian_rate_times_a_vector_equals_the_matrix_form(angle):
    rng = np.random.default_rng(12)
    x, xd, y = angle * _unit(rng), rng.normal(size=3), rng.normal(size=3)
    np.testing.assert_allclose(
        ev.left_jacobian_rate_times(x, xd, y), ev.left_jacobian_rate(x, xd) @ y, atol=1e-14
    )


def test_relative_rates_in_frame_one_map_to_world_axes():
    rng = np.random.default_rng(10)
    R10, w1, dw1 = pin.exp3(rng.normal(size=3)), rng.normal(size=3), rng.normal(size=3)
    Rr0, wt, dwt = pin.exp3(rng.normal(size=3)), rng.normal(size=3), rng.normal(size=3)

    def R1(t):
        return pin.exp3(t * w1 + 0.5 * t * t * dw1) @ R10

    def R2(t):  # d/dt R_r = [ω̃]ₓ R_r with ω̃(t) ≈ ω̃ + t dω̃ in frame-1 axes
        return R1(t) @ pin.exp3(t * wt + 0.5 * t * t * dwt) @ Rr0

    def w_rel(t):
        h = 1e-6
        return (pin.log3(R2(t + h) @ R2(t - h).T) - pin.log3(R1(t + h) @ R1(t - h).T)) / (2 * h)

    w_world, dw_world = ev.relative_rates_to_world(R10, w1, w_rel(0.0), wt, dwt)
    assert _rel_err(w_world, w_rel(0.0)) <= RTOL
    h = 1e-4
    assert _rel_err(dw_world, (w_rel(h) - w_rel(-h)) / (2 * h)) <= 1e-5


@pytest.mark.parametrize("degrees", [10, 30, 60, 90, 120, 150])
def test_paper_form_error_for_perpendicular_relative_motion(degrees):
    """Worked numbers: for α = ½ and ω₂ − ω₁ ⟂ the relative axis, the exact ω_a is
    the paper's turned by θ/4 and longer by 1/cos(θ/4), a relative error of sin(θ/4)."""
    theta = np.deg2rad(degrees)
    mode = Mode.parallel()
    R1, R2 = np.eye(3), pin.exp3(theta * np.array([0.0, 0.0, 1.0]))
    dw = np.array([1.0, 0.0, 0.0])
    exact = ev.exact_absolute_angular_map(R1, R2, mode).G @ dw
    paper = 0.5 * dw
    turn = np.arccos(exact @ paper / np.linalg.norm(exact) / np.linalg.norm(paper))
    assert turn == pytest.approx(theta / 4, rel=1e-9)
    assert np.linalg.norm(exact) / np.linalg.norm(paper) == pytest.approx(1 / np.cos(theta / 4))
    assert _rel_err(paper, exact) == pytest.approx(np.sin(theta / 4), rel=1e-9)
    parallel_dw = np.array([0.0, 0.0, 1.0])  # along the axis the two forms agree
    exact_par = ev.exact_absolute_angular_map(R1, R2, mode).G @ parallel_dw
    np.testing.assert_allclose(exact_par, 0.5 * parallel_dw, atol=1e-15)
