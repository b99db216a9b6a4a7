"""The held-out simulator (tests/heldout/sim.py) against closed forms, so that a disagreement
between it and the project's identification can be blamed on the identification.

Tolerances: RK4 at 0.1 ms on plants with time constants ≥ 10 ms is accurate to ~1e-8 relative,
so the linear checks use 1e-6; dry-friction switching is exact to one substep of the input; the
energy balance is limited by the trapezoid rule on the sampled power (1e-4 at 0.1 ms samples).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from heldout.cases import CASE_TABLE, draw_cases
from heldout.generate import case_description
from heldout.sim import Controller, Friction, Plant, Sensor, simulate
from scipy.linalg import expm

RNG = np.random.default_rng(0)
KM, KB, RA = 0.0836, 0.0831, 0.34  # SEED table D.3 E-0642


def _rigid(**kw: object) -> Plant:
    base: dict[str, object] = dict(
        ratio=100.0,
        J_motor_kg_m2=1e-4,
        J_load_kg_m2=3e-4,
        friction_motor=Friction(),
        friction_load=Friction(),
        Km_Nm_per_A=KM,
        Kb_V_s_per_rad=KB,
        Ra_ohm=RA,
    )
    base.update(kw)
    return Plant(**base)  # type: ignore[arg-type]


def _run(plant: Plant, u: np.ndarray, ts: float = 1e-3, sensor: Sensor | None = None, **kw: object):
    return simulate(
        plant,
        sensor or Sensor(0),
        sample_period_s=ts,
        n_samples=u.size,
        rng=np.random.default_rng(1),
        command=u,
        **kw,  # type: ignore[arg-type]
    )


def test_voltage_step_is_the_first_order_response() -> None:
    """J·ω' = Km/Ra·V − (Fv + Km·Kb/Ra)·ω − Fc while moving: ω∞·(1 − e^{−t/τ})."""
    fc, fv, v = 0.05, 1e-3, 5.0
    p = _rigid(friction_motor=Friction.symmetric(fc, fv))
    u = np.full(1500, v)
    r = _run(p, u)
    b = fv + KM * KB / RA
    w_inf = (KM / RA * v - fc) / b
    tau = 4e-4 / b
    t = r.time_s
    np.testing.assert_allclose(
        r.omega_m_rad_per_s, w_inf * (1 - np.exp(-t / tau)), atol=1e-6 * w_inf
    )
    theta = w_inf * (t - tau * (1 - np.exp(-t / tau)))
    np.testing.assert_allclose(r.theta_m_rad, theta, atol=1e-6 * theta[-1])


def test_inductance_and_two_mass_match_the_matrix_exponential() -> None:
    """Linear plants (no dry friction, moving one way) against x(t) = e^{At}·x0 + ∫e^{As}B u."""
    L, k, c, fv = 3e-3, 40.0, 0.02, 2e-3
    jm, jl = 1e-4, 3e-4
    p = _rigid(
        La_H=L,
        coupling="spring",
        stiffness_Nm_per_rad=k,
        damping_Nm_s_per_rad=c,
        friction_motor=Friction.symmetric(0.0, fv),
        J_motor_kg_m2=jm,
        J_load_kg_m2=jl,
    )
    v = 6.0
    r = _run(p, np.full(800, v))
    # state (θm, ωm, θl, ωl, i)
    a = np.array(
        [
            [0, 1, 0, 0, 0],
            [-k / jm, -(c + fv) / jm, k / jm, c / jm, KM / jm],
            [0, 0, 0, 1, 0],
            [k / jl, c / jl, -k / jl, -c / jl, 0],
            [0, -KB / L, 0, 0, -RA / L],
        ]
    )
    b = np.array([0, 0, 0, 0, v / L])
    big = np.zeros((6, 6))
    big[:5, :5] = a
    big[:5, 5] = b
    for j in (50, 200, 799):
        x = expm(big * r.time_s[j])[:5, 5]
        got = [
            r.theta_m_rad[j],
            r.omega_m_rad_per_s[j],
            r.theta_l_rad[j],
            r.omega_l_rad_per_s[j],
            r.current_A[j],
        ]
        np.testing.assert_allclose(got, x, rtol=1e-6, atol=1e-9)


def test_energy_balance_of_a_driven_two_mass_joint() -> None:
    """∫V·i dt = ∫R·i² + ½L·i² + ½Jm·ωm² + ½Jl·ωl² + ½k·δ² + ∫(c·δ'² + Fv·ωm² + Fc·|ωm|) dt."""
    L, k, c, fv, fc = 2e-3, 30.0, 0.01, 1e-3, 0.04
    jm, jl = 1e-4, 3e-4
    p = _rigid(
        Kb_V_s_per_rad=KM,  # in SI Kb = Km (power conservation); the seed's differ by rounding
        La_H=L,
        coupling="spring",
        stiffness_Nm_per_rad=k,
        damping_Nm_s_per_rad=c,
        friction_motor=Friction.symmetric(fc, fv),
        J_motor_kg_m2=jm,
        J_load_kg_m2=jl,
    )
    ts = 1e-4
    n = 6000
    t = ts * np.arange(n)
    u = 4.0 + 2.0 * np.sin(2 * math.pi * 3 * t)  # one sense of motion: no stick
    r = _run(p, u, ts=ts)
    i, wm, wl = r.current_A, r.omega_m_rad_per_s, r.omega_l_rad_per_s
    assert np.all(wm[10:] > 0)
    d = r.theta_m_rad - r.theta_l_rad
    dd = wm - wl
    # u is held per sample; integrate the power with the held u over the sample (trapezoid on i)
    e_in = float(np.sum(u[:-1] * 0.5 * (i[:-1] + i[1:])) * ts)
    p_loss = RA * i**2 + c * dd**2 + fv * wm**2 + fc * np.abs(wm)
    e_loss = np.trapezoid(p_loss, dx=ts)
    e_store = (
        0.5 * L * i[-1] ** 2
        + 0.5 * jm * wm[-1] ** 2
        + 0.5 * jl * wl[-1] ** 2
        + 0.5 * k * d[-1] ** 2
    )
    assert abs(e_in - e_loss - e_store) < 2e-4 * e_in


def test_break_away_exactly_at_the_static_level() -> None:
    """A torque ramp a·t on a mass at rest: no motion while a·t ≤ Fs, motion right after."""
    fs = 0.2
    slope = 1.0  # N·m/s → the command ramps 1 V/s on a 1 N·m/V drive
    p = _rigid(
        input_kind="torque", drive_gain=1.0, ratio=1.0, friction_motor=Friction.symmetric(fs, 1e-3)
    )
    ts = 1e-3
    t = ts * np.arange(400)
    r = _run(p, slope * t, ts=ts, substep_s=1e-5)
    moving = np.flatnonzero(r.omega_m_rad_per_s != 0.0)
    # the command is held per sample: the first sample whose level exceeds Fs starts the
    # motion, seen moving at the next sample
    first_above = int(np.flatnonzero(slope * t > fs)[0])
    assert moving[0] == first_above + 1
    assert np.all(r.theta_m_rad[t < fs / slope] == 0.0)


def test_stribeck_holds_between_coulomb_and_static_and_runs_above() -> None:
    fc, fs = 0.1, 0.18
    fr = Friction(fc, fc, 0.02, 0.02, fs, fs, 5.0, 2.0)
    p = _rigid(input_kind="torque", drive_gain=1.0, ratio=1.0, friction_motor=fr)
    held = _run(p, np.full(500, 0.15))
    assert np.all(held.theta_m_rad == 0.0)
    runs = _run(p, np.full(500, 0.19))
    w = runs.omega_m_rad_per_s[-1]
    # steady speed where 0.19 = Fc + (Fs − Fc)·exp(−(w/ws)²) + Fv·w
    assert pytest.approx(fc + (fs - fc) * math.exp(-((w / 5.0) ** 2)) + 0.02 * w, rel=1e-6) == 0.19


def test_a_coasting_mass_stops_and_stays_stopped() -> None:
    """After the drive is cut, J·ω' = −Fc: stop at t = J·ω0/Fc, then exactly at rest."""
    fc = 0.05
    p = _rigid(
        input_kind="torque", drive_gain=1.0, ratio=1.0, friction_motor=Friction.symmetric(fc, 0.0)
    )
    u = np.zeros(1000)
    u[:100] = 0.25  # 0.1 s at 0.25 N·m
    r = _run(p, u)
    j = 4e-4
    w0 = (0.25 - fc) / j * 0.1
    t_stop = 0.1 + j * w0 / fc
    stopped = r.time_s > t_stop + 2e-3
    assert np.all(r.omega_m_rad_per_s[stopped] == 0.0)
    assert np.ptp(r.theta_m_rad[stopped]) == 0.0
    theta_stop = 0.5 * (0.25 - fc) / j * 0.1**2 + w0**2 / (2 * fc / j)
    assert r.theta_m_rad[-1] == pytest.approx(theta_stop, rel=1e-3)


def test_encoder_quantisation_step() -> None:
    p = _rigid(friction_motor=Friction.symmetric(0.02, 1e-3))
    r = _run(p, np.full(600, 0.6), sensor=Sensor(2000))
    q = 2 * math.pi / 2000
    counts = r.position / q
    np.testing.assert_allclose(counts, np.rint(counts), atol=1e-9)
    steps = np.unique(np.rint(np.diff(counts)))
    assert steps.min() >= 0 and 1 in steps  # slow start: single-count steps
    assert np.all(r.position <= r.theta_m_rad + 1e-12)
    assert np.all(r.theta_m_rad - r.position < q)


def test_pendulum_small_oscillation_period() -> None:
    """Unbalanced load, no friction: J·θ'' = −G·cos(θ/N + φ), ω² = G/(N·J) about q + φ = −π/2."""
    g, n, j = 0.3, 100.0, 4e-4
    phi = 0.4
    q_eq = -math.pi / 2 - phi
    p = _rigid(
        input_kind="torque", drive_gain=1.0, gravity="cosine", gravity_Nm=g, gravity_phase_rad=phi
    )
    r = _run(p, np.zeros(7000), theta0_rad=n * (q_eq + 0.01))
    x = r.theta_m_rad - n * q_eq
    cross = np.flatnonzero(np.sign(x[:-1]) != np.sign(x[1:]))
    t_cross = r.time_s[cross] - x[cross] / (x[cross + 1] - x[cross]) * 1e-3
    period = 2 * np.mean(np.diff(t_cross))
    assert period == pytest.approx(2 * math.pi / math.sqrt(g / (n * j)), rel=2e-3)


def test_backlash_dead_travel_equals_the_play() -> None:
    """Load held by its friction; a small motor torque crosses the gap and rests on the contact
    at a penetration τ/k: the motor travels play + τ/k each way."""
    play, k = 0.5, 200.0
    p = _rigid(
        input_kind="torque",
        drive_gain=1.0,
        ratio=1.0,
        coupling="backlash",
        backlash_rad=play,
        stiffness_Nm_per_rad=k,
        damping_Nm_s_per_rad=0.2,
        friction_motor=Friction.symmetric(0.0, 0.05),  # slow approach: a soft impact
        friction_load=Friction.symmetric(1.0, 0.0),
    )
    u = np.concatenate([np.full(600, 0.05), np.full(600, -0.05)])
    r = _run(p, u, substep_s=2e-5)
    assert np.all(r.theta_l_rad == 0.0)
    up, down = r.theta_m_rad[599], r.theta_m_rad[-1]
    assert up == pytest.approx(0.5 * play + 0.05 / k, rel=1e-3)
    assert up - down == pytest.approx(play + 2 * 0.05 / k, rel=1e-3)


def test_closed_loop_steady_state_under_a_constant_load() -> None:
    """PD (cascade) with a constant load G and no friction: kv·kp·e·b0 = G at rest; PI removes e."""
    g = 0.15
    ts = 1e-3
    kp, kv = 30.0, 0.2
    p = _rigid(input_kind="current", drive_gain=2.0, gravity="constant", gravity_Nm=g)
    b0 = KM * 2.0
    ref = np.zeros(4000)
    pd = simulate(
        p,
        Sensor(0),
        sample_period_s=ts,
        n_samples=ref.size,
        rng=RNG,
        reference=ref,
        controller=Controller(kp=kp, kv=kv, output_limit=10.0),
    )
    e_expected = g / (b0 * kv * kp)
    assert -pd.position[-1] == pytest.approx(e_expected, rel=1e-4)
    pid = simulate(
        p,
        Sensor(0),
        sample_period_s=ts,
        n_samples=ref.size,
        rng=RNG,
        reference=ref,
        controller=Controller(kp=kp, kv=kv, ki=60.0, output_limit=10.0),
    )
    assert abs(pid.position[-1]) < 1e-3 * e_expected


def test_speed_estimates_and_output_limit() -> None:
    """The controller's output on a known ramp: the two speed estimates and the limit."""
    p = _rigid(input_kind="torque", drive_gain=1.0, ratio=1.0, J_motor_kg_m2=1e3)  # barely moves
    ref = np.linspace(0.0, 1.0, 50)
    for est in ("two_sample_average", "backward_difference"):
        r = simulate(
            p,
            Sensor(0),
            sample_period_s=1e-3,
            n_samples=50,
            rng=RNG,
            reference=ref,
            controller=Controller(kp=2.0, kv=0.5, output_limit=0.4, speed_estimate=est),
        )
        assert np.max(np.abs(r.command)) == pytest.approx(0.4)
        assert np.all(np.abs(r.command) <= 0.4)


@pytest.mark.parametrize("index", range(len(CASE_TABLE)))
def test_every_case_is_drawn_and_described(index: int) -> None:
    """Each case draws and describes (no truth in the description), and the same seed draws
    the same parameters whether alone or in the sweep."""
    (case,) = draw_cases(3, [index])
    again = draw_cases(3)[index]
    assert case.effect_params == again.effect_params
    doc = case_description(case)
    text = repr(doc)
    assert case.effect not in text or case.effect == "none"
    assert "truth" not in text
    assert len(case.runs) >= 6
