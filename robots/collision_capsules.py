"""Capsule collision bodies for self-collision avoidance, and their attachment to a robot.

A capsule is a segment a→b in a joint's frame swept by a radius. Talos and G1 get capsules
fitted to the collision meshes of example-robot-data (:func:`fit_capsule`, one capsule per group
of links on one joint); Hubo II+ gets the capsule table of :mod:`robots.hubo2plus_collision`.
The pairs never checked are the SRDF's disabled pairs (Talos), pairs of bodies on adjacent joints,
and pairs closer than ``rest_clearance`` in the robot's standing configuration (bodies that touch
by design, the rule SRDF generators apply).

Use :func:`attach_self_collision` before turning ``LimitConfig(self_collision=True)`` on.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from functools import cache
from pathlib import Path

import coal
import numpy as np
import pinocchio as pin

from wbc.errors import InvalidParameterError, ModelError
from wbc.robot import Robot
from wbc.solvers.limits.self_collision import SelfCollisionModel

#: Pairs closer than this in the standing configuration (m) are not checked.
REST_CLEARANCE = 0.05


@dataclass(frozen=True)
class CapsuleSpec:
    """A capsule on one joint's body.

    Attributes:
        name: Body name (used in row labels, ``self_collision[a|b]``).
        joint: Name of the joint whose body carries it.
        frame: Name of the model frame (link) it belongs to (SRDF pairs refer to links).
        a: Segment start in the joint frame (3,), m.
        b: Segment end in the joint frame (3,), m.
        radius: Radius (m), > 0.
    """

    name: str
    joint: str
    frame: str
    a: tuple[float, float, float]
    b: tuple[float, float, float]
    radius: float


def capsule_geometry(model: pin.Model, specs: Sequence[CapsuleSpec]) -> pin.GeometryModel:
    """A pinocchio geometry model of coal capsules (z axis along each segment).

    Raises:
        ModelError: A joint or frame not in the model, or a non-positive radius.
    """
    geom = pin.GeometryModel()
    z = np.array([0.0, 0.0, 1.0])
    for s in specs:
        if not model.existJointName(s.joint) or not model.existFrame(s.frame):
            raise ModelError(f"capsule {s.name!r}: joint {s.joint!r} or frame {s.frame!r} missing")
        if not s.radius > 0.0:
            raise ModelError(f"capsule {s.name!r} has radius {s.radius}; it must be > 0")
        a, b = np.asarray(s.a, float), np.asarray(s.b, float)
        axis = b - a
        length = float(np.linalg.norm(axis))
        R = np.eye(3) if length < 1e-12 else pin.Quaternion.FromTwoVectors(z, axis).matrix()
        placement = pin.SE3(R, 0.5 * (a + b))
        obj = pin.GeometryObject(
            s.name,
            model.getJointId(s.joint),
            model.getFrameId(s.frame),
            placement,
            coal.Capsule(s.radius, length),
        )
        geom.addGeometryObject(obj)
    return geom


def fit_capsule(points: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """A capsule (a, b, r) holding every point, its axis the points' principal direction.

    r is the largest distance of a point from the axis; each end is moved inwards as far as
    its hemisphere still holds the points beyond it.

    Args:
        points: (k×3) points, m.

    Raises:
        InvalidParameterError: Fewer than two points.
    """
    P = np.asarray(points, dtype=float).reshape(-1, 3)
    if P.shape[0] < 2:
        raise InvalidParameterError(f"fitting a capsule needs >= 2 points, got {P.shape[0]}")
    mean = P.mean(axis=0)
    _, _, Vt = np.linalg.svd(P - mean, full_matrices=False)
    u = Vt[0]
    t = (P - mean) @ u
    radial = np.linalg.norm((P - mean) - np.outer(t, u), axis=1)
    r = float(radial.max()) + 1e-4
    reach = np.sqrt(np.maximum(r * r - radial * radial, 0.0))
    t_a, t_b = float((t + reach).min()), float((t - reach).max())
    if t_a > t_b:
        mid = 0.5 * (t_a + t_b)
        t_a = t_b = mid
        r = float(np.linalg.norm(P - (mean + mid * u), axis=1).max()) + 1e-4
    return mean + t_a * u, mean + t_b * u, r


def _shape_points(shape) -> np.ndarray:
    """Points spanning a coal shape in its own frame (mesh vertices, box corners, ...)."""
    kind = type(shape).__name__
    if kind.startswith("BVHModel"):
        return np.asarray(shape.vertices(), dtype=float)
    if kind == "Cylinder":
        ang = np.linspace(0.0, 2.0 * np.pi, 16, endpoint=False)
        ring = np.column_stack([shape.radius * np.cos(ang), shape.radius * np.sin(ang)])
        h = shape.halfLength
        return np.vstack([np.column_stack([ring, np.full(16, z)]) for z in (-h, h)])
    if kind == "Box":
        hs = np.asarray(shape.halfSide)
        signs = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)])
        return signs * hs
    if kind == "Sphere":
        return np.vstack([np.eye(3), -np.eye(3)]) * shape.radius
    raise ModelError(f"cannot fit a capsule to a {kind} collision shape")


def fitted_capsules(
    model: pin.Model, collision: pin.GeometryModel, groups: Mapping[str, Sequence[str]]
) -> list[CapsuleSpec]:
    """One capsule per group of links, fitted to the links' collision shapes.

    Args:
        model: The robot model.
        collision: Its collision geometry (meshes, primitives).
        groups: ``{capsule name: [link names]}``; the links of a group must share a joint.

    Raises:
        ModelError: A link without collision shapes, or links of a group on different joints.
    """
    specs = []
    for name, links in groups.items():
        pts, joint = [], None
        for obj in collision.geometryObjects:
            link = model.frames[obj.parentFrame].name
            if link not in links:
                continue
            if joint is not None and obj.parentJoint != joint:
                raise ModelError(f"capsule {name!r}: links {list(links)} are on different joints")
            joint = obj.parentJoint
            local = _shape_points(obj.geometry)
            pts.append(local @ obj.placement.rotation.T + obj.placement.translation)
        if joint is None:
            raise ModelError(f"capsule {name!r}: no collision shape on links {list(links)}")
        a, b, r = fit_capsule(np.vstack(pts))
        a3 = (float(a[0]), float(a[1]), float(a[2]))
        b3 = (float(b[0]), float(b[1]), float(b[2]))
        specs.append(CapsuleSpec(name, model.names[joint], links[0], a3, b3, r))
    return specs


def srdf_disabled_links(path: Path) -> set[frozenset[str]]:
    """The link pairs an SRDF's ``disable_collisions`` entries exclude."""
    root = ET.parse(path).getroot()
    return {
        frozenset((e.get("link1", ""), e.get("link2", ""))) for e in root.iter("disable_collisions")
    }


def _disabled_pairs(
    model: pin.Model,
    specs: Sequence[CapsuleSpec],
    q_rest: np.ndarray,
    links_off: Iterable[frozenset[str]],
    clearance: float,
) -> list[tuple[str, str]]:
    """Pairs never checked: SRDF link pairs, adjacent joints, bodies near each other at rest."""
    links_off = set(links_off)
    geom = capsule_geometry(model, specs)
    data, gdata = model.createData(), None
    pin.forwardKinematics(model, data, q_rest)
    off = []
    for i, si in enumerate(specs):
        for j in range(i + 1, len(specs)):
            sj = specs[j]
            ji, jj = model.getJointId(si.joint), model.getJointId(sj.joint)
            adjacent = ji == jj or model.parents[ji] == jj or model.parents[jj] == ji
            if adjacent or frozenset((si.frame, sj.frame)) in links_off:
                off.append((si.name, sj.name))
                continue
            geom.addCollisionPair(pin.CollisionPair(i, j))
    gdata = pin.GeometryData(geom)
    pin.updateGeometryPlacements(model, data, geom, gdata)
    for k, cp in enumerate(geom.collisionPairs):
        if pin.computeDistance(geom, gdata, k).min_distance < clearance:
            off.append((specs[cp.first].name, specs[cp.second].name))
    return off


def self_collision_model(
    robot: Robot,
    specs: Sequence[CapsuleSpec],
    links_off: Iterable[frozenset[str]] = (),
    clearance: float = REST_CLEARANCE,
) -> SelfCollisionModel:
    """The self-collision model of ``robot`` from capsules (disabled pairs as in the module doc)."""
    off = _disabled_pairs(robot.model, specs, robot.q_standing, links_off, clearance)
    return SelfCollisionModel(robot.model, capsule_geometry(robot.model, specs), disabled=off)


_TALOS_GROUPS = {"torso": ["torso_2_link"], "base": ["base_link"], "head": ["head_2_link"]}
for _s in ("left", "right"):
    _TALOS_GROUPS |= {
        f"{_s}_upper_arm": [f"arm_{_s}_3_link"],
        f"{_s}_elbow": [f"arm_{_s}_4_link"],
        f"{_s}_forearm": [f"arm_{_s}_5_link"],
        f"{_s}_hand": [
            f"arm_{_s}_7_link",
            f"wrist_{_s}_ft_link",
            f"wrist_{_s}_ft_tool_link",
            f"gripper_{_s}_base_link",
        ],
    }

_G1_GROUPS = {"torso": ["torso_link"], "head": ["head_link"]}
for _s in ("left", "right"):
    _G1_GROUPS |= {
        f"{_s}_upper_arm": [f"{_s}_shoulder_yaw_link"],
        f"{_s}_forearm": [f"{_s}_elbow_link"],
        f"{_s}_wrist": [f"{_s}_wrist_pitch_link"],
        f"{_s}_hand": [f"{_s}_wrist_yaw_link"],
    }


@cache
def _fitted(name: str) -> tuple[tuple[CapsuleSpec, ...], frozenset[frozenset[str]]]:
    """Capsules fitted to a robot's collision meshes (loaded once per process) and SRDF pairs."""
    import robots
    from robots.erd_data import robot_file

    full = robots.load(name, geometry=True)
    if full.collision_model is None:
        raise ModelError(f"the collision meshes of {name!r} could not be loaded")
    groups = _G1_GROUPS if name == "g1" else _TALOS_GROUPS
    specs = tuple(fitted_capsules(full.model, full.collision_model, groups))
    links_off: frozenset[frozenset[str]] = frozenset()
    if name.startswith("talos"):
        links_off = frozenset(srdf_disabled_links(robot_file("talos_data/srdf/talos.srdf")))
    return specs, links_off


def attach_self_collision(robot: Robot) -> SelfCollisionModel:
    """Build the robot's self-collision model and set it as ``robot.self_collision``.

    Args:
        robot: A robot from :func:`robots.load` (``talos``, ``talos_full``, ``g1``,
            ``hubo2plus``).

    Returns:
        The model (also stored on the robot).

    Raises:
        ModelError: A robot without capsules.
    """
    if robot.name == "hubo2plus":
        from robots.hubo2plus_collision import hubo2plus_capsules

        specs: Sequence[CapsuleSpec] = hubo2plus_capsules(robot.model)
        links_off: frozenset[frozenset[str]] = frozenset()
    elif robot.name in ("talos", "talos_full", "g1"):
        specs, links_off = _fitted(robot.name)
    else:
        raise ModelError(
            f"no collision capsules for robot {robot.name!r}; known: talos, talos_full, g1, "
            "hubo2plus (or build a wbc.solvers.limits.SelfCollisionModel yourself)"
        )
    scm = self_collision_model(robot, specs, links_off)
    robot.self_collision = scm  # type: ignore[attr-defined]
    return scm
