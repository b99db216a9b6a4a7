"""Compliance in closed loop: the two-body fit to the measured frequency response
(:mod:`planner.ident.resonance`), and the diagnosis of a held-out compliant EMPS-like loop.

The logs here are simulated by a two-body closed loop written in this file from the equations of
motion (not :mod:`planner.ident.plant`), or by the independent held-out simulator in
``tests/heldout``; the sampled response is checked against scipy's own zero-order-hold
discretisation.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from heldout.cases import CASE_TABLE, draw_cases
from heldout.generate import write_case
from scipy.signal import cont2discrete

from planner.ident.description import load_logset
from planner.ident.resonance import resonance_screen, two_body_response
from planner.ident.verdict import diagnose_logset

FloatArray = np.ndarray


def _state_space(
    jm: float, jl: float, k: float, c: float, bm: float, bl: float
) -> tuple[FloatArray, FloatArray]:
    a = np.array(
        [
            [0.0, 1.0, 0.0, 0.0],
            [-k / jm, -(c + bm) / jm, k / jm, c / jm],
            [0.0, 0.0, 0.0, 1.0],
            [k / jl, c / jl, -k / jl, -(c + bl) / jl],
        ]
    )
    b = np.array([[0.0], [1.0 / jm], [0.0], [0.0]])
    return a, b


@pytest.mark.parametrize("sensor_on_motor", [True, False])
def test_two_body_response_is_the_zero_order_hold_equivalent(sensor_on_motor: bool) -> None:
    dt, mass, frac, f_r, zeta, bm, bl = 0.002, 90.0, 0.3, 24.0, 0.07, 60.0, 40.0
    jm, jl = frac * mass, (1.0 - frac) * mass
    jr = jm * jl / mass
    w = 2.0 * math.pi * f_r
    a, b = _state_space(jm, jl, jr * w * w, 2.0 * zeta * jr * w, bm, bl)
    cmat = np.array([[1.0, 0.0, 0.0, 0.0]]) if sensor_on_motor else np.array([[0, 0, 1.0, 0]])
    ad, bd, cd, _, _ = cont2discrete((a, b, cmat, np.zeros((1, 1))), dt, method="zoh")
    freq = np.linspace(2.0, 200.0, 60)
    z = np.exp(2j * math.pi * freq * dt)
    h_ref = [complex((cd @ np.linalg.solve(zk * np.eye(4) - ad, bd))[0, 0]) for zk in z]
    h = two_body_response(freq, dt, mass, frac, f_r, zeta, bm, bl, sensor_on_motor=sensor_on_motor)
    np.testing.assert_allclose(np.abs(h), np.abs(np.array(h_ref)), rtol=5e-3)


def _closed_loop_logs(
    *,
    mass: float,
    motor_fraction: float,
    f_r: float,
    zeta: float,
    coulomb: float,
    viscous: float,
    load_share: float,
    sensor_on_motor: bool,
    seed: int,
    dt: float = 0.001,
) -> list[tuple[FloatArray, FloatArray]]:
    """(position, logged force) of an EMPS-like PD loop on two bodies and a spring-damper:
    trapezoid moves, steps of the reference and force pulses at the controller's output; a
    4096-count encoder on a 2.5 mm screw, drive noise the log does not hold. Semi-implicit
    Euler, 20 substeps per sample."""
    rng = np.random.default_rng(seed)
    jm, jl = motor_fraction * mass, (1.0 - motor_fraction) * mass
    jr = jm * jl / mass
    w = 2.0 * math.pi * f_r
    k, c = jr * w * w, 2.0 * zeta * jr * w
    quantum = 0.0025 / 4096
    gain, kp, kv = 35.0, 30.0, 140.0  # N/V, 1/s, V/(m/s): a 6 Hz loop on 90 kg
    n_sub = 20
    h = dt / n_sub
    runs = []
    for kind in ("trapezoid", "steps", "pulses", "trapezoid"):
        n = 4000
        t = np.arange(n) * dt
        if kind == "steps":
            ref = 0.01 * np.floor(t / 0.6) * rng.choice([-1.0, 1.0])
        else:
            v_max, acc = rng.uniform(0.1, 0.2), 1.0
            v = np.clip(np.minimum(t, 3.0 - t) * acc, 0.0, v_max) * (t < 3.0)
            ref = np.cumsum(v) * dt
        pulses = np.zeros(n)
        if kind == "pulses":
            for t0 in np.arange(0.3, 3.8, 0.25):
                a0 = round(t0 / dt)
                pulses[a0 : a0 + round(rng.uniform(0.01, 0.03) / dt)] = rng.uniform(2.0, 4.0) * (
                    rng.choice([-1.0, 1.0])
                )
        qm = vm = ql = vl = 0.0
        qs_prev = qf_prev = 0.0
        q_log, f_log = np.zeros(n), np.zeros(n)
        for i in range(n):
            q_sens = qm if sensor_on_motor else ql
            qs = math.floor(q_sens / quantum + 0.5) * quantum
            qf = 0.5 * (qs + qs_prev)
            v_est = (qf - qf_prev) / dt if i > 0 else 0.0
            qs_prev, qf_prev = qs, qf
            u = float(np.clip(kv * (kp * (ref[i] - qs) - v_est) + pulses[i], -10.0, 10.0))
            q_log[i], f_log[i] = qs, gain * u
            f_app = gain * (u + rng.normal(0.0, 0.01))
            for _ in range(n_sub):
                spring = k * (qm - ql) + c * (vm - vl)
                fm = (1.0 - load_share) * (coulomb * math.tanh(vm / 1e-4) + viscous * vm)
                fl = load_share * (coulomb * math.tanh(vl / 1e-4) + viscous * vl)
                vm += h * (f_app - spring - fm) / jm
                vl += h * (spring - fl) / jl
                qm += h * vm
                ql += h * vl
        runs.append((q_log, f_log))
    return runs


@pytest.mark.parametrize(
    ("f_r", "zeta", "frac", "share", "on_motor"),
    [
        (24.0, 0.07, 0.3, 0.5, True),  # the held-out EMPS-like case's ranges
        (16.0, 0.03, 0.5, 0.3, True),
        (28.0, 0.1, 0.3, 0.7, False),  # a load-side encoder: no anti-resonance
    ],
)
def test_resonance_screen_recovers_a_simulated_two_body_loop(
    f_r: float, zeta: float, frac: float, share: float, on_motor: bool
) -> None:
    mass, viscous = 90.0, 200.0
    runs = _closed_loop_logs(
        mass=mass,
        motor_fraction=frac,
        f_r=f_r,
        zeta=zeta,
        coulomb=20.0,
        viscous=viscous,
        load_share=share,
        sensor_on_motor=on_motor,
        seed=3,
    )
    # the rigid fit's mass is off (a two-body joint): the screen refits it
    found = resonance_screen(runs, 0.001, 1.1 * mass, viscous, 5.0, sensor_on_motor=on_motor)
    assert found
    best = found[0]
    assert best.frequency_hz == pytest.approx(f_r, rel=0.04)
    # the spectral window widens a narrow peak (a start: the output-error fit refines it)
    assert 0.5 <= best.damping_ratio / zeta <= 2.0
    assert best.mass == pytest.approx(mass, rel=0.08)
    if on_motor:  # the motor share shows in the anti-resonance only with the encoder there
        assert best.motor_fraction == pytest.approx(frac, abs=0.06)
    assert best.cost < 0.1 * best.rigid_cost


def test_resonance_screen_on_a_rigid_loop_removes_little() -> None:
    """A rigid joint (a spring far above the band) leaves nothing for two bodies to fit: the
    best fit's misfit stays near the rigid body's."""
    runs = _closed_loop_logs(
        mass=90.0,
        motor_fraction=0.3,
        f_r=2000.0,
        zeta=0.5,
        coulomb=20.0,
        viscous=200.0,
        load_share=0.5,
        sensor_on_motor=True,
        seed=4,
    )
    found = resonance_screen(runs, 0.001, 90.0, 200.0, 5.0)
    assert found
    assert found[0].cost > 0.3 * found[0].rigid_cost


COMPLIANCE_EMPS = 16  # EMPS-like force drive, position loop, motor-side encoder
SEED = 6174
"""Session 6's fresh seed on which main 5d454a3 answered `unexplained` (compliance's fit ended
at 148 Hz, truth 23.7 Hz), so the diagnosis test fails there."""


def test_compliance_in_an_emps_like_closed_loop_is_named_and_halves_the_gap(
    tmp_path: Path,
) -> None:
    assert CASE_TABLE[COMPLIANCE_EMPS][:4] == ("joint_compliance", "emps", "force", True)
    (case,) = draw_cases(SEED, [COMPLIANCE_EMPS])
    write_case(case, tmp_path, SEED)
    truth = json.loads((tmp_path / "truth" / f"{case.name}.json").read_text(encoding="utf-8"))
    ls = load_logset(tmp_path / "sets" / case.name / "description.yaml")
    v = diagnose_logset(ls, candidates=("compliance", "backlash"))
    assert v.verdict == "compliance", [(c.name, c.score, c.test_gap) for c in v.candidates]
    assert v.gap_after <= 0.5 * v.gap_before
    pars = {c.name: c.parameters for c in v.candidates}["compliance"]
    ep = truth["effect_params"]
    assert pars["frequency_hz"] == pytest.approx(ep["natural_hz"], rel=0.05)
    pl = truth["plant"]
    share = pl["J_motor_kg_m2"] / (pl["J_motor_kg_m2"] + pl["J_load_kg_m2"])
    assert pars["motor_fraction"] == pytest.approx(share, abs=0.05)
