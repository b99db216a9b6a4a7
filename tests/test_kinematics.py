"""Kinematics against the seed's closed forms, pinocchio, finite differences; the error cases."""

from __future__ import annotations

import math

import numpy as np
import pytest

from planner.dynamics import RigidBody
from planner.dynamics.kinematics import (
    JointLimitError,
    UnreachableTargetError,
    auger_spindle_angle,
    forward_kinematics,
    inverse_kinematics,
    jacobian,
    kinematic_structure,
    tool_positions,
)
from planner.errors import InputError
from planner.machines import ArmModel, load_arm

# A trailer arm whose tool tip is off the forearm's x axis: not the seed's layout, so it takes
# the generic D-H chain and the numeric inverse kinematics.
GENERIC = {"tool.tip_m": [0.40, 0.05, 0.30]}


def _in_limits(arm: ArmModel, rng: np.random.Generator, k: int, margin: float = 0.02) -> np.ndarray:
    lo = np.array([j.lower.v if not j.continuous else -math.pi for j in arm.joints])
    hi = np.array([j.upper.v if not j.continuous else math.pi for j in arm.joints])
    span = hi - lo
    return rng.uniform(lo + margin * span, hi - margin * span, size=(k, arm.dof))


def _seed_trailer(arm: ArmModel, q: np.ndarray) -> np.ndarray:
    """(5.8) written out."""
    l1, l2 = arm.joints[1].dh.a_m.v, arm.joints[2].dh.a_m.v
    l3, _, l4 = arm.tool.tip_m.vec
    d1, t2, t3 = q
    return np.array(
        [
            l1 + l2 * np.cos(t2) + l3 * np.cos(t2 + t3),
            -l2 * np.sin(t2) - l3 * np.sin(t2 + t3),
            -l4 + d1,
        ]
    )


def _seed_auger(arm: ArmModel, q: np.ndarray) -> np.ndarray:
    """(8.6) written out: l1 = a of row 2, l3 = −d of row 3, l4 = −tip z."""
    l1, l3, l4 = arm.joints[1].dh.a_m.v, -arm.joints[2].dh.d_m.v, -arm.tool.tip_m.vec[2]
    return np.array([l1, l3 + l4 - q[1], q[0]])


def test_structures_recognised() -> None:
    assert kinematic_structure(load_arm("trailer_arm")) == "trailer"
    assert kinematic_structure(load_arm("auger_arm")) == "auger"
    assert kinematic_structure(load_arm("trailer_arm", GENERIC)) == "generic"


@pytest.mark.parametrize("name", ["trailer_arm", "auger_arm", "generic"])
def test_fk_and_jacobian_equal_seed_and_pinocchio(name: str) -> None:
    arm = load_arm("trailer_arm", GENERIC) if name == "generic" else load_arm(name)
    rb = RigidBody(arm)
    rng = np.random.default_rng(11)
    for q in rng.uniform(-2.5, 2.5, size=(30, 3)):
        fk = forward_kinematics(arm, q)
        assert np.allclose(fk.p_tool_in_base_m, rb.p_tool_in_base_m(q), rtol=0, atol=1e-12)
        assert np.allclose(fk.T_base_from_tool, rb.T_base_from_tool(q), rtol=0, atol=1e-12)
        if name == "trailer_arm":
            assert np.allclose(fk.p_tool_in_base_m, _seed_trailer(arm, q), rtol=0, atol=1e-12)
        if name == "auger_arm":
            assert np.allclose(fk.p_tool_in_base_m, _seed_auger(arm, q), rtol=0, atol=1e-12)
        J = jacobian(arm, q)
        assert np.allclose(J, rb.tool_jacobian(q), rtol=0, atol=1e-12)
        # tool frame: J = ³R₀ ⁰J (5.32)
        R = fk.T_base_from_tool[:3, :3]
        assert np.allclose(jacobian(arm, q, "tool"), R.T @ J, rtol=0, atol=1e-12)


def test_trailer_jacobians_are_5_31_and_5_32() -> None:
    arm = load_arm("trailer_arm")
    l2, l3 = arm.joints[2].dh.a_m.v, arm.tool.tip_m.vec[0]
    q = np.array([0.3, 0.4, -1.1])
    s2, c2, s3, c3 = np.sin(0.4), np.cos(0.4), np.sin(-1.1), np.cos(-1.1)
    s23, c23 = np.sin(-0.7), np.cos(-0.7)
    J0 = [[0, -l2 * s2 - l3 * s23, -l3 * s23], [0, -l2 * c2 - l3 * c23, -l3 * c23], [1, 0, 0]]
    J3 = [[0, l2 * s3, 0], [0, l3 + l2 * c3, l3], [-1, 0, 0]]
    assert np.allclose(jacobian(arm, q), J0, rtol=0, atol=1e-15)
    assert np.allclose(jacobian(arm, q, "tool"), J3, rtol=0, atol=1e-15)


def test_auger_tool_jacobian_is_8_10() -> None:
    arm = load_arm("auger_arm")
    th = 0.83
    J3 = [[np.sin(th), 0, 0], [np.cos(th), 0, 0], [0, 1, 0]]
    assert np.allclose(jacobian(arm, [0.1, 0.2, th], "tool"), J3, rtol=0, atol=1e-15)


@pytest.mark.parametrize("name", ["trailer_arm", "auger_arm", "generic"])
def test_jacobian_against_finite_differences(name: str) -> None:
    arm = load_arm("trailer_arm", GENERIC) if name == "generic" else load_arm(name)
    rng = np.random.default_rng(5)
    h = 1e-6
    for q in rng.uniform(-2.0, 2.0, size=(10, 3)):
        fd = np.column_stack(
            [
                (tool_positions(arm, q + h * e) - tool_positions(arm, q - h * e)) / (2 * h)
                for e in np.eye(3)
            ]
        )
        # central differences: error ~ h² |p'''| ≈ 1e-12 m; 1e-8 leaves room for rounding
        assert np.allclose(jacobian(arm, q), fd, rtol=0, atol=1e-8)


def test_tool_positions_batched() -> None:
    arm = load_arm("trailer_arm")
    q = np.random.default_rng(2).uniform(-1, 1, size=(4, 5, 3))
    p = tool_positions(arm, q)
    assert p.shape == (4, 5, 3)
    assert np.allclose(p[2, 3], forward_kinematics(arm, q[2, 3]).p_tool_in_base_m, atol=1e-15)


def test_trailer_ik_round_trip_both_elbows() -> None:
    arm = load_arm("trailer_arm")
    rng = np.random.default_rng(3)
    for q in _in_limits(arm, rng, 200):
        if abs(q[2]) < 0.05:  # the two elbows nearly coincide: nothing to tell apart
            continue
        p = tool_positions(arm, q)
        sols = inverse_kinematics(arm, p, within_limits_only=False)
        assert [s.elbow for s in sols] == [1, -1]
        for s in sols:
            assert s.residual_m < 1e-12
            assert np.allclose(tool_positions(arm, s.q), p, rtol=0, atol=1e-12)
            assert s.method == "5.14-5.27"
        mine = sols[0] if q[2] > 0 else sols[1]
        assert np.allclose(mine.q, q, rtol=0, atol=1e-9)
        assert mine.within_limits
        # the default keeps only solutions within the limits, and ours is one of them
        good = inverse_kinematics(arm, p)
        assert all(s.within_limits for s in good)
        assert any(np.allclose(s.q, q, atol=1e-9) for s in good)


def test_trailer_ik_equals_seed_formulas() -> None:
    """θ3 = ±atan2(g1, g2) (5.16–5.18), θ2 = atan2(−Py, Px − l1) − atan2(q2, q1) (5.27)."""
    arm = load_arm("trailer_arm")
    l1, l2 = arm.joints[1].dh.a_m.v, arm.joints[2].dh.a_m.v
    l3, _, l4 = arm.tool.tip_m.vec
    px, py, pz = 0.95, -0.35, 0.1
    g2 = px**2 + py**2 + l1**2 - l2**2 - l3**2 - 2 * px * l1
    g1 = math.sqrt(4 * l2**2 * l3**2 - g2**2)
    sols = inverse_kinematics(arm, [px, py, pz], within_limits_only=False)
    for s, sign in zip(sols, (1, -1), strict=True):
        th3 = sign * math.atan2(g1, g2)
        th2 = math.atan2(-py, px - l1) - math.atan2(l3 * math.sin(th3), l2 + l3 * math.cos(th3))
        assert s.q == pytest.approx([pz + l4, th2, th3], abs=1e-12)


def test_auger_ik_round_trip() -> None:
    arm = load_arm("auger_arm")
    rng = np.random.default_rng(4)
    for q in _in_limits(arm, rng, 50):
        p = tool_positions(arm, q)
        (s,) = inverse_kinematics(arm, p, q_seed=q)
        assert s.method == "8.8"
        assert np.allclose(s.q, q, rtol=0, atol=1e-12)
        assert s.within_limits
        # (8.8): θ3 from the tool frame's orientation
        T = forward_kinematics(arm, q).T_base_from_tool
        th = auger_spindle_angle(T)
        assert math.cos(th - q[2]) == pytest.approx(1.0, abs=1e-12)


def test_auger_ik_tool_tip_offset() -> None:
    """(8.8) with the tool tip: d2 = l3 + l4 − Py."""
    arm = load_arm("auger_arm")
    l1, l3, l4 = 0.15, 0.10, 0.45
    (s,) = inverse_kinematics(arm, [l1, 0.40, 0.2])
    assert s.q == pytest.approx([0.2, l3 + l4 - 0.40, 0.0], abs=1e-12)


def test_generic_numeric_ik_round_trip() -> None:
    arm = load_arm("trailer_arm", GENERIC)
    rng = np.random.default_rng(6)
    for q in _in_limits(arm, rng, 15, margin=0.1):
        p = tool_positions(arm, q)
        (s,) = inverse_kinematics(arm, p)
        assert s.method == "damped_least_squares"
        assert s.within_limits
        assert np.linalg.norm(tool_positions(arm, s.q) - p) < 1e-6


def test_unreachable_outer_radius() -> None:
    arm = load_arm("trailer_arm")  # l1 = 0.2, l2 + l3 = 1.05
    with pytest.raises(UnreachableTargetError) as info:
        inverse_kinematics(arm, [0.2 + 1.25, 0.0, 0.0])
    err = info.value
    assert err.bound == "outer radius l2 + l3"
    assert err.distance_m == pytest.approx(0.20, abs=1e-12)
    assert err.reason == "outside_workspace"
    assert np.allclose(err.target_m, [1.45, 0.0, 0.0])
    assert "0.2 m beyond" in str(err)
    assert isinstance(err, InputError)


def test_unreachable_inner_radius() -> None:
    arm = load_arm("trailer_arm")  # |l2 − l3| = 0.15
    with pytest.raises(UnreachableTargetError) as info:
        inverse_kinematics(arm, [0.2 + 0.05, 0.0, 0.0])
    assert info.value.bound == "inner radius |l2 − l3|"
    assert info.value.distance_m == pytest.approx(0.10, abs=1e-12)


def test_auger_x_fixed_at_l1() -> None:
    arm = load_arm("auger_arm")
    with pytest.raises(UnreachableTargetError) as info:
        inverse_kinematics(arm, [0.18, 0.3, 0.1])
    assert info.value.bound == "x = l1"
    assert info.value.distance_m == pytest.approx(0.03, abs=1e-12)
    assert "x = l1 = 0.15 m" in str(info.value)


def test_joint_limit_shoulder_stroke() -> None:
    arm = load_arm("trailer_arm")  # d1 = Pz + l4 must lie in [0, 0.762]
    with pytest.raises(JointLimitError) as info:
        inverse_kinematics(arm, [0.9, 0.2, 0.6])
    err = info.value
    assert (err.joint, err.side) == ("shoulder", "upper")
    assert err.value == pytest.approx(0.95, abs=1e-12)
    assert err.limit == pytest.approx(0.762, abs=1e-12)
    assert "shoulder" in str(err) and "upper limit" in str(err)


def test_joint_limit_revolute_both_elbows() -> None:
    """A target behind the column needs θ2 near 180°, beyond the upper arm's ±45°."""
    arm = load_arm("trailer_arm")
    p = tool_positions(arm, [0.3, math.pi, 0.3])
    with pytest.raises(JointLimitError) as info:
        inverse_kinematics(arm, p)
    assert info.value.joint == "upper_arm"
    assert "elbow +1" in str(info.value) and "elbow -1" in str(info.value)
    sols = inverse_kinematics(arm, p, within_limits_only=False)
    assert len(sols) == 2 and not any(s.within_limits for s in sols)


def test_auger_vertical_limit() -> None:
    arm = load_arm("auger_arm")  # d2 = l3 + l4 − Py = 0.55 − Py must lie in [0, 0.33]
    with pytest.raises(JointLimitError) as info:
        inverse_kinematics(arm, [0.15, 0.1, 0.1])
    assert (info.value.joint, info.value.side) == ("vertical", "upper")
    assert info.value.value == pytest.approx(0.45, abs=1e-12)


def test_generic_unreachable() -> None:
    arm = load_arm("trailer_arm", GENERIC)
    with pytest.raises(UnreachableTargetError) as info:
        inverse_kinematics(arm, [3.0, 0.0, 0.0])
    assert info.value.bound == "numeric search"
    assert info.value.distance_m > 1.0


def test_bad_arguments() -> None:
    arm = load_arm("trailer_arm")
    with pytest.raises(InputError, match="3 values"):
        forward_kinematics(arm, [0.1, 0.2])
    with pytest.raises(InputError, match="3 finite"):
        inverse_kinematics(arm, [0.1, float("nan"), 0.0])
