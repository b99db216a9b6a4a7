"""Geometric joint-space paths q(s) for time parametrisation.

A path is a function of a scalar path parameter s ∈ [0, S]. Here s is chosen so that it reads as
"seconds at the joint speed limits": each piece between waypoints is as long as the slowest joint
would take at its limit (``max_j |Δq_j| / scale_j``). toppra then works with ṡ of order 1, which
keeps its numbers well conditioned for any mix of prismatic (m) and revolute (rad) joints.

Paths implement toppra's ``AbstractGeometricPath`` interface (``__call__(s, order)``, ``dof``,
``path_interval``, ``waypoints``), so they can be handed to toppra directly; they do not derive
from it, because importing toppra costs ≈ 0.7 s (it loads matplotlib.pyplot and
scipy.interpolate's whole tree) and the default engine does not need it.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from planner.errors import InputError
from planner.machines.schema import ArmModel

if TYPE_CHECKING:  # imported where a path has via points: scipy.interpolate costs ~0.4 s
    from scipy.interpolate import CubicSpline

__all__ = [
    "JointPath",
    "ShapedPath",
    "as_joint_vector",
    "check_joint_limits",
    "check_path_limits",
    "joint_path",
    "joints_for_tool_points",
]

FloatArray = NDArray[np.float64]
PathPositions = float | Sequence[float] | FloatArray
"""Path parameter(s) s: a scalar or a series (K,), in [0, length_s]."""

_LIMIT_TOL = 1e-9


def as_joint_vector(arm: ArmModel, q: Sequence[float] | FloatArray, name: str) -> FloatArray:
    """``q`` as a float array of shape (n,), in joint units (m|rad).

    Raises:
        InputError: wrong number of values or a value that is not finite.
    """
    v = np.asarray(q, dtype=float).reshape(-1)
    if v.shape != (arm.dof,):
        raise InputError(
            f"{name} must have {arm.dof} values (one per joint: "
            f"{', '.join(j.name for j in arm.joints)}), got {v.shape[0]}"
        )
    bad = [arm.joints[i].name for i in range(arm.dof) if not np.isfinite(v[i])]
    if bad:
        raise InputError(f"{name}: joint {bad[0]} is not a finite number")
    return v


def check_joint_limits(arm: ArmModel, q: FloatArray, name: str) -> None:
    """Raise if a joint vector lies outside the travel limits.

    Raises:
        InputError: naming the joint, the value and the limit it exceeds.
    """
    for i, j in enumerate(arm.joints):
        lo, hi = j.lower.v, j.upper.v
        if q[i] < lo - _LIMIT_TOL or q[i] > hi + _LIMIT_TOL:
            side, lim = ("lower", lo) if q[i] < lo else ("upper", hi)
            raise InputError(
                f"{name}: joint {j.name} = {q[i]:.6g} {j.unit} is beyond its {side} limit "
                f"{lim:.6g} {j.unit}",
                f"choose a value in [{lo:.6g}, {hi:.6g}] {j.unit}",
            )


class JointPath:
    """A joint-space path through waypoints: a straight line (two waypoints) or a natural cubic
    spline (three or more), parametrised by s ∈ [0, S].

    Args:
        waypoints: joint waypoints, shape (K, n), m|rad, K ≥ 2, consecutive ones distinct.
        scale: per-joint speed used to measure path length, shape (n,), joint units per second
            (the joint speed limits); s advances by ``max_j |Δq_j| / scale_j`` per piece.
    """

    def __init__(self, waypoints: FloatArray, scale: FloatArray) -> None:
        wp = np.asarray(waypoints, dtype=float)
        if wp.ndim != 2 or wp.shape[0] < 2:
            raise InputError("a path needs at least two waypoints")
        sc = np.asarray(scale, dtype=float)
        steps = np.max(np.abs(np.diff(wp, axis=0)) / sc, axis=1)
        if np.any(steps <= 0.0):
            k = int(np.argmin(steps))
            raise InputError(
                f"waypoints {k} and {k + 1} are the same joint position",
                "remove the repeated via point",
            )
        self._wp = wp
        self._knots = np.concatenate([[0.0], np.cumsum(steps)])
        self._spline: CubicSpline | None = None
        if wp.shape[0] > 2:
            from scipy.interpolate import CubicSpline

            # Natural end conditions (q'' = 0): q' stays non-zero at the ends, so the speed
            # limits x ≤ (v/|q'|)² stay finite everywhere on the path.
            self._spline = CubicSpline(self._knots, wp, axis=0, bc_type="natural")

    @property
    def dof(self) -> int:
        """Number of joints."""
        return int(self._wp.shape[1])

    @property
    def path_interval(self) -> FloatArray:
        """[0, S], the range of the path parameter."""
        return np.array([0.0, float(self._knots[-1])])

    @property
    def length_s(self) -> float:
        """S, the path length in seconds at the joint speed limits."""
        return float(self._knots[-1])

    @property
    def waypoints(self) -> FloatArray:
        """Waypoints, shape (K, n), m|rad."""
        return self._wp.copy()

    @property
    def knots(self) -> FloatArray:
        """Path parameter at each waypoint, shape (K,)."""
        return self._knots.copy()

    @property
    def is_line(self) -> bool:
        """True for a straight line (two waypoints)."""
        return self._spline is None

    def __call__(self, path_positions: PathPositions, order: int = 0) -> FloatArray:
        """q(s) (order 0), q'(s) (1) or q''(s) (2); shape (n,) for a scalar s, (len(s), n)."""
        s = np.asarray(path_positions, dtype=float)
        scalar = s.ndim == 0
        s1 = np.clip(np.atleast_1d(s), 0.0, self.length_s)
        if self._spline is not None:
            out = np.asarray(self._spline(s1, order), dtype=float)
        else:
            d = (self._wp[1] - self._wp[0]) / self.length_s
            if order == 0:
                out = self._wp[0] + s1[:, None] * d
            elif order == 1:
                out = np.broadcast_to(d, (s1.size, self.dof)).copy()
            else:
                out = np.zeros((s1.size, self.dof))
        return out[0] if scalar else out


class ShapedPath(JointPath):
    """A monotone per-joint re-timing of the straight line from ``q_from`` to ``q_to``:
    q_i(s) = q_from_i + Δ_i·φ_i(σ), σ = s/S, with

        φ_i(σ) = σ + c_i·σ(1 − σ) + d_i·sin(2πσ)/(2π).

    φ_i(0) = 0, φ_i(1) = 1 and φ_i' = 1 + c_i(1 − 2σ) + d_i·cos(2πσ) > 0 when
    |c_i| + |d_i| < 1, so each joint moves one way only and stays between its endpoints (inside
    its travel limits), like the OCP's paths. c_i > 0 moves joint i early, c_i < 0 late;
    d_i > 0 makes it start and end slowly and catch up in the middle (so that it does not take
    the torque a slower joint needs to speed up and to stop), d_i < 0 the reverse. c = d = 0 is
    the straight line. S is the straight line's length (:class:`JointPath`).

    Args:
        q_from, q_to: endpoints, shape (n,), m|rad.
        scale: joint speed limits, shape (n,) (as :class:`JointPath`).
        shape: (c, d), shape (2, n).

    Raises:
        InputError: coefficients of the wrong shape or with |c_i| + |d_i| ≥ 1.
    """

    def __init__(
        self, q_from: FloatArray, q_to: FloatArray, scale: FloatArray, shape: FloatArray
    ) -> None:
        super().__init__(np.vstack([q_from, q_to]), scale)
        cd = np.asarray(shape, dtype=float)
        if cd.shape != (2, self.dof) or not np.all(np.abs(cd[0]) + np.abs(cd[1]) < 1.0):
            raise InputError(
                f"path shape must be (c, d) with {self.dof} values each and |c| + |d| < 1"
            )
        self.shape = cd
        self._delta = self._wp[1] - self._wp[0]

    @property
    def is_line(self) -> bool:
        """True only when every coefficient is 0."""
        return bool(np.all(self.shape == 0.0))

    def __call__(self, path_positions: PathPositions, order: int = 0) -> FloatArray:
        """q(s), q'(s) or q''(s) (order 0, 1, 2); shape (n,) for a scalar s, (len(s), n)."""
        s = np.asarray(path_positions, dtype=float)
        scalar = s.ndim == 0
        S = self.length_s
        u = (np.clip(np.atleast_1d(s), 0.0, S) / S)[:, None]
        c, d = self.shape[0][None, :], self.shape[1][None, :]
        w = 2.0 * np.pi * u
        if order == 0:
            phi = u + c * u * (1.0 - u) + d * np.sin(w) / (2.0 * np.pi)
            out = self._wp[0] + self._delta * phi
        elif order == 1:
            out = self._delta * (1.0 + c * (1.0 - 2.0 * u) + d * np.cos(w)) / S
        else:
            out = self._delta * (-2.0 * c - 2.0 * np.pi * d * np.sin(w)) / S**2
        return out[0] if scalar else out


def joint_path(
    arm: ArmModel,
    q_from: FloatArray,
    q_to: FloatArray,
    via: Sequence[Sequence[float] | FloatArray] | FloatArray | None,
    scale: FloatArray,
) -> JointPath:
    """The path from ``q_from`` through ``via`` (shape (V, n), m|rad) to ``q_to``; every point is
    checked against the travel limits, and so is the spline between them.

    Raises:
        InputError: a point or the path between them outside the limits; repeated points.
    """
    q0 = as_joint_vector(arm, q_from, "from")
    q1 = as_joint_vector(arm, q_to, "to")
    check_joint_limits(arm, q0, "from")
    check_joint_limits(arm, q1, "to")
    pts = [q0]
    for k, v in enumerate(via if via is not None else []):
        qv = as_joint_vector(arm, v, f"via[{k}]")
        check_joint_limits(arm, qv, f"via[{k}]")
        pts.append(qv)
    pts.append(q1)
    path = JointPath(np.vstack(pts), scale)
    check_path_limits(arm, path)
    return path


def check_path_limits(arm: ArmModel, path: JointPath, samples: int = 400) -> None:
    """Raise if the path leaves the travel limits anywhere (``samples`` points plus the knots).

    Raises:
        InputError: naming the joint, where along the path, and the limit.
    """
    s = np.union1d(np.linspace(0.0, path.length_s, samples), path.knots)
    q = path(s)
    lo = np.array([j.lower.v for j in arm.joints])
    hi = np.array([j.upper.v for j in arm.joints])
    bad = (q < lo - _LIMIT_TOL) | (q > hi + _LIMIT_TOL)
    if bad.any():
        k, i = np.argwhere(bad)[0]
        j = arm.joints[int(i)]
        side, lim = ("lower", lo[i]) if q[k, i] < lo[i] else ("upper", hi[i])
        frac = s[k] / path.length_s
        raise InputError(
            f"the spline through the via points takes joint {j.name} to {q[k, i]:.6g} {j.unit}, "
            f"beyond its {side} limit {lim:.6g} {j.unit}, {100 * frac:.0f} % along the path",
            "move the via points away from the limit or add one where the spline overshoots",
        )


def joints_for_tool_points(
    arm: ArmModel,
    p_tool_in_base_m: FloatArray,
    q_start: FloatArray,
) -> FloatArray:
    """Joint waypoints that put the tool tip on each point, shape (K, n), m|rad.

    Uses the arm's inverse kinematics (``planner.dynamics.kinematics``) and, where a point has
    several solutions (the trailer arm's two elbows), the one closest to the previous waypoint in
    the speed-scaled joint metric, starting from ``q_start`` (shape (n,)); so consecutive points
    stay on one elbow branch whenever they can.

    Args:
        p_tool_in_base_m: tool-tip points in the base frame, shape (K, 3), m.
        q_start: joint position the move starts from, shape (n,), m|rad.

    Raises:
        InputError: a point outside the workspace or reachable only outside the joint limits.
    """
    from planner.dynamics import kinematics  # imported here: only tool-space paths need it

    pts = np.asarray(p_tool_in_base_m, dtype=float).reshape(-1, 3)
    prev = as_joint_vector(arm, q_start, "start")
    out = []
    for k, p in enumerate(pts):
        try:
            sols = kinematics.inverse_kinematics(arm, p)
        except InputError as exc:
            raise InputError(f"tool point {k} {p.tolist()} m: {exc.message}", exc.hint) from exc
        qs = [np.asarray(s.q, dtype=float).reshape(-1) for s in sols]
        if not qs:
            raise InputError(f"tool point {k} {p.tolist()} m has no inverse-kinematics solution")
        best = min(qs, key=lambda q: float(np.sum((q - prev) ** 2)))
        check_joint_limits(arm, best, f"tool point {k}")
        out.append(best)
        prev = best
    return np.vstack(out)
