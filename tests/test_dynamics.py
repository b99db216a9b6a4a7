"""The seed's closed forms (B.22–B.24, 8.11–8.13) in CasADi against pinocchio's RNEA."""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

import casadi as ca
import numpy as np
import pinocchio as pin
import pytest
from typer.testing import CliRunner

from planner.cli.main import app
from planner.dynamics import RigidBody, casadi_dynamics, composite_last_link
from planner.dynamics.urdf import R_world_from_base, arm_urdf, rpy_from_matrix
from planner.errors import InputError
from planner.machines import ArmModel, load_arm

REL = 1e-9

# User overrides of masses and centres (off-axis link 3 for the auger arm on purpose: the
# general PPR form must then carry the M13 coupling that (8.12) drops).
OVERRIDES: dict[str, dict[str, object]] = {
    "trailer_arm": {
        "joints.upper_arm.link.mass_kg": 41.0,
        "joints.upper_arm.link.com_m": [0.31, -0.04, 0.02],
        "joints.forearm.link.com_m": {"value": [150.0, 30.0, -10.0], "unit": "mm", "source": "t"},
        "tool.mass_kg": 18.0,
        "tool.com_m": [0.40, 0.05, 0.2],
    },
    "auger_arm": {
        "joints.spindle.link.com_m": [0.03, -0.02, -0.1],
        "joints.vertical.link.mass_kg": 7.0,
        "tool.com_m": [0.01, 0.02, -0.3],
        "tool.tip_m": [0.005, -0.01, -0.45],
    },
}

CASES = [
    (name, payload, over)
    for name in ("trailer_arm", "auger_arm")
    for payload in (None, 4.0)
    for over in (False, True)
]


def _arm(name: str, over: bool) -> ArmModel:
    return load_arm(name, OVERRIDES[name] if over else None)


def _close(a: np.ndarray, b: np.ndarray) -> None:
    scale = max(float(np.linalg.norm(b)), 1e-12)
    assert float(np.linalg.norm(a - b)) <= REL * scale, (a, b)


@pytest.mark.parametrize(("name", "payload", "over"), CASES)
def test_closed_form_equals_rnea(name: str, payload: float | None, over: bool) -> None:
    arm = _arm(name, over)
    rb = RigidBody(arm, payload, with_armature=False)
    cf = casadi_dynamics(arm, payload)
    rng = np.random.default_rng(20260302)
    for _ in range(25):
        q = rng.uniform(-2.0, 2.0, 3)
        qd = rng.normal(0.0, 2.0, 3)
        qdd = rng.normal(0.0, 5.0, 3)
        _close(cf.tau_numpy(q, qd, qdd), rb.rnea(q, qd, qdd))
        _close(np.asarray(cf.M(q)), rb.mass_matrix(q))
        _close(np.asarray(cf.g(q)).ravel(), rb.gravity(q))
        _close(np.asarray(cf.h(q, qd)).ravel() + np.asarray(cf.g(q)).ravel(), rb.bias(q, qd))


@pytest.mark.parametrize(
    ("name", "overrides"),
    [
        (
            "trailer_arm",
            {
                "joints.upper_arm.dh.alpha_rad": 0.0,
                "joints.upper_arm.dh.d_m": 0.05,
                "joints.forearm.dh.theta_rad": 0.3,
                "joints.shoulder.dh.theta_rad": -0.4,
            },
        ),
        (
            "auger_arm",
            {
                "joints.vertical.dh.alpha_rad": -1.5707963267948966,
                "joints.vertical.dh.theta_rad": 0.6,
                "joints.spindle.dh.theta_rad": -0.2,
                "joints.spindle.dh.a_m": 0.03,
                "joints.spindle.link.com_m": [0.02, 0.01, -0.1],
            },
        ),
    ],
)
def test_closed_form_with_dh_offsets(name: str, overrides: dict[str, object]) -> None:
    """Constant D-H offsets and the other sign of the twist keep the structure: still equal."""
    arm = load_arm(name, overrides)
    rb, cf = RigidBody(arm), casadi_dynamics(arm)
    rng = np.random.default_rng(8)
    for _ in range(10):
        q, qd, qdd = rng.normal(size=(3, 3))
        _close(cf.tau_numpy(q, qd, qdd), rb.rnea(q, qd, qdd))


def test_trailer_matches_seed_terms() -> None:
    """B.22's τ1 = (m1+m2+m3)(d̈1 + g) and (6.3)'s H23 = m3 l2 (xc3 S3 + yc3 C3) by hand."""
    arm = load_arm("trailer_arm")
    cf = casadi_dynamics(arm, 3.0)
    m_all = sum(j.link.mass_kg.v for j in arm.joints) + arm.tool.mass_kg.v + 3.0
    tau = cf.tau_numpy(np.array([0.3, 0.2, 0.1]), np.zeros(3), np.array([0.5, 0.0, 0.0]))
    assert tau[0] == pytest.approx(m_all * (0.5 + 9.80665), rel=1e-12)
    l3 = composite_last_link(arm, 3.0)
    l2 = arm.joints[2].dh.a_m.v
    th3 = 0.7
    H23 = l3.mass_kg * l2 * (l3.com_m[0] * np.sin(th3) + l3.com_m[1] * np.cos(th3))
    h = np.asarray(cf.h([0.0, 0.4, th3], [0.0, 1.5, -2.0])).ravel()
    assert h[1] == pytest.approx(-2 * H23 * 1.5 * -2.0 - H23 * 4.0, rel=1e-12)
    assert h[2] == pytest.approx(H23 * 1.5**2, rel=1e-12)


def test_auger_on_axis_is_seed_diagonal_form() -> None:
    """With link 3's centre on the spindle, M = diag(m123, m23, I3,33) and G = [0, m23 g, 0]."""
    arm = load_arm("auger_arm")
    cf = casadi_dynamics(arm, 0.3)
    l3 = composite_last_link(arm, 0.3)
    assert np.allclose(l3.com_m[:2], 0.0)
    m1, m2 = arm.joints[0].link.mass_kg.v, arm.joints[1].link.mass_kg.v
    M = np.asarray(cf.M([0.1, 0.2, 1.3]))
    expect = np.diag([m1 + m2 + l3.mass_kg, m2 + l3.mass_kg, l3.inertia_com_kg_m2[2, 2]])
    assert np.allclose(M, expect, rtol=1e-12, atol=1e-14)
    G = np.asarray(cf.g([0.1, 0.2, 1.3])).ravel()
    assert np.allclose(G, [0.0, (m2 + l3.mass_kg) * 9.80665, 0.0], rtol=1e-12, atol=1e-12)


def test_composite_parallel_axis() -> None:
    """Two point masses: centre at the weighted mean, Izz about it = Σ m r²."""
    arm = load_arm(
        "auger_arm",
        {
            "joints.spindle.link.mass_kg": 1.0,
            "joints.spindle.link.com_m": [0.1, 0.0, 0.0],
            "joints.spindle.link.inertia_kg_m2": [0.0] * 6,
            "tool.mass_kg": 3.0,
            "tool.com_m": [-0.1, 0.0, 0.0],
            "tool.inertia_kg_m2": [0.0] * 6,
        },
    )
    link = composite_last_link(arm, 0.0)
    assert link.mass_kg == pytest.approx(4.0)
    assert link.com_m[0] == pytest.approx(-0.05)
    # 1·0.15² + 3·0.05² = 0.03
    assert link.inertia_com_kg_m2[2, 2] == pytest.approx(0.03, rel=1e-12)
    assert link.izz_about_axis_kg_m2 == pytest.approx(0.03 + 4.0 * 0.05**2, rel=1e-12)


def test_tilted_gravity_ppr_still_matches() -> None:
    """The PPR form carries any gravity direction (vehicle on a slope)."""
    arm = load_arm(
        "auger_arm",
        {"gravity_m_per_s2": [1.2, 9.6, -1.5], "joints.spindle.link.com_m": [0.02, 0.01, -0.1]},
    )
    rb, cf = RigidBody(arm), casadi_dynamics(arm)
    rng = np.random.default_rng(7)
    for _ in range(10):
        q, qd, qdd = rng.normal(size=(3, 3))
        _close(cf.tau_numpy(q, qd, qdd), rb.rnea(q, qd, qdd))


def test_mx_expressions_match_function() -> None:
    cf = casadi_dynamics(load_arm("trailer_arm"), 2.0)
    q, qd, qdd = ca.MX.sym("q", 3), ca.MX.sym("qd", 3), ca.MX.sym("qdd", 3)
    f = ca.Function("f", [q, qd, qdd], [cf.tau_expr(q, qd, qdd)])
    x = ([0.1, 0.5, -0.4], [0.2, -1.0, 2.0], [1.0, 0.3, -0.2])
    assert np.allclose(np.asarray(f(*x)), np.asarray(cf.tau(*x)), rtol=1e-14, atol=0)
    Mx = ca.Function("Mx", [q], [cf.mass_matrix_expr(q)])
    assert np.allclose(np.asarray(Mx(x[0])), np.asarray(cf.M(x[0])), rtol=1e-14, atol=0)


@pytest.mark.parametrize(
    ("name", "overrides", "needle"),
    [
        ("trailer_arm", {"gravity_m_per_s2": [0.0, 1.0, -9.75]}, "not along joint 1"),
        (
            "trailer_arm",
            {"joints.shoulder.type": "revolute", "joints.shoulder.upper": 1.0},
            "RRR",
        ),
        ("trailer_arm", {"joints.forearm.dh.alpha_rad": 0.5}, "α2"),
        ("trailer_arm", {"joints.upper_arm.dh.alpha_rad": 1.0}, "α1"),
        ("auger_arm", {"joints.vertical.dh.alpha_rad": 0.0}, "perpendicular"),
    ],
)
def test_uncovered_structures_raise(name: str, overrides: dict[str, object], needle: str) -> None:
    with pytest.raises(InputError, match=needle) as info:
        casadi_dynamics(load_arm(name, overrides))
    assert "RigidBody" in str(info.value)


def test_payload_above_capacity_raises() -> None:
    with pytest.raises(InputError, match="capacity"):
        casadi_dynamics(load_arm("auger_arm"), 50.0)


# --------------------------------------------------------------------------- URDF export


def _urdf_q(model: pin.Model, q: np.ndarray) -> np.ndarray:
    """Our joint vector in the URDF model's configuration (continuous joints: cos, sin)."""
    out = np.zeros(model.nq)
    for jid in range(1, model.njoints):
        jm = model.joints[jid]
        k = model.idx_vs[jid]
        if jm.nq == 2:
            out[jm.idx_q : jm.idx_q + 2] = [np.cos(q[k]), np.sin(q[k])]
        else:
            out[jm.idx_q] = q[k]
    return out


@pytest.mark.parametrize(("name", "payload", "over"), CASES)
def test_urdf_round_trip_rnea(name: str, payload: float | None, over: bool) -> None:
    arm = _arm(name, over)
    text = arm_urdf(arm, payload)
    root = ET.fromstring(text.split("\n", 1)[1])  # valid XML
    assert root.tag == "robot"
    assert {j.get("name") for j in root.iter("joint")} >= {j.name for j in arm.joints}
    model = pin.buildModelFromXML(text)
    assert [model.names[i] for i in range(1, model.njoints)] == [j.name for j in arm.joints]
    g = float(np.linalg.norm(arm.gravity_m_per_s2.vec))
    model.gravity = pin.Motion(np.array([0.0, 0.0, -g, 0.0, 0.0, 0.0]))  # world z up
    data = model.createData()
    rb = RigidBody(arm, payload)
    R = R_world_from_base(arm.gravity_m_per_s2.vec)
    tip = model.getFrameId("tool_tip")
    rng = np.random.default_rng(99)
    for _ in range(15):
        q, qd, qdd = rng.normal(size=(3, 3))
        qu = _urdf_q(model, q)
        _close(np.array(pin.rnea(model, data, qu, qd, qdd)), rb.rnea(q, qd, qdd))
        pin.framesForwardKinematics(model, data, qu)
        p_world = np.array(data.oMf[tip].translation)
        assert np.allclose(p_world, R @ rb.p_tool_in_base_m(q), rtol=0, atol=1e-12)


def test_rpy_round_trip_including_gimbal_lock() -> None:
    rng = np.random.default_rng(1)
    angles = [*rng.uniform(-3, 3, size=(20, 3)), [0.3, np.pi / 2, 0.0], [-0.7, -np.pi / 2, 0.0]]
    for r, p, y in angles:
        R = pin.rpy.rpyToMatrix(r, p, y)
        back = pin.rpy.rpyToMatrix(*rpy_from_matrix(R))
        assert np.allclose(back, R, rtol=0, atol=1e-12)


def test_urdf_limits_from_drive() -> None:
    arm = load_arm("trailer_arm")
    root = ET.fromstring(arm_urdf(arm).split("\n", 1)[1])
    lim = next(j for j in root.iter("joint") if j.get("name") == "shoulder").find("limit")
    assert lim is not None
    assert float(lim.get("upper", "nan")) == pytest.approx(0.762, rel=1e-15)
    # peak 960 oz-in through a 0.25 in/rev screw: 6.779 N·m · 2π / 6.35e-3 m
    assert float(lim.get("effort", "nan")) == pytest.approx(
        960 * 7.0615518e-3 * 2 * np.pi / 6.35e-3
    )
    # 1850 rpm · 6.35 mm/rev
    assert float(lim.get("velocity", "nan")) == pytest.approx(1850 / 60 * 6.35e-3)


def test_export_urdf_cli(tmp_path: Path) -> None:
    runner = CliRunner()
    res = runner.invoke(app, ["export-urdf", "auger_arm", "--payload-kg", "2"])
    assert res.exit_code == 0, res.output
    assert pin.buildModelFromXML(res.stdout).nv == 3
    out = tmp_path / "sub" / "trailer.urdf"
    res = runner.invoke(app, ["export-urdf", "trailer_arm", "--out", str(out)])
    assert res.exit_code == 0
    ET.parse(out)
    res = runner.invoke(app, ["export-urdf", "auger_arm", "--payload-kg", "100"])
    assert res.exit_code == 2
    assert "capacity" in res.output and "Traceback" not in res.output
    res = runner.invoke(app, ["export-urdf", "guide_vehicle"])
    assert res.exit_code == 2 and "arm was expected" in res.output
