"""The compiled closed form against the Python reference, and its checked boundary.

Every comparison runs both engines of ``GaussSolver`` on the same rows of the same tick: random
stacks of 1–4 levels on Talos, G1 and Hubo II+ (feasible, infeasible, rank-deficient, point and
missing contacts), contacts removed and added mid-run, and the ECTS mode switches of the scissors
scenario. The inputs of the kernel are fuzzed with hypothesis: every bad one raises a
``wbc.errors`` exception.
"""

from __future__ import annotations

import copy
import os
import zlib
from typing import ClassVar

import numpy as np
import pytest
from fdcheck import random_state
from hypothesis import given, settings
from hypothesis import strategies as st
from stack_cases import random_hand_task

import robots
import wbc
from tasks import CoMTask, ContactTask, ECTSTask, PostureTask
from wbc import _kernel
from wbc.errors import InputError, InvalidParameterError, NonFiniteError, ShapeError
from wbc.solvers.gauss import GaussSolver
from wbc.solvers.kernel import CompiledGauss

_LOADED: dict = {}


def fresh_robot(name: str):
    """A private copy of robot ``name`` (without meshes), loaded once per module."""
    if name not in _LOADED:
        _LOADED[name] = robots.load(name, geometry=False)
    return copy.deepcopy(_LOADED[name])


#: Relative agreement of the two engines (on q̈, u, τ, f and the Gauss cost).
REL_TOL = 1e-10


def _rel(x: np.ndarray, y: np.ndarray) -> float:
    scale = max(float(np.linalg.norm(y)), 1.0)
    return float(np.linalg.norm(np.asarray(x) - np.asarray(y))) / scale


def assert_engines_agree(
    kernel: wbc.GaussResult, ref: wbc.GaussResult, exact_sigma: bool = False
) -> None:
    """The kernel's result equals the Python reference's to :data:`REL_TOL`.

    Singular values are compared to 1e-8 when both are exact (``exact_sigma`` or the SVD
    kernel); pivoted-QR estimates |R_rr| depend on the pivot order, where near-equal column
    norms may be taken in another order, so they are only required to agree within a factor 2.
    """
    for what in ("qdd", "u", "tau", "f"):
        assert _rel(getattr(kernel, what), getattr(ref, what)) <= REL_TOL, what
    assert abs(kernel.gauss_cost - ref.gauss_cost) <= REL_TOL * max(1.0, ref.gauss_cost)
    assert abs(kernel.split_residual - ref.split_residual) <= 1e-8 * max(1.0, np.abs(ref.u).max())
    assert kernel.info == ref.info
    assert kernel.forces.keys() == ref.forces.keys()
    assert kernel.residuals.keys() == ref.residuals.keys()
    assert len(kernel.levels) == len(ref.levels)
    for dk, dr in zip(kernel.levels, ref.levels, strict=True):
        assert (dk.index, dk.rows, dk.rank, dk.truncated, dk.null_space_dim) == (
            dr.index,
            dr.rows,
            dr.rank,
            dr.truncated,
            dr.null_space_dim,
        )
        assert abs(dk.residual_norm - dr.residual_norm) <= 1e-8 * max(1.0, dr.residual_norm)
        if exact_sigma:
            assert dk.sigma_min == pytest.approx(dr.sigma_min, rel=1e-8, abs=1e-12)
        else:
            assert 0.5 * dr.sigma_min - 1e-12 <= dk.sigma_min <= 2.0 * dr.sigma_min + 1e-12


def random_stack(robot, rng, n_levels: int, kind: str) -> wbc.Stack:
    """A random stack of ``n_levels`` levels.

    ``kind``: ``feasible`` (two flat feet, CoM, hands), ``infeasible`` (a posture task in a
    level with the others: more rows than joints), ``deficient`` (a hand task twice with other
    references), ``point`` (point-contact feet: under-actuated), ``airborne`` (no contact).
    """
    if kind == "point":
        contacts = [ContactTask(robot, "l_sole", kind="point")]
        if rng.random() < 0.5:
            contacts.append(ContactTask(robot, "r_sole", kind="point"))
    elif kind == "airborne":
        contacts = []
    else:
        contacts = [ContactTask(robot, "l_sole"), ContactTask(robot, "r_sole")]
    com = CoMTask(robot, weight=rng.uniform(0.5, 5))
    com.set_reference(robot.com + rng.normal(0, 0.02, 3))
    others: list = [
        com,
        random_hand_task(robot, rng, "l_hand"),
        random_hand_task(robot, rng, "r_hand"),
    ]
    if kind == "deficient":
        others.append(random_hand_task(robot, rng, "l_hand", name="l_hand_again"))
    if kind == "infeasible" or rng.random() < 0.5:
        others.append(PostureTask(robot, weight=rng.uniform(0.01, 1.0)))
    if n_levels == 1:
        return wbc.Stack([contacts + others] if contacts else [others])
    levels: list[list] = [list(contacts)] if contacts else []
    if kind == "infeasible":
        # a first level with more rows than joints (the tall path or its fallback)
        levels = [contacts + others]
        others = [random_hand_task(robot, rng, "l_hand", name="l_hand_low")]
    while len(levels) < n_levels and others:
        levels.append([others.pop(0)])
    if others:
        levels[-1].extend(others)
    while len(levels) < n_levels:
        levels.append([random_hand_task(robot, rng, "r_hand", name=f"r_hand_{len(levels)}")])
    return wbc.Stack(levels)


def _both(robot, stack, **options) -> tuple[wbc.GaussResult, wbc.GaussResult]:
    rows = stack.rows()
    kernel = GaussSolver(engine="kernel", **options).solve(robot, stack, rows)
    assert kernel.info is not None
    ref = GaussSolver(engine="python", **options).solve(robot, stack, rows)
    return kernel, ref


KINDS = ("feasible", "infeasible", "deficient", "point", "airborne")


@pytest.mark.parametrize("name", ["talos", "g1", "hubo2plus"])
@pytest.mark.parametrize("n_levels", [1, 2, 3, 4])
@pytest.mark.parametrize("kind", KINDS)
def test_kernel_equals_python_on_random_stacks(name, n_levels, kind):
    robot = fresh_robot(name)
    rng = np.random.default_rng(zlib.crc32(f"{name}-{n_levels}-{kind}".encode()))
    for _ in range(3):
        q, v, _ = random_state(robot, rng)
        robot.update(q, v)
        stack = random_stack(robot, rng, n_levels, kind)
        kernel, ref = _both(robot, stack)
        assert_engines_agree(kernel, ref)


@pytest.mark.slow
@pytest.mark.parametrize("name", ["talos", "g1", "hubo2plus"])
def test_kernel_equals_python_sweep(name):
    """Twenty states for every kind and depth of stack."""
    robot = fresh_robot(name)
    rng = np.random.default_rng(zlib.crc32(f"sweep-{name}".encode()))
    for kind in KINDS:
        for n_levels in (1, 2, 3, 4):
            for _ in range(20):
                q, v, _ = random_state(robot, rng)
                robot.update(q, v)
                assert_engines_agree(*_both(robot, random_stack(robot, rng, n_levels, kind)))


@pytest.mark.parametrize("name", ["talos", "hubo2plus"])
@pytest.mark.parametrize(
    "options",
    [
        {"prioritized": False},
        {"method": "svd"},
        {"damping": 1e-3},
        {"exact_sigma": True},
        {"rcond": 1e-4},
    ],
    ids=["weighted", "svd", "damped", "exact-sigma", "coarse-rcond"],
)
@pytest.mark.parametrize("kind", KINDS)
def test_kernel_equals_python_for_every_option(name, options, kind):
    robot = fresh_robot(name)
    rng = np.random.default_rng(7)
    q, v, _ = random_state(robot, rng)
    robot.update(q, v)
    kernel, ref = _both(robot, random_stack(robot, rng, 3, kind), **options)
    exact = bool(options.get("exact_sigma")) or "damping" in options or "method" in options
    assert_engines_agree(kernel, ref, exact_sigma=exact)


def test_each_path_of_the_closed_form_is_exercised_and_agrees(talos):
    """The tall first level, the stacked leading levels and the base-rows start all occur."""
    rng = np.random.default_rng(3)
    q, v, _ = random_state(talos, rng)
    talos.update(q, v)
    compiled = CompiledGauss()
    seen = set()
    for kind, n_levels in (("infeasible", 2), ("feasible", 3), ("point", 2)):
        stack = random_stack(talos, rng, n_levels, kind)
        rows = stack.rows()
        blocks = [lv.weighted() for lv in rows]
        contact = [r for lv in rows for r in lv if r.is_contact]
        Jc = np.concatenate([r.A for r in contact]) if contact else np.zeros((0, talos.nv))
        out = compiled.solve(
            talos.data.M,
            talos.h,
            np.concatenate([blk[0] for blk in blocks]),
            np.concatenate([blk[1] for blk in blocks]),
            [blk[0].shape[0] for blk in blocks],
            Jc,
            rcond=1e-9,
        )
        if out.tall_path:
            seen.add("tall")
        if out.base_constraint_rows:
            seen.add("base rows")
        if out.stack_considered and not out.stack_deficient:
            seen.add("stacked")
        kernel, ref = _both(talos, stack)
        assert_engines_agree(kernel, ref)
    assert seen == {"tall", "stacked", "base rows"}
    assert compiled.ticks == 3


def test_stack_retry_counter_is_kept_as_in_python(talos):
    """After row-rank deficient leading levels both engines skip stacking for as many ticks."""
    rng = np.random.default_rng(11)
    q, v, _ = random_state(talos, rng)
    talos.update(q, v)
    again = ContactTask(talos, "l_sole", name="l_sole_again")
    stack = wbc.Stack(
        [
            [ContactTask(talos, "l_sole"), ContactTask(talos, "r_sole")],
            [again],
            [PostureTask(talos)],
        ]
    )
    kernel, ref = GaussSolver(engine="kernel"), GaussSolver(engine="python")
    for _ in range(3):
        rows = stack.rows()
        assert_engines_agree(kernel.solve(talos, stack, rows), ref.solve(talos, stack, rows))
        assert kernel._stack_skip == ref._stack_skip > 0


@pytest.mark.parametrize("name", ["talos", "g1", "hubo2plus"])
def test_contacts_changing_mid_run(name):
    """A foot lifted and put back, then both lost and regained: equal on every tick."""
    robot = fresh_robot(name)
    rng = np.random.default_rng(5)
    q, v, _ = random_state(robot, rng, spread=0.2)
    robot.update(q, v)
    stack = random_stack(robot, rng, 3, "feasible")
    kernel, ref = GaussSolver(engine="kernel"), GaussSolver(engine="python")
    removed: list = []
    for tick in range(40):
        if tick in (10, 25):
            removed.append(stack.remove("l_sole"))
        if tick == 26:
            removed.append(stack.remove("r_sole"))
        if tick in (18, 32, 34) and removed:
            stack.add(removed.pop(0), 0)
        rows = stack.rows()
        res_k, res_p = kernel.solve(robot, stack, rows), ref.solve(robot, stack, rows)
        assert_engines_agree(res_k, res_p)
        v = v + 1e-3 * res_p.qdd
        q = robot.integrate(q, v, 1e-3)
        robot.update(q, v)
    assert not removed


class _Shadowed(GaussSolver):
    """The kernel engine, checked on every solve against the Python engine on the same rows."""

    compared = 0
    modes: ClassVar[set[str]] = set()

    def __init__(self, *args, **kwargs):
        kwargs.pop("engine", None)
        super().__init__(*args, engine="kernel", **kwargs)
        self._reference = GaussSolver(*args, engine="python", **kwargs)

    def solve(self, robot, stack, rows=None):
        rows = stack.rows() if rows is None else rows
        ref = self._reference.solve(robot, stack, rows)
        out = super().solve(robot, stack, rows)
        assert_engines_agree(out, ref)
        type(self).compared += 1
        type(self).modes.update(repr(t.mode) for t in stack if isinstance(t, ECTSTask))
        return out


def test_ects_mode_switches_of_the_scissors_scenario(monkeypatch):
    """Hubo II+ through the serial scissors (one-hand, then cooperative modes, ramped)."""
    import wbc.scheduler.dispatch as dispatch
    from scenarios.scissors import build
    from wbc.app.runner import run_setup

    monkeypatch.setattr(dispatch, "GaussSolver", _Shadowed)
    _Shadowed.compared, _Shadowed.modes = 0, set()
    setup = build("hubo2plus", "serial:left", robot=fresh_robot("hubo2plus"))
    result = run_setup(setup, solver="gauss", sim="kinematic")
    assert _Shadowed.compared >= result.summary["ticks"] == 2000
    assert len(_Shadowed.modes) >= 2  # the switch from the orthogonal to the serial mode


# ----------------------------------------------------------------------------- the boundary
NV = 8


def _good() -> dict:
    rng = np.random.default_rng(0)
    X = rng.normal(size=(NV, NV))
    return {
        "M": X @ X.T + NV * np.eye(NV),
        "h": rng.normal(size=NV),
        "A": rng.normal(size=(5, NV)),
        "b": rng.normal(size=5),
        "rows": [2, 3],
        "Jc": rng.normal(size=(3, NV)),
    }


def test_good_small_problem_meets_its_levels():
    args = _good()
    out = CompiledGauss().solve(**args, rcond=1e-9)
    np.testing.assert_allclose(args["A"] @ out.qdd, args["b"], atol=1e-9)
    assert out.diagnostics.shape == (2, 7)


@pytest.mark.parametrize(
    ("key", "value", "match"),
    [
        ("M", np.eye(NV + 1), r"h has shape \(8,\), expected \(9,\)"),
        ("M", np.eye(6), "M has shape"),
        ("M", np.zeros((NV, NV + 1)), "M has shape"),
        ("h", np.zeros(NV - 1), "h has shape"),
        ("h", np.zeros((NV, 1)), "h has shape"),
        ("A", np.zeros((5, NV - 1)), "A has shape"),
        ("A", np.zeros(5), "A has shape"),
        ("b", np.zeros(4), "b has shape"),
        ("Jc", np.zeros((3, NV + 2)), "Jc has shape"),
        ("rows", [2, 2], "A has shape"),
    ],
)
def test_wrong_shapes_raise_shape_error(key, value, match):
    args = _good() | {key: value}
    with pytest.raises(ShapeError, match=match):
        CompiledGauss().solve(**args, rcond=1e-9)


@pytest.mark.parametrize(
    ("options", "match"),
    [
        ({"rcond": -1.0}, "rcond"),
        ({"rcond": 1.0}, "rcond"),
        ({"rcond": float("nan")}, "rcond"),
        ({"rcond": 1e-9, "damping": -1.0}, "damping"),
        ({"rcond": 1e-9, "damping": float("inf")}, "damping"),
    ],
)
def test_parameters_out_of_range_raise(options, match):
    with pytest.raises(InvalidParameterError, match=match):
        CompiledGauss().solve(**_good(), **options)


def test_bad_level_sizes_and_non_numbers_raise():
    with pytest.raises(InvalidParameterError, match="level rows must be >= 0"):
        CompiledGauss().solve(**(_good() | {"rows": [-1, 6]}), rcond=1e-9)
    with pytest.raises(InvalidParameterError, match="level rows must be integers"):
        CompiledGauss().solve(**(_good() | {"rows": [2.5, 2.5]}), rcond=1e-9)
    with pytest.raises(InvalidParameterError, match="h must be an array of real numbers"):
        CompiledGauss().solve(**(_good() | {"h": ["x"] * NV}), rcond=1e-9)


def test_not_positive_definite_mass_matrix_raises():
    with pytest.raises(FloatingPointError, match="not positive definite"):
        CompiledGauss().solve(**(_good() | {"M": -np.eye(NV)}), rcond=1e-9)


def test_engine_is_checked():
    with pytest.raises(InvalidParameterError, match="engine must be one of"):
        GaussSolver(engine="fortran")
    assert GaussSolver().engine == "kernel"


def test_zero_size_levels_and_no_contacts_are_solved():
    """Empty levels (every task of a level left out) and no contact at all are valid input."""
    args = _good() | {
        "A": np.zeros((0, NV)),
        "b": np.zeros(0),
        "rows": [0, 0],
        "Jc": np.zeros((0, NV)),
    }
    out = CompiledGauss().solve(**args, rcond=1e-9)
    assert out.diagnostics[:, 0].tolist() == [0.0, 0.0]
    assert out.base_constraint_rows == 6
    np.testing.assert_allclose(out.u[:6], 0.0, atol=1e-12)  # free fall: nothing on the base
    assert np.isfinite(out.qdd).all()


_ARRAY_KEYS = ("M", "h", "A", "b", "Jc")


@settings(derandomize=True, deadline=None)
@given(
    key=st.sampled_from(_ARRAY_KEYS),
    index=st.integers(0, 10_000),
    value=st.sampled_from([np.nan, np.inf, -np.inf]),
)
def test_fuzz_non_finite_entries_raise_non_finite_error(key, index, value):
    args = _good()
    arr = np.array(args[key], dtype=float)
    flat = arr.reshape(-1)
    k = index % flat.size
    if key == "M":  # only the upper triangle is read: put it there
        i, j = divmod(k, NV)
        k = min(i, j) * NV + max(i, j)
    flat[k] = value
    args[key] = arr
    with pytest.raises(NonFiniteError, match=f"{key} is not finite"):
        CompiledGauss().solve(**args, rcond=1e-9)


def test_only_the_upper_triangle_of_m_is_checked():
    """The kernel reads M's upper triangle only: a NaN below the diagonal changes nothing."""
    args = _good()
    clean = CompiledGauss().solve(**args, rcond=1e-9)
    M = args["M"].copy()
    M[np.tril_indices(NV, -1)] = np.nan
    out = CompiledGauss().solve(**dict(args, M=M), rcond=1e-9)
    np.testing.assert_array_equal(out.qdd, clean.qdd)


def test_finite_entries_whose_sum_overflows_are_accepted():
    """Finiteness is decided per entry: entries near the largest float pass even though their
    sum overflows (the kernel's first test is the sum)."""
    args = _good()
    huge = np.finfo(float).max / 2
    args["Jc"] = np.full_like(args["Jc"], huge)
    with np.errstate(over="ignore"):
        assert not np.isfinite(args["Jc"].sum())
    try:
        CompiledGauss().solve(**args, rcond=1e-9)
    except NonFiniteError as exc:  # pragma: no cover - the failure this test guards against
        pytest.fail(f"finite entries refused: {exc}")
    except FloatingPointError:
        pass  # what the arithmetic makes of them is not this test's concern


_dims = st.integers(0, 12)


@settings(derandomize=True, deadline=None)
@given(
    nv=st.integers(0, 12),
    m_rows=st.lists(st.integers(0, 6), min_size=0, max_size=4),
    m=_dims,
    nh=_dims,
    nb=_dims,
    nc=_dims,
    cols=st.tuples(_dims, _dims),
    rcond=st.sampled_from([1e-9, 0.0, -1.0, 2.0, np.nan]),
    damping=st.sampled_from([0.0, 1e-3, -1.0, np.inf]),
    use_svd=st.booleans(),
    exact_sigma=st.booleans(),
)
def test_fuzz_shapes_never_crash(
    nv, m_rows, m, nh, nb, nc, cols, rcond, damping, use_svd, exact_sigma
):
    """Any combination of sizes: a result with finite entries, or a wbc.errors exception."""
    rng = np.random.default_rng(nv * 1000 + m)
    X = rng.normal(size=(nv, nv))
    args = {
        "M": X @ X.T + (nv + 1) * np.eye(nv),
        "h": rng.normal(size=nh),
        "A": rng.normal(size=(m, cols[0])),
        "b": rng.normal(size=nb),
        "rows": m_rows,
        "Jc": rng.normal(size=(nc, cols[1])),
    }
    try:
        out = CompiledGauss().solve(
            **args, rcond=rcond, damping=damping, use_svd=use_svd, exact_sigma=exact_sigma
        )
    except InputError:
        return
    assert np.isfinite(out.qdd).all() and np.isfinite(out.tau).all() and np.isfinite(out.f).all()
    assert out.qdd.shape == (nv,) and out.tau.shape == (nv - 6,)


@settings(derandomize=True, deadline=None)
@given(
    shape=st.sampled_from([(), (0,), (3,), (3, 3), (0, 0), (2, 2, 2)]),
    which=st.integers(0, 5),
)
def test_fuzz_raw_module_entry_rejects_bad_arrays(shape, which):
    """The extension itself (without the Python wrapper) raises, never crashes: a wbc.errors
    exception for a bad shape, TypeError for an argument nanobind cannot read as an array."""
    good = _good()
    args = [good["M"], good["h"], good["A"], good["b"], good["rows"], good["Jc"]]
    args[which] = np.zeros(shape) if which != 4 else list(np.zeros(shape).ravel().astype(int))
    if which == 4 and sum(args[4]) == 5:
        return
    with pytest.raises((InputError, TypeError)):
        _kernel.GaussKernel().solve(*args, 1e-9, 0.0, False, False, True)


@pytest.mark.skipif(not os.path.isdir("/proc/self/task"), reason="needs Linux /proc")
def test_kernel_spawns_no_threads(talos):
    """The process has as many OS threads after a hundred kernel solves as before."""
    rng = np.random.default_rng(2)
    q, v, _ = random_state(talos, rng)
    talos.update(q, v)
    stack = random_stack(talos, rng, 3, "feasible")
    solver = GaussSolver(engine="kernel")
    solver.solve(talos, stack)
    before = len(os.listdir("/proc/self/task"))
    for _ in range(100):
        solver.solve(talos, stack)
    assert solver._compiled is not None and solver._compiled.ticks == 101
    assert len(os.listdir("/proc/self/task")) == before


def test_solver_with_the_kernel_pickles_and_copies(talos):
    import pickle

    rng = np.random.default_rng(4)
    q, v, _ = random_state(talos, rng)
    talos.update(q, v)
    stack = random_stack(talos, rng, 2, "feasible")
    solver = GaussSolver(engine="kernel", rcond=1e-8)
    expected = solver.solve(talos, stack)
    for other in (pickle.loads(pickle.dumps(solver)), copy.deepcopy(solver)):
        assert other.engine == "kernel" and other.rcond == 1e-8
        assert other._compiled is not None and other._compiled is not solver._compiled
        np.testing.assert_array_equal(other.solve(talos, stack).qdd, expected.qdd)


def test_results_of_a_tick_are_kept_by_the_next(talos):
    # The kernel hands its buffers over to NumPy: a later solve never writes into them.
    robot = talos
    stack = random_stack(robot, np.random.default_rng(5), 2, "feasible")
    solver = GaussSolver(engine="kernel")
    q, v, _ = random_state(robot, np.random.default_rng(6))
    robot.update(q, v)
    first = solver.solve(robot, stack)
    kept = {k: getattr(first, k).copy() for k in ("qdd", "u", "tau", "f")}
    residuals = {k: r.copy() for k, r in first.residuals.items()}
    q2, v2, _ = random_state(robot, np.random.default_rng(7))
    robot.update(q2, v2)
    second = solver.solve(robot, stack)
    for k, x in kept.items():
        np.testing.assert_array_equal(getattr(first, k), x)
        assert not np.shares_memory(getattr(second, k), x)
    for k, r in residuals.items():
        np.testing.assert_array_equal(first.residuals[k], r)
