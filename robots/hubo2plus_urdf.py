"""Write the Hubo II+ URDF from the parameter table: ``python -m robots.hubo2plus_urdf``.

The file ``robots/data/hubo2plus.urdf`` is generated once from the table of
:mod:`robots.hubo2plus_table` and shipped with the package; ``robots.load("hubo2plus")`` reads it
like the Talos and G1 URDFs, and other tools (MuJoCo's compiler, PlaCo) can read it too.
A test checks that the shipped file is what this module writes, so after an edit of the table run
this module again.

The URDF holds the kinematics, inertias and limits: one link per body (``Body_Torso``,
``Body_Hip``, ``Body_LHY``, ...), one revolute joint per Hubo joint code, and the operational
frames (``torso``, ``waist``, ``l_sole``, ...) as massless links on fixed joints named
``<frame>_joint``. Geometry elements are added per link through ``link_elements`` (e.g. the
``<collision>`` capsules of a collision model); without them the file has none, and the loader
builds its drawing primitives in code.
"""

from __future__ import annotations

import argparse
from collections.abc import Mapping, Sequence
from pathlib import Path
from xml.sax.saxutils import quoteattr

import numpy as np
import pinocchio as pin

from robots.hubo2plus_table import BODY_NAMES, END_FRAMES, JOINTS, body_inertia, build_model
from wbc.errors import InvalidParameterError

#: The shipped URDF.
URDF_PATH = Path(__file__).with_name("data") / "hubo2plus.urdf"

#: Extra XML elements per link name, written inside that ``<link>`` (e.g. ``<collision>`` blocks).
LinkElements = Mapping[str, Sequence[str]]

_AXIS_XYZ = {"x": "1 0 0", "y": "0 1 0", "z": "0 0 1"}


def _numbers(values: Sequence[float] | np.ndarray) -> str:
    """Space-separated shortest round-trip decimals (``repr`` of each float): exact on reading."""
    return " ".join(repr(float(v)) for v in np.atleast_1d(values))


def _link(name: str, inertia: pin.Inertia | None, extra: Sequence[str]) -> list[str]:
    """A ``<link>`` with its inertial block (about the CoM, body axes) and extra elements."""
    body = []
    if inertia is not None:
        I3 = inertia.inertia
        terms = {
            "ixx": I3[0, 0], "ixy": I3[0, 1], "ixz": I3[0, 2],
            "iyy": I3[1, 1], "iyz": I3[1, 2], "izz": I3[2, 2],
        }  # fmt: skip
        body += [
            "    <inertial>",
            f'      <origin xyz="{_numbers(inertia.lever)}" rpy="0 0 0"/>',
            f'      <mass value="{_numbers([inertia.mass])}"/>',
            "      <inertia " + " ".join(f'{k}="{_numbers([v])}"' for k, v in terms.items()) + "/>",
            "    </inertial>",
        ]
    body += [f"    {element}" for element in extra]
    if not body:
        return [f"  <link name={quoteattr(name)}/>"]
    return [f"  <link name={quoteattr(name)}>", *body, "  </link>"]


def _revolute(model: pin.Model, code: str, parent: str, axis: str) -> list[str]:
    """A revolute ``<joint>`` with its placement in the parent joint frame and its limits."""
    jid = model.getJointId(code)
    iq, iv = model.joints[jid].idx_q, model.joints[jid].idx_v
    limit = (
        f'lower="{_numbers([model.lowerPositionLimit[iq]])}" '
        f'upper="{_numbers([model.upperPositionLimit[iq]])}" '
        f'effort="{_numbers([model.effortLimit[iv]])}" '
        f'velocity="{_numbers([model.velocityLimit[iv]])}"'
    )
    return [
        f'  <joint name="{code}" type="revolute">',
        f'    <parent link="{parent}"/>',
        f'    <child link="{BODY_NAMES[code]}"/>',
        f'    <origin xyz="{_numbers(model.jointPlacements[jid].translation)}" rpy="0 0 0"/>',
        f'    <axis xyz="{_AXIS_XYZ[axis]}"/>',
        f"    <limit {limit}/>",
        "  </joint>",
    ]


def _fixed_frame(name: str, parent: str, offset: np.ndarray) -> list[str]:
    """An operational frame: a massless link on a fixed joint ``<name>_joint``."""
    return [
        f"  <link name={quoteattr(name)}/>",
        f'  <joint name="{name}_joint" type="fixed">',
        f'    <parent link="{parent}"/>',
        f'    <child link="{name}"/>',
        f'    <origin xyz="{_numbers(offset)}" rpy="0 0 0"/>',
        "  </joint>",
    ]


def urdf_text(link_elements: LinkElements | None = None) -> str:
    """The Hubo II+ URDF built from the parameter table.

    Args:
        link_elements: Extra XML elements per link name (e.g. ``{"Body_LKP": ["<collision>...
            </collision>"]}``), written inside that link; none by default.

    Returns:
        The URDF document (UTF-8 text, one element per line).

    Raises:
        InvalidParameterError: ``link_elements`` names a link that is not in the model.
    """
    extra = dict(link_elements or {})
    unknown = set(extra) - set(BODY_NAMES.values()) - set(END_FRAMES)
    if unknown:
        raise InvalidParameterError(
            f"link_elements names links the model does not have: {sorted(unknown)}; "
            f"links: {', '.join(sorted(BODY_NAMES.values()))}"
        )
    model = build_model()
    lines = [
        '<?xml version="1.0"?>',
        "<!-- KAIST Hubo II+ (B-sym build), generated by robots/hubo2plus_urdf.py from the",
        "     parameter table in robots/hubo2plus_table.py; do not edit by hand. -->",
        f'<robot name="{model.name}">',
    ]
    lines += _link(BODY_NAMES[None], body_inertia(None), extra.get(BODY_NAMES[None], ()))
    for code, parent, axis, _ in JOINTS:
        name = BODY_NAMES[code]
        lines += _link(name, body_inertia(code), extra.get(name, ()))
        lines += _revolute(model, code, BODY_NAMES[parent], axis)
    for name, (owner, offset) in END_FRAMES.items():
        lines += _fixed_frame(name, BODY_NAMES[owner], offset)
    lines.append("</robot>")
    return "\n".join(lines) + "\n"


def write_urdf(path: Path = URDF_PATH, link_elements: LinkElements | None = None) -> Path:
    """Write :func:`urdf_text` to ``path`` (default: the shipped file) and return the path."""
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(urdf_text(link_elements), encoding="utf-8")
    return path


def main(argv: Sequence[str] | None = None) -> int:
    """Command line: write the URDF (to the shipped location unless ``--output`` is given)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--output", type=Path, default=URDF_PATH, help=f"default: {URDF_PATH}")
    args = parser.parse_args(argv)
    print(write_urdf(args.output))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
