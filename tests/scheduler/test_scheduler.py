"""The Scheduler: commands, agreement report and verdicts, strict mode, contact ramps, timings."""

from __future__ import annotations

import dataclasses

import numpy as np
import pinocchio as pin
import pytest

from tasks import CoMTask, ContactTask, FrameTask, PostureTask
from wbc import GaussSolver, HQPSolver, LimitConfig, QPSolver, Scheduler, Stack
from wbc.errors import DisagreementError, InvalidParameterError, UnknownNameError

DT = 2e-3


def gentle_stack(robot, com_offset=(0.0, 0.01, -0.01)):
    """Both soles, a small CoM move and a posture: no limit is reached."""
    robot.update(robot.q_standing, np.zeros(robot.nv))
    com = CoMTask(robot, kp=30)
    com.set_reference(robot.com + np.asarray(com_offset))
    return Stack(
        [[ContactTask(robot, "l_sole"), ContactTask(robot, "r_sole")], [com], [PostureTask(robot)]]
    )


def run(sched, robot, q, v, t, duration, record=None):
    """Integrate the command's q̈ (trapezoidal on q) for ``duration`` seconds."""
    cmd = None
    for _ in range(round(duration / DT)):
        cmd = sched.step(q, v, t)
        if record is not None:
            record.append(cmd)
        v_new = v + cmd.qdd * DT
        q = pin.integrate(robot.model, q, 0.5 * (v + v_new) * DT)
        v = v_new
        t += DT
    return q, v, t, cmd


# ---------------------------------------------------------------------- the command
def test_step_returns_a_full_command(talos):
    stack = gentle_stack(talos)
    sched = Scheduler(talos, stack, solvers=("gauss", "hqp"), torque_limits=True, friction=True)
    cmd = sched.step(talos.q_standing, np.zeros(talos.nv), 0.0)
    assert cmd.source == "hqp"
    assert set(cmd.results) == {"gauss", "hqp"}
    assert np.array_equal(cmd.tau, cmd.results["hqp"].tau)
    assert np.all(np.isfinite(cmd.tau)) and cmd.tau.shape == (talos.na,)
    assert set(cmd.forces) == {"l_sole", "r_sole"}
    assert {"update", "rows", "gauss", "hqp", "agreement", "total"} <= set(cmd.timings)
    assert cmd.timings["total"] >= cmd.timings["hqp"] > 0.0
    a = cmd.agreement
    assert a.verdict == "agree" and not a.reasons and not a.any_active
    assert a.qdd_rel <= 1e-6 and a.tau_abs <= 1e-6
    assert sched.gauss.prioritized and isinstance(sched.qp, HQPSolver)
    assert "agree" in str(a)


@pytest.mark.parametrize("arm_bound", [None, 1.0])
def test_the_agreement_record_has_every_field_and_is_frozen(talos, arm_bound):
    """The record ``assess`` builds (without the dataclass's ``__init__``) is the dataclass's own:
    each field set once, no other attribute, equal to the one built field by field, frozen."""
    from wbc.scheduler.agreement import Agreement

    lo0, hi0 = talos.tau_min.copy(), talos.tau_max.copy()
    try:
        if arm_bound is not None:  # a torque row active: the exact comparison runs
            talos.set_joint_torque_limit("arm_left_4_joint", -arm_bound, arm_bound)
        sched = Scheduler(talos, gentle_stack(talos), solvers=("gauss", "hqp"))
        a = sched.step(talos.q_standing, np.zeros(talos.nv), 0.0).agreement
    finally:
        talos.set_torque_limits(lo0, hi0)
    assert list(vars(a)) == [f.name for f in dataclasses.fields(Agreement)]
    assert (arm_bound is not None) == a.any_active
    again = Agreement(**vars(a))
    assert repr(again) == repr(a) and type(again) is type(a)
    with pytest.raises(dataclasses.FrozenInstanceError):
        a.verdict = "agree"  # type: ignore[misc]


def test_closed_loop_agreement_and_timings(talos):
    """1 s at 500 Hz, closed form and weighted QP with torque limits and friction: they agree on
    every tick (≤ 1e-6 relative q̈); the timings per stage are reported."""
    stack = gentle_stack(talos)
    sched = Scheduler(talos, stack, solvers=("gauss", "qp"), torque_limits=True, friction=0.6)
    assert not sched.gauss.prioritized
    cmds = []
    run(sched, talos, talos.q_standing.copy(), np.zeros(talos.nv), 0.0, 1.0, cmds)
    rels = [c.agreement.qdd_rel for c in cmds]
    assert max(rels) <= 1e-6
    assert {c.agreement.verdict for c in cmds} == {"agree"}
    for c in cmds[::50]:  # the skipped limit check of the closed form says what the full one says
        g, q = c.results["gauss"], c.results["qp"]
        xg = np.concatenate([g.qdd, g.f])
        assert c.agreement.gauss_violations == q.inequalities.violations(xg, sched.qp.active_tol)
    med = {k: float(np.median([c.timings[k] for c in cmds])) for k in cmds[0].timings}
    assert all(v > 0.0 for v in med.values())
    assert med["total"] < 0.05  # generous: a shared machine; the report quotes the medians
    print(
        "\nmedian timings (µs):",
        {k: round(v * 1e6) for k, v in med.items()},
        "max rel q̈ diff:",
        f"{max(rels):.1e}",
    )


@pytest.mark.parametrize("chain", ["arm", "leg"])
def test_tight_torque_bound_is_reported(talos, chain):
    """A bound at half the closed form's torque: the command respects it and the report names
    the joint as active and as violated by the closed form. On an arm joint the QP has to change
    q̈ ("explained"); on a leg joint it redistributes the contact forces and q̈ stays the closed
    form's ("agree", with the joint still named in the reasons)."""
    stack = gentle_stack(talos)
    q, v = talos.q_standing, np.zeros(talos.nv)
    talos.update(q, v)
    g = GaussSolver().solve(talos, stack)
    pick = np.array([j.startswith(chain) for j in talos.joint_names])
    k = int(np.argmax(np.abs(g.tau) * pick))
    joint = talos.joint_names[k]
    lo0, hi0 = talos.tau_min.copy(), talos.tau_max.copy()
    try:
        bound = 0.5 * abs(g.tau[k])
        talos.set_joint_torque_limit(joint, -bound, bound)
        sched = Scheduler(talos, stack, solvers=("gauss", "hqp"), strict=True)
        cmd = sched.step(q, v, 0.0)
    finally:
        talos.set_torque_limits(lo0, hi0)
    a = cmd.agreement
    assert abs(cmd.tau[k]) <= bound + 1e-6
    assert abs(cmd.results["gauss"].tau[k]) > bound + 1.0
    assert a.verdict == ("explained" if chain == "arm" else "agree")
    assert (a.qdd_rel > 1e-6) == (chain == "arm")
    assert f"torque[{joint}]" in a.active_names()
    assert f"torque[{joint}]" in [s.name for s in a.gauss_violations]
    assert any(joint in r for r in a.reasons)
    margin = next(s for s in a.active if s.name == f"torque[{joint}]")
    assert abs(margin.margin) <= 1e-6 and margin.unit == "N·m"


class _Sabotaged(HQPSolver):
    """An HQP whose q̈ is off by 0.1 with nothing active: a disagreement by construction."""

    def solve(self, *args, **kwargs):
        res = super().solve(*args, **kwargs)
        return dataclasses.replace(res, qdd=res.qdd + 0.1)


def test_strict_raises_on_unexplained_disagreement(talos):
    stack = gentle_stack(talos)
    q, v = talos.q_standing, np.zeros(talos.nv)
    lax = Scheduler(talos, stack, solvers=("gauss", _Sabotaged(LimitConfig(torque=False))))
    cmd = lax.step(q, v, 0.0)
    assert cmd.agreement.verdict == "disagree" and cmd.agreement.qdd_rel > 1e-3
    strict = Scheduler(
        talos, stack, solvers=("gauss", _Sabotaged(LimitConfig(torque=False))), strict=True
    )
    with pytest.raises(DisagreementError, match="disagree"):
        strict.step(q, v, 0.0)


def test_no_contact_both_solvers_keep_the_base_rows(talos):
    """Without contacts both solvers put the base rows of the dynamics above the tasks: the
    closed form's base force is zero (nothing left to split) and the two agree (strict does not
    raise)."""
    talos.update(talos.q_standing, np.zeros(talos.nv))
    stack = Stack([[CoMTask(talos)], [PostureTask(talos)]])
    sched = Scheduler(talos, stack, solvers=("gauss", "hqp"), strict=True)
    cmd = sched.step(talos.q_standing, np.zeros(talos.nv), 0.0)
    assert cmd.agreement.verdict == "agree", str(cmd.agreement)
    assert cmd.agreement.qdd_rel <= 1e-10
    assert cmd.results["gauss"].split_residual <= 1e-9
    assert not any("not splittable" in r for r in cmd.agreement.reasons)


def test_fallback_command_is_finite_and_flagged(talos):
    """Truly infeasible limits: the command still carries finite torques, flagged fallback."""
    stack = gentle_stack(talos)
    q = talos.q_standing.copy()
    q[7:] = talos.model.upperPositionLimit[7:]
    v = np.zeros(talos.nv)
    v[6:] = talos.model.velocityLimit[6:]
    lo0, hi0 = talos.tau_min.copy(), talos.tau_max.copy()
    try:
        talos.set_torque_limits(-np.ones(talos.na), np.ones(talos.na))
        sched = Scheduler(talos, stack, solvers=("gauss", "hqp"), joint_limits=True, strict=True)
        cmd = sched.step(q, v, 0.0)
    finally:
        talos.set_torque_limits(lo0, hi0)
    assert np.all(np.isfinite(cmd.tau)) and cmd.source == "hqp"
    assert cmd.agreement.verdict == "fallback" and cmd.agreement.qp_fallback
    assert any("relaxed" in r for r in cmd.agreement.reasons)


# ---------------------------------------------------------------------- solver choices
def test_solver_choices(talos):
    stack = gentle_stack(talos)
    q, v = talos.q_standing, np.zeros(talos.nv)
    only = Scheduler(talos, stack, solvers=("gauss",))
    cmd = only.step(q, v, 0.0)
    assert cmd.source == "gauss" and cmd.agreement is None and only.gauss.prioritized
    cmd = Scheduler(talos, stack, solvers="qp").step(q, v, 0.0)
    assert cmd.source == "qp" and cmd.agreement is None
    custom = QPSolver(LimitConfig(torque=False), solver="daqp")
    s = Scheduler(talos, stack, solvers=(GaussSolver(prioritized=False), custom))
    assert s.qp is custom
    assert s.step(q, v, 0.0).agreement.verdict == "agree"


@pytest.mark.parametrize("solvers", [(), ("foo",), ("qp", "hqp"), ("gauss", "gauss"), ("gauss", 3)])
def test_bad_solver_lists(talos, solvers):
    with pytest.raises(InvalidParameterError, match="solver"):
        Scheduler(talos, gentle_stack(talos), solvers=solvers)


#: What the error message of each bad limit setting names.
_LIMIT_MESSAGE = {
    "friction": "friction",
    "facets": "facets",
    "f_min": "f_min|normal force",
    "backend": "nope",
    "tol": "tolerance",
}


@pytest.mark.parametrize(
    "kwargs",
    [{"friction": -0.5}, {"facets": 2}, {"f_min": -1.0}, {"backend": "nope"}, {"tol": -1.0}],
)
def test_bad_limit_settings(talos, kwargs):
    key = next(iter(kwargs))
    with pytest.raises(InvalidParameterError, match=_LIMIT_MESSAGE[key]):
        Scheduler(talos, gentle_stack(talos), solvers=("gauss", "hqp"), **kwargs)


# ---------------------------------------------------------------------- contacts that come and go
def _stand_on_right(talos, solvers=("gauss", "hqp")):
    """Both soles down, CoM moved over the right sole and settled for 1.5 s."""
    talos.update(talos.q_standing, np.zeros(talos.nv))
    com = CoMTask(talos, kp=30)
    stack = Stack(
        [[ContactTask(talos, "l_sole"), ContactTask(talos, "r_sole")], [com], [PostureTask(talos)]]
    )
    sched = Scheduler(talos, stack, solvers=solvers, torque_limits=True, friction=True)
    rf = talos.frame_placement("r_sole").translation
    com.set_reference(np.array([rf[0], 0.9 * rf[1], talos.com[2]]))
    q, v, t, cmd = run(sched, talos, talos.q_standing.copy(), np.zeros(talos.nv), 0.0, 1.5)
    return sched, stack, q, v, t, cmd


def _normal(talos, stack_or_frame, f):
    R = talos.frame_placement(stack_or_frame).rotation
    return float(R[:, 2] @ f[:3])


@pytest.mark.parametrize("solvers", [("gauss", "hqp"), ("gauss",)])
def test_remove_contact_with_ramp_has_no_torque_step(talos, solvers):
    """Removing the left sole over 0.2 s: its normal force follows the ramp down to 0, the task
    is swapped for the hold task once it carries nothing, and no tick changes any torque by more
    than 3 N·m (an abrupt removal jumps by tens of N·m)."""
    sched, stack, q, v, t, cmd = _stand_on_right(talos, solvers)
    f0 = _normal(talos, "l_sole", cmd.forces["l_sole"])
    assert f0 > 100.0  # the left sole did carry load
    talos.update(q, v)
    sched.remove_contact(
        "l_sole", transition=0.2, replace_with=FrameTask(talos, "l_sole", name="l_foot", kp=30)
    )
    assert "l_sole" in sched.transitions
    cmds = [cmd]
    q, v, t, _ = run(sched, talos, q, v, t, 0.4, cmds)
    steps = np.abs(np.diff([c.tau for c in cmds], axis=0)).max()
    assert steps <= 3.0
    ramp = [c for c in cmds[1:] if "l_sole" in c.ramps]
    assert len(ramp) == round(0.2 / DT) + 1
    # the QP bounds the normal force by the ramp; the closed form alone only weighs it by 1/s²
    slack = 1e-6 if "hqp" in solvers else 0.01 * f0
    for c in ramp:
        fn = _normal(talos, "l_sole", c.forces["l_sole"])
        assert fn <= f0 * c.ramps["l_sole"] + slack
    assert abs(_normal(talos, "l_sole", ramp[-1].forces["l_sole"])) <= 1e-6
    assert ramp[-1].ramps["l_sole"] == 0.0
    after = cmds[len(ramp) + 1]
    assert set(after.forces) == {"r_sole"}
    assert stack.level_of("l_foot") == 0 and "l_sole" not in [t_.name for t_ in stack]
    assert not sched.transitions
    if "hqp" in solvers:
        assert all(not c.agreement.qp_fallback for c in cmds[1:])


def test_abrupt_removal_steps_the_torque(talos):
    sched, _, q, v, t, cmd = _stand_on_right(talos)
    talos.update(q, v)
    sched.remove_contact("l_sole", replace_with=FrameTask(talos, "l_sole", name="l_foot"))
    nxt = sched.step(q, v, t)
    assert set(nxt.forces) == {"r_sole"}
    assert np.abs(nxt.tau - cmd.tau).max() > 30.0


def test_add_contact_with_ramp(talos):
    """Putting the left sole back over 0.2 s in place of its hold task: its force starts at 0,
    stays under the ramp, and torques change by at most 3 N·m per tick."""
    sched, stack, q, v, t, cmd = _stand_on_right(talos)
    talos.update(q, v)
    sched.remove_contact(
        "l_sole", transition=0.05, replace_with=FrameTask(talos, "l_sole", name="l_foot", kp=30)
    )
    q, v, t, cmd = run(sched, talos, q, v, t, 0.2)
    assert "l_sole" not in cmd.forces
    talos.update(q, v)
    sched.add_contact(ContactTask(talos, "l_sole"), level=0, transition=0.2, replaces="l_foot")
    cmds = [cmd]
    q, v, t, _ = run(sched, talos, q, v, t, 0.4, cmds)
    first = cmds[1]
    assert first.ramps["l_sole"] == 0.0
    assert abs(_normal(talos, "l_sole", first.forces["l_sole"])) <= 1e-6
    mg = 9.81 * pin.computeTotalMass(talos.model)
    for c in cmds[1:]:
        if "l_sole" in c.ramps:
            assert _normal(talos, "l_sole", c.forces["l_sole"]) <= mg * c.ramps["l_sole"] + 1e-6
    assert np.abs(np.diff([c.tau for c in cmds], axis=0)).max() <= 3.0
    assert not sched.transitions and "l_foot" not in [t_.name for t_ in stack]
    assert _normal(talos, "l_sole", cmds[-1].forces["l_sole"]) > 10.0


def test_contact_change_validation(talos):
    stack = gentle_stack(talos)
    sched = Scheduler(talos, stack, solvers=("gauss", "hqp"))
    with pytest.raises(UnknownNameError, match="unknown task 'nope'"):
        sched.remove_contact("nope")
    with pytest.raises(InvalidParameterError, match="not a contact"):
        sched.remove_contact("com")
    with pytest.raises(InvalidParameterError, match="transition time must be finite and >= 0"):
        sched.remove_contact("l_sole", transition=-0.1)
    sched.remove_contact("l_sole", transition=0.1)
    with pytest.raises(InvalidParameterError, match="already in transition"):
        sched.remove_contact("l_sole", transition=0.1)
    with pytest.raises(InvalidParameterError, match="needs a contact task"):
        sched.add_contact(CoMTask(talos, name="com2"))
    with pytest.raises(InvalidParameterError, match="already in the stack"):
        sched.add_contact(ContactTask(talos, "r_sole"))
    with pytest.raises(InvalidParameterError, match=r"level must be in 0\.\.3, got 7"):
        sched.add_contact(ContactTask(talos, "l_sole", name="l2"), level=7)
    with pytest.raises(UnknownNameError, match="unknown task 'nope'"):
        sched.add_contact(ContactTask(talos, "l_sole", name="l2"), replaces="nope")
