"""The shipped Hubo II+ URDF: generated from the parameter table, read back equal to its model."""

from __future__ import annotations

import tomllib
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

import robots
from robots import hubo2plus, hubo2plus_table, hubo2plus_urdf
from wbc.errors import InvalidParameterError

TOL = 1e-12


@pytest.fixture(scope="module")
def models():
    """(model built from the table, model read from the shipped URDF)."""
    return hubo2plus_table.build_model(), hubo2plus.load_model()


def test_the_shipped_file_is_what_the_generator_writes():
    assert hubo2plus_urdf.URDF_PATH.read_text(encoding="utf-8") == hubo2plus_urdf.urdf_text()


def test_the_urdf_is_package_data():
    """The wheel takes the ``robots`` folder whole, and no exclusion pattern drops the URDF."""
    pyproject = Path(__file__).resolve().parents[2] / "pyproject.toml"
    wheel = tomllib.loads(pyproject.read_text(encoding="utf-8"))["tool"]["scikit-build"]["wheel"]
    assert "robots" in wheel["packages"]
    root = Path(robots.__file__).parents[1]
    path = hubo2plus_urdf.URDF_PATH.relative_to(root)
    assert path.parts[0] == "robots" and hubo2plus_urdf.URDF_PATH.is_file()
    assert not any(path.match(p.removeprefix("**/")) for p in wheel.get("exclude", []))


def test_joints_bodies_and_limits_equal_the_table_model(models):
    built, read = models
    assert (read.nq, read.nv, read.njoints) == (built.nq, built.nv, built.njoints)
    assert list(read.names) == list(built.names)
    for j in range(1, built.njoints):
        name = built.names[j]
        assert read.names[read.parents[j]] == built.names[built.parents[j]], name
        assert read.joints[j].shortname() == built.joints[j].shortname(), name
        np.testing.assert_allclose(
            read.jointPlacements[j].homogeneous, built.jointPlacements[j].homogeneous,
            rtol=0, atol=TOL, err_msg=name,
        )  # fmt: skip
        Yr, Yb = read.inertias[j], built.inertias[j]
        assert abs(Yr.mass - Yb.mass) <= TOL, name
        np.testing.assert_allclose(Yr.lever, Yb.lever, rtol=0, atol=TOL, err_msg=name)
        np.testing.assert_allclose(Yr.inertia, Yb.inertia, rtol=0, atol=TOL, err_msg=name)
    for limits in ("lowerPositionLimit", "upperPositionLimit"):
        np.testing.assert_allclose(getattr(read, limits)[7:], getattr(built, limits)[7:], atol=TOL)
    for limits in ("effortLimit", "velocityLimit"):
        np.testing.assert_allclose(getattr(read, limits)[6:], getattr(built, limits)[6:], atol=TOL)
    assert read.effortLimit[6:].min() >= 9.0  # real limits, not the parser's defaults


def test_frames_and_dynamics_equal_the_table_model(models):
    built, read = models
    rng = np.random.default_rng(7)
    q = pin.integrate(built, pin.neutral(built), rng.uniform(-0.5, 0.5, built.nv))
    v = rng.standard_normal(built.nv)
    db, dr = built.createData(), read.createData()
    pin.framesForwardKinematics(built, db, q)
    pin.framesForwardKinematics(read, dr, q)
    names = [f.name for f in built.frames if f.type in (pin.BODY, pin.OP_FRAME)]
    assert len(names) == 26 + 6
    for name in names:
        assert read.existFrame(name), name
        np.testing.assert_allclose(
            dr.oMf[read.getFrameId(name)].homogeneous, db.oMf[built.getFrameId(name)].homogeneous,
            rtol=0, atol=TOL, err_msg=name,
        )  # fmt: skip
    np.testing.assert_allclose(pin.crba(read, dr, q), pin.crba(built, db, q), rtol=0, atol=TOL)
    a = np.zeros(built.nv)
    np.testing.assert_allclose(
        pin.rnea(read, dr, q, v, a), pin.rnea(built, db, q, v, a), rtol=1e-12, atol=1e-10
    )


def test_the_loaded_robot_reads_the_urdf():
    robot = robots.load("hubo2plus", geometry=False)
    assert "hubo2plus.urdf" in robot.description
    assert [robot.model.names[j] for j in range(2, robot.model.njoints)] == [
        row.code for row in hubo2plus_table.JOINTS
    ]


def test_collision_elements_can_be_added_per_link(tmp_path):
    sphere = '<collision><geometry><sphere radius="0.05"/></geometry></collision>'
    path = hubo2plus_urdf.write_urdf(tmp_path / "hubo.urdf", {"Body_LKP": [sphere]})
    model = pin.buildModelFromUrdf(str(path), pin.JointModelFreeFlyer())
    geom = pin.buildGeomFromUrdf(model, str(path), pin.COLLISION)
    assert geom.ngeoms == 1
    assert model.names[geom.geometryObjects[0].parentJoint] == "LKP"
    with pytest.raises(InvalidParameterError, match=r"\['Body_Nose'\]"):
        hubo2plus_urdf.urdf_text({"Body_Nose": [sphere]})


def test_mujoco_compiles_the_urdf(models):
    """Other tools read the file: MuJoCo's compiler gives the 25 hinges with the table's ranges
    and, the torso being fixed to the world without a free joint, the mass of the rest."""
    mujoco = pytest.importorskip("mujoco")
    built, _ = models
    mj = mujoco.MjModel.from_xml_path(str(hubo2plus_urdf.URDF_PATH))
    names = [mujoco.mj_id2name(mj, mujoco.mjtObj.mjOBJ_JOINT, i) for i in range(mj.njnt)]
    assert names == [row.code for row in hubo2plus_table.JOINTS]
    np.testing.assert_allclose(mj.jnt_range[:, 0], built.lowerPositionLimit[7:], atol=TOL)
    np.testing.assert_allclose(mj.jnt_range[:, 1], built.upperPositionLimit[7:], atol=TOL)
    moving = sum(built.inertias[j].mass for j in range(2, built.njoints))
    assert mj.body_mass.sum() == pytest.approx(moving, abs=1e-9)
