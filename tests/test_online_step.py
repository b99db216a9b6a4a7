"""The generated straight-line tests of ``OnlineMotion.step`` (tracking tolerance, limits'
region) decide exactly what the indexed loops they replace decide, edge values included: a
value exactly on the tolerance, one ulp beyond it, NaN, ±inf, −0.0, lists of another length."""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import pytest

from planner.trajectory.online_codegen import _follow_test, _region_test

Lists = tuple[list[float], list[float], list[float]]


def _reference_track(
    state: Lists,
    sp: Lists,
    tol: list[float],
    ref: list[float],
    joints: list[tuple[int, float]],
    dt_s: float,
) -> int:
    """The loops of the step before they were generated (same comparisons, same order)."""
    n = len(sp[0])
    cur = state[0] + state[1] + state[2]
    s = sp[0] + sp[1] + sp[2]
    if cur != s:
        for i in range(3 * n):
            if not abs(cur[i] - s[i]) <= tol[i]:
                return 0
    for i, dist in joints:
        d = s[i] - ref[i]
        if d > dist or -d > dist:
            return 2
    for i, dist in joints:
        d = s[i] + s[n + i] * dt_s - ref[i]
        if d > dist or -d > dist:
            return 3
    return 1


def _edge_values(rng: np.random.Generator, s: float, t: float) -> float:
    """A value near ``s`` at the tolerance ``t``'s edges, or a special one."""
    return float(
        rng.choice(
            [
                s,
                s + t,
                s - t,
                math.nextafter(s + t, math.inf),
                math.nextafter(s - t, -math.inf),
                s + 0.5 * t,
                s - 3.0 * t,
                math.nan,
                math.inf,
                -math.inf,
                -0.0,
            ]
        )
    )


@pytest.mark.parametrize("n", [1, 2, 3, 4])
def test_generated_tracking_and_region_tests_equal_the_loops(n: int) -> None:
    rng = np.random.default_rng(n)
    dt_s = 1e-3
    made: dict[tuple[tuple[int, float], ...], tuple[Callable[..., int], Callable[..., bool]]] = {}
    for trial in range(2000):
        joints = [(j, float(rng.choice([0.005, 0.02]))) for j in range(n) if rng.random() < 0.7]
        key = tuple(joints)
        if key not in made:
            made[key] = (_follow_test(n, joints, dt_s), _region_test(joints))
        track, leaves = made[key]
        sp_q, sp_v, sp_a = (rng.normal(0.0, 1.0, n).tolist() for _ in range(3))
        sp = (sp_q, sp_v, sp_a)
        tol = rng.choice([0.0, 1e-4, 1e-2], 3 * n).tolist()
        flat = [x for row in sp for x in row]
        state = (
            flat
            if trial % 7 == 0  # exact feedback
            else [
                _edge_values(rng, s, t) if rng.random() < 0.3 else s
                for s, t in zip(flat, tol, strict=True)
            ]
        )
        ql, vl, al = state[:n], state[n : 2 * n], state[2 * n :]
        # the configuration of the limits: near the set point, at the refresh distance's edge
        ref = [
            q - float(rng.choice([0.0, 0.005, 0.02, -0.02, 0.019])) * float(rng.random() < 0.5)
            for q in sp[0]
        ]
        expected = _reference_track((ql, vl, al), sp, tol, ref, joints, dt_s)
        assert track(ql, vl, al, sp, tol, ref) == expected
        now = any(abs(ql[i] - ref[i]) > d for i, d in joints)
        assert leaves(ql, ref) == now


def test_a_state_of_another_length_is_a_value_error() -> None:
    track = _follow_test(3, [(1, 0.02)], 1e-3)
    sp = ([0.0] * 3, [0.0] * 3, [0.0] * 3)
    with pytest.raises(ValueError):
        track([0.0] * 4, [0.0] * 3, [0.0] * 3, sp, [1.0] * 9, [0.0] * 3)
    with pytest.raises(ValueError):
        track([0.0] * 3, [0.0] * 2, [0.0] * 3, sp, [1.0] * 9, [0.0] * 3)


def test_states_of_other_shapes_are_flattened_or_refused_as_before() -> None:
    """An (n, 1) or (1, n) array or a list is taken as its n values (the same set points as 1-D
    arrays), an array of another size or a 0-d one is an InputError, on the first step and
    later."""
    from planner.errors import InputError
    from planner.machines.loader import load_arm
    from planner.trajectory.online import OnlineMotion

    arm = load_arm("trailer_arm")
    flat, shaped = OnlineMotion(arm), OnlineMotion(arm)
    lo = np.maximum([j.lower.v for j in arm.joints], -6.0)
    hi = np.minimum([j.upper.v for j in arm.joints], 6.0)
    q, goal = lo + 0.3 * (hi - lo), lo + 0.7 * (hi - lo)
    z = np.zeros(arm.dof)
    a = flat.step(q, z, z, goal)
    b = shaped.step(q[:, None], z[None, :], z.tolist(), goal[:, None])  # type: ignore[arg-type]
    rng = np.random.default_rng(5)
    for k in range(300):
        noise = rng.normal(0.0, 1e-5, (3, arm.dof)) * (k % 3 != 0)
        a = flat.step(a.q + noise[0], a.qd + noise[1], a.qdd + noise[2], goal)
        b = shaped.step(
            (b.q + noise[0])[:, None],
            list(b.qd + noise[1]),  # type: ignore[arg-type]
            (b.qdd + noise[2])[None, :],
            goal[None, :],
        )
        assert np.array_equal(a.q, b.q) and np.array_equal(a.qd, b.qd)
        assert a.resynced == b.resynced
    for bad in (np.zeros(arm.dof + 1), np.zeros((2, arm.dof)), np.array(0.0)):
        with pytest.raises(InputError):
            shaped.step(bad, b.qd, b.qdd, goal)
        with pytest.raises(InputError):
            OnlineMotion(arm).step(bad, z, z, goal)
