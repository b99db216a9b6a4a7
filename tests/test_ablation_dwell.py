"""The ablation dwell is simulated like every arm move: the same simulator and controller, with
the ground under the tool tip; its verdict comes from that simulation and its contact force is
read from the simulated tool tip (not constructed from the approach)."""

from __future__ import annotations

import numpy as np
import pytest

from planner.dynamics import ActuatorSet, RigidBody
from planner.machines import load_arm
from planner.mission.ablation import AblationGeometry, plan_ablation_cycle_moves
from planner.mission.moves import MoveCache
from planner.mission.schema import SafetySpec
from planner.trajectory.contact import GroundContact, plan_contact_hold

# the bundled trailer mission's spot in the arm frame: the approach lowers the vertical axis
# 0.1 m onto the ground (planner plan missions/trailer_ablation.yaml)
Q_CONTACT = np.array([0.15, 0.690648069, -1.70546224])
Q_ABOVE = np.array([0.25, 0.690648069, -1.70546224])
Q_STOW = np.array([0.4, 0.0, 0.0])
DWELL_S = 2.0


def _cycle(safety: SafetySpec, k: float = 2.0e4) -> tuple[object, ...]:
    arm = load_arm("trailer_arm")
    geom = AblationGeometry(Q_STOW, Q_ABOVE, Q_CONTACT, 0.1)
    cyc = plan_ablation_cycle_moves(MoveCache(arm, "toppra", True, 0.1), geom, DWELL_S, safety, k)
    kinds = [m.kind for m in cyc.moves]
    assert kinds == ["arm_move", "arm_move", "ablation", "retract", "arm_move"]
    return cyc, cyc.moves[1], cyc.moves[2]


def test_dwell_is_simulated_with_the_contact() -> None:
    cyc, approach, dwell = _cycle(SafetySpec(contact_force_N=30.0, max_contact_force_N=60.0))
    r = dwell.result
    assert r.simulated and r.verified, [v.message for v in r.violations]
    assert dwell.verified and cyc.verified
    c = dwell.contact
    assert c["violated"] == 0.0
    assert 30.0 <= c["peak_force_N"] <= 60.0
    assert c["min_dwell_force_N"] == pytest.approx(30.0, rel=0.05)  # held at the target
    # the dwell is its own simulation, not the approach's figures repeated
    assert not np.allclose(r.max_current_A, approach.result.max_current_A)
    press = r.extra["press_s"]
    assert isinstance(press, float)
    assert r.duration_s == pytest.approx(DWELL_S + 2 * press, abs=1e-3)
    # the plan presses δ = F/k into the ground and releases to the surface at the end
    rb = RigidBody(load_arm("trailer_arm"))
    tr = r.trajectory
    depth = rb.p_tool_in_base_m(Q_CONTACT)[2] - rb.p_tool_in_base_m(tr.q[tr.q.shape[0] // 2])[2]
    assert depth == pytest.approx(c["penetration_cmd_m"], rel=1e-6)
    assert c["penetration_cmd_m"] == pytest.approx(30.0 / 2.0e4)
    np.testing.assert_allclose(tr.q[-1], Q_CONTACT, atol=1e-12)


def test_a_force_bound_the_dwell_overshoots_makes_it_unverified() -> None:
    # the bound at the target itself: the simulated force overshoots it on the way in
    _, _, dwell = _cycle(SafetySpec(contact_force_N=30.0, max_contact_force_N=30.0))
    assert dwell.result.simulated and dwell.result.verified  # the arm itself is fine
    assert dwell.contact["violated"] == 1.0 and dwell.contact["peak_force_N"] > 30.0
    assert not dwell.verified


def test_pushing_beyond_the_motor_fails_the_simulation() -> None:
    """A force beyond what the vertical axis' peak current pushes: the simulation says so."""
    arm = load_arm("trailer_arm")
    act = ActuatorSet(arm)
    push_N = float(act.I_peak_A[0] * act.Km[0] * act.n[0] * act.efficiency[0])
    hold = plan_contact_hold(arm, Q_CONTACT, Q_ABOVE, 1.0, 1.5 * push_N, 3 * push_N, 1.0e7)
    assert hold.result.simulated and not hold.result.verified
    assert {v.constraint for v in hold.result.violations} & {"current", "voltage", "tracking"}


def test_ground_contact_pushes_only_from_below() -> None:
    g = GroundContact(np.zeros(3), np.array([0.0, 0.0, 1.0]), 1.0e4, 100.0)
    np.testing.assert_allclose(g(0.0, np.array([0.0, 0.0, 0.01]), np.zeros(3)), 0.0)
    np.testing.assert_allclose(g(0.0, np.array([0.0, 0.0, -0.001]), np.zeros(3)), [0, 0, 10.0])
    # moving up out of the ground fast: the damper cannot pull
    np.testing.assert_allclose(g(0.0, np.array([0, 0, -0.001]), np.array([0, 0, 1.0])), 0.0)


def test_joint_and_tool_contact_models_agree() -> None:
    """The trailer arm's vertical axis alone moves the tip along the ground's normal, so the
    contact on that joint (compiled engine) is the tool-tip contact (Python engine)."""
    arm = load_arm("trailer_arm")
    a = plan_contact_hold(arm, Q_CONTACT, Q_ABOVE, 0.5, 30.0, 60.0, 2.0e4)
    b = plan_contact_hold(arm, Q_CONTACT, Q_ABOVE, 0.5, 30.0, 60.0, 2.0e4, joint_space=False)
    assert a.result.extra["contact_model"] == "joint"
    assert b.result.extra["contact_model"] == "tool"
    assert a.peak_force_N == pytest.approx(b.peak_force_N, rel=1e-6)
    assert a.min_dwell_force_N == pytest.approx(b.min_dwell_force_N, rel=1e-6)
    np.testing.assert_allclose(a.result.max_current_A, b.result.max_current_A, rtol=1e-6)
    assert a.result.verified == b.result.verified


def test_contact_term_runs_the_same_in_both_engines() -> None:
    """A ContactTerm in a TabulatedLoad: the compiled kernel and the Python engine agree, and the
    ground only pushes."""
    from planner.dynamics.loads import ContactTerm, TabulatedLoad
    from planner.sim import ArmSimulator

    arm = load_arm("trailer_arm")
    term = ContactTerm(joint=0, surface_q=0.15, sense=1.0, stiffness=2.0e4, damping=300.0)
    load = TabulatedLoad(3, (), (term,))
    np.testing.assert_allclose(load(0.0, np.array([0.149, 0, 0]), np.zeros(3)), [20.0, 0, 0])
    np.testing.assert_allclose(load(0.0, np.array([0.151, 0, 0]), np.zeros(3)), 0.0)
    np.testing.assert_allclose(load(0.0, np.array([0.149, 0, 0]), np.array([1.0, 0, 0])), 0.0)
    q = np.array([[0.149, 0.1, 0.0], [0.1495, 0.1, 0.0]])
    qd = np.array([[0.0, 0, 0], [0.01, 0, 0]])
    np.testing.assert_allclose(
        load.evaluate(np.zeros(2), q, qd), [load(0.0, q[k], qd[k]) for k in range(2)]
    )
    t = np.arange(0.0, 0.3, 1e-3)
    V = np.zeros((t.size, 3))
    V[:, 0] = -8.0  # drive the vertical axis down onto the ground
    q0 = np.array([0.152, 0.69, -1.7])
    runs = [
        ArmSimulator(arm, external_load=load, engine=e).run_voltage(t, V, q0)
        for e in ("compiled", "python")
    ]
    assert runs[0].q[:, 0].min() < 0.15  # it reached the ground
    np.testing.assert_allclose(runs[0].q, runs[1].q, rtol=0, atol=1e-9)
    np.testing.assert_allclose(runs[0].current_A, runs[1].current_A, rtol=1e-6, atol=1e-6)
