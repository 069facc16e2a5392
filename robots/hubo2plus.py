"""KAIST Hubo II+ (25 DoF) built in code: ``robots.load("hubo2plus")``.

The model is the "B-sym" build (source (b)'s numbers, a mirrored left side): a free-flyer root
at the torso, 25 revolute joints (waist HPY; per leg HY, HR, HP, KP, AP, AR; per arm SP, SR, SY,
EP, WY, WP), one body per joint, and the end frames ``l_sole``, ``r_sole``, ``l_hand``,
``r_hand`` plus the aliases ``torso`` (the base body) and ``waist`` (Body_Hip, moved by HPY). Neck
and fingers are left out. Joints are named by their Hubo codes (``"HPY"``, ``"LHY"``, ...).

Sources (only numbers are taken from them, no code):

- (a) ``robodreamer/Robopy``, ``construct_Huboplus.py``,
  commit 21daf22ee7794e60223175202cb03226c10bc2cc ("Hubo II+ model, Andy Park (Purdue)"): joint
  translations, axes, masses, CoMs, inertias, the sole and hand frames.
- (b) ``WPI-ARC/hubo_ros_core``, ``hubo_description/huboplus/huboplus.xml``, file commit
  7259a5be716f42598bf199472a0c11d025582bca (BSD license): 6-significant-digit copies of (a)'s
  numbers, the torso CoM at the torso frame origin, the ankle-roll origin at x = 0.0711787 from the
  ankle-pitch axis, and the joint position limits.
- (c) ``daslrobotics/openHubo``, ``huboplus/huboplus.kinbody.xml`` (version 03ba44410f03...): the
  OpenRAVE model both descend from, used for the reference torque (``maxtorque``) and velocity
  (``maxvel``) limits.

Build choices (the parameter table and its sources are in the documentation's Robots page):

- Numbers are (b)'s: the table's full-precision values rounded to 6 significant digits (which is
  how (b) prints them), with (b)'s torso CoM [0 0 0], LAR/RAR x offset 0.0711787 and RWP Ixz.
- **Mirror-consistent left side.** Four left-side offsets in the sources carry a sign slip of the
  parent CoM y; the build uses the mirror of the right side instead:
  LHY y = 0.0884999, LHR y = -7.3455e-05, LSY y = 0 and LWP y = -0.010. The source values are kept
  in :data:`SOURCE_LEFT_Y` for reference.
- Sole frames sit at the physical point directly below the ankle axes, [-0.0711787 0 -0.09448]
  from LAR/RAR; hand (grasp) frames 0.1222 m below WP. All end-frame rotations are the identity.
- Position limits from (b); torque and velocity limits from (c) ((b)'s effort 10 / velocity 1 are
  placeholders).
- **Sole rectangle: a choice, not source data.** No source states the foot-plate size; the contact
  rectangle is 0.20 m × 0.12 m centred on the sole frame (under the ankle).
- Geometry is simple primitives (boxes, capsules, spheres) for drawing; the head sphere is visual
  only (the neck's mass is not in the model).
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from robots.standing import put_soles_on_ground
from wbc.errors import ModelError
from wbc.robot import ContactSpec, Robot

try:  # pinocchio 4 wheels ship coal; older ones hppfcl.
    import coal as _fcl
except ImportError:  # pragma: no cover - depends on the installed wheels
    import hppfcl as _fcl

#: Torso frame: the base. Joint translations are in the parent joint frame (m), axes positive unit.
#: (code, parent code or None for the torso, axis, translation from the parent joint frame).
_JOINTS: tuple[tuple[str, str | None, str, tuple[float, float, float]], ...] = (
    ("HPY", None, "z", (0.0122662, 0.00245974, -0.15262)),
    ("LHY", "HPY", "z", (0.000125136, 0.0884999, -0.0764689)),  # mirror of RHY (source 0.0885155)
    ("LHR", "LHY", "x", (0.0520001, -7.3455e-05, -0.091004)),  # mirror of RHR (source 1.50498e-06)
    ("LHP", "LHR", "y", (-0.0529074, 0.0655748, 9.99159e-05)),
    ("LKP", "LHP", "y", (0.000766364, -0.0445011, -0.280007)),
    ("LAP", "LKP", "y", (7.20248e-06, 0.0247555, -0.279942)),
    ("LAR", "LAP", "x", (0.0711787, -0.0466006, -1.04e-10)),  # (b)'s x; (a) has x = 0
    ("RHY", "HPY", "z", (0.000125136, -0.0884999, -0.0764689)),
    ("RHR", "RHY", "x", (0.0520001, 7.3455e-05, -0.091004)),
    ("RHP", "RHR", "y", (-0.0529074, -0.0655748, 9.99159e-05)),
    ("RKP", "RHP", "y", (0.000766364, 0.0445011, -0.280007)),
    ("RAP", "RKP", "y", (7.20248e-06, -0.0247555, -0.279942)),
    ("RAR", "RAP", "x", (0.0711787, 0.0466006, -1.04e-10)),
    ("LSP", None, "y", (0.0122581, 0.143973, 0.0486356)),
    ("LSR", "LSP", "x", (0.0269, 0.072, 0.0)),
    ("LSY", "LSR", "z", (-0.0269, 0.0, -0.0245)),  # mirror of RSY (source -0.000166249)
    ("LEP", "LSY", "y", (0.0219936, -0.018, -0.157505)),
    ("LWY", "LEP", "z", (-0.0219906, 0.018, -0.111408)),
    ("LWP", "LWY", "y", (1.72973e-06, -0.01, -0.05255)),  # mirror of RWP (source -0.00872953)
    ("RSP", None, "y", (0.0122581, -0.139027, 0.0486356)),
    ("RSR", "RSP", "x", (0.0269, -0.072, 0.0)),
    ("RSY", "RSR", "z", (-0.0269, 0.0, -0.0245)),
    ("REP", "RSY", "y", (0.0219936, 0.018, -0.157505)),
    ("RWY", "REP", "z", (-0.0219906, -0.018, -0.111408)),
    ("RWP", "RWY", "y", (1.72973e-06, 0.01, -0.05255)),
)

#: The left-side y offsets as the sources print them (m); the build uses the mirror of the right.
SOURCE_LEFT_Y: dict[str, float] = {
    "LHY": 0.0885155,
    "LHR": 1.50498e-06,
    "LSY": -0.000166249,
    "LWP": -0.00872953,
}

#: Bodies: joint code (``None`` = torso) → (mass kg, CoM in body frame m,
#: inertia about the CoM [Ixx Iyy Izz Ixy Ixz Iyz] kg·m²), full precision as in the table.
# fmt: off
_BODIES: dict[str | None, tuple[float, tuple[float, ...], tuple[float, ...]]] = {
    None: (7.5033387994, (0.0, 0.0, 0.0),  # (b): torso CoM at the torso frame origin
           (0.102019217897, 0.083272393713, 0.086493014809,
            2.4546177e-05, 0.007130222433, -0.001317325511)),
    "HPY": (3.417193968804, (-0.013850358943, 7.806523e-06, -0.035461283862),
            (0.018034853826, 0.009123817212, 0.022051361197,
             3.175306e-05, -0.000513489041, -6.9061669e-05)),
    "LHY": (0.826125012988, (0.034706500276, 3.7480007e-05, -0.072615273181),
            (0.001518175906, 0.002863333718, 0.002114373967,
             2.135861e-06, 0.000434128327, -1.57525e-07)),
    "LHR": (1.93265668478, (-0.049747912596, 0.012531116599, -0.015643664572),
            (0.004034872008, 0.003327066518, 0.003171733387,
             7.9452031e-05, -0.000125342881, -0.000551964047)),
    "LHP": (2.820095294731, (0.01950489135, -0.059577480789, -0.175201757627),
            (0.029510226255, 0.027377052037, 0.008380352842,
             0.000184398776, -0.000370291227, 0.000656580164)),
    "LKP": (1.809116607048, (0.012825433376, -0.007275670525, -0.171431348038),
            (0.023215644043, 0.020834230825, 0.005920398408,
             0.000251648144, -0.001293430587, 0.002780676346)),
    "LAP": (1.635010626057, (0.019870246084, -0.045969255056, 0.01150694105),
            (0.002316586138, 0.003304106079, 0.002794946081,
             1.8740179e-05, 0.000369899, 6.3815303e-05)),
    "LAR": (1.20318, (-0.051509407797, 0.002163982128, -0.069388069491),
            (0.002951826559, 0.005247924231, 0.005168173927,
             3.2321137e-05, 0.000141769152, 5.9540355e-05)),
    "RHY": (0.826125012988, (0.034706500276, -3.7480007e-05, -0.072615273181),
            (0.001518175906, 0.002863333718, 0.002114373967,
             -2.135861e-06, 0.000434128327, 1.57525e-07)),
    "RHR": (1.93265668478, (-0.049747912596, -0.012531116599, -0.015643664572),
            (0.004034872008, 0.003327066518, 0.003171733387,
             -7.9452031e-05, -0.000125342881, 0.000551964047)),
    "RHP": (2.820095294731, (0.01950489135, 0.059577480789, -0.175201757627),
            (0.029510226255, 0.027377052037, 0.008380352842,
             -0.000184398776, -0.000370291227, -0.000656580164)),
    "RKP": (1.809116607048, (0.012825433376, 0.007275670525, -0.171431348038),
            (0.023215644043, 0.020834230825, 0.005920398408,
             -0.000251648144, -0.001293430587, -0.002780676346)),
    "RAP": (1.635010626057, (0.019870246084, 0.045969255056, 0.01150694105),
            (0.002316586138, 0.003304106079, 0.002794946081,
             -1.8740179e-05, 0.000369899, -6.3815303e-05)),
    "RAR": (1.20318, (-0.051509407797, -0.002163982128, -0.069388069491),
            (0.002951826559, 0.005247924231, 0.005168173927,
             -3.2321137e-05, 0.000141769152, -5.9540355e-05)),
    "LSP": (0.646654803406, (0.016720721524, 0.057040679167, 9.918731e-06),
            (0.000893730666, 0.000930159822, 0.001243225119,
             -0.000156483989, 4.98007e-07, 1.57095e-07)),
    "LSR": (0.413367772877, (-0.036207973807, -8.3124345e-05, -0.001266848323),
            (0.00026928334, 0.00037678951, 0.000360354691,
             4.52571e-07, 3.236618e-06, 9.93935e-07)),
    "LSY": (1.154608561577, (0.004561211264, 3.1057603e-05, -0.090782377537),
            (0.003654788538, 0.003647313707, 0.000606330376,
             2.054362e-06, 0.00041844822, -3.0964786e-05)),
    "LEP": (0.440940029986, (-0.021734910228, 0.017831394355, -0.061087268246),
            (0.000502700471, 0.000494150112, 0.000131786442,
             3.645865e-06, -1.4138784e-05, 7.655278e-06)),
    "LWY": (0.53773814955, (-0.001220192079, 0.000635233335, -0.023804318643),
            (0.000634569731, 0.00056391751, 0.000305422235,
             -4.62486e-07, 6.206816e-06, 3.5404433e-05)),
    "LWP": (0.164392998329, (-0.000258199377, 0.011441986656, -0.046147242821),
            (9.7432742e-05, 0.000144494281, 0.000122681345,
             -5.22155e-07, -1.17317e-06, 9.492703e-06)),
    "RSP": (0.646654803406, (0.016720721524, -0.057040679167, 9.918731e-06),
            (0.000893730666, 0.000930159822, 0.001243225119,
             0.000156483989, 4.98007e-07, -1.57095e-07)),
    "RSR": (0.413367772877, (-0.036207973807, 8.3124345e-05, -0.001266848323),
            (0.00026928334, 0.00037678951, 0.000360354691,
             -4.52571e-07, 3.236618e-06, -9.93935e-07)),
    "RSY": (1.154608561577, (0.004561211264, -3.1057603e-05, -0.090782377537),
            (0.003654788538, 0.003647313707, 0.000606330376,
             -2.054362e-06, 0.00041844822, 3.0964786e-05)),
    "REP": (0.440940029986, (-0.021734910228, -0.017831394355, -0.061087268246),
            (0.000502700471, 0.000494150112, 0.000131786442,
             -3.645865e-06, -1.4138784e-05, -7.655278e-06)),
    "RWY": (0.53773814955, (-0.001220192079, -0.000635233335, -0.023804318643),
            (0.000634569731, 0.00056391751, 0.000305422235,
             4.62486e-07, 6.206816e-06, -3.5404433e-05)),
    "RWP": (0.164392998329, (-0.000258199377, -0.011441986656, -0.046147242821),
            (9.7432742e-05, 0.000144494281, 0.000122681345,
             5.22155e-07, -1.17317e-06, -9.492703e-06)),  # Ixz from (b), the mirror of LWP
}
# fmt: on

#: Limits: code → ((b) lower rad, (b) upper rad, (c) max torque N·m, (c) max velocity rad/s).
_LIMITS: dict[str, tuple[float, float, float, float]] = {
    "HPY": (-3.14158, 3.14158, 71.0, 3.77),
    "LHY": (-1.5708, 1.5708, 71.0, 3.77),
    "LHR": (-0.488692, 0.488692, 95.0, 1.86),
    "LHP": (-1.48353, 1.6057, 95.0, 4.71),
    "LKP": (-0.0698132, 2.60054, 95.0, 4.71),
    "LAP": (-1.29154, 1.69297, 71.0, 9.42),
    "LAR": (-0.191986, 0.191986, 71.0, 2.98),
    "RHY": (-1.5708, 1.5708, 71.0, 3.77),
    "RHR": (-0.488692, 0.488692, 95.0, 1.86),
    "RHP": (-1.48353, 1.6057, 95.0, 4.71),
    "RKP": (-0.0698132, 2.60054, 95.0, 4.71),
    "RAP": (-1.29154, 1.69297, 71.0, 9.42),
    "RAR": (-0.191986, 0.191986, 71.0, 2.98),
    "LSP": (-3.14158, 3.14158, 35.0, 6.48),
    "LSR": (-1.5708, 1.5708, 35.0, 9.42),
    "LSY": (-3.14158, 3.14158, 25.0, 9.42),
    "LEP": (-2.49582, 0.0698132, 25.0, 7.85),
    "LWY": (-3.14158, 3.14158, 9.0, 9.42),
    "LWP": (-1.64061, 1.01229, 9.0, 9.42),
    "RSP": (-3.14158, 3.14158, 35.0, 6.48),
    "RSR": (-1.5708, 1.5708, 35.0, 9.42),
    "RSY": (-3.14158, 3.14158, 25.0, 9.42),
    "REP": (-2.49582, 0.0698132, 25.0, 7.85),
    "RWY": (-3.14158, 3.14158, 9.0, 9.42),
    "RWP": (-1.64061, 1.01229, 9.0, 9.42),
}

#: Body names of the sources, by the joint that moves the body.
BODY_NAMES: dict[str | None, str] = {None: "Body_Torso", "HPY": "Body_Hip"} | {
    code: f"Body_{code}" for code, *_ in _JOINTS if code != "HPY"
}

#: Sole frame in the LAR/RAR joint frame (m): the point directly below the ankle axes.
SOLE_OFFSET = np.array([-0.0711787, 0.0, -0.09448])
#: Hand (grasp) frame in the LWP/RWP joint frame (m).
HAND_OFFSET = np.array([0.0, 0.0, -0.1222])
#: Contact rectangle half sizes (m): 0.20 m × 0.12 m, a documented choice (no source gives it).
SOLE_HALF_LENGTH = 0.10
SOLE_HALF_WIDTH = 0.06
#: Default Coulomb friction coefficient of the soles.
SOLE_FRICTION = 0.6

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

_AXES = {"x": pin.JointModelRX, "y": pin.JointModelRY, "z": pin.JointModelRZ}


def _source_b(x) -> np.ndarray:
    """Round to 6 significant digits, the precision in which source (b) prints (a)'s numbers."""
    return np.array([float(f"{v:.6g}") for v in np.atleast_1d(x)])


def _inertia(mass: float, com, terms) -> pin.Inertia:
    """Spatial inertia from mass, CoM and [Ixx Iyy Izz Ixy Ixz Iyz] about the CoM (body axes)."""
    (m,) = _source_b(mass)
    c = _source_b(com)
    ixx, iyy, izz, ixy, ixz, iyz = _source_b(terms)
    I3 = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
    return pin.Inertia(m, c, I3)


def build_model() -> pin.Model:
    """The Hubo II+ kinematic and inertial model (B-sym), free-flyer root at the torso.

    At ``pin.neutral(model)`` the base is at the identity and all 25 joints are at 0 (straight legs,
    hanging arms). Frames: one BODY frame per source body (``Body_Torso``, ``Body_Hip``,
    ``Body_LHY``, ...) and the operational frames ``torso``, ``waist``, ``l_sole``, ``r_sole``,
    ``l_hand`` and ``r_hand``.

    Returns:
        The pinocchio model (nq = 32, nv = 31), joints named by their Hubo codes.
    """
    model = pin.Model()
    model.name = "hubo2plus"
    ident = pin.SE3.Identity()
    root = model.addJoint(0, pin.JointModelFreeFlyer(), ident, "root_joint")
    joint_ids: dict[str | None, int] = {None: root}
    frame_ids: dict[str | None, int] = {}
    model.appendBodyToJoint(root, _inertia(*_BODIES[None]), ident)
    root_frame = model.addJointFrame(root, 0)
    frame_ids[None] = model.addBodyFrame(BODY_NAMES[None], root, ident, root_frame)
    for code, parent, axis, translation in _JOINTS:
        lower, upper, tau_max, vel_max = _LIMITS[code]
        placement = pin.SE3(np.eye(3), _source_b(translation))
        jid = model.addJoint(
            joint_ids[parent],
            _AXES[axis](),
            placement,
            code,
            np.array([tau_max]),
            np.array([vel_max]),
            np.array([lower]),
            np.array([upper]),
        )
        joint_ids[code] = jid
        model.appendBodyToJoint(jid, _inertia(*_BODIES[code]), ident)
        joint_frame = model.addJointFrame(jid, frame_ids[parent])
        frame_ids[code] = model.addBodyFrame(BODY_NAMES[code], jid, ident, joint_frame)
    ends = {
        "torso": (None, ident),
        "waist": ("HPY", ident),
        "l_sole": ("LAR", pin.SE3(np.eye(3), SOLE_OFFSET)),
        "r_sole": ("RAR", pin.SE3(np.eye(3), SOLE_OFFSET)),
        "l_hand": ("LWP", pin.SE3(np.eye(3), HAND_OFFSET)),
        "r_hand": ("RWP", pin.SE3(np.eye(3), HAND_OFFSET)),
    }
    for name, (code, placement) in ends.items():
        model.addFrame(
            pin.Frame(name, joint_ids[code], frame_ids[code], placement, pin.FrameType.OP_FRAME),
            False,
        )
    return model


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


def build_geometry(model: pin.Model) -> pin.GeometryModel:
    """Simple primitive geometry (capsules along the links, boxes for torso, pelvis, feet, hands).

    Args:
        model: A model from :func:`build_model`.

    Returns:
        A geometry model usable as visual or collision model (colours in ``meshColor``).
    """
    geom = pin.GeometryModel()

    def add(name: str, code: str | None, shape, placement: pin.SE3, color) -> None:
        jid = model.getJointId(code) if code else 1
        fid = model.getFrameId(BODY_NAMES[code])
        obj = pin.GeometryObject(name, jid, fid, placement, shape)
        obj.meshColor = np.array(color, dtype=float)
        geom.addGeometryObject(obj)

    def capsule(name: str, code: str | None, a, b, radius: float, color=_GREY) -> None:
        placement, length = _segment_placement(np.asarray(a, float), np.asarray(b, float))
        add(name, code, _fcl.Capsule(radius, length), placement, color)

    def box(name: str, code: str | None, centre, size, color=_GREY) -> None:
        add(name, code, _fcl.Box(*size), pin.SE3(np.eye(3), np.asarray(centre, float)), color)

    t = {code: _source_b(tr) for code, _, _, tr in _JOINTS}
    # Joint origins at the zero pose (all frames parallel to the torso): pitch-axis segments are
    # drawn in the vertical plane of the ankle (legs) or of the shoulder yaw axis (arms), where
    # the origins themselves sit at different points along the pitch axes.
    data = model.createData()
    pin.forwardKinematics(model, data, pin.neutral(model))
    y0 = {code: data.oMi[model.getJointId(code)].translation[1] for code in t}

    def on_line(code: str, point, line: str) -> np.ndarray:
        """A point of joint ``code``'s frame moved along y into the plane of joint ``line``."""
        out = np.array(point, dtype=float)
        out[1] = y0[line] - y0[code]
        return out

    box("torso", None, [0.005, 0.0025, -0.045], [0.17, 0.24, 0.23])
    add(
        "head", None, _fcl.Sphere(0.085), pin.SE3(np.eye(3), np.array([0.012, 0.0025, 0.19])), _DARK
    )
    box("pelvis", "HPY", [0.0, 0.0, -0.07], [0.13, 0.22, 0.09], _DARK)
    for s in ("L", "R"):
        capsule(f"{s}_hip", f"{s}HR", [0.0, 0.0, 0.0], t[f"{s}HP"], 0.04, _DARK)
        ar = f"{s}AR"
        capsule(
            f"{s}_thigh",
            f"{s}HP",
            on_line(f"{s}HP", [0.0, 0.0, 0.0], ar),
            on_line(f"{s}HP", t[f"{s}KP"] * [1, 0, 1], ar),
            0.05,
        )
        capsule(
            f"{s}_shin",
            f"{s}KP",
            on_line(f"{s}KP", [0.0, 0.0, 0.0], ar),
            on_line(f"{s}KP", t[f"{s}AP"] * [1, 0, 1], ar),
            0.045,
        )
        sole = SOLE_OFFSET
        capsule(f"{s}_ankle", f"{s}AR", [sole[0], 0.0, 0.0], sole + [0.0, 0.0, 0.03], 0.035, _DARK)
        box(
            f"{s}_foot",
            f"{s}AR",
            sole + [0.0, 0.0, 0.015],
            [2 * SOLE_HALF_LENGTH, 2 * SOLE_HALF_WIDTH, 0.03],
            _DARK,
        )
        add(f"{s}_shoulder", f"{s}SP", _fcl.Sphere(0.045), pin.SE3(np.eye(3), t[f"{s}SR"]), _DARK)
        sy = f"{s}SY"
        capsule(f"{s}_upper_arm", sy, [0.0, 0.0, 0.0], t[f"{s}EP"] * [1, 0, 1], 0.04)
        capsule(
            f"{s}_forearm",
            f"{s}EP",
            on_line(f"{s}EP", [0.0, 0.0, 0.0], sy),
            on_line(f"{s}EP", t[f"{s}WY"], sy),
            0.035,
        )
        capsule(f"{s}_wrist", f"{s}WY", [0.0, 0.0, 0.0], t[f"{s}WP"], 0.03, _DARK)
        box(f"{s}_hand", f"{s}WP", 0.6 * HAND_OFFSET, [0.04, 0.07, 0.11], _ORANGE)
    return geom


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
    model = build_model()
    if model.nv != 31:  # pragma: no cover - guards edits of the tables above
        raise ModelError(f"Hubo II+ build has nv = {model.nv}, expected 31")
    tau_max = np.array([_LIMITS[code][2] for code, *_ in _JOINTS])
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
        description="KAIST Hubo II+ 25-DoF, built in code from the shared parameter table "
        "(B-sym), nv = 31",
    )
