"""Contact rows: the friction pyramid of point contacts and the wrench cone of flat soles.

Contact forces follow the contact rows' own convention: per contact, [force (3); torque (3)] at
the contact frame origin in world axes (force only for a point contact), the rows' A being the
``LOCAL_WORLD_ALIGNED`` frame Jacobian. Friction rows act on the force expressed in the contact
frame (z along the surface normal), ``f_local = Rᵀ f`` with R the frame's rotation.

* Point contact: the Coulomb cone ‖f_t‖ ≤ μ f_n linearized as the N-gon inscribed in the circle
  of radius μ f_n (inner approximation: every admitted force satisfies the true cone). Facet
  normals sit at angles 2πk/N in the contact frame: cos φ_k f_x + sin φ_k f_y ≤ μ cos(π/N) f_n,
  so N = 4 is the square |f_x|, |f_y| ≤ μ f_n/√2.
* Flat (``"6d"``) contact: the contact wrench cone of the rectangular sole (half sizes X along the
  frame's x, Y along y), i.e. exactly the wrenches at the frame origin that four corner forces can
  produce when each stays in the square inner pyramid (μ̃ = μ/√2 per axis, so each corner force
  meets the true cone). In closed form (16 rows on the local wrench (f, τ)): resultant friction
  |f_x|, |f_y| ≤ μ̃ f_z; centre of pressure inside the sole |τ_x| ≤ Y f_z, |τ_y| ≤ X f_z; yaw
  torque −μ̃(X+Y) f_z + |Y f_x − μ̃ τ_x| + |X f_y − μ̃ τ_y| ≤ τ_z ≤ μ̃(X+Y) f_z − |Y f_x + μ̃ τ_x|
  − |X f_y + μ̃ τ_y| (four rows per side). The force variable stays the 6D wrench at the frame
  origin so that the QP's forces compare one to one with the closed form's.
* Normal force: f_min ≤ n·f ≤ f_max per contact (f_max = +∞ except during a contact ramp, see
  :class:`~wbc.solvers.limits.config.ContactForceBounds`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from wbc.errors import InvalidParameterError, StackError, check_gain


@dataclass(frozen=True)
class ContactInfo:
    """What the limits need to know about one contact of the stack.

    Attributes:
        name: Contact task name.
        frame_index: Index of the contact frame.
        kind: ``"6d"`` (wrench) or ``"point"`` (force).
        offset: Index of the contact's first force component in f.
        dim: 6 or 3.
        mu: The contact task's own friction coefficient.
        half_length: Half sole size along the frame's x axis (m).
        half_width: Half sole size along the frame's y axis (m).
    """

    name: str
    frame_index: int
    kind: str
    offset: int
    dim: int
    mu: float
    half_length: float
    half_width: float


def contact_infos(stack, contact_rows) -> list[ContactInfo]:
    """Describe the contacts of a stack, in the order of their rows (the order of f).

    Args:
        stack: The stack the rows come from (its tasks carry ``spec`` and ``frame_index``).
        contact_rows: The contact rows of the tick, in order.

    Raises:
        StackError: A contact task without a contact spec, or with neither 3 nor 6 rows.
    """
    out, k = [], 0
    for r in contact_rows:
        task = stack.task(r.name)
        spec = getattr(task, "spec", None)
        fid = getattr(task, "frame_index", None)
        if spec is None or fid is None:
            raise StackError(
                f"contact task {r.name!r} has no contact spec (spec, frame_index); "
                "use tasks.ContactTask or give the task these attributes"
            )
        if r.dim not in (3, 6):
            raise StackError(
                f"contact task {r.name!r} has {r.dim} rows; a contact has 6 (flat) or 3 (point)"
            )
        out.append(
            ContactInfo(
                name=r.name,
                frame_index=int(fid),
                kind="6d" if r.dim == 6 else "point",
                offset=k,
                dim=r.dim,
                mu=float(spec.mu),
                half_length=float(spec.half_length),
                half_width=float(spec.half_width),
            )
        )
        k += r.dim
    return out


# ---------------------------------------------------------------------- local cone matrices
def friction_pyramid(mu: float, facets: int = 4) -> np.ndarray:
    """Rows G (facets×3) with G f_local ≤ 0: the inscribed N-gon of the Coulomb cone.

    Args:
        mu: Friction coefficient, > 0.
        facets: Number of facets N ≥ 3.

    Returns:
        Row k = [cos φ_k, sin φ_k, −μ cos(π/N)], φ_k = 2πk/N, acting on the force in the contact
        frame (N).

    Raises:
        InvalidParameterError: μ ≤ 0 or N < 3.
    """
    mu = _check_mu(mu)
    if facets < 3:
        raise InvalidParameterError(f"a friction pyramid needs >= 3 facets, got {facets}")
    phi = 2.0 * np.pi * np.arange(facets) / facets
    slope = np.full(facets, -mu * np.cos(np.pi / facets))
    return np.column_stack([np.cos(phi), np.sin(phi), slope])


def contact_wrench_cone(mu: float, half_length: float, half_width: float) -> np.ndarray:
    """Rows W (16×6) with W w_local ≤ 0: the wrench cone of a rectangular sole.

    Args:
        mu: Friction coefficient of the Coulomb cone, > 0; the corner pyramids use μ/√2.
        half_length: Half sole size X along the frame's x axis (m), ≥ 0.
        half_width: Half sole size Y along the frame's y axis (m), ≥ 0.

    Returns:
        Rows on the local wrench (f_x, f_y, f_z, τ_x, τ_y, τ_z) at the frame origin: 4 friction,
        4 centre-of-pressure and 8 yaw-torque rows (module docstring). Their names are
        :data:`WRENCH_CONE_ROWS`.

    Raises:
        InvalidParameterError: μ ≤ 0 or a negative half size.
    """
    m = _check_mu(mu) / np.sqrt(2.0)
    X = check_gain("sole half length", half_length)
    Y = check_gain("sole half width", half_width)
    rows = [
        [1.0, 0.0, -m, 0.0, 0.0, 0.0],
        [-1.0, 0.0, -m, 0.0, 0.0, 0.0],
        [0.0, 1.0, -m, 0.0, 0.0, 0.0],
        [0.0, -1.0, -m, 0.0, 0.0, 0.0],
        [0.0, 0.0, -Y, 1.0, 0.0, 0.0],
        [0.0, 0.0, -Y, -1.0, 0.0, 0.0],
        [0.0, 0.0, -X, 0.0, 1.0, 0.0],
        [0.0, 0.0, -X, 0.0, -1.0, 0.0],
    ]
    for s1, s2 in ((1, 1), (1, -1), (-1, 1), (-1, -1)):
        # τ_z ≥ −m(X+Y) f_z + s1 (Y f_x − m τ_x) + s2 (X f_y − m τ_y)
        rows.append([s1 * Y, s2 * X, -m * (X + Y), -s1 * m, -s2 * m, -1.0])
    for s1, s2 in ((1, 1), (1, -1), (-1, 1), (-1, -1)):
        # τ_z ≤ m(X+Y) f_z − s1 (Y f_x + m τ_x) − s2 (X f_y + m τ_y)
        rows.append([s1 * Y, s2 * X, -m * (X + Y), s1 * m, s2 * m, 1.0])
    return np.array(rows)


#: Row names of :func:`contact_wrench_cone`, in order.
WRENCH_CONE_ROWS: tuple[str, ...] = (
    "friction+x",
    "friction-x",
    "friction+y",
    "friction-y",
    "cop+y",
    "cop-y",
    "cop-x",
    "cop+x",
    "yaw_min++",
    "yaw_min+-",
    "yaw_min-+",
    "yaw_min--",
    "yaw_max++",
    "yaw_max+-",
    "yaw_max-+",
    "yaw_max--",
)
_WRENCH_CONE_UNITS = ("N",) * 4 + ("N·m",) * 12


def _check_mu(mu) -> float:
    mu = check_gain("friction coefficient", mu)
    if mu <= 0.0:
        raise InvalidParameterError(f"friction coefficient must be > 0, got {mu}")
    return mu


def _tag_group(tag: str) -> str:
    if tag.startswith("friction"):
        return "friction"
    if tag.startswith("cop"):
        return "cop"
    return "yaw_torque"
