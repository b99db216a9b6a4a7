"""The exported URDF loads in yourdfpy and in pinocchio; its transmissions carry exactly the
reflected rotor inertia of the integrated model (541 kg on the trailer arm's ball screw); its
<dynamics> the identified friction; and MoveIt's joint_limits.yaml keeps every box-limited
motion within the motors' voltage and peak current (checked with the inverse actuator model)."""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
import yaml
import yourdfpy
from typer.testing import CliRunner

from planner.cli.main import app
from planner.dynamics import ActuatorSet, RigidBody
from planner.dynamics.urdf import DRAKE_NS, arm_urdf, moveit_joint_limits
from planner.errors import InputError
from planner.machines import load_arm

ARMS = ["trailer_arm", "auger_arm"]


def _q_urdf(model: pin.Model, q: np.ndarray) -> np.ndarray:
    out = np.zeros(model.nq)
    for jid in range(1, model.njoints):
        jm = model.joints[jid]
        k = model.idx_vs[jid]
        if jm.nq == 2:
            out[jm.idx_q : jm.idx_q + 2] = [np.cos(q[k]), np.sin(q[k])]
        else:
            out[jm.idx_q] = q[k]
    return out


def _actuators(text: str) -> dict[str, tuple[float, float, float]]:
    """joint -> (mechanicalReduction, drake:rotor_inertia, drake:gear_ratio) (nan if absent)."""
    root = ET.fromstring(text.split("\n", 1)[1])
    out = {}
    for tr in root.iter("transmission"):
        joint = tr.find("joint")
        act = tr.find("actuator")
        assert joint is not None and act is not None
        red = act.find("mechanicalReduction")
        rot = act.find(f"{{{DRAKE_NS}}}rotor_inertia")
        gear = act.find(f"{{{DRAKE_NS}}}gear_ratio")
        out[joint.get("name", "")] = (
            float(red.text or "nan") if red is not None else np.nan,
            float(rot.get("value", "nan")) if rot is not None else np.nan,
            float(gear.get("value", "nan")) if gear is not None else np.nan,
        )
    return out


@pytest.mark.parametrize("name", ARMS)
def test_yourdfpy_loads_it_with_friction_transmissions_and_shapes(
    tmp_path: Path, name: str
) -> None:
    arm = load_arm(name)
    path = tmp_path / f"{name}.urdf"
    path.write_text(arm_urdf(arm))
    robot = yourdfpy.URDF.load(str(path), build_collision_scene_graph=True, load_meshes=False)
    assert robot.validate()
    act = ActuatorSet(arm)
    joints = {j.name: j for j in robot.robot.joints}
    for k, j in enumerate(arm.joints):
        uj = joints[j.name]
        assert uj.type in ("prismatic", "revolute", "continuous")
        visc = max(j.friction.viscous_pos_Nm_s_per_rad.v, j.friction.viscous_neg_Nm_s_per_rad.v)
        coul = max(j.friction.coulomb_pos_Nm.v, -j.friction.coulomb_neg_Nm.v)
        assert float(uj.dynamics.damping) == pytest.approx(visc * act.n[k] ** 2, rel=1e-15)
        assert float(uj.dynamics.friction) == pytest.approx(coul * act.n[k], rel=1e-15)
    # (yourdfpy does not read <transmission>: checked with ElementTree)
    trans = _actuators(path.read_text())
    assert set(trans) == {j.name for j in arm.joints}
    for k, j in enumerate(arm.joints):
        assert trans[j.name][0] == pytest.approx(act.n[k], rel=1e-15)
    links = {lk.name: lk for lk in robot.robot.links}
    for j in arm.joints:
        lk = links[f"{j.name}_link"]
        assert lk.visuals and lk.collisions
    assert links[arm.tool.name].visuals
    # the collision scene builds and has a finite extent of the order of the arm
    scene = robot.collision_scene
    assert scene is not None
    extent = np.ptp(scene.bounds, axis=0)
    assert np.all(np.isfinite(extent)) and 0.05 < float(extent.max()) < 5.0
    # yourdfpy's forward kinematics agrees with pinocchio's at the tool tip
    model = pin.buildModelFromXML(arm_urdf(arm))
    data = model.createData()
    rng = np.random.default_rng(5)
    for _ in range(5):
        q = np.array([rng.uniform(max(j.lower.v, -3), min(j.upper.v, 3)) for j in arm.joints])
        robot.update_cfg({j.name: float(v) for j, v in zip(arm.joints, q, strict=True)})
        T = robot.get_transform("tool_tip", "world")
        pin.framesForwardKinematics(model, data, _q_urdf(model, q))
        p = data.oMf[model.getFrameId("tool_tip")].translation
        assert np.allclose(T[:3, 3], p, rtol=0, atol=1e-12)


@pytest.mark.parametrize("name", ARMS)
def test_transmissions_carry_the_reflected_inertia_exactly(name: str) -> None:
    arm = load_arm(name)
    text = arm_urdf(arm)
    acts = _actuators(text)
    model = pin.buildModelFromXML(text)
    # What Drake does with drake:rotor_inertia and drake:gear_ratio: J·N² on the joint.
    for jid in range(1, model.njoints):
        _, rotor, gear = acts[model.names[jid]]
        model.armature[model.idx_vs[jid]] = rotor * gear**2
    data = model.createData()
    rb = RigidBody(arm, with_armature=True)
    rng = np.random.default_rng(7)
    for _ in range(10):
        q = rng.normal(size=len(arm.joints))
        M = pin.crba(model, data, _q_urdf(model, q))
        M = np.triu(M) + np.triu(M, 1).T
        assert np.allclose(M, rb.mass_matrix(q), rtol=1e-12, atol=1e-12)
    if name == "trailer_arm":
        # the figure: 541 kg reflected on the ball screw against 122 kg of moving mass
        _, rotor, gear = acts["shoulder"]
        assert rotor * gear**2 == pytest.approx(541.0, rel=2e-3)


def test_reflected_inertia_in_links_only_where_exact() -> None:
    for name in ARMS:
        arm = load_arm(name)
        text = arm_urdf(arm, reflected_inertia_in_links=True)
        acts = _actuators(text)
        model = pin.buildModelFromXML(text)
        moved = [n for n, (_, rotor, _) in acts.items() if np.isnan(rotor)]
        assert len(moved) <= 1 and (not moved or moved[0] == arm.joints[0].name)
        for jid in range(1, model.njoints):
            _, rotor, gear = acts[model.names[jid]]
            if not np.isnan(rotor):
                model.armature[model.idx_vs[jid]] = rotor * gear**2
        data = model.createData()
        rb = RigidBody(arm, with_armature=True)
        g = float(np.linalg.norm(arm.gravity_m_per_s2.vec))
        model.gravity = pin.Motion(np.array([0.0, 0.0, -g, 0.0, 0.0, 0.0]))
        rng = np.random.default_rng(11)
        for _ in range(10):
            q, qd, qdd = rng.normal(size=(3, len(arm.joints)))
            tau = pin.rnea(model, data, _q_urdf(model, q), qd, qdd)
            assert np.allclose(tau, rb.rnea(q, qd, qdd), rtol=1e-10, atol=1e-9), name


@pytest.mark.parametrize("name", ARMS)
def test_moveit_limits_keep_the_motors_within_their_limits(name: str) -> None:
    arm = load_arm(name)
    doc = moveit_joint_limits(arm)
    lim = doc["joint_limits"]
    assert isinstance(lim, dict)
    act = ActuatorSet(arm)
    rb = RigidBody(arm)  # links; the actuator model adds the rotor inertia
    v = np.array([lim[j.name]["max_velocity"] for j in arm.joints])
    a = np.array([lim[j.name]["max_acceleration"] for j in arm.joints])
    assert np.all(v > 0) and np.all(a > 0)
    assert np.all(v < act.joint_speed_limit())
    rng = np.random.default_rng(2024)  # not the seed the limits were computed with
    lo = np.array([max(j.lower.v, -np.pi) for j in arm.joints])
    hi = np.array([min(j.upper.v, np.pi) for j in arm.joints])
    worst_v, worst_i = 0.0, 0.0
    for _ in range(300):
        q = lo + (hi - lo) * rng.random(len(arm.joints))
        qd = v * rng.choice([-1.0, 1.0], size=v.size) * rng.uniform(0.0, 1.0, size=v.size)
        qdd = a * rng.choice([-1.0, 1.0], size=a.size)
        st = act.voltage_for(qd, qdd, rb.rnea(q, qd, qdd))
        worst_v = max(worst_v, float(np.max(np.abs(st.voltage_V) / act.V_max_V)))
        worst_i = max(worst_i, float(np.max(np.abs(st.current_A) / act.I_peak_A)))
    assert worst_v <= 1.0 and worst_i <= 1.0, (worst_v, worst_i)
    assert max(worst_v, worst_i) > 0.3  # the bounds are not needlessly timid


def test_export_urdf_cli_writes_moveit_limits_beside(tmp_path: Path) -> None:
    runner = CliRunner()
    out = tmp_path / "cfg" / "trailer.urdf"
    res = runner.invoke(app, ["export-urdf", "trailer_arm", "--out", str(out), "--json", "-"])
    assert res.exit_code == 0, res.output
    limits = out.parent / "joint_limits.yaml"
    doc = yaml.safe_load(limits.read_text())
    assert set(doc["joint_limits"]) == {"shoulder", "upper_arm", "forearm"}
    assert limits.read_text().startswith("# MoveIt joint limits of trailer_arm")
    # rerun: our own file is rewritten; a user's file is not
    assert runner.invoke(app, ["export-urdf", "trailer_arm", "--out", str(out)]).exit_code == 0
    theirs = tmp_path / "theirs" / "joint_limits.yaml"
    theirs.parent.mkdir()
    theirs.write_text("joint_limits: {}\n")
    res = runner.invoke(app, ["export-urdf", "trailer_arm", "--out", str(theirs.parent / "a.urdf")])
    assert res.exit_code == 2 and "not written by planner" in res.output
    assert theirs.read_text() == "joint_limits: {}\n"
    assert not (theirs.parent / "a.urdf").exists()
    res = runner.invoke(app, ["export-urdf", "auger_arm", "--no-shapes"])
    assert res.exit_code == 0 and "<visual>" not in res.stdout
    with pytest.raises(InputError):
        arm_urdf(load_arm("auger_arm"), payload_kg=-1.0)
