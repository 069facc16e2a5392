"""Type stub of the compiled closed form (built from src/ by CMake and nanobind)."""

from collections.abc import Sequence
from typing import Literal, overload

import numpy as np
import numpy.typing as npt

#: A certified stage point: (y, z, side int8, (primal, stationarity, dual, complementarity,
#: active rows, face gap), corrections).
_StagePoint = tuple[
    np.ndarray, np.ndarray, np.ndarray, tuple[float, float, float, float, int, float], int
]

DIAGNOSTIC_COLUMNS: tuple[str, ...]
EIGEN_VERSION: str
ISA: str

class StandardRows:
    def __init__(self, nv: int, nq: int) -> None: ...
    @property
    def rows(self) -> int: ...
    @property
    def tasks(self) -> int: ...
    def add_pose(
        self,
        row: int,
        n: int,
        kept: np.ndarray,
        cols: np.ndarray,
        t: np.ndarray,
        R: np.ndarray,
        params: np.ndarray,
    ) -> int: ...
    def add_com(self, row: int, kept: np.ndarray, params: np.ndarray) -> int: ...
    def add_posture(
        self,
        row: int,
        n: int,
        kept: np.ndarray,
        q_offset: int,
        v_offset: int,
        params: np.ndarray,
    ) -> int: ...
    def set_terms(
        self,
        J: np.ndarray,
        dJ: np.ndarray,
        Jcom: np.ndarray,
        com: np.ndarray,
        vcom: np.ndarray,
        acom: np.ndarray,
    ) -> None: ...
    def write_tick(
        self, A: np.ndarray, b: np.ndarray, q: npt.ArrayLike, v: npt.ArrayLike
    ) -> list[int]: ...
    def write(
        self,
        A: np.ndarray,
        b: np.ndarray,
        J: npt.ArrayLike,
        dJ: npt.ArrayLike,
        Jcom: npt.ArrayLike,
        com: npt.ArrayLike,
        vcom: npt.ArrayLike,
        acom: npt.ArrayLike,
        q: npt.ArrayLike,
        v: npt.ArrayLike,
    ) -> list[int]: ...

class GaussKernel:
    def __init__(self) -> None: ...
    @property
    def ticks(self) -> int: ...
    def solve_levels(
        self,
        M: npt.ArrayLike,
        h: npt.ArrayLike,
        As: list[np.ndarray],
        bs: list[np.ndarray],
        sqrt_weights: list[np.ndarray],
        contact_rows: np.ndarray,
        rcond: float,
        damping: float,
        use_svd: bool,
        exact_sigma: bool,
        try_stack: bool,
        n_unactuated: int = 6,
    ) -> tuple[tuple, np.ndarray]: ...
    def solve(
        self,
        M: npt.ArrayLike,
        h: npt.ArrayLike,
        A: npt.ArrayLike,
        b: npt.ArrayLike,
        rows: list[int],
        Jc: npt.ArrayLike,
        rcond: float,
        damping: float,
        use_svd: bool,
        exact_sigma: bool,
        try_stack: bool,
        n_unactuated: int = 6,
    ) -> tuple[
        np.ndarray,
        np.ndarray,
        np.ndarray,
        np.ndarray,
        np.ndarray,
        float,
        float,
        float,
        int,
        bool,
        bool,
        bool,
    ]: ...

def pd_rows(
    A: np.ndarray,
    b: np.ndarray,
    J: npt.ArrayLike,
    drift: npt.ArrayLike,
    velocity: npt.ArrayLike,
    error: npt.ArrayLike,
    kp: npt.ArrayLike,
    kd: npt.ArrayLike,
    v_d: npt.ArrayLike,
    a_d: npt.ArrayLike,
    kept: npt.ArrayLike,
) -> bool: ...
def is_rigid_transform(H: np.ndarray, tol: float) -> bool: ...
def bound_excess(x: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> float: ...
def all_finite(arrays: list[np.ndarray]) -> bool: ...
def state_quaternion_norm(
    q: np.ndarray, v: np.ndarray, max_speed: float, max_coordinate: float
) -> float: ...
def pose_rows(
    A: np.ndarray,
    b: np.ndarray,
    J: npt.ArrayLike,
    drift: npt.ArrayLike,
    velocity: npt.ArrayLike,
    R: npt.ArrayLike,
    p: npt.ArrayLike,
    R_ref: npt.ArrayLike,
    p_ref: npt.ArrayLike,
    kp: npt.ArrayLike,
    kd: npt.ArrayLike,
    v_d: npt.ArrayLike,
    a_d: npt.ArrayLike,
    kept: npt.ArrayLike,
    n: int,
) -> bool: ...
def pose_rows_frame(
    A: np.ndarray,
    b: np.ndarray,
    J: npt.ArrayLike,
    drift: npt.ArrayLike,
    velocity: npt.ArrayLike,
    H: npt.ArrayLike,
    H_ref: npt.ArrayLike,
    kp: npt.ArrayLike,
    kd: npt.ArrayLike,
    v_d: npt.ArrayLike,
    a_d: npt.ArrayLike,
    kept: npt.ArrayLike,
    n: int,
) -> bool: ...
def log3(R: npt.ArrayLike) -> np.ndarray: ...
def ects_rows(
    A: np.ndarray,
    b: np.ndarray,
    J1: npt.ArrayLike,
    v1: npt.ArrayLike,
    d1: npt.ArrayLike,
    H1: npt.ArrayLike,
    J2: npt.ArrayLike,
    v2: npt.ArrayLike,
    d2: npt.ArrayLike,
    H2: npt.ArrayLike,
    H_abs: npt.ArrayLike,
    H_rel: npt.ArrayLike,
    twist_abs: npt.ArrayLike,
    twist_rel: npt.ArrayLike,
    acc_abs: npt.ArrayLike,
    acc_rel: npt.ArrayLike,
    kp: npt.ArrayLike,
    kd: npt.ArrayLike,
    kept: npt.ArrayLike,
    alpha: float,
    beta: float,
    phi_prev: npt.ArrayLike,
    phi: np.ndarray,
) -> int: ...

class EctsRows:
    def __init__(
        self,
        J: np.ndarray,
        dJ: np.ndarray,
        t1: np.ndarray,
        R1: np.ndarray,
        cols1: np.ndarray,
        t2: np.ndarray,
        R2: np.ndarray,
        cols2: np.ndarray,
        params: np.ndarray,
        kept: np.ndarray,
    ) -> None: ...
    @property
    def rows(self) -> int: ...
    def write(
        self,
        A: np.ndarray,
        b: np.ndarray,
        v: npt.ArrayLike,
        alpha: float,
        beta: float,
        phi_prev: npt.ArrayLike,
        phi: np.ndarray,
    ) -> int: ...

class CollisionKernel:
    def __init__(
        self,
        ends: npt.ArrayLike,
        body_joint: list[int],
        pair_a: list[int],
        pair_b: list[int],
        radius_sum: npt.ArrayLike,
        masks: npt.ArrayLike,
        n_joints: int,
    ) -> None: ...
    @property
    def n_pairs(self) -> int: ...
    @property
    def seconds(self) -> tuple[float, float]: ...
    def rows(
        self,
        placements: npt.ArrayLike,
        J: npt.ArrayLike,
        dJ: npt.ArrayLike,
        v: npt.ArrayLike,
        margin: float,
        influence: float,
        kp: float,
        kd: float,
        deceleration: float,
        keep: np.ndarray,
        Jd: np.ndarray,
        values: np.ndarray,
    ) -> int: ...

def qp_kkt_point(
    H: npt.ArrayLike,
    g: npt.ArrayLike,
    C: npt.ArrayLike,
    lo: npt.ArrayLike,
    hi: npt.ArrayLike,
    side: np.ndarray,
    y: npt.ArrayLike,
    rcond: float = ...,
) -> tuple[np.ndarray, np.ndarray]: ...
def qp_certificate(
    H: npt.ArrayLike,
    g: npt.ArrayLike,
    C: npt.ArrayLike,
    lo: npt.ArrayLike,
    hi: npt.ArrayLike,
    y: npt.ArrayLike,
    z: npt.ArrayLike,
) -> tuple[float, float, float, float, int, float]: ...
def held_rows_closed_form(
    M: npt.ArrayLike,
    h: npt.ArrayLike,
    Jc: npt.ArrayLike,
    A: npt.ArrayLike,
    b: npt.ArrayLike,
    rows: Sequence[int],
    C_held: npt.ArrayLike,
    b_held: npt.ArrayLike,
    rcond: float,
    damping: float,
    nu: int,
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64], float]: ...
@overload
def qp_correct_active_set(
    H: npt.ArrayLike,
    g: npt.ArrayLike,
    C: npt.ArrayLike,
    lo: npt.ArrayLike,
    hi: npt.ArrayLike,
    y: npt.ArrayLike,
    z: npt.ArrayLike | None,
    max_corrections: int,
    remaining: float,
    tighten: bool,
    start: npt.ArrayLike | None = None,
    feasible: Literal[False] = False,
) -> _StagePoint | None: ...
@overload
def qp_correct_active_set(
    H: npt.ArrayLike,
    g: npt.ArrayLike,
    C: npt.ArrayLike,
    lo: npt.ArrayLike,
    hi: npt.ArrayLike,
    y: npt.ArrayLike,
    z: npt.ArrayLike | None,
    max_corrections: int,
    remaining: float,
    tighten: bool,
    start: npt.ArrayLike | None,
    feasible: Literal[True],
) -> tuple[_StagePoint | None, npt.NDArray[np.float64] | None]: ...
def qp_certified_optimum(
    H: npt.ArrayLike,
    g: npt.ArrayLike,
    C: npt.ArrayLike,
    lo: npt.ArrayLike,
    hi: npt.ArrayLike,
    y: npt.ArrayLike,
    z: npt.ArrayLike | None,
    max_corrections: int,
    remaining: float,
    start: npt.ArrayLike | None = None,
    fallbacks: bool = True,
) -> (
    tuple[np.ndarray, np.ndarray, np.ndarray, tuple[float, float, float, float, int, float], int]
    | None
): ...
def qp_stage_first(
    H: npt.ArrayLike,
    g: npt.ArrayLike,
    CZ: npt.ArrayLike,
    cx: npt.ArrayLike,
    ln: npt.ArrayLike,
    un: npt.ArrayLike,
    feasible: bool,
    frozen: npt.ArrayLike | None,
    y0: npt.ArrayLike | None,
    free: npt.ArrayLike | None,
    start: npt.ArrayLike | None,
    kkt_first: bool,
    remaining: float,
) -> tuple[
    int,
    np.ndarray,
    np.ndarray,
    np.ndarray,
    np.ndarray | None,
    np.ndarray | None,
    np.ndarray | None,
    np.ndarray | None,
    np.ndarray | None,
    tuple[np.ndarray, np.ndarray, np.ndarray, tuple[float, float, float, float, int, float], int]
    | None,
    np.ndarray | None,
]: ...
def qp_pin_search(
    CZ: npt.ArrayLike,
    cx: npt.ArrayLike,
    ln: npt.ArrayLike,
    un: npt.ArrayLike,
    frozen: npt.ArrayLike | None,
    trial: npt.ArrayLike | None,
) -> tuple[np.ndarray | None, np.ndarray | None]: ...
def qp_base_rows(
    Mb: npt.ArrayLike, Jc: npt.ArrayLike, hb: npt.ArrayLike
) -> tuple[np.ndarray, np.ndarray] | None: ...
def qp_null_space(B: npt.ArrayLike, tol: float) -> tuple[int, np.ndarray, float]: ...
def qp_level_stage(
    B: npt.ArrayLike, e: npt.ArrayLike, tol: float
) -> tuple[int, np.ndarray, np.ndarray | None, np.ndarray | None, np.ndarray | None]: ...
def nnls(A: npt.ArrayLike, b: npt.ArrayLike, maxiter: int) -> np.ndarray | None: ...
def qp_tighten(
    H: npt.ArrayLike,
    g: npt.ArrayLike,
    C: npt.ArrayLike,
    lo: npt.ArrayLike,
    hi: npt.ArrayLike,
    y: npt.ArrayLike,
    z: npt.ArrayLike,
    side: np.ndarray,
    corrections: int,
    remaining: float,
) -> (
    tuple[np.ndarray, np.ndarray, np.ndarray, tuple[float, float, float, float, int, float], int]
    | None
): ...
def qp_resolve_degenerate_vertex(
    H: npt.ArrayLike,
    g: npt.ArrayLike,
    C: npt.ArrayLike,
    lo: npt.ArrayLike,
    hi: npt.ArrayLike,
    y: npt.ArrayLike,
    remaining: float,
) -> (
    tuple[np.ndarray, np.ndarray, np.ndarray, tuple[float, float, float, float, int, float], int]
    | None
): ...
def qp_primal_active_set(
    H: npt.ArrayLike,
    g: npt.ArrayLike,
    C: npt.ArrayLike,
    lo: npt.ArrayLike,
    hi: npt.ArrayLike,
    y: npt.ArrayLike,
    max_steps: int,
    remaining: float,
) -> (
    tuple[np.ndarray, np.ndarray, np.ndarray, tuple[float, float, float, float, int, float], int]
    | None
): ...
