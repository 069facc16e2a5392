"""KAIST Hubo II+ (25 DoF): ``robots.load("hubo2plus")``, read from the URDF in the package.

The URDF ``robots/data/hubo2plus.urdf`` is generated from the parameter table of
:mod:`robots.hubo2plus_table` (sources, build choices) by :mod:`robots.hubo2plus_urdf`, and loaded
here like the Talos and G1 URDFs. This module adds what a URDF does not hold: the standing
posture, the sole contacts and simple primitive geometry (boxes, capsules, spheres) for drawing;
the head sphere is visual only (the neck's mass is not in the model).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pinocchio as pin

from robots.hubo2plus_table import (
    BODY_NAMES,
    HAND_OFFSET,
    JOINTS,
    LIMITS,
    SOLE_FRICTION,
    SOLE_HALF_LENGTH,
    SOLE_HALF_WIDTH,
    SOLE_OFFSET,
    SOURCE_LEFT_Y,
    build_model,
    source_b,
)
from robots.hubo2plus_urdf import URDF_PATH
from robots.standing import put_soles_on_ground
from wbc.errors import ModelError
from wbc.robot import ContactSpec, Robot

try:  # pinocchio 4 wheels ship coal; older ones hppfcl.
    import coal as _fcl
except ImportError:  # pragma: no cover - depends on the installed wheels
    import hppfcl as _fcl

#: Standing posture (rad): knees bent 0.5 rad, hip and ankle pitch summing to -0.5 so the soles
#: stay parallel to the upright torso, split (-0.32 / -0.18) so the CoM lies over the sole
#: midpoint within 1 mm; upper arms 0.3 rad forward and elbows at -1.2 rad so the hands are in
#: front of the body, ready for bimanual tasks.
STANDING_POSTURE: dict[str, float] = {
    "LHP": -0.32,
    "LKP": 0.5,
    "LAP": -0.18,
    "RHP": -0.32,
    "RKP": 0.5,
    "RAP": -0.18,
    "LSP": -0.3,
    "LEP": -1.2,
    "RSP": -0.3,
    "REP": -1.2,
}

# ---------------------------------------------------------------------------- drawing geometry
_GREY = np.array([0.72, 0.74, 0.78, 1.0])
_DARK = np.array([0.25, 0.27, 0.32, 1.0])
_ORANGE = np.array([0.95, 0.55, 0.15, 1.0])


def _segment_placement(a: np.ndarray, b: np.ndarray) -> tuple[pin.SE3, float]:
    """Placement of a z-aligned primitive spanning the segment a→b, and the segment length."""
    d = b - a
    length = float(np.linalg.norm(d))
    z = np.array([0.0, 0.0, 1.0])
    u = d / length
    axis = np.cross(z, u)
    s = float(np.linalg.norm(axis))
    R = (
        pin.exp3(axis / s * np.arctan2(s, float(z @ u)))
        if s > 1e-12
        else (np.eye(3) if u[2] > 0 else np.diag([1.0, -1.0, -1.0]))
    )
    return pin.SE3(R, 0.5 * (a + b)), length


class _Primitives:
    """Adds coloured primitives to a geometry model, each attached to a body of the model."""

    def __init__(self, model: pin.Model):
        self.model = model
        self.geom = pin.GeometryModel()
        self.t = {code: source_b(tr) for code, _, _, tr in JOINTS}
        # Joint origins at the zero pose (all frames parallel to the torso): pitch-axis segments
        # are drawn in the vertical plane of the ankle (legs) or of the shoulder yaw axis (arms),
        # where the origins themselves sit at different points along the pitch axes.
        data = model.createData()
        pin.forwardKinematics(model, data, pin.neutral(model))
        self.y0 = {code: data.oMi[model.getJointId(code)].translation[1] for code in self.t}

    def add(self, name: str, code: str | None, shape, placement: pin.SE3, color) -> None:
        """Attach ``shape`` at ``placement`` in the body of joint ``code`` (``None``: torso)."""
        jid = self.model.getJointId(code) if code else 1
        fid = self.model.getFrameId(BODY_NAMES[code])
        obj = pin.GeometryObject(name, jid, fid, placement, shape)
        obj.meshColor = np.array(color, dtype=float)
        self.geom.addGeometryObject(obj)

    def capsule(self, name: str, code: str | None, a, b, radius: float, color=_GREY) -> None:
        """A capsule of ``radius`` (m) from point a to point b of the body's frame."""
        placement, length = _segment_placement(np.asarray(a, float), np.asarray(b, float))
        self.add(name, code, _fcl.Capsule(radius, length), placement, color)

    def box(self, name: str, code: str | None, centre, size, color=_GREY) -> None:
        """A box of full ``size`` (m) centred at ``centre`` in the body's frame."""
        placement = pin.SE3(np.eye(3), np.asarray(centre, float))
        self.add(name, code, _fcl.Box(*size), placement, color)

    def on_line(self, code: str, point, line: str) -> np.ndarray:
        """A point of joint ``code``'s frame moved along y into the plane of joint ``line``."""
        out = np.array(point, dtype=float)
        out[1] = self.y0[line] - self.y0[code]
        return out


def _leg(p: _Primitives, s: str) -> None:
    """Hip, thigh, shin, ankle and foot of side ``s`` (``"L"`` or ``"R"``)."""
    t, ar = p.t, f"{s}AR"
    p.capsule(f"{s}_hip", f"{s}HR", [0.0, 0.0, 0.0], t[f"{s}HP"], 0.04, _DARK)
    for segment, top, bottom, radius in (("thigh", "HP", "KP", 0.05), ("shin", "KP", "AP", 0.045)):
        code = f"{s}{top}"
        a = p.on_line(code, [0.0, 0.0, 0.0], ar)
        b = p.on_line(code, t[f"{s}{bottom}"] * [1, 0, 1], ar)
        p.capsule(f"{s}_{segment}", code, a, b, radius)
    sole = SOLE_OFFSET
    p.capsule(f"{s}_ankle", f"{s}AR", [sole[0], 0.0, 0.0], sole + [0.0, 0.0, 0.03], 0.035, _DARK)
    p.box(
        f"{s}_foot",
        f"{s}AR",
        sole + [0.0, 0.0, 0.015],
        [2 * SOLE_HALF_LENGTH, 2 * SOLE_HALF_WIDTH, 0.03],
        _DARK,
    )


def _arm(p: _Primitives, s: str) -> None:
    """Shoulder, upper arm, forearm, wrist and hand of side ``s`` (``"L"`` or ``"R"``)."""
    t, sy = p.t, f"{s}SY"
    p.add(f"{s}_shoulder", f"{s}SP", _fcl.Sphere(0.045), pin.SE3(np.eye(3), t[f"{s}SR"]), _DARK)
    p.capsule(f"{s}_upper_arm", sy, [0.0, 0.0, 0.0], t[f"{s}EP"] * [1, 0, 1], 0.04)
    p.capsule(
        f"{s}_forearm",
        f"{s}EP",
        p.on_line(f"{s}EP", [0.0, 0.0, 0.0], sy),
        p.on_line(f"{s}EP", t[f"{s}WY"], sy),
        0.035,
    )
    p.capsule(f"{s}_wrist", f"{s}WY", [0.0, 0.0, 0.0], t[f"{s}WP"], 0.03, _DARK)
    p.box(f"{s}_hand", f"{s}WP", 0.6 * HAND_OFFSET, [0.04, 0.07, 0.11], _ORANGE)


def build_geometry(model: pin.Model) -> pin.GeometryModel:
    """Simple primitive geometry (capsules along the links, boxes for torso, pelvis, feet, hands).

    Args:
        model: A Hubo II+ model (:func:`load_model` or :func:`build_model`).

    Returns:
        A geometry model usable as visual or collision model (colours in ``meshColor``).
    """
    p = _Primitives(model)
    p.box("torso", None, [0.005, 0.0025, -0.045], [0.17, 0.24, 0.23])
    head = pin.SE3(np.eye(3), np.array([0.012, 0.0025, 0.19]))
    p.add("head", None, _fcl.Sphere(0.085), head, _DARK)
    p.box("pelvis", "HPY", [0.0, 0.0, -0.07], [0.13, 0.22, 0.09], _DARK)
    for s in ("L", "R"):  # the order of the objects: per side, the leg then the arm
        _leg(p, s)
        _arm(p, s)
    return p.geom


# ---------------------------------------------------------------------------- loader
def standing_configuration(model: pin.Model) -> np.ndarray:
    """The standing configuration (nq,): :data:`STANDING_POSTURE`, both soles flat at z = 0.

    The soles' midpoint is at the world origin (x = y = 0); the torso is upright.
    """
    q = pin.neutral(model)
    for code, value in STANDING_POSTURE.items():
        q[model.joints[model.getJointId(code)].idx_q] = value
    return put_soles_on_ground(model, q, "l_sole", "r_sole")


def load_hubo2plus(geometry: bool = True) -> Robot:
    """Hubo II+ (25 actuated joints, nv = 31) standing with bent knees, hands before the chest.

    Args:
        geometry: Build the primitive visual/collision geometry.

    Returns:
        The robot with contacts ``l_sole`` and ``r_sole`` (0.20 m × 0.12 m, μ = 0.6) and torque
        limits from source (c).
    """
    model = load_model()
    tau_max = np.array([LIMITS[code].effort for code, *_ in JOINTS])
    visual = build_geometry(model) if geometry else None
    collision = build_geometry(model) if geometry else None
    contacts = {
        side: ContactSpec(
            side, "6d", half_length=SOLE_HALF_LENGTH, half_width=SOLE_HALF_WIDTH, mu=SOLE_FRICTION
        )
        for side in ("l_sole", "r_sole")
    }
    limbs = {
        "left leg": ["LHY", "LHR", "LHP", "LKP", "LAP", "LAR"],
        "right leg": ["RHY", "RHR", "RHP", "RKP", "RAP", "RAR"],
        "waist": ["HPY"],
        "left arm": ["LSP", "LSR", "LSY", "LEP", "LWY", "LWP"],
        "right arm": ["RSP", "RSR", "RSY", "REP", "RWY", "RWP"],
    }
    return Robot(
        model,
        name="hubo2plus",
        limbs=limbs,
        q_standing=standing_configuration(model),
        contacts=contacts,
        torque_limits=tau_max,
        visual_model=visual,
        collision_model=collision,
        description="KAIST Hubo II+ 25-DoF (B-sym build of the parameter table, read from "
        "robots/data/hubo2plus.urdf), nv = 31",
    )


def load_model(path: Path = URDF_PATH) -> pin.Model:
    """The Hubo II+ model read from its URDF, free-flyer root at the torso (nq = 32, nv = 31).

    Raises:
        ModelError: The file is missing or does not describe the 25-joint Hubo II+.
    """
    if not path.is_file():
        raise ModelError(f"Hubo II+ URDF not found at {path}; run python -m robots.hubo2plus_urdf")
    model = pin.buildModelFromUrdf(str(path), pin.JointModelFreeFlyer())
    if model.nv != 31:
        raise ModelError(f"{path} gives a model with nv = {model.nv}, expected 31 (Hubo II+)")
    return model


__all__ = [
    "BODY_NAMES",
    "HAND_OFFSET",
    "SOLE_OFFSET",
    "SOURCE_LEFT_Y",
    "STANDING_POSTURE",
    "build_geometry",
    "build_model",
    "load_hubo2plus",
    "load_model",
    "standing_configuration",
]
