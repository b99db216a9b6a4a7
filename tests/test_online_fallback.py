"""OnlineMotion's limits through casadi when the straight-line translation lacks an operation:
the same steps, only slower."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

import planner.trajectory.online as online
import planner.trajectory.online_codegen as codegen
import planner.trajectory.online_limits as online_limits
from planner.machines.loader import load_arm


def test_casadi_call_equals_the_translation() -> None:
    x = ca.SX.sym("x", 3)
    y = ca.SX.sym("y", 2)
    f = ca.Function("f", [x, y], [ca.vertcat(x[0] * y[1] - x[2], x[1] / (1 + y[0] ** 2)), x[2]])
    args = ([0.3, -1.2, 2.5], [0.7, -0.4])
    fast, slow = codegen.sx_to_python(f)(*args), codegen._casadi_call(f)(*args)
    assert len(fast) == len(slow) == 2
    for a, b in zip(fast, slow, strict=True):
        assert np.allclose(a, b, rtol=1e-12, atol=0.0)


def test_online_motion_falls_back_to_casadi(monkeypatch: pytest.MonkeyPatch) -> None:
    arm = load_arm("trailer_arm")
    q0 = np.array([0.2, -0.3, 0.4])
    goal = np.array([0.4, 0.2, 1.0])
    z = np.zeros(3)
    want = online.OnlineMotion(arm).step(q0, z, z, goal)

    def untranslatable(f: ca.Function) -> object:
        raise NotImplementedError("pretend an operation is missing")

    monkeypatch.setattr(online_limits, "sx_to_python", untranslatable)
    got = online.OnlineMotion(arm).step(q0, z, z, goal)
    for name in ("q", "qd", "qdd"):
        assert np.allclose(getattr(got, name), getattr(want, name), rtol=1e-9, atol=1e-12)
