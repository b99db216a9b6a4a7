"""The single-joint simulator against numbers worked by hand from the seed's model (6.31, 7.11)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from planner.machines import load_arm
from planner.sim.joint import JointParams, simulate_joint

DT = 1e-3


@pytest.fixture(scope="module")
def arm_params() -> dict[str, JointParams]:
    arm = load_arm("trailer_arm")
    return {j.name: JointParams.from_arm(arm, j.name) for j in arm.joints}


def _b_total(p: JointParams, sense: int) -> float:
    visc = p.viscous_pos_Nm_s_per_rad if sense > 0 else p.viscous_neg_Nm_s_per_rad
    return visc + p.Kb_V_s_per_rad * p.Km_Nm_per_A / p.Ra_ohm


@pytest.mark.parametrize("joint", ["upper_arm", "forearm"])
@pytest.mark.parametrize("volts", [9.0, -9.0, 4.0, -3.0])
def test_steady_state_speed_is_7_3(
    arm_params: dict[str, JointParams], joint: str, volts: float
) -> None:
    p = arm_params[joint]
    res = simulate_joint(p, np.full(3000, volts), DT)
    sense = 1 if volts > 0 else -1
    coulomb = p.coulomb_pos_Nm if sense > 0 else p.coulomb_neg_Nm
    # (7.3) at steady state: 0 = (Km/Ra)·V − η_f,s − (η_v,s + Kb·Km/Ra)·v
    v_ss = (p.Km_Nm_per_A / p.Ra_ohm * volts - coulomb) / _b_total(p, sense)
    assert res.motor_velocity_rad_per_s[-1] == pytest.approx(v_ss, rel=1e-9)


def test_coast_down_time_and_distance(arm_params: dict[str, JointParams]) -> None:
    p = arm_params["forearm"]
    w0 = 60.0
    res = simulate_joint(p, np.zeros(1500), DT, initial_velocity_rad_per_s=w0, substeps=16)
    b, fc, inertia = _b_total(p, 1), p.coulomb_pos_Nm, p.inertia_kg_m2
    # I·ω̇ = −Fc − b·ω  ⇒  stops at T = (I/b)·ln(1 + b·ω0/Fc), after (I/b)·ω0 − (Fc/b)·T
    t_stop = inertia / b * math.log(1.0 + b * w0 / fc)
    dist = inertia / b * w0 - fc / b * t_stop
    stopped = np.flatnonzero(res.motor_velocity_rad_per_s == 0.0)
    assert res.time_s[stopped[0]] == pytest.approx(t_stop, abs=1.5 * DT)
    assert res.motor_angle_rad[-1] == pytest.approx(dist, rel=2e-3)
    # stuck for good: no creep, no chatter
    assert np.all(res.motor_velocity_rad_per_s[stopped[0] :] == 0.0)
    assert np.all(res.motor_angle_rad[stopped[0] :] == res.motor_angle_rad[-1])


@pytest.mark.parametrize("joint", ["upper_arm", "forearm"])
def test_voltage_dead_band_per_sense(arm_params: dict[str, JointParams], joint: str) -> None:
    p = arm_params[joint]
    ra_km = p.Ra_ohm / p.Km_Nm_per_A
    v_up = max(p.stiction_Nm, p.coulomb_pos_Nm) * ra_km  # break-away voltage, + sense
    v_down = -max(p.stiction_Nm, -p.coulomb_neg_Nm) * ra_km
    for volts in (0.999 * v_up, 0.5 * v_up, 0.0, 0.5 * v_down, 0.999 * v_down):
        res = simulate_joint(p, np.full(500, volts), DT, initial_angle_rad=1.0)
        assert np.all(res.motor_angle_rad == 1.0), volts
        assert np.all(res.motor_velocity_rad_per_s == 0.0), volts
    assert simulate_joint(p, np.full(500, 1.01 * v_up), DT).motor_angle_rad[-1] > 0.0
    assert simulate_joint(p, np.full(500, 1.01 * v_down), DT).motor_angle_rad[-1] < 0.0
    # the steady-state line extrapolates to the Coulomb level at zero speed (7.4)
    for sense, coulomb in ((1, p.coulomb_pos_Nm), (-1, p.coulomb_neg_Nm)):
        v1, v2 = sense * 5.0, sense * 9.0
        s1 = simulate_joint(p, np.full(3000, v1), DT).motor_velocity_rad_per_s[-1]
        s2 = simulate_joint(p, np.full(3000, v2), DT).motor_velocity_rad_per_s[-1]
        intercept = v1 - s1 * (v2 - v1) / (s2 - s1)
        assert intercept == pytest.approx(coulomb * ra_km, rel=1e-9)


def test_shoulder_sinks_at_zero_volts_and_is_held_in_the_7_8_band(
    arm_params: dict[str, JointParams],
) -> None:
    p = arm_params["shoulder"]
    assert p.gravity_torque_Nm > p.stiction_Nm  # table 7.1: 171.14 > 119.93 oz-in
    res = simulate_joint(p, np.zeros(2000), DT, initial_angle_rad=300.0)
    sink = (-p.gravity_torque_Nm - p.coulomb_neg_Nm) / _b_total(p, -1)
    assert sink < 0.0
    assert res.motor_velocity_rad_per_s[-1] == pytest.approx(sink, rel=1e-9)
    ra_km = p.Ra_ohm / p.Km_Nm_per_A
    # (7.8): η_fs + TR·G = (Km/Ra)·V_A for up; the lower edge holds it against gravity
    v_a_up = (p.gravity_torque_Nm + p.stiction_Nm) * ra_km
    v_a_down = (p.gravity_torque_Nm - p.stiction_Nm) * ra_km
    assert v_a_down > 0.0  # a positive voltage is needed to hold the shoulder
    for volts in np.linspace(1.0001 * v_a_down, 0.9999 * v_a_up, 7):
        held = simulate_joint(p, np.full(400, volts), DT, initial_angle_rad=300.0)
        assert np.all(held.motor_angle_rad == 300.0), volts
    assert simulate_joint(p, np.full(400, 0.99 * v_a_down), DT).motor_angle_rad[-1] < 0.0
    assert simulate_joint(p, np.full(400, 1.01 * v_a_up), DT).motor_angle_rad[-1] > 0.0


def test_energy_balance_within_one_percent(arm_params: dict[str, JointParams]) -> None:
    p = arm_params["shoulder"]
    volts = np.concatenate(
        [
            np.full(300, 16.0),
            np.full(200, 5.0),
            np.full(300, -6.0),
            np.zeros(300),
            np.full(200, 12.0),
        ]
    )
    r = simulate_joint(p, volts, DT, initial_angle_rad=200.0)
    w = r.motor_velocity_rad_per_s
    w_next = np.append(w[1:], w[-1])[:-1]
    w_now = w[:-1]
    v = volts[:-1]
    km, kb, ra = p.Km_Nm_per_A, p.Kb_V_s_per_rad, p.Ra_ohm

    def trap(f_now: np.ndarray, f_next: np.ndarray) -> float:
        return float(np.sum(0.5 * (f_now + f_next)) * DT)

    # each sample holds its voltage: i(t) = (V_k − Kb·ω(t))/Ra over the interval
    e_in = trap(v * (v - kb * w_now) / ra, v * (v - kb * w_next) / ra)
    e_r = trap((v - kb * w_now) ** 2 / ra, (v - kb * w_next) ** 2 / ra)

    def friction_power(x: np.ndarray) -> np.ndarray:
        pos = (p.coulomb_pos_Nm + p.viscous_pos_Nm_s_per_rad * x) * x
        neg = (p.coulomb_neg_Nm + p.viscous_neg_Nm_s_per_rad * x) * x
        return np.where(x > 0, pos, np.where(x < 0, neg, 0.0))

    e_f = trap(friction_power(w_now), friction_power(w_next))
    kinetic = 0.5 * p.inertia_kg_m2 * (w[-1] ** 2 - w[0] ** 2)
    potential = p.gravity_torque_Nm * (r.motor_angle_rad[-1] - r.motor_angle_rad[0])
    # back-EMF power Kb·i·ω becomes mechanical power Km·i·ω
    mech_in = km / kb * (e_in - e_r)
    assert e_f > 0.0 and abs(potential) > 0.1 * e_f
    assert mech_in == pytest.approx(e_f + kinetic + potential, rel=0.01)


def test_effects_validate_and_inductance_lags(arm_params: dict[str, JointParams]) -> None:
    p = arm_params["forearm"]
    with pytest.raises(Exception, match="unknown effect"):
        p.replace(effects={"magic": {}})
    with pytest.raises(Exception, match="needs parameters"):
        p.replace(effects={"stribeck": {"excess_Nm": 0.1}})
    lag = p.replace(effects={"armature_inductance": {"inductance_H": 0.34 * 5e-3}})
    volts = np.full(400, 9.0)
    fast = simulate_joint(p, volts, DT)
    slow = simulate_joint(lag, volts, DT)
    # same steady speed, reached later; the current rises as 1 − exp(−t·Ra/La) at stall
    assert slow.motor_velocity_rad_per_s[-1] == pytest.approx(fast.motor_velocity_rad_per_s[-1])
    assert slow.motor_angle_rad[-1] < fast.motor_angle_rad[-1]
    assert slow.current_A[1] == pytest.approx(9.0 / 0.34 * (1 - math.exp(-DT / 5e-3)), rel=0.02)


def test_measured_outputs_are_quantised_and_seeded(arm_params: dict[str, JointParams]) -> None:
    p = arm_params["forearm"]
    a = simulate_joint(p, np.full(300, 6.0), DT, voltage_noise_V=0.02, seed=3)
    b = simulate_joint(p, np.full(300, 6.0), DT, voltage_noise_V=0.02, seed=3)
    q = 2 * math.pi / 400
    counts = a.motor_angle_measured_rad / q
    assert np.allclose(counts, np.round(counts), atol=1e-6)
    assert np.all(np.abs(a.motor_angle_measured_rad - a.motor_angle_rad) < q + 1e-12)
    assert np.array_equal(a.voltage_measured_V, b.voltage_measured_V)
    assert np.std(a.voltage_measured_V - 6.0) == pytest.approx(0.02, rel=0.2)
