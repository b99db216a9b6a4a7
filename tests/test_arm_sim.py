"""The coupled arm simulator (planner.sim.arm) against numbers computed by hand from the model.

Notation (motor side, SI, per joint): Km, Kb, Ra; n motor rad per joint unit; Jm rotor + screw or
wave generator; I = Jm + M_ii/n² with the other joints locked; c± Coulomb and b± viscous
friction (table 7.1); B± = b± + Km·Kb/Ra; G = g(q)_1/n the gravity torque of joint 1 at its motor.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from planner.errors import InputError
from planner.machines import ArmModel, load_arm
from planner.sim import ArmReference, ArmSimulator, ControllerConfig, JointParams, simulate_joint

OZ_IN = 7.0615518e-3
LOCK = 1000.0  # N·m of stiction at the motor: holds a joint whatever the coupling


def _locked_arm(name: str, free: int) -> ArmModel:
    """The arm with every joint but ``free`` held by a huge stiction (the seed's 7.1 procedure:
    lock the others)."""
    base = load_arm(name)
    over = {
        f"joints.{j.name}.friction.stiction_Nm": LOCK
        for k, j in enumerate(base.joints)
        if k != free
    }
    return load_arm(name, over)


def _grid(duration_s: float, step_s: float = 1e-3) -> np.ndarray:
    return np.arange(0.0, duration_s + 0.5 * step_s, step_s)


def _volts(t: np.ndarray, values: list[float]) -> np.ndarray:
    return np.tile(np.asarray(values, dtype=float), (t.size, 1))


def _hold_voltage_joint1(sim: ArmSimulator, q: np.ndarray) -> float:
    """Centre of joint 1's holding band (7.8): Ra·G/Km."""
    a = sim.actuators
    G = sim.rigid_body.gravity(q)[0] / a.n[0]
    return float(a.Ra[0] * G / a.Km[0])


# --------------------------------------------------------------------------- 7.3 steady state
@pytest.mark.parametrize(
    ("joint", "volts"), [(0, 30.0), (0, -5.0), (1, 20.0), (1, -20.0), (2, 20.0)]
)
def test_steady_state_speed_against_voltage(joint: int, volts: float) -> None:
    # (7.2)/(7.3) at steady state: ω_ss = (Km/Ra·V − G − c_s) / (b_s + Km·Kb/Ra), G only joint 1.
    arm = _locked_arm("trailer_arm", joint)
    sim = ArmSimulator(arm)
    a = sim.actuators
    q0 = np.array([0.3, -0.5 if volts > 0 else 0.5, 0.0])
    G = sim.rigid_body.gravity(q0)[0] / a.n[0] if joint == 0 else 0.0
    j = joint
    c = a.coulomb_pos_Nm[j] if volts > 0 else a.coulomb_neg_Nm[j]
    b = a.viscous_pos[j] if volts > 0 else a.viscous_neg[j]
    w_ss = (a.Km[j] / a.Ra[j] * volts - G - c) / (b + a.Km[j] * a.Kb[j] / a.Ra[j])
    t = _grid(0.8, 5e-3)
    V = np.zeros((t.size, 3))
    V[:, j] = volts
    r = sim.run_voltage(t, V, q0)
    w_end = r.qd[-1, j] * a.n[j]
    assert w_end == pytest.approx(w_ss, rel=2e-4)
    others = [k for k in range(3) if k != j]
    assert np.all(r.q[:, others] == q0[others])  # locked joints exactly at rest
    assert np.all(r.stuck[:, others])


def test_joint1_gravity_torque_is_table_7_1() -> None:
    # Table 7.1: TR·G = 171.1379 oz-in at the motor; the model's moving mass was chosen for it.
    sim = ArmSimulator(load_arm("trailer_arm"))
    G = sim.rigid_body.gravity(np.array([0.3, 0.1, 0.2]))[0] / sim.actuators.n[0]
    assert pytest.approx(171.1379 * OZ_IN, rel=1e-3) == G


# --------------------------------------------------------------------------- coast-down
@pytest.mark.parametrize(("joint", "w0"), [(2, 150.0), (1, -80.0)])
def test_coast_down_time(joint: int, w0: float) -> None:
    # V = 0 (terminals shorted): I·ω̇ = −(B·ω + F), F = |c_s|, B = b_s + Km·Kb/Ra, so the joint
    # stops at t = (I/B)·ln((B·|ω0| + F)/F) and then stays exactly there (drive 0 < stiction).
    arm = _locked_arm("trailer_arm", joint)
    sim = ArmSimulator(arm)
    a = sim.actuators
    j = joint
    q0 = np.array([0.3, -0.4 if w0 > 0 else 0.6, 0.2])
    qd0 = np.zeros(3)
    qd0[j] = w0 / a.n[j]
    I = a.J_motor_kg_m2[j] + sim.rigid_body.mass_matrix(q0)[j, j] / a.n[j] ** 2
    F = a.coulomb_pos_Nm[j] if w0 > 0 else -a.coulomb_neg_Nm[j]
    B = (a.viscous_pos[j] if w0 > 0 else a.viscous_neg[j]) + a.Km[j] * a.Kb[j] / a.Ra[j]
    t_stop = I / B * math.log((B * abs(w0) + F) / F)
    t = _grid(t_stop + 0.2, 2e-3)
    r = sim.run_voltage(t, np.zeros((t.size, 3)), q0, qd0)
    sticks = r.events_of(j, "stick")
    assert len(sticks) == 1
    assert sticks[0].time_s == pytest.approx(t_stop, rel=2e-3)
    after = r.time_s > sticks[0].time_s
    assert np.all(r.stuck[after, j])
    assert np.all(r.q[after, j] == r.q[-1, j])  # no creep
    assert not r.events_of(j, "breakaway")  # no chatter


# --------------------------------------------------------------------------- dead band
@pytest.mark.parametrize("joint", [1, 2])
@pytest.mark.parametrize("sense", [1.0, -1.0])
def test_voltage_dead_band_per_sense(joint: int, sense: float) -> None:
    # Coupled arm, nothing locked by override: joint 1 held by its gravity voltage Ra·G/Km, the
    # third joint at 0 V. The joint under test breaks away when Km/Ra·|V| exceeds its breakaway
    # torque in that sense, max(stiction, |c_s|) (see planner.sim.arm): V_A = Ra·that/Km (7.4).
    sim = ArmSimulator(load_arm("trailer_arm"))
    a = sim.actuators
    j = joint
    q0 = np.array([0.3, 0.0, 0.0])
    brk = max(a.stiction_Nm[j], a.coulomb_pos_Nm[j] if sense > 0 else -a.coulomb_neg_Nm[j])
    v_band = a.Ra[j] * brk / a.Km[j]
    t = _grid(0.3, 2e-3)
    for factor, moves in ((0.999, False), (1.001, True)):
        V = np.zeros((t.size, 3))
        V[:, 0] = _hold_voltage_joint1(sim, q0)
        V[:, j] = sense * factor * v_band
        r = sim.run_voltage(t, V, q0)
        if moves:
            assert np.sign(r.q[-1, j] - q0[j]) == sense
            assert r.events_of(j, "breakaway")[0].time_s == 0.0
        else:
            assert np.all(r.q == q0)  # exactly at rest, all joints
            assert np.all(r.stuck) and not r.events
    if a.stiction_Nm[j] < brk:
        # Between Ra·stiction/Km and V_A: stiction is exceeded but the sliding friction of that
        # sense is larger still, so the joint cannot slide (7.11 taken consistently).
        V = np.zeros((t.size, 3))
        V[:, 0] = _hold_voltage_joint1(sim, q0)
        V[:, j] = sense * a.Ra[j] * 0.5 * (a.stiction_Nm[j] + brk) / a.Km[j]
        r = sim.run_voltage(t, V, q0)
        assert np.all(r.q == q0)


# --------------------------------------------------------------------------- joint 1 and gravity
def test_joint1_sinks_at_zero_volts() -> None:
    # G = 1.2085 N·m > stiction 0.8469 N·m: at 0 V the shoulder breaks away downwards at once and
    # sinks at ω = (−G − c−)/(b− + Km·Kb/Ra) (7.2 with V = 0).
    sim = ArmSimulator(load_arm("trailer_arm"))
    a = sim.actuators
    q0 = np.array([0.4, 0.0, 0.0])
    G = sim.rigid_body.gravity(q0)[0] / a.n[0]
    assert a.stiction_Nm[0] < G
    w_ss = (-G - a.coulomb_neg_Nm[0]) / (a.viscous_neg[0] + a.Km[0] * a.Kb[0] / a.Ra[0])
    t = _grid(0.3, 2e-3)
    r = sim.run_voltage(t, np.zeros((t.size, 3)), q0)
    assert r.events_of(0, "breakaway")[0].time_s == 0.0
    assert r.qd[-1, 0] * a.n[0] == pytest.approx(w_ss, rel=1e-4)
    assert r.q[-1, 0] < q0[0]


def test_joint1_sinks_onto_its_end_stop_and_stays() -> None:
    # From 3 mm above the bottom at the sinking speed ω of the test above, the shoulder reaches
    # the end stop at about 3 mm / (ω/n) and then rests on it exactly, its kinetic energy booked
    # as impact loss so that the energy ledger still closes.
    sim = ArmSimulator(load_arm("trailer_arm"))
    a = sim.actuators
    q0 = np.array([0.003, 0.0, 0.0])
    G = sim.rigid_body.gravity(q0)[0] / a.n[0]
    w_ss = (-G - a.coulomb_neg_Nm[0]) / (a.viscous_neg[0] + a.Km[0] * a.Kb[0] / a.Ra[0])
    t = _grid(1.0, 2e-3)
    r = sim.run_voltage(t, np.zeros((t.size, 3)), q0)
    hit = r.events_of(0, "limit")
    assert len(hit) == 1
    assert hit[0].time_s == pytest.approx(0.003 / (-w_ss / a.n[0]), rel=0.02)
    after = r.time_s > hit[0].time_s
    assert np.all(r.q[after, 0] == 0.0) and np.all(r.stuck[after, 0])
    e = r.energy
    assert e.impact_J > 0.0
    assert abs(e.residual_J) < 1e-6 * abs(e.potential_end_J - e.potential_start_J)


def test_joint1_held_by_any_voltage_in_the_7_8_band() -> None:
    # (7.8): at rest Km/Ra·V − G must stay within ±stiction, so V_down = Ra·(G − η_s)/Km and
    # V_up = Ra·(G + η_s)/Km bound the voltages that hold the shoulder exactly.
    sim = ArmSimulator(load_arm("trailer_arm"))
    a = sim.actuators
    q0 = np.array([0.4, 0.2, -0.3])
    G = sim.rigid_body.gravity(q0)[0] / a.n[0]
    v_down = a.Ra[0] * (G - a.stiction_Nm[0]) / a.Km[0]
    v_up = a.Ra[0] * (G + a.stiction_Nm[0]) / a.Km[0]
    assert v_down == pytest.approx(1.7520, abs=1e-3)
    assert v_up == pytest.approx(9.9591, abs=1e-3)
    t = _grid(0.2, 2e-3)
    for frac in (0.001, 0.25, 0.5, 0.75, 0.999):
        r = sim.run_voltage(t, _volts(t, [v_down + frac * (v_up - v_down), 0.0, 0.0]), q0)
        assert np.all(r.q == q0) and np.all(r.stuck)
    below = sim.run_voltage(t, _volts(t, [v_down - 0.01, 0.0, 0.0]), q0)
    above = sim.run_voltage(t, _volts(t, [v_up + 0.01, 0.0, 0.0]), q0)
    assert below.q[-1, 0] < q0[0] < above.q[-1, 0]


def test_tool_force_and_joint_load_reach_joint1() -> None:
    # A tool-tip force F_z = m·g upwards (base z is joint 1's axis, J_z1 = 1) or the same joint
    # load cancels gravity: the shoulder is then held at 0 V, which alone would let it sink.
    arm = load_arm("trailer_arm")
    q0 = np.array([0.4, 0.3, -0.5])
    probe = ArmSimulator(arm)
    lift = float(probe.rigid_body.gravity(q0)[0])
    assert probe.rigid_body.tool_jacobian(q0)[2, 0] == pytest.approx(1.0)
    t = _grid(0.2, 2e-3)
    zero = np.zeros((t.size, 3))
    by_tool = ArmSimulator(arm, tool_force=lambda _t, _p, _v: np.array([0.0, 0.0, lift]))
    by_load = ArmSimulator(arm, external_load=lambda _t, _q, _qd: np.array([lift, 0.0, 0.0]))
    for sim in (by_tool, by_load):
        r = sim.run_voltage(t, zero, q0)
        assert np.all(r.q == q0)
    # Twice that force lifts it against c+ : ω = (G − c+)/(b+ + Km·Kb/Ra) upwards.
    a = probe.actuators
    up = ArmSimulator(arm, tool_force=lambda _t, _p, _v: np.array([0.0, 0.0, 2.0 * lift]))
    r = up.run_voltage(_grid(0.3, 2e-3), np.zeros((151, 3)), q0)
    G = lift / a.n[0]
    w_ss = (G - a.coulomb_pos_Nm[0]) / (a.viscous_pos[0] + a.Km[0] * a.Kb[0] / a.Ra[0])
    assert r.qd[-1, 0] * a.n[0] == pytest.approx(w_ss, rel=1e-3)


# --------------------------------------------------------------------------- coupled stick–slip
@pytest.mark.parametrize(("factor", "breaks"), [(0.9, False), (1.1, True)])
def test_coupling_torque_against_stiction(factor: float, breaks: bool) -> None:
    # Joint 2 starts from rest under V2 with joints 1 and 3 stuck. Its constrained acceleration
    # is q̈2 = n2·(Km/Ra·V2 − c2+)/(M22 + n2²·Jm2); joint 3's stiction must then supply
    # |M32·q̈2|/n3 at its motor. V2* makes that equal to joint 3's breakaway torque in the sense
    # of the reaction: below it joint 3 stays exactly at rest (q̈2 only falls as joint 2 speeds
    # up), above it joint 3 breaks away at t = 0.
    sim = ArmSimulator(load_arm("trailer_arm"))
    a = sim.actuators
    q0 = np.array([0.3, -0.6, 0.0])
    M = sim.rigid_body.mass_matrix(q0)
    n2, n3 = a.n[1], a.n[2]
    sense3 = -np.sign(M[2, 1])  # the reaction pushes joint 3 against joint 2's acceleration
    brk3 = max(a.stiction_Nm[2], a.coulomb_pos_Nm[2] if sense3 > 0 else -a.coulomb_neg_Nm[2])
    qdd2 = brk3 * n3 / abs(M[2, 1])
    v_star = (
        a.Ra[1]
        / a.Km[1]
        * (qdd2 * (M[1, 1] + n2**2 * a.J_motor_kg_m2[1]) / n2 + a.coulomb_pos_Nm[1])
    )
    t = _grid(0.25, 1e-3)
    r = sim.run_voltage(t, _volts(t, [_hold_voltage_joint1(sim, q0), factor * v_star, 0.0]), q0)
    assert np.all(r.q[:, 0] == q0[0])
    assert r.q[-1, 1] > q0[1]
    if breaks:
        ev = r.events_of(2, "breakaway")
        assert ev and ev[0].time_s == 0.0
        assert np.sign(r.q[5, 2] - q0[2]) == sense3
    else:
        assert np.all(r.q[:, 2] == q0[2]) and np.all(r.stuck[:, 2])


# --------------------------------------------------------------------------- vs planner.sim.joint
def test_agrees_with_single_joint_simulator() -> None:
    # Only joint 3 moves (others locked): the coupled model reduces to 6.31/7.1 with
    # I = Jm + M33/n², which planner.sim.joint integrates on its own (semi-implicit Euler; many
    # substeps so that its first-order error is small). Voltage steps: run, coast to a stop,
    # reverse, then a voltage inside the dead band.
    arm = _locked_arm("trailer_arm", 2)
    sim = ArmSimulator(arm)
    a = sim.actuators
    q0 = np.array([0.3, 0.0, -1.0])
    dt = 1e-3
    v3 = np.concatenate([np.full(300, 20.0), np.zeros(300), np.full(300, -15.0), np.full(200, 1.0)])
    V = np.zeros((v3.size, 3))
    V[:, 2] = v3
    r = sim.run_voltage(np.arange(v3.size) * dt, V, q0)
    j = 2
    p = JointParams(
        Km_Nm_per_A=a.Km[j],
        Kb_V_s_per_rad=a.Kb[j],
        Ra_ohm=a.Ra[j],
        inertia_kg_m2=a.J_motor_kg_m2[j] + sim.rigid_body.mass_matrix(q0)[j, j] / a.n[j] ** 2,
        coulomb_pos_Nm=a.coulomb_pos_Nm[j],
        coulomb_neg_Nm=a.coulomb_neg_Nm[j],
        viscous_pos_Nm_s_per_rad=a.viscous_pos[j],
        viscous_neg_Nm_s_per_rad=a.viscous_neg[j],
        stiction_Nm=a.stiction_Nm[j],
        motor_rad_per_joint_unit=a.n[j],
    )
    ref = simulate_joint(p, v3, dt, initial_angle_rad=q0[j] * a.n[j], substeps=200)
    w_arm = r.qd[:, j] * a.n[j]
    scale = float(np.max(np.abs(ref.motor_velocity_rad_per_s)))
    assert np.max(np.abs(w_arm - ref.motor_velocity_rad_per_s)) < 2e-3 * scale
    th = r.q[:, j] * a.n[j]
    assert np.max(np.abs(th - ref.motor_angle_rad)) < 2e-3 * np.ptp(ref.motor_angle_rad)
    assert len(r.events_of(j, "stick")) == 2  # the coast and the final dead-band voltage


# --------------------------------------------------------------------------- inductance
def test_armature_current_rise_with_inductance() -> None:
    # La > 0 and the joint held (V below the dead band): i(t) = V/Ra·(1 − exp(−t·Ra/La)).
    arm = load_arm("trailer_arm", {"joints.forearm.motor.La_H": 2e-3})
    sim = ArmSimulator(arm)
    a = sim.actuators
    assert sim.dt_s <= 0.5 * 2e-3 / a.Ra[2]
    q0 = np.array([0.3, 0.0, 0.0])
    V3 = 0.5 * a.Ra[2] * a.stiction_Nm[2] / a.Km[2]
    t = _grid(0.03, 1e-3)
    r = sim.run_voltage(t, _volts(t, [_hold_voltage_joint1(sim, q0), 0.0, V3]), q0)
    tau_e = 2e-3 / a.Ra[2]
    # current_A is the mean over [t_k, t_k+1): integrate the closed form over each interval.
    t0, t1 = t[:-1], t[1:]
    mean = V3 / a.Ra[2] * (1 - tau_e * (np.exp(-t0 / tau_e) - np.exp(-t1 / tau_e)) / (t1 - t0))
    assert np.max(np.abs(r.current_A[:-1, 2] - mean)) < 5e-3 * V3 / a.Ra[2]
    assert np.all(r.q == q0)


# --------------------------------------------------------------------------- controlled moves
def _quintic(qa: np.ndarray, qb: np.ndarray, duration_s: float) -> ArmReference:
    t = _grid(duration_s)
    s = t / duration_s
    p = 10 * s**3 - 15 * s**4 + 6 * s**5
    pd = (30 * s**2 - 60 * s**3 + 30 * s**4) / duration_s
    pdd = (60 * s - 180 * s**2 + 120 * s**3) / duration_s**2
    d = qb - qa
    return ArmReference(t, qa + np.outer(p, d), np.outer(pd, d), np.outer(pdd, d))


@pytest.fixture(scope="module")
def trailer_move() -> tuple[ArmSimulator, ArmReference, object]:
    sim = ArmSimulator(load_arm("trailer_arm"))
    ref = _quintic(np.array([0.2, -0.3, 0.4]), np.array([0.35, 0.3, -0.5]), 2.5)
    return sim, ref, sim.track(ref)


def test_tracking_slow_move_within_1mm(trailer_move: tuple) -> None:
    sim, ref, r = trailer_move
    assert r.time_s[-1] == pytest.approx(ref.time_s[-1] + 0.1, abs=1e-9)
    assert r.max_tool_error_m < 1e-3
    assert not r.saturated.any()
    assert np.all(np.abs(r.voltage_V) <= sim.actuators.V_max_V)
    # No creep: a joint stuck at a sample with no event of its own before the next sample has
    # the same position there, bit for bit.
    for j in range(3):
        t_ev = np.array([e.time_s for e in r.events_of(j)])
        k_ev = np.searchsorted(r.time_s, t_ev, side="right") - 1
        quiet = r.stuck[:-1, j].copy()
        quiet[k_ev[k_ev < quiet.size]] = False
        assert np.all(r.q[1:, j][quiet] == r.q[:-1, j][quiet])
        assert quiet.sum() > 50
    assert r.stuck[-1].all()


def test_energy_balance_over_a_controlled_move(trailer_move: tuple) -> None:
    # Electrical energy in = copper + friction + Δkinetic + Δpotential (+ the small Km ≠ Kb
    # conversion term of table D.3's catalogue constants), within 1 %.
    _sim, _ref, r = trailer_move
    e = r.energy
    e_in = float(np.sum(e.electrical_in_J))
    out = float(np.sum(e.copper_J) + np.sum(e.friction_J) + np.sum(e.conversion_J))
    out += e.kinetic_end_J - e.kinetic_start_J + e.potential_end_J - e.potential_start_J
    assert e_in > 100.0
    assert abs(e_in - out) < 0.01 * e_in
    # The samples carry the same electrical energy: Σ V·ī·Δt.
    e_samples = np.sum(r.voltage_V[:-1] * r.current_A[:-1] * np.diff(r.time_s)[:, None])
    assert e_samples == pytest.approx(e_in, rel=1e-9)
    # ΔPE by hand: the whole moving mass (121.94 kg) lifted by Δd1.
    m = 57.26 + 30.0 + 12.0 + 50 * 0.45359237
    dpe = m * 9.80665 * (r.q[-1, 0] - r.q[0, 0])
    assert e.potential_end_J - e.potential_start_J == pytest.approx(dpe, rel=1e-6)


def test_auger_arm_tracking_with_drilling_load() -> None:
    # Spindle at constant speed against a soil torque of 1.7 N·m (dry soil, 8.2.2) and 44.5 N of
    # thrust on the vertical axis, both in the feedforward: the tool tip stays within 1 mm and
    # the spindle's steady current is the torque over the gear and Km plus friction:
    # i = (τ/n3 + c+ + b+·ω_m + Kb·0)/Km at the motor, with ω_m = n3·q̇3.
    arm = load_arm("auger_arm")

    def soil(_t: float, _q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        return np.array([0.0, 44.5 if qd[1] < 0 else 0.0, -1.7 if qd[2] > 0 else 0.0])

    sim = ArmSimulator(arm, external_load=soil)
    a = sim.actuators
    qa = np.array([0.1, 0.3, 0.0])
    qb = np.array([0.1, 0.29, 2.0 * 2.0 * math.pi])  # 10 mm down while turning 2 rev (5 mm pitch)
    dur = 4.0
    ref = _quintic(qa, qb, dur)
    r = sim.track(ref)
    assert r.max_tool_error_m < 1e-3
    mid = np.argmin(np.abs(r.time_s - dur / 2))
    w3 = ref.sample(r.time_s[mid : mid + 1])[1][0, 2] * a.n[2]
    expected = (1.7 / a.n[2] + a.coulomb_pos_Nm[2] + a.viscous_pos[2] * w3) / a.Km[2]
    # Around mid-move the acceleration is zero for a quintic; the inertia term is then small.
    i3 = float(np.mean(r.current_A[mid - 5 : mid + 5, 2]))
    assert i3 == pytest.approx(expected, rel=0.02)


# --------------------------------------------------------------------------- bad input
def test_bad_input_is_an_input_error() -> None:
    sim = ArmSimulator(load_arm("trailer_arm"))
    t = _grid(0.01)
    with pytest.raises(InputError, match="voltage_V"):
        sim.run_voltage(t, np.zeros((t.size, 2)), np.zeros(3))
    with pytest.raises(InputError, match="outside its travel"):
        sim.run_voltage(t, np.zeros((t.size, 3)), np.array([2.0, 0.0, 0.0]))
    with pytest.raises(InputError, match="strictly increasing"):
        ArmReference(np.zeros(3), np.zeros((3, 3)), np.zeros((3, 3)), np.zeros((3, 3)))
    with pytest.raises(InputError, match="rate_hz"):
        sim.track(ArmReference.hold([0.3, 0.0, 0.0], 0.1), ControllerConfig(rate_hz=0.0))
    bad = ArmSimulator(load_arm("trailer_arm"), external_load=lambda _t, _q, _qd: np.zeros(2))
    with pytest.raises(InputError, match="external_load"):
        bad.run_voltage(t, np.zeros((t.size, 3)), np.array([0.3, 0.0, 0.0]))


# --------------------------------------------------------------------------- compiled engine
# The compiled engine (planner.sim.arm_kernel) must reproduce the Python engine (pinocchio's ABA
# per substep), the reference: same substeps, stick–slip decisions and events; only the
# arithmetic's order differs (closed-form M, h, g and a 3×3 Cholesky solve instead of ABA), so
# the runs agree to rounding: ~1e-16 relative per operation, grown by the integration over
# thousands of substeps to ~1e-14 (measured). The bounds leave five orders of magnitude for that
# and still fail at once if any equation differs (a term of the model is ≥ 1e-6 of the motion).
REL_Q = 1e-9  # positions, speeds, angles: relative to the largest magnitude in the run
REL_I = 1e-6  # currents: 1/(Ra·V) amplifies the voltage's rounding, and i = (V − Kb·ω)/Ra cancels


def _engines(arm: ArmModel, **kw: object) -> tuple[ArmSimulator, ArmSimulator]:
    fast = ArmSimulator(arm, engine="compiled", **kw)  # type: ignore[arg-type]
    ref = ArmSimulator(arm, engine="python", **kw)  # type: ignore[arg-type]
    assert fast.engine == "compiled" and ref.engine == "python"
    return fast, ref


def _assert_same_run(a: object, b: object) -> None:
    """Two SimResults of the same run: equal to rounding (see REL_Q, REL_I)."""
    for name in ("q", "qd", "motor_angle_rad", "motor_speed_rad_per_s", "p_tool_in_base_m"):
        x, y = getattr(a, name), getattr(b, name)
        scale = max(float(np.max(np.abs(y))), 1e-12)
        assert np.max(np.abs(x - y)) <= REL_Q * scale, name
    for name in ("current_A", "current_abs_max_A", "voltage_V"):
        x, y = getattr(a, name), getattr(b, name)
        scale = max(float(np.max(np.abs(y))), 1e-12)
        assert np.max(np.abs(x - y)) <= REL_I * scale, name
    assert np.array_equal(a.stuck, b.stuck)  # type: ignore[attr-defined]
    assert np.array_equal(a.saturated, b.saturated)  # type: ignore[attr-defined]
    assert np.array_equal(a.encoder_counts, b.encoder_counts)  # type: ignore[attr-defined]
    ea, eb = a.events, b.events  # type: ignore[attr-defined]
    assert [(e.joint, e.kind) for e in ea] == [(e.joint, e.kind) for e in eb]
    assert np.allclose([e.time_s for e in ea], [e.time_s for e in eb], rtol=0, atol=1e-12)
    la, lb = a.energy, b.energy  # type: ignore[attr-defined]
    names = ("electrical_in_J", "copper_J", "friction_J", "transmission_J", "external_work_J")
    e_scale = max(1e-9, lb.kinetic_start_J, *(float(np.sum(np.abs(getattr(lb, k)))) for k in names))
    for name in names:
        assert np.max(np.abs(getattr(la, name) - getattr(lb, name))) <= REL_I * e_scale, name
    assert abs(la.impact_J - lb.impact_J) <= REL_I * e_scale


def test_compiled_engine_coast_down_and_dead_band() -> None:
    # coast-down to a stick (locked arm), then the coupled arm's dead band per sense: below it
    # nothing moves, above it the joint breaks away at t = 0
    fast, ref = _engines(_locked_arm("trailer_arm", 2))
    q0, qd0 = np.array([0.3, -0.4, 0.2]), np.array([0.0, 0.0, 1.5])
    t = _grid(0.6, 2e-3)
    runs = [(fast.run_voltage(t, np.zeros((t.size, 3)), q0, qd0), None)]
    runs[0] = (runs[0][0], ref.run_voltage(t, np.zeros((t.size, 3)), q0, qd0))
    assert len(runs[0][0].events_of(2, "stick")) == 1
    fast, ref = _engines(load_arm("trailer_arm"))
    a = fast.actuators
    q0 = np.array([0.3, 0.0, 0.0])
    for j, sense, factor in ((1, 1.0, 1.001), (2, -1.0, 1.001), (2, 1.0, 0.999)):
        brk = max(a.stiction_Nm[j], a.coulomb_pos_Nm[j] if sense > 0 else -a.coulomb_neg_Nm[j])
        V = np.zeros((t.size, 3))
        V[:, 0] = _hold_voltage_joint1(fast, q0)
        V[:, j] = sense * factor * a.Ra[j] * brk / a.Km[j]
        runs.append((fast.run_voltage(t, V, q0), ref.run_voltage(t, V, q0)))
    for r_fast, r_ref in runs:
        assert r_ref is not None
        _assert_same_run(r_fast, r_ref)
    assert runs[1][0].events_of(1, "breakaway") and not runs[3][0].events


def test_compiled_engine_coupled_stick_slip_and_end_stop() -> None:
    # joint 2 starts under a voltage that makes joint 3 break away through the coupling
    # (test_coupling_torque_against_stiction), a stop/restart cycle, and the shoulder sinking
    # onto its end stop (impact energy)
    fast, ref = _engines(load_arm("trailer_arm"))
    q0 = np.array([0.3, -0.6, 0.0])
    t = _grid(0.4, 1e-3)
    v2 = np.where(t < 0.2, 40.0, -25.0)
    V = np.column_stack([np.full(t.size, _hold_voltage_joint1(fast, q0)), v2, np.zeros(t.size)])
    r_fast, r_ref = fast.run_voltage(t, V, q0), ref.run_voltage(t, V, q0)
    assert r_fast.events_of(2, "breakaway") and r_fast.events_of(1, "stick")
    _assert_same_run(r_fast, r_ref)
    q0 = np.array([0.003, 0.0, 0.0])
    t = _grid(0.9, 3e-3)
    r_fast = fast.run_voltage(t, np.zeros((t.size, 3)), q0)
    r_ref = ref.run_voltage(t, np.zeros((t.size, 3)), q0)
    assert r_fast.events_of(0, "limit") and r_fast.energy.impact_J > 0.0
    _assert_same_run(r_fast, r_ref)


def test_compiled_engine_tracking(trailer_move: tuple) -> None:
    # the closed loop (ZOH, quantised encoder, filtered PD, saturation) on the trailer arm's
    # quintic, and the auger arm with the plain encoder and the reference-velocity filter
    sim, ref_traj, r_fast = trailer_move
    assert sim.engine == "compiled"
    r_ref = ArmSimulator(load_arm("trailer_arm"), engine="python").track(ref_traj)
    _assert_same_run(r_fast, r_ref)
    assert r_fast.q_ref is not None and r_ref.q_ref is not None
    assert np.array_equal(r_fast.q_ref, r_ref.q_ref)
    assert np.allclose(r_fast.tool_error_m, r_ref.tool_error_m, rtol=0, atol=1e-12)
    fast, ref = _engines(load_arm("auger_arm"))
    mv = _quintic(np.array([0.05, 0.05, 0.0]), np.array([0.3, 0.25, 6.0]), 0.8)
    ctl = ControllerConfig(quantised_encoder=False, filter_reference_velocity=True)
    _assert_same_run(fast.track(mv, ctl), ref.track(mv, ctl))


def _with_effects(base: ArmModel, effects: dict[str, dict[str, dict[str, float]]]) -> ArmModel:
    """``base`` with ``Joint.effects`` set: joint name → effect → parameters (SI)."""
    doc = base.model_dump(exclude_none=True)
    for j in doc["joints"]:
        if j["name"] in effects:
            j["effects"] = {
                name: {k: {"value": v, "source": "test"} for k, v in pars.items()}
                for name, pars in effects[j["name"]].items()
            }
    return ArmModel.model_validate(doc)


def test_compiled_engine_effects() -> None:
    # every effect of Joint.effects (values as tests/test_arm_effects.py): the rigid ones on the
    # forearm under tracking; the two-body ones (backlash on the forearm, compliance of about
    # 12 Hz on the upper arm) in open loop
    rigid = {
        "stribeck": {"excess_Nm": 0.25, "speed_rad_per_s": 2.0},
        "position_ripple": {"amplitude_Nm": 0.15, "cycles_per_rev": 6.0, "phase_rad": 0.7},
        "gravity": {"amplitude_Nm": 0.2, "phase_rad": 0.5},
        "armature_inductance": {"inductance_H": 0.34 * 5e-3},
    }
    fast, ref = _engines(_with_effects(load_arm("trailer_arm"), {"forearm": rigid}))
    mv = _quintic(np.array([0.3, 0.0, -1.0]), np.array([0.32, 0.1, 0.2]), 0.6)
    _assert_same_run(fast.track(mv), ref.track(mv))
    spring = {"stiffness_Nm_per_rad": 0.5, "damping_Nm_s_per_rad": 1e-3}
    two = {"forearm": {"backlash": {"gap_rad": 0.8}}, "upper_arm": {"joint_compliance": spring}}
    fast, ref = _engines(_with_effects(load_arm("trailer_arm"), two))
    t = _grid(0.3, 1e-3)
    q0 = np.array([0.3, 0.0, -1.0])
    V = np.zeros((t.size, 3))
    V[:, 0] = _hold_voltage_joint1(fast, q0)
    V[:, 1] = np.where(t < 0.15, 12.0, -12.0)
    V[:, 2] = np.where(t < 0.1, 15.0, -15.0)
    r_fast, r_ref = fast.run_voltage(t, V, q0), ref.run_voltage(t, V, q0)
    n = fast.actuators.n
    for j in (1, 2):  # rotor and link apart: the two-body joints are simulated as such
        assert np.max(np.abs(r_fast.motor_angle_rad[:, j] - n[j] * r_fast.q[:, j])) > 0.1
    _assert_same_run(r_fast, r_ref)


def _soil(t: float, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
    """The mission's soil load as it was written before it had a tabulated form (a closure in
    planner.mission.cycle): 1.7 N·m on the spindle, 44.5 N against the vertical axis going
    down, both built up over the first 5 mm below q2 = 0.295 m."""
    out = np.zeros(3)
    f = -1.0 * (float(q[1]) - 0.295) / 0.005
    if f <= 0.0:
        return out
    f = min(f, 1.0)
    if -float(qd[1]) > 0.0:
        out[1] = 44.5 * f * math.tanh(-float(qd[1]) / 1e-4)
    out[2] = -1.7 * f * math.tanh(float(qd[2]) / 1e-2)
    return out


def test_tabulated_load_is_the_mission_soil_load_and_runs_compiled() -> None:
    from planner.dynamics.loads import LoadTerm, TabulatedLoad
    from planner.mission.drilling import LoadSpec

    load = LoadSpec(torque_Nm=1.7, thrust_N=44.5, surface_q=0.295).external_load(3)
    assert isinstance(load, TabulatedLoad)
    rng = np.random.default_rng(7)
    q = np.column_stack([np.full(200, 0.1), rng.uniform(0.28, 0.30, 200), np.zeros(200)])
    qd = rng.normal(scale=[0.0, 1e-3, 5.0], size=(200, 3))
    closure = np.array([_soil(0.0, q[k], qd[k]) for k in range(200)])
    called = np.array([load(0.0, q[k], qd[k]) for k in range(200)])
    assert np.abs(closure).max() > 40.0
    np.testing.assert_allclose(called, closure, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(load.evaluate(np.zeros(200), q, qd), closure, rtol=1e-12, atol=1e-12)
    # drilling down 10 mm from just above the surface, with a time-tabulated extra torque
    ramp = LoadTerm(2, -0.4, time_knots_s=(0.2, 0.5), time_values=(0.0, 1.0))
    timed = TabulatedLoad(3, (*load.terms, ramp))
    fast, ref = _engines(load_arm("auger_arm"), external_load=timed)
    mv = _quintic(np.array([0.1, 0.297, 0.0]), np.array([0.1, 0.287, 4.0 * math.pi]), 1.0)
    r_fast, r_ref = fast.track(mv), ref.track(mv)
    assert r_fast.energy.external_work_J[2] < -1.0  # the soil took work from the spindle
    _assert_same_run(r_fast, r_ref)
    # a callable without a tabulated form runs in the Python engine, and says so
    sim = ArmSimulator(load_arm("auger_arm"), external_load=_soil)
    assert sim.engine == "python" and "TabulatedLoad" in sim.engine_reason
    with pytest.raises(InputError, match="compiled engine cannot"):
        ArmSimulator(load_arm("auger_arm"), external_load=_soil, engine="compiled")
    with pytest.raises(InputError, match="strictly increasing"):
        TabulatedLoad(3, (LoadTerm(0, 1.0, position_knots=(1.0, 0.0), position_values=(0, 1)),))


def test_compiled_engine_falls_back_for_other_structures() -> None:
    # a tilted trailer (gravity across the prismatic axis) has no closed form (B.22–B.24
    # assume a level trailer): the Python engine runs; the tool-tip positions of the compiled
    # engine's D-H chain are pinocchio's
    tilted = load_arm("trailer_arm", {"gravity_m_per_s2": [0.0, 1.0, -9.75]})
    sim = ArmSimulator(tilted)
    assert sim.engine == "python" and "closed-form" in sim.engine_reason
    fast = ArmSimulator(load_arm("trailer_arm"))
    q = np.random.default_rng(1).uniform(-1.0, 1.0, (50, 3))
    np.testing.assert_allclose(fast._tool_positions(q), fast.p_tool_in_base_m(q), atol=1e-12)
    with pytest.raises(InputError, match="engine"):
        ArmSimulator(load_arm("trailer_arm"), engine="fortran")
