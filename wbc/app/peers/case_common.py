"""What the peers' case scripts share: case parameters, URDF rewriting, timing summaries.

Imported by ``placo_case.py`` and ``tsid_case.py`` both when they run as scripts in a peer's
virtual environment and when our tests import them, so it uses only the standard library and
numpy. :func:`machine_info` comes from ``machine.py`` beside it (shared with ``wbc bench``).
"""

from __future__ import annotations

import importlib
import math
import os
import re
from typing import Any, Protocol

import numpy as np

if __package__:  # imported as wbc.app.peers.case_common
    from .machine import machine_info
else:  # loaded next to a case script run in a peer's virtual environment (on its sys.path)
    machine_info = importlib.import_module("machine").machine_info

# Case parameters. Frame names are those of the example-robot-data URDFs; the ``extra_frames``
# are added to the URDF text as fixed links (PlaCo reads frames from the URDF only).
CASES: dict[str, dict[str, Any]] = {
    "talos-standing-hands": {
        "robot": "talos",
        "soles": ("left_sole_link", "right_sole_link"),
        "hands": ("wrist_left_ft_tool_link", "wrist_right_ft_tool_link"),
        "extra_frames": {},
        "sole_size": (0.20, 0.13),  # length (local x), width (local y) in m
    },
    "g1-standing-hands": {
        "robot": "g1",
        "soles": ("peer_l_sole", "peer_r_sole"),
        "hands": ("left_rubber_hand", "right_rubber_hand"),
        "extra_frames": {
            "peer_l_sole": ("left_ankle_roll_link", (0.035, 0.0, -0.035)),
            "peer_r_sole": ("right_ankle_roll_link", (0.035, 0.0, -0.035)),
        },
        "sole_size": (0.17, 0.05),
    },
}
# ``talos-standing-hands`` with three joints' torque limits lowered below the load of standing:
# the bounds (N·m, symmetric) come in the state file's ``torque_limits`` (``wbc bench`` computes
# them from its closed form at the standing configuration).
CASES["talos-torque-bound"] = dict(CASES["talos-standing-hands"], torque_bound=True)

# Shared by both cases (the ``params`` key of the output repeats them).
COMMON: dict[str, Any] = {
    "dt": 1e-3,
    "mu": 0.3,
    "kp_com": 100.0,
    "kp_hands": 100.0,
    "kp_posture": 10.0,
    "weight_com": 1.0,
    "weight_hands": 1.0,
    "weight_posture": 1e-2,
    "torque_cost": 1e-6,  # PlaCo's default 1e-3 made Talos diverge
    "hand_amplitude_m": (0.0, 0.0, 0.03),  # per world axis; the right hand's is negated
    "hand_frequency_hz": 0.5,
    "torque_limits": True,
}

_PACKAGE_RE = re.compile(r"package://([^\"'<>\s]+)")
# A self-closing element, or an opening tag (not ending in "/>") up to its closing tag.
_GEOMETRY_RE = re.compile(
    r"<(visual|collision)\b[^>]*/>|<(visual|collision)\b[^>]*(?<!/)>.*?</\2\s*>", re.S
)


def rewrite_urdf(
    text: str,
    package_dirs: dict[str, str] | None = None,
    strip_geometry: bool = True,
    extra_frames: dict[str, tuple[str, tuple[float, float, float]]] | None = None,
) -> str:
    """Return URDF text that PlaCo can load from a string.

    PlaCo resolves mesh files relative to the URDF, not through ``package://`` URIs, and the
    dynamics need no meshes. So either the ``<visual>``/``<collision>`` elements are removed, or
    each ``package://NAME/rest`` is replaced by an absolute path ``package_dirs[NAME]/rest``.

    Args:
        text: URDF XML text.
        package_dirs: ``{package name: absolute folder}`` for the ``package://`` rewrite. A URI
            whose package is not in it is left as is.
        strip_geometry: Remove visual and collision elements (then no mesh is ever opened).
        extra_frames: ``{new link name: (parent link, (x, y, z) offset)}``: fixed links to add
            (e.g. a sole frame offset from an ankle link), inserted before ``</robot>``.

    Returns:
        The rewritten URDF text.

    Raises:
        ValueError: The text has no ``</robot>`` closing tag while extra frames were asked for, or
            an extra frame's name is already a link.
    """
    if strip_geometry:
        text = _GEOMETRY_RE.sub("", text)
    if package_dirs:

        def _resolve(match: re.Match[str]) -> str:
            name, _, rest = match.group(1).partition("/")
            base = package_dirs.get(name)
            return os.path.join(base, rest) if base is not None else match.group(0)

        text = _PACKAGE_RE.sub(_resolve, text)
    if extra_frames:
        end = text.rfind("</robot>")
        if end < 0:
            raise ValueError("URDF text has no </robot> tag; cannot add frames")
        parts = []
        for name, (parent, xyz) in extra_frames.items():
            if re.search(rf"<link\s+name\s*=\s*[\"']{re.escape(name)}[\"']", text):
                raise ValueError(f"URDF already has a link named {name!r}")
            x, y, z = (float(c) for c in xyz)
            parts.append(
                f'  <link name="{name}"/>\n'
                f'  <joint name="{name}_fixed" type="fixed">\n'
                f'    <parent link="{parent}"/>\n    <child link="{name}"/>\n'
                f'    <origin xyz="{x!r} {y!r} {z!r}" rpy="0 0 0"/>\n  </joint>\n'
            )
        text = text[:end] + "".join(parts) + text[end:]
    return text


def summarize_us(samples_ns: list[int] | np.ndarray) -> dict[str, float]:
    """Median and 99th percentile of durations in nanoseconds, returned in microseconds.

    Args:
        samples_ns: Durations in ns (at least one).

    Returns:
        ``{"median": µs, "p99": µs, "mean": µs, "n": count}``.

    Raises:
        ValueError: No samples.
    """
    a = np.asarray(samples_ns, dtype=float) * 1e-3
    if a.size == 0:
        raise ValueError("no timing samples")
    return {
        "median": float(np.median(a)),
        "p99": float(np.percentile(a, 99)),
        "mean": float(a.mean()),
        "n": int(a.size),
    }


CONTACT_KINDS = ("planar", "points")


def corner_frames(case: dict[str, Any]) -> dict[str, tuple[str, tuple[float, float, float]]]:
    """Four corner frames per sole (``SOLE_c0`` .. ``SOLE_c3``), for ``--contacts points``."""
    length, width = case["sole_size"]
    out = {}
    for sole in case["soles"]:
        for i, (sx, sy) in enumerate(((1, 1), (1, -1), (-1, -1), (-1, 1))):
            out[f"{sole}_c{i}"] = (sole, (0.5 * sx * length, 0.5 * sy * width, 0.0))
    return out


def hand_target(t: float, side: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Offset, velocity and acceleration of a hand target from its start at time ``t``.

    Args:
        t: Time in s.
        side: 0 for the left hand, 1 for the right one (mirror image).

    Returns:
        Three world-axis 3-vectors: position offset (m), velocity (m/s), acceleration (m/s²).
    """
    w = 2.0 * math.pi * COMMON["hand_frequency_hz"]
    amp = np.asarray(COMMON["hand_amplitude_m"], dtype=float)
    if side:
        amp = -amp
    s, c = math.sin(w * t), math.cos(w * t)
    return amp * s, amp * (w * c), amp * (-w * w * s)


class CaseRunner(Protocol):
    """``run(case, ticks, urdf, state, warmup, contacts) -> result dict`` of a peer script."""

    def __call__(
        self, case: str, ticks: int, urdf: str, state: Any, warmup: int, contacts: str
    ) -> dict[str, Any]: ...


def script_main(
    peer: str,
    description: str,
    run: CaseRunner,
    contact_kinds: tuple[str, ...],
    argv: list[str] | None = None,
) -> int:
    """Command line of a peer case script: parse, run, print one JSON line; the exit status.

    Args:
        peer: Peer name, put in the error line.
        description: The script's one-line description.
        run: ``run(case, ticks, urdf, state, warmup, contacts) -> dict``.
        contact_kinds: Accepted ``--contacts`` values; the first is the default.
        argv: Arguments (``sys.argv[1:]`` by default).
    """
    import argparse
    import json

    parser = argparse.ArgumentParser(description=description)
    parser.add_argument("case", choices=sorted(CASES))
    parser.add_argument("ticks", type=int)
    parser.add_argument("--urdf", required=True, help="the robot's example-robot-data URDF")
    parser.add_argument("--state", help="JSON file with the standing configuration")
    parser.add_argument("--warmup", type=int, default=100)
    parser.add_argument("--contacts", choices=contact_kinds, default=contact_kinds[0])
    args = parser.parse_args(argv)
    if args.ticks < 1 or args.warmup < 0:
        parser.error("ticks must be >= 1 and --warmup >= 0")
    state = None
    if args.state:
        with open(args.state, encoding="utf-8") as fh:
            state = json.load(fh)
    try:
        out = run(args.case, args.ticks, args.urdf, state, args.warmup, args.contacts)
    except Exception as exc:  # reported to the parent as JSON, not as a traceback
        error = f"{type(exc).__name__}: {exc}"
        print(json.dumps({"peer": peer, "case": args.case, "error": error}))
        return 1
    print(json.dumps(out))
    return 0
