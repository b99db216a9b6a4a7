"""The speed paths of plan_move give the same answers as the reference paths they replace."""

from __future__ import annotations

import numpy as np
import pytest

from planner.dynamics import ActuatorSet, RigidBody
from planner.machines.loader import load_arm
from planner.trajectory import api, plan_move


@pytest.mark.parametrize("name", ["trailer_arm", "auger_arm"])
def test_inverse_model_closed_form_equals_pinocchio_rnea(
    name: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    arm = load_arm(name)
    rigid = RigidBody(arm, payload_kg=3.0)
    act = ActuatorSet(arm)
    rng = np.random.default_rng(4)
    T = 200
    lo = np.maximum([j.lower.v for j in arm.joints], -3.0)
    hi = np.minimum([j.upper.v for j in arm.joints], 3.0)
    q = rng.uniform(lo, hi, size=(T, arm.dof))
    qd = rng.normal(size=(T, arm.dof))
    qdd = rng.normal(size=(T, arm.dof))
    t = np.arange(T, dtype=np.float64) * 1e-3
    assert api.closed_form_packed(rigid)[0] is not None  # the fast path is the one tested
    volt, cur = api.inverse_model(rigid, act, t, q, qd, qdd)
    monkeypatch.setattr(api, "closed_form_packed", lambda _rigid: (None, "forced"))
    volt_ref, cur_ref = api.inverse_model(rigid, act, t, q, qd, qdd)
    np.testing.assert_allclose(cur, cur_ref, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(volt, volt_ref, rtol=1e-9, atol=1e-8)


def test_screened_shape_search_is_exact_where_it_counts() -> None:
    """The screening solves only rank candidates: the plan's duration is an exact solve, and a
    shaped path is kept only when that exact solve beats the straight line."""
    arm = load_arm("trailer_arm")
    res = plan_move(arm, [0.1, -0.5, -1.0], [0.5, 0.4, 1.2], verify=False)
    info = res.extra["path"]
    assert info["search_solves"] <= api.SHAPE_BUDGET + 4
    if info["shape"] == "shaped":
        assert info["shaped_duration_s"] < info["straight_line_duration_s"] * (1 - 1e-3)
        line = plan_move(arm, [0.1, -0.5, -1.0], [0.5, 0.4, 1.2], verify=False, path_shape="line")
        assert res.duration_s < line.duration_s
