"""Closed-loop windows of a two-body model (:func:`planner.ident.plant.simulate_loop_windows`):
a restart from the measured body's state keeps the hidden deflection, as the open-loop windows
do; a spring restarted relaxed rings."""

from __future__ import annotations

import math

import numpy as np

from planner.ident.plant import LoopParams, PlantParams, simulate_loop_windows, simulate_plant


def _two_body() -> tuple[PlantParams, LoopParams, np.ndarray, float]:
    mass, frac, f_r, zeta = 90.0, 0.3, 24.0, 0.05
    jr = frac * (1.0 - frac) * mass
    w = 2.0 * math.pi * f_r
    p = PlantParams(
        mass=mass,
        coulomb_pos=20.0,
        coulomb_neg=20.0,
        viscous_pos=150.0,
        viscous_neg=150.0,
        stiction=20.0,
        effects={
            "compliance": {
                "stiffness": jr * w * w,
                "damping": 2.0 * zeta * jr * w,
                "motor_fraction": frac,
                "load_friction_share": 0.5,
            }
        },
    )
    loop = LoopParams(
        cascade=True,
        kp=30.0,
        kd_or_kv=140.0,
        ki=0.0,
        two_sample_average=False,
        output_limit=10.0,
        gain=35.0,
        quantum=0.0,
    )
    dt = 0.001
    t = np.arange(3000) * dt
    ref = np.cumsum(np.clip(np.minimum(t, 2.5 - t), 0.0, 0.15) * (t < 2.5)) * dt
    return p, loop, ref, dt


def test_one_window_is_the_whole_run() -> None:
    p, loop, ref, dt = _two_body()
    ext = np.zeros_like(ref)
    whole = simulate_plant(p, dt, reference=ref, excitation=ext, loop=loop)
    one = simulate_loop_windows(
        p, dt, ref, ext, loop, np.zeros(1, dtype=np.int64), np.zeros(1), np.zeros(1)
    )
    np.testing.assert_array_equal(one.force_cmd, whole.force_cmd)
    np.testing.assert_array_equal(one.position, whole.position)


def test_restarts_at_the_true_state_keep_the_deflection() -> None:
    """Restarted every 0.1 s from the sensed body's own simulated state, the windows follow the
    whole run (the controller's speed estimate restarts at the true speed: small differences);
    restarted as separate runs (both bodies together, the spring relaxed) they ring."""
    p, loop, ref, dt = _two_body()
    ext = np.zeros_like(ref)
    whole = simulate_plant(p, dt, reference=ref, excitation=ext, loop=loop)
    starts = np.arange(0, ref.size, 100, dtype=np.int64)
    q0s, v0s = whole.position[starts], whole.speed[starts]
    kept = simulate_loop_windows(p, dt, ref, ext, loop, starts, q0s, v0s)
    relaxed = np.concatenate(
        [
            simulate_plant(
                p,
                dt,
                reference=ref[a : a + 100],
                excitation=ext[a : a + 100],
                loop=loop,
                q0=float(q),
                v0=float(v),
            ).force_cmd
            for a, q, v in zip(starts, q0s, v0s, strict=True)
        ]
    )
    err_kept = float(np.sqrt(np.mean((kept.force_cmd - whole.force_cmd) ** 2)))
    err_relaxed = float(np.sqrt(np.mean((relaxed - whole.force_cmd) ** 2)))
    scale = float(np.sqrt(np.mean(whole.force_cmd**2)))
    assert err_kept < 0.02 * scale
    assert err_relaxed > 5.0 * err_kept
