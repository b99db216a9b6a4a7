"""``Joint.effects`` in the arm simulator and the trajectory planner.

The arm simulator (planner.sim.arm) must use the equations of the single-joint kernel
(planner.sim.joint) for every effect: with one joint moving and the others locked by a huge
stiction (the seed's 7.1 procedure), the two independent integrators must agree. The planner must
stay conservative with effects present, and a model written by ``planner discrepancy
--write-model`` must plan and verify.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from planner.cli.main import app
from planner.errors import InputError, ModelFileError
from planner.ident.example import make_example_dataset
from planner.machines import ArmModel, load_arm
from planner.sim import ArmSimulator, JointParams, simulate_joint
from planner.trajectory import plan_move
from planner.trajectory.constraints import PathDynamics
from planner.trajectory.path import joint_path

LOCK = 1000.0  # N·m of stiction at the motor: holds a joint whatever the coupling
FOREARM = 2
Q0 = np.array([0.3, 0.0, -1.0])


def _with_effects(
    base: ArmModel, effects: dict[str, dict[str, float]], joint: str = "forearm"
) -> ArmModel:
    doc = base.model_dump(exclude_none=True)
    for j in doc["joints"]:
        if j["name"] == joint:
            j["effects"] = {
                name: {k: {"value": v, "source": "test"} for k, v in pars.items()}
                for name, pars in effects.items()
            }
    return ArmModel.model_validate(doc)


def _joint_doc(
    base: ArmModel, joint: str, effects: dict[str, dict[str, float]]
) -> dict[str, object]:
    doc = base.joint(joint).model_dump(exclude_none=True)
    doc["effects"] = {
        name: {k: {"value": v, "source": "test"} for k, v in pars.items()}
        for name, pars in effects.items()
    }
    return doc


def _without_effects(arm: ArmModel) -> ArmModel:
    doc = arm.model_dump(exclude_none=True)
    for j in doc["joints"]:
        j["effects"] = {}
    return ArmModel.model_validate(doc)


def _locked_forearm() -> ArmModel:
    base = load_arm("trailer_arm")
    over = {
        f"joints.{j.name}.friction.stiction_Nm": LOCK for j in base.joints if j.name != "forearm"
    }
    return load_arm("trailer_arm", over)


def _compliance() -> dict[str, float]:
    # 12 Hz resonance with damping ratio 0.1 on the reduced inertia of the forearm
    p = JointParams.from_arm(load_arm("trailer_arm"), "forearm", Q0)
    jm = p.motor_inertia_kg_m2
    j_red = jm * (p.inertia_kg_m2 - jm) / p.inertia_kg_m2
    w_n = 2.0 * math.pi * 12.0
    return {"stiffness_Nm_per_rad": j_red * w_n**2, "damping_Nm_s_per_rad": 0.2 * j_red * w_n}


# Representative values, in the ranges planner.ident.example draws from (forearm: Coulomb
# ≈ 0.52 N·m, Ra = 0.34 Ω).
EFFECTS: dict[str, dict[str, float] | None] = {
    "stribeck": {"excess_Nm": 0.25, "speed_rad_per_s": 2.0},
    "position_ripple": {"amplitude_Nm": 0.15, "cycles_per_rev": 6.0, "phase_rad": 0.7},
    "backlash": {"gap_rad": 0.8},
    "armature_inductance": {"inductance_H": 0.34 * 5e-3},
    "gravity": {"amplitude_Nm": 0.2, "phase_rad": 0.5},
    "joint_compliance": None,  # from _compliance()
}


# The arm simulator's substep for the comparison: its default for the rigid effects; the
# explicit two-body coupling is first order in h, so the contact (150 Hz) and the 12 Hz spring
# get fine steps here (at the default step they agree to ≈ 4 % in speed, 0.3 % in angle).
STEP_S: dict[str, float | None] = {"backlash": 1.25e-5, "joint_compliance": 5e-5}


@pytest.mark.parametrize("effect", list(EFFECTS))
def test_arm_simulator_agrees_with_single_joint_kernel(effect: str) -> None:
    # Voltage steps on the forearm: run, coast to a stop, reverse, a slow run just above the
    # break-away voltage (speeds of the Stribeck region), then a voltage inside the dead band;
    # planner.sim.joint at 5 µs substeps is the reference.
    pars = EFFECTS[effect] or _compliance()
    arm = _with_effects(_locked_forearm(), {effect: pars})
    sim = ArmSimulator(arm, dt_s=STEP_S.get(effect))
    dt = 1e-3
    v3 = np.concatenate(
        [
            np.full(300, 20.0),
            np.zeros(300),
            np.full(300, -15.0),
            np.full(300, 3.5),
            np.full(100, 1.0),
        ]
    )
    V = np.zeros((v3.size, 3))
    V[:, FOREARM] = v3
    r = sim.run_voltage(np.arange(v3.size) * dt, V, Q0)
    p = JointParams.from_arm(arm, "forearm", Q0)
    assert p.effects == {effect: pars}
    n = p.motor_rad_per_joint_unit
    ref = simulate_joint(p, v3, dt, initial_angle_rad=Q0[FOREARM] * n, substeps=200)
    assert r.motor_speed_rad_per_s is not None
    w_scale = float(np.max(np.abs(ref.motor_velocity_rad_per_s)))
    th_scale = float(np.ptp(ref.motor_angle_rad))
    w_err = np.max(np.abs(r.motor_speed_rad_per_s[:, FOREARM] - ref.motor_velocity_rad_per_s))
    th_err = np.max(np.abs(r.motor_angle_rad[:, FOREARM] - ref.motor_angle_rad))
    assert w_err < 5e-3 * w_scale
    assert th_err < 5e-3 * th_scale
    load_err = np.max(np.abs(r.q[:, FOREARM] * n - ref.load_angle_rad))
    assert load_err < 5e-3 * th_scale
    # the locked joints stay put, and the effect changes the motion by more than the tolerance
    assert np.all(r.q[:, 0] == Q0[0])
    nominal = simulate_joint(
        p.replace(effects={}), v3, dt, initial_angle_rad=Q0[FOREARM] * n, substeps=200
    )
    size = max(
        np.max(np.abs(nominal.motor_velocity_rad_per_s - ref.motor_velocity_rad_per_s)) / w_scale,
        np.max(np.abs(nominal.motor_angle_rad - ref.motor_angle_rad)) / th_scale,
    )
    assert size > 2 * 5e-3


def test_two_body_joint_has_its_own_rotor_angle_and_encoder() -> None:
    # Backlash: at the reversal the rotor crosses the gap alone, so rotor and link angles differ
    # by up to half the gap (0.4 motor rad) and the encoder reads the rotor.
    arm = _with_effects(_locked_forearm(), {"backlash": {"gap_rad": 0.8}})
    sim = ArmSimulator(arm)
    t = np.arange(600) * 1e-3
    V = np.zeros((t.size, 3))
    V[:300, FOREARM], V[300:, FOREARM] = 15.0, -15.0
    r = sim.run_voltage(t, V, Q0)
    n = sim.actuators.n[FOREARM]
    dev = r.motor_angle_rad[:, FOREARM] - n * r.q[:, FOREARM]
    # (the 150 Hz contact gives a little at the impact)
    assert 0.35 < np.max(np.abs(dev)) < 0.6
    res = 2 * math.pi / sim.actuators.counts_per_rev[FOREARM]
    assert np.all(
        r.encoder_counts[:, FOREARM] == np.floor(r.motor_angle_rad[:, FOREARM] / res + 1e-9)
    )
    # energy: what goes in is accounted for within the explicit coupling's O(h) error
    e = r.energy
    assert abs(e.residual_J) < 0.02 * float(np.sum(e.electrical_in_J))


def test_effects_of_a_bad_model_are_input_errors() -> None:
    base = load_arm("trailer_arm")
    # Unknown effects and missing parameters are refused when the model loads, naming the
    # joint; values the schema cannot judge (signs) when the simulator is built.
    for effects, pattern in (
        ({"cogging": {"amplitude_Nm": 0.1}}, r"joints\.forearm.*cogging"),
        ({"gravity": {"amplitude_Nm": 0.1}}, r"joints\.forearm.*gravity.*phase_rad"),
        ({"stribeck": {"excess_Nm": 0.1}}, r"joints\.forearm.*stribeck.*speed_rad_per_s"),
    ):
        with pytest.raises(ModelFileError, match=pattern):
            load_arm("trailer_arm", {"joints.forearm": _joint_doc(base, "forearm", effects)})
    with pytest.raises(InputError, match="backlash"):
        ArmSimulator(_with_effects(base, {"backlash": {"gap_rad": -0.1}}))
    with pytest.raises(InputError, match="forearm"):
        plan_move(
            _with_effects(base, {"stribeck": {"excess_Nm": 0.1, "speed_rad_per_s": -1.0}}),
            Q0,
            [0.3, 0.0, 0.0],
        )


def test_constraints_bound_stribeck_and_ripple() -> None:
    # Break-away at the start: max(stiction, c + excess); while moving the row's side of the
    # friction interval and ±|ripple|, in amperes: excess/Km, |A|/Km.
    excess, amp = 0.3, 0.12
    arm = _with_effects(
        load_arm("trailer_arm"),
        {
            "stribeck": {"excess_Nm": excess, "speed_rad_per_s": 2.0},
            "position_ripple": {"amplitude_Nm": -amp, "cycles_per_rev": 4.0, "phase_rad": 0.0},
        },
    )
    from planner.dynamics import ActuatorSet, RigidBody

    rigid, act = RigidBody(arm), ActuatorSet(arm)
    q1 = np.array([0.3, 0.0, 1.0])
    path = joint_path(arm, Q0, q1, None, act.joint_speed_limit())
    s = np.linspace(0.0, path.length_s, 5)
    dyn = PathDynamics(rigid, act, path, s, act.joint_speed_limit())
    nominal = PathDynamics(RigidBody(_without_effects(arm)), act, path, s, act.joint_speed_limit())
    z = np.zeros_like(dyn.q)
    g_eff = dyn.coefficients(dyn.direction, z)[2]
    g_nom = nominal.coefficients(nominal.direction, z)[2]
    km = act.Km[FOREARM]
    start = max(act.stiction_Nm[FOREARM], act.coulomb_pos_Nm[FOREARM] + excess) / km
    assert g_eff[0, FOREARM] - g_nom[0, FOREARM] == pytest.approx(
        start - max(act.stiction_Nm[FOREARM], act.coulomb_pos_Nm[FOREARM]) / km, rel=1e-9
    )
    np.testing.assert_allclose(g_eff[1:], g_nom[1:], rtol=0, atol=1e-12)
    up, down = dyn.spread_A(dyn.direction)
    assert up[0, FOREARM] == pytest.approx(amp / km)
    assert up[2, FOREARM] == pytest.approx((amp + excess) / km)
    assert down[2, FOREARM] == pytest.approx(amp / km)
    assert np.all(up[:, :FOREARM] == 0.0)
    # worst case in the midpoint check: |i| grows by exactly the spread on its own side
    u, x = np.zeros(s.size), np.full(s.size, 4.0)
    i_eff, _ = dyn.exact(u, x, z)
    i_nom, _ = nominal.exact(u, x, z)
    assert abs(i_eff[2, FOREARM]) - abs(i_nom[2, FOREARM]) == pytest.approx((amp + excess) / km)


@pytest.fixture(scope="module")
def written_ripple_model(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A corrected model written by ``planner discrepancy --write-model`` from logs with a
    hidden position ripple (short runs to keep the test fast)."""
    root = tmp_path_factory.mktemp("effects")
    ds = make_example_dataset(
        root / "logs", effect="position_ripple", seed=3, step_run_s=0.8, long_run_s=3.0
    )
    model = root / "corrected.yaml"
    out = root / "out.json"
    res = CliRunner().invoke(
        app, ["discrepancy", str(ds.path), "--json", str(out), "--write-model", str(model)]
    )
    assert res.exit_code == 0, res.output
    doc = json.loads(out.read_text())
    assert doc["missing_effect"] == "position_ripple"
    return model


def test_written_model_plans_verifies_and_is_no_faster(written_ripple_model: Path) -> None:
    arm = load_arm(written_ripple_model)
    assert "position_ripple" in arm.joint("forearm").effects
    q1 = [0.3, 0.0, 1.0]
    with_ripple = plan_move(written_ripple_model, Q0, q1)
    nominal = plan_move(_without_effects(arm), Q0, q1)
    assert with_ripple.verified and with_ripple.simulated, with_ripple.violations
    assert nominal.verified
    # the ripple bound takes current/voltage from the forearm: never faster, here slower
    assert with_ripple.duration_s >= nominal.duration_s
    assert with_ripple.duration_s > nominal.duration_s * (1 + 1e-3)
    assert "warnings" not in with_ripple.to_json()


def test_methods_without_effect_constraints_say_so(written_ripple_model: Path) -> None:
    # ruckig plans with the nominal joint model: the result must say that the effects enter
    # only its verification (no silent default).
    res = plan_move(written_ripple_model, Q0, [0.3, 0.0, 1.0], method="ruckig", verify=False)
    warnings = res.to_json()["warnings"]
    assert any("forearm.position_ripple" in w and "verification" in w for w in warnings)


def test_verification_simulates_backlash() -> None:
    # The planner treats the joint as rigid; the verification's two-body simulation must see
    # the dead zone: half the gap at the forearm (0.4 rad / 100 = 4 mrad) on a link of about a
    # metre leaves the 1 mm tracking tolerance far behind, where the rigid model tracks to
    # a tenth of a millimetre.
    base = load_arm("trailer_arm")
    q1 = [0.3, 0.0, 1.0]
    rigid = plan_move(base, Q0, q1)
    loose = plan_move(_with_effects(base, {"backlash": {"gap_rad": 0.8}}), Q0, q1)
    assert rigid.verified and rigid.max_tracking_error_m < 2e-4
    # the verification's run travels with the result (MoveResult.simulation), not in its JSON
    sim = rigid.simulation
    assert sim is not None and sim.time_s[-1] >= rigid.duration_s
    np.testing.assert_allclose(np.max(sim.current_abs_max_A, axis=0), rigid.max_current_A)
    assert "simulation" not in rigid.to_json()
    assert loose.duration_s == pytest.approx(rigid.duration_s, rel=1e-9)
    assert not loose.verified
    assert loose.max_tracking_error_m > 1e-3
    assert any(v.constraint == "tracking" for v in loose.violations)
