"""How visible a hidden effect is, judged with the simulator's true states (no tool involved).

The nominal inverse model of the issue (motor side)::

    τ_nom = J·ω' + Fv±·ω + Fc±·sign(ω) + offset

is fitted by least squares to the drive torque the description implies (the logged command times
the described gain, the known back-EMF removed) on the true motor speed and acceleration of every
moving sample of every run. What it cannot explain, relative to the drive torque's RMS, is the
effect's signature with perfect states: a lower bound on what any tool working from the nominal
structure must find. On ``none`` sets it is the input noise alone (the reference level); an
effect close to that level is one no tool can be asked to name.
"""

from __future__ import annotations

import numpy as np

from .cases import Case
from .sim import Record

__all__ = ["unexplained_torque_ratio"]


def unexplained_torque_ratio(case: Case, records: list[Record]) -> float:
    """RMS of the nominal fit's residual torque / RMS of the drive torque (moving samples)."""
    rig = case.rig
    rows: list[np.ndarray] = []
    rhs: list[np.ndarray] = []
    ts = case.sample_period_s
    for rec in records:
        # per sample interval: the held command against the mean acceleration and mid speed
        w0, w1 = rec.omega_m_rad_per_s[:-1], rec.omega_m_rad_per_s[1:]
        acc = (w1 - w0) / ts
        w = 0.5 * (w0 + w1)
        u = rec.command[:-1]
        if case.input_kind == "voltage":
            tau = rig.Km / rig.Ra * (u - rig.Kb * w)
        elif case.input_kind == "current":
            tau = rig.Km * case.drive_gain * u
        else:
            tau = case.drive_gain * u / rig.ratio
        moving = (w0 * w1 > 0) & (np.abs(w) > 1e-3 * max(float(np.max(np.abs(w))), 1e-9))
        if not np.any(moving):
            continue
        wp, wn = np.where(w > 0, w, 0.0), np.where(w < 0, w, 0.0)
        sp, sn = (w > 0).astype(float), -(w < 0).astype(float)
        a = np.column_stack([acc, wp, wn, sp, sn, np.ones_like(w)])
        rows.append(a[moving])
        rhs.append(tau[moving])
    if not rows:
        return float("nan")
    a_all, b_all = np.vstack(rows), np.concatenate(rhs)
    theta, *_ = np.linalg.lstsq(a_all, b_all, rcond=None)
    res = b_all - a_all @ theta
    return float(np.sqrt(np.mean(res**2)) / np.sqrt(np.mean(b_all**2)))
