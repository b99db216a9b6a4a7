"""Forward and inverse kinematics and Jacobians of the arms (seed 5.3, 8.3).

Three structures, recognised from the joint types, the modified D-H rows and the tool tip:

- ``"trailer"`` (table 5.1: rows (0, 0, d1, 0), (l1, 180°, 0, θ2), (l2, 0, 0, θ3), tool tip
  [l3, 0, l4] in frame {3}): forward kinematics (5.8), inverse kinematics (5.14)–(5.27) with
  both elbow solutions (the ± of 5.16), Jacobians (5.31) in the base frame and (5.32) in the
  tool frame.
- ``"auger"`` (table 8.1: rows (0, 0, d1, 0), (l1, 90°, d2, 0), (0, 0, −l3, θ3), tool tip
  [0, 0, −l4]): forward kinematics (8.6), inverse kinematics (8.8) with the tool-tip offset
  (d2 = l3 + l4 − Py), Jacobians from (8.6) and (8.10). The tip's x is always l1.
- ``"generic"``: any other serial chain of modified D-H rows; forward kinematics and Jacobians
  from the chain, inverse kinematics by damped least squares.

Joint vectors q: shape (n,), in joint order, m for prismatic and rad for revolute joints.
Positions: metres in the base frame {0}. The tool frame has frame {n}'s orientation, at the tip.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from planner.errors import InputError
from planner.machines.schema import ArmModel

__all__ = [
    "ForwardKinematics",
    "IKSolution",
    "JointLimitError",
    "KinematicsError",
    "Structure",
    "UnreachableTargetError",
    "auger_spindle_angle",
    "dh_transform",
    "forward_kinematics",
    "inverse_kinematics",
    "jacobian",
    "kinematic_structure",
    "tool_positions",
]

FloatArray = NDArray[np.float64]
Structure = Literal["trailer", "auger", "generic"]
_STRUCT_TOL = 1e-12
_LIMIT_TOL = 1e-9


# --------------------------------------------------------------------------- errors


class KinematicsError(InputError):
    """A tool-tip target the arm cannot take.

    Attributes:
        target_m: the target tool-tip position in the base frame, shape (3,), m.
        reason: a short machine-readable reason ("outside_workspace", "joint_limit",
            "x_fixed", "no_convergence").
    """

    def __init__(self, target_m: FloatArray, reason: str, message: str, hint: str = "") -> None:
        self.target_m = np.asarray(target_m, dtype=float).copy()
        self.reason = reason
        where = np.array2string(self.target_m, precision=6, separator=", ")
        super().__init__(f"tool-tip target {where} m: {message}", hint)


class UnreachableTargetError(KinematicsError):
    """The target is outside the arm's geometric workspace.

    Attributes:
        bound: which bound it violates ("outer radius l2 + l3", "inner radius |l2 − l3|",
            "x = l1", "numeric search").
        distance_m: how far outside that bound the target is, m (> 0).
    """

    def __init__(
        self,
        target_m: FloatArray,
        reason: str,
        bound: str,
        distance_m: float,
        message: str,
        hint: str = "",
    ) -> None:
        self.bound = bound
        self.distance_m = float(distance_m)
        super().__init__(target_m, reason, message, hint)


class JointLimitError(KinematicsError):
    """The target is reachable, but only with a joint beyond its travel.

    Attributes:
        joint: name of the (first) offending joint.
        side: "lower" or "upper".
        value: the joint value the target needs (m|rad).
        limit: that joint's limit (m|rad).
        violations: one line per solution and offending joint.
    """

    def __init__(
        self,
        target_m: FloatArray,
        joint: str,
        side: str,
        value: float,
        limit: float,
        violations: list[str],
    ) -> None:
        self.joint = joint
        self.side = side
        self.value = float(value)
        self.limit = float(limit)
        self.violations = list(violations)
        super().__init__(
            target_m,
            "joint_limit",
            "reachable only outside the joint limits: " + "; ".join(violations),
            "move the target, or override the joint's lower/upper limit in a model file of your "
            "own if the machine really travels further",
        )


# --------------------------------------------------------------------------- results


@dataclass(frozen=True)
class ForwardKinematics:
    """Where the arm is for one joint vector.

    Attributes:
        q: the joint vector, shape (n,), m|rad.
        p_tool_in_base_m: tool tip in the base frame, shape (3,), m.
        T_base_from_tool: pose of the tool frame (frame {n}'s axes, at the tip), shape (4, 4).
        T_base_from_joint: pose of each joint frame {1}..{n}, shape (n, 4, 4), m.
    """

    q: FloatArray
    p_tool_in_base_m: FloatArray
    T_base_from_tool: FloatArray
    T_base_from_joint: FloatArray


@dataclass(frozen=True)
class IKSolution:
    """One inverse-kinematics solution.

    Attributes:
        q: joint vector, shape (n,), m|rad; revolute angles are shifted by whole turns into
            their limits where possible (and otherwise left in (−π, π]).
        elbow: +1 or −1, the sign taken in (5.16) (sign of θ3) for the trailer arm; 0 where the
            structure has no elbow choice.
        within_limits: every joint within its travel.
        violations: one line per joint outside its travel (empty when within limits).
        method: "5.14-5.27", "8.8" or "damped_least_squares".
        residual_m: |FK(q) − target|, m.
    """

    q: FloatArray
    elbow: int
    within_limits: bool
    violations: tuple[str, ...] = field(default_factory=tuple)
    method: str = ""
    residual_m: float = 0.0


# --------------------------------------------------------------------------- structure


def dh_transform(a_m: float, alpha_rad: float, d_m: float, theta_rad: float) -> FloatArray:
    """Homogeneous transform of one modified D-H row (here, not in rigid_body, so that
    kinematics needs no pinocchio), ``T_prev_from_this``, shape (4, 4)."""
    ca, sa = np.cos(alpha_rad), np.sin(alpha_rad)
    ct, st = np.cos(theta_rad), np.sin(theta_rad)
    return np.array(
        [
            [ct, -st, 0.0, a_m],
            [st * ca, ct * ca, -sa, -sa * d_m],
            [st * sa, ct * sa, ca, ca * d_m],
            [0.0, 0.0, 0.0, 1.0],
        ]
    )


def _rows(arm: ArmModel) -> list[tuple[float, float, float, float]]:
    return [(j.dh.a_m.v, j.dh.alpha_rad.v, j.dh.d_m.v, j.dh.theta_rad.v) for j in arm.joints]


def _zero(x: float) -> bool:
    return abs(x) <= _STRUCT_TOL


def _angle_is(x: float, target: float) -> bool:
    return abs(math.sin(x - target)) <= _STRUCT_TOL and math.cos(x - target) > 0.0


def kinematic_structure(arm: ArmModel) -> Structure:
    """Which closed forms apply: "trailer" (table 5.1 layout), "auger" (table 8.1) or
    "generic"."""
    return _geometry(arm).structure


def _detect_structure(arm: ArmModel) -> Structure:
    types = "".join("P" if j.type == "prismatic" else "R" for j in arm.joints)
    tip = arm.tool.tip_m.vec
    if len(arm.joints) != 3:
        return "generic"
    r0, r1, r2 = _rows(arm)
    base_ok = _zero(r0[0]) and _angle_is(r0[1], 0.0) and _zero(r0[2]) and _zero(r0[3])
    if not base_ok:
        return "generic"
    if (
        types == "PRR"
        and _angle_is(r1[1], math.pi)
        and _zero(r1[2])
        and _zero(r1[3])
        and _angle_is(r2[1], 0.0)
        and _zero(r2[2])
        and _zero(r2[3])
        and _zero(tip[1])
    ):
        return "trailer"
    if (
        types == "PPR"
        and _angle_is(r1[1], math.pi / 2)
        and _zero(r1[2])
        and _zero(r1[3])
        and _zero(r2[0])
        and _angle_is(r2[1], 0.0)
        and _zero(tip[0])
        and _zero(tip[1])
    ):
        return "auger"
    return "generic"


@dataclass(frozen=True)
class _Lengths:
    l1: float
    l2: float
    l3: float
    l4: float


@dataclass(frozen=True)
class _Geometry:
    """What the kinematics read from a description, gathered once per arm object."""

    structure: Structure
    rows: list[tuple[float, float, float, float]]
    prismatic: tuple[bool, ...]
    lower: FloatArray
    upper: FloatArray
    tip: FloatArray
    lengths: _Lengths


_CACHE: dict[int, tuple[ArmModel, _Geometry]] = {}


def _geometry(arm: ArmModel) -> _Geometry:
    # Descriptions are frozen; the cache holds the arm itself, so its id is not reused meanwhile.
    hit = _CACHE.get(id(arm))
    if hit is not None and hit[0] is arm:
        return hit[1]
    structure = _detect_structure(arm)
    geom = _Geometry(
        structure=structure,
        rows=_rows(arm),
        prismatic=tuple(j.type == "prismatic" for j in arm.joints),
        lower=np.array([j.lower.v for j in arm.joints]),
        upper=np.array([j.upper.v for j in arm.joints]),
        tip=np.asarray(arm.tool.tip_m.vec, dtype=float),
        lengths=_lengths_of(arm, structure),
    )
    if len(_CACHE) >= 64:
        _CACHE.pop(next(iter(_CACHE)))
    _CACHE[id(arm)] = (arm, geom)
    return geom


def _lengths(arm: ArmModel, structure: Structure) -> _Lengths:
    return _geometry(arm).lengths


def _lengths_of(arm: ArmModel, structure: Structure) -> _Lengths:
    if structure == "generic":
        return _Lengths(0.0, 0.0, 0.0, 0.0)
    r = _rows(arm)
    tip = arm.tool.tip_m.vec
    if structure == "trailer":  # (5.6): tip [l3, 0, l4] in frame {3}
        return _Lengths(l1=r[1][0], l2=r[2][0], l3=tip[0], l4=tip[2])
    # (8.6): row 3 d = −l3, tip [0, 0, −l4]
    return _Lengths(l1=r[1][0], l2=0.0, l3=-r[2][2], l4=-tip[2])


def _qvec(arm: ArmModel, q: FloatArray | list[float], name: str = "q") -> FloatArray:
    v = np.asarray(q, dtype=float)
    if v.shape[-1:] != (arm.dof,):
        raise InputError(f"{name} must have {arm.dof} values (joint order), got shape {v.shape}")
    if not np.all(np.isfinite(v)):
        raise InputError(f"{name} must be finite, got {v.tolist()}")
    return v


# --------------------------------------------------------------------------- forward


def _chain(arm: ArmModel, q: FloatArray) -> FloatArray:
    """Joint frames {1}..{n} in {0}, shape (n, 4, 4)."""
    geom = _geometry(arm)
    out = np.empty((arm.dof, 4, 4))
    T = np.eye(4)
    for i, (prismatic, (a, alpha, d, theta)) in enumerate(
        zip(geom.prismatic, geom.rows, strict=True)
    ):
        if prismatic:
            T = T @ dh_transform(a, alpha, d + q[i], theta)
        else:
            T = T @ dh_transform(a, alpha, d, theta + q[i])
        out[i] = T
    return out


def _tip_transform(arm: ArmModel) -> FloatArray:
    T = np.eye(4)
    T[:3, 3] = _geometry(arm).tip
    return T


def forward_kinematics(arm: ArmModel, q: FloatArray | list[float]) -> ForwardKinematics:
    """Tool-tip position and frames for joint vector ``q`` (shape (n,), m|rad).

    The tip position is the seed's closed form for the trailer arm (5.8) and the auger arm (8.6),
    the D-H chain otherwise; the frames always come from the chain (5.5, 8.4).
    """
    qv = _qvec(arm, q).reshape(-1)
    frames = _chain(arm, qv)
    T_tool = frames[-1] @ _tip_transform(arm)
    structure = kinematic_structure(arm)
    if structure != "generic":
        T_tool[:3, 3] = tool_positions(arm, qv)
    return ForwardKinematics(
        q=qv,
        p_tool_in_base_m=T_tool[:3, 3].copy(),
        T_base_from_tool=T_tool,
        T_base_from_joint=frames,
    )


def tool_positions(arm: ArmModel, q: FloatArray | list[float]) -> FloatArray:
    """Tool-tip positions for many joint vectors at once.

    Args:
        q: joint vectors, shape (..., n), m|rad.

    Returns:
        Tool tips in the base frame, shape (..., 3), m: (5.8), (8.6) or the D-H chain.
    """
    qv = _qvec(arm, q)
    structure = kinematic_structure(arm)
    if structure == "trailer":
        L = _lengths(arm, structure)
        t2, t23 = qv[..., 1], qv[..., 1] + qv[..., 2]
        return np.stack(
            [
                L.l1 + L.l2 * np.cos(t2) + L.l3 * np.cos(t23),
                -L.l2 * np.sin(t2) - L.l3 * np.sin(t23),
                qv[..., 0] - L.l4,
            ],
            axis=-1,
        )
    if structure == "auger":
        L = _lengths(arm, structure)
        return np.stack(
            [np.full(qv.shape[:-1], L.l1), L.l3 + L.l4 - qv[..., 1], qv[..., 0]], axis=-1
        )
    flat = qv.reshape(-1, arm.dof)
    tip = np.append(_geometry(arm).tip, 1.0)
    pts = np.array([(_chain(arm, row)[-1] @ tip)[:3] for row in flat])
    return pts.reshape((*qv.shape[:-1], 3))


# --------------------------------------------------------------------------- Jacobians


def jacobian(
    arm: ArmModel, q: FloatArray | list[float], frame: Literal["base", "tool"] = "base"
) -> FloatArray:
    """Linear Jacobian of the tool tip, shape (3, n): ṗ = J q̇ (m/s per m/s|rad/s).

    Args:
        q: joint vector, shape (n,), m|rad.
        frame: "base" gives ⁰J (5.31; from 8.6 for the auger arm), "tool" gives it in the tool
            frame (frame {n}'s axes): (5.32), (8.10).
    """
    if frame not in ("base", "tool"):
        raise InputError(f"frame must be 'base' or 'tool', got {frame!r}")
    qv = _qvec(arm, q).reshape(-1)
    structure = kinematic_structure(arm)
    if structure == "trailer":
        L = _lengths(arm, structure)
        s2, c2 = math.sin(qv[1]), math.cos(qv[1])
        s3, c3 = math.sin(qv[2]), math.cos(qv[2])
        s23, c23 = math.sin(qv[1] + qv[2]), math.cos(qv[1] + qv[2])
        if frame == "base":  # (5.31)
            return np.array(
                [
                    [0.0, -L.l2 * s2 - L.l3 * s23, -L.l3 * s23],
                    [0.0, -L.l2 * c2 - L.l3 * c23, -L.l3 * c23],
                    [1.0, 0.0, 0.0],
                ]
            )
        return np.array(  # (5.32)
            [[0.0, L.l2 * s3, 0.0], [0.0, L.l3 + L.l2 * c3, L.l3], [-1.0, 0.0, 0.0]]
        )
    if structure == "auger":
        if frame == "base":  # derivative of (8.6): p = [l1, l3 + l4 − d2, d1]
            return np.array([[0.0, 0.0, 0.0], [0.0, -1.0, 0.0], [1.0, 0.0, 0.0]])
        s3, c3 = math.sin(qv[2]), math.cos(qv[2])
        return np.array([[s3, 0.0, 0.0], [c3, 0.0, 0.0], [0.0, 1.0, 0.0]])  # (8.10)
    frames = _chain(arm, qv)
    p = (frames[-1] @ np.append(arm.tool.tip_m.vec, 1.0))[:3]
    J = np.empty((3, arm.dof))
    for i, j in enumerate(arm.joints):
        z, o = frames[i][:3, 2], frames[i][:3, 3]
        J[:, i] = z if j.type == "prismatic" else np.cross(z, p - o)
    if frame == "tool":
        return frames[-1][:3, :3].T @ J
    return J


# --------------------------------------------------------------------------- inverse


def auger_spindle_angle(R_base_from_tool: FloatArray) -> float:
    """θ3 of the auger arm from the tool frame's orientation (8.8): atan2(r31, r32), rad.

    Args:
        R_base_from_tool: rotation of frame {3} (= tool frame) in {0}, shape (3, 3) or (4, 4).
    """
    R = np.asarray(R_base_from_tool, dtype=float)
    return math.atan2(float(R[2, 0]), float(R[2, 1]))


def _wrap(angle: float, lo: float, hi: float, near: float) -> float:
    """``angle`` shifted by whole turns into [lo, hi] (the one nearest ``near``), else into
    (−π, π]."""
    two_pi = 2.0 * math.pi
    k_lo = math.ceil((lo - _LIMIT_TOL - angle) / two_pi)
    k_hi = math.floor((hi + _LIMIT_TOL - angle) / two_pi)
    if k_lo <= k_hi:
        k_near = round((near - angle) / two_pi)
        k = min(max(k_near, k_lo), k_hi)
        return angle + k * two_pi
    return math.atan2(math.sin(angle), math.cos(angle))


def _violations(arm: ArmModel, q: FloatArray) -> list[tuple[str, str, float, float, str]]:
    geom = _geometry(arm)
    if np.all(q >= geom.lower - _LIMIT_TOL) and np.all(q <= geom.upper + _LIMIT_TOL):
        return []
    out = []
    for j, v in zip(arm.joints, q, strict=True):
        lo, hi = j.lower.v, j.upper.v
        if v < lo - _LIMIT_TOL:
            out.append((j.name, "lower", float(v), lo, f"{lo - v:.6g} {j.unit} below"))
        elif v > hi + _LIMIT_TOL:
            out.append((j.name, "upper", float(v), hi, f"{v - hi:.6g} {j.unit} above"))
    return out


def _describe(arm: ArmModel, name: str, side: str, value: float, limit: float, by: str) -> str:
    unit = arm.joint(name).unit
    return f"{name} would be at {value:.6g} {unit}, {by} its {side} limit {limit:.6g} {unit}"


def _solution(
    arm: ArmModel, q: FloatArray, target: FloatArray, elbow: int, method: str
) -> IKSolution:
    bad = _violations(arm, q)
    residual = float(np.linalg.norm(tool_positions(arm, q) - target))
    return IKSolution(
        q=q,
        elbow=elbow,
        within_limits=not bad,
        violations=tuple(_describe(arm, *b) for b in bad),
        method=method,
        residual_m=residual,
    )


def _near(arm: ArmModel, q_seed: FloatArray | None, i: int) -> float:
    if q_seed is not None:
        return float(q_seed[i])
    j = arm.joints[i]
    return 0.5 * (j.lower.v + j.upper.v) if not j.continuous else 0.0


def _ik_trailer(
    arm: ArmModel, p: FloatArray, q_seed: FloatArray | None, tol_m: float
) -> list[IKSolution]:
    L = _lengths(arm, "trailer")
    px, py, pz = (float(x) for x in p)
    d1 = pz + L.l4  # (5.14)
    r = math.hypot(px - L.l1, py)
    outer, inner = L.l2 + L.l3, abs(L.l2 - L.l3)
    if r > outer + tol_m:
        raise UnreachableTargetError(
            p,
            "outside_workspace",
            "outer radius l2 + l3",
            r - outer,
            f"it is {r:.6g} m from joint 2's axis, {r - outer:.6g} m beyond the arm's reach "
            f"l2 + l3 = {outer:.6g} m",
            "bring the target closer to the column (the tool-tip circle around joint 2's axis)",
        )
    if r < inner - tol_m:
        raise UnreachableTargetError(
            p,
            "outside_workspace",
            "inner radius |l2 − l3|",
            inner - r,
            f"it is {r:.6g} m from joint 2's axis, {inner - r:.6g} m inside the unreachable "
            f"core of radius |l2 − l3| = {inner:.6g} m",
            "move the target further from joint 2's axis",
        )
    g2 = px**2 + py**2 + L.l1**2 - L.l2**2 - L.l3**2 - 2.0 * px * L.l1  # (5.18)
    g1 = math.sqrt(max(4.0 * L.l2**2 * L.l3**2 - g2**2, 0.0))  # (5.17)
    sols: list[IKSolution] = []
    for elbow in (1, -1):
        th3 = elbow * math.atan2(g1, g2)  # (5.16)
        q1, q2 = L.l2 + L.l3 * math.cos(th3), L.l3 * math.sin(th3)  # (5.21)
        th2 = math.atan2(-py, px - L.l1) - math.atan2(q2, q1)  # (5.27)
        lo, hi = _geometry(arm).lower, _geometry(arm).upper
        q = np.array(
            [
                d1,
                _wrap(th2, lo[1], hi[1], _near(arm, q_seed, 1)),
                _wrap(th3, lo[2], hi[2], _near(arm, q_seed, 2)),
            ]
        )
        if sols and np.allclose(q, sols[0].q, rtol=0.0, atol=1e-12):
            break  # on the workspace boundary the two elbows coincide
        sols.append(_solution(arm, q, p, elbow, "5.14-5.27"))
    return sols


def _ik_auger(
    arm: ArmModel, p: FloatArray, q_seed: FloatArray | None, tol_m: float
) -> list[IKSolution]:
    L = _lengths(arm, "auger")
    px, py, pz = (float(x) for x in p)
    if abs(px - L.l1) > tol_m:
        raise UnreachableTargetError(
            p,
            "x_fixed",
            "x = l1",
            abs(px - L.l1),
            f"the auger arm's tool tip always has x = l1 = {L.l1:.6g} m (8.6), the target has "
            f"x = {px:.6g} m ({abs(px - L.l1):.6g} m off)",
            "set the target's x to l1: the arm reaches other x only by moving the vehicle",
        )
    theta3 = float(q_seed[2]) if q_seed is not None else 0.0  # position leaves θ3 free
    q = np.array([pz, L.l3 + L.l4 - py, theta3])  # (8.8) with the tool-tip offset l4
    return [_solution(arm, q, p, 0, "8.8")]


def _dls(
    arm: ArmModel,
    p: FloatArray,
    seeds: list[FloatArray],
    lo: FloatArray,
    hi: FloatArray,
    tol_m: float,
    max_iter: int = 200,
) -> tuple[FloatArray, float]:
    """Damped least squares from each seed in turn, q kept in [lo, hi]: (best q, its error)."""
    best_q, best_err = seeds[0], math.inf
    lam = 1e-3
    for q0 in seeds:
        q = np.clip(np.array(q0, dtype=float), lo, hi)
        for _ in range(max_iter):
            e = p - tool_positions(arm, q)
            err = float(np.linalg.norm(e))
            if err < best_err:
                best_q, best_err = q.copy(), err
            if err <= tol_m * 1e-3:
                break
            J = jacobian(arm, q)
            dq = J.T @ np.linalg.solve(J @ J.T + lam**2 * np.eye(3), e)
            q = np.clip(q + dq, lo, hi)
        if best_err <= tol_m * 1e-3:
            break
    return best_q, best_err


def _ik_numeric(
    arm: ArmModel, p: FloatArray, q_seed: FloatArray | None, tol_m: float
) -> list[IKSolution]:
    lo = np.array([j.lower.v for j in arm.joints])
    hi = np.array([j.upper.v for j in arm.joints])
    cont = np.array([j.continuous for j in arm.joints])
    span_lo, span_hi = np.where(cont, -math.pi, lo), np.where(cont, math.pi, hi)
    rng = np.random.default_rng(0)  # fixed: the same target always gives the same answer
    seeds = [q_seed] if q_seed is not None else []
    seeds.append(0.5 * (span_lo + span_hi))
    seeds += list(rng.uniform(span_lo, span_hi, size=(8, arm.dof)))
    q, err = _dls(arm, p, seeds, lo, hi, tol_m)
    if err > tol_m:
        # Not within the limits: is it reachable at all? (then the caller names the joint)
        free = np.full(arm.dof, np.inf)
        q_free, err_free = _dls(arm, p, seeds, -free, free, tol_m)
        if err_free > tol_m:
            raise UnreachableTargetError(
                p,
                "no_convergence",
                "numeric search",
                err_free,
                f"no joint vector reaches it: the closest found is {err_free:.6g} m away "
                "(damped least squares from several starts, limits ignored)",
                "move the target into the arm's workspace",
            )
        q = q_free
    q = q.copy()
    for i, j in enumerate(arm.joints):
        if j.type == "revolute" and not j.continuous:
            q[i] = _wrap(q[i], j.lower.v, j.upper.v, _near(arm, q_seed, i))
    return [_solution(arm, q, p, 0, "damped_least_squares")]


def inverse_kinematics(
    arm: ArmModel,
    p_tool_in_base_m: FloatArray | list[float],
    *,
    q_seed: FloatArray | list[float] | None = None,
    within_limits_only: bool = True,
    tol_m: float = 1e-6,
) -> list[IKSolution]:
    """Joint vectors that put the tool tip at ``p_tool_in_base_m``.

    Args:
        p_tool_in_base_m: target tool tip in the base frame, shape (3,), m.
        q_seed: shape (n,), m|rad: which whole turn to pick for revolute joints (nearest), the
            auger arm's free spindle angle θ3 (position does not fix it; default 0), and the
            starting point of the numeric search for generic arms.
        within_limits_only: return only solutions within the joint limits (and raise if there is
            none); off, return every solution with ``within_limits`` telling.
        tol_m: how far outside the workspace a target may lie and still count as on its
            boundary (the trailer arm's radii, the auger arm's x = l1), and the numeric search's
            position tolerance, m.

    Returns:
        The solutions: both elbows (+1 first) for the trailer arm (one on the workspace boundary),
        one for the auger arm and for generic arms.

    Raises:
        UnreachableTargetError: outside the workspace, saying which bound and how far.
        JointLimitError: reachable only with a joint outside its travel, naming it and the limit.
    """
    p = np.asarray(p_tool_in_base_m, dtype=float).reshape(-1)
    if p.shape != (3,) or not np.all(np.isfinite(p)):
        raise InputError(f"p_tool_in_base_m must be 3 finite numbers (m), got {p.tolist()}")
    if not (math.isfinite(tol_m) and tol_m > 0.0):
        raise InputError(f"tol_m must be > 0, got {tol_m}")
    seed = None if q_seed is None else _qvec(arm, q_seed, "q_seed").reshape(-1)
    structure = kinematic_structure(arm)
    if structure == "trailer":
        sols = _ik_trailer(arm, p, seed, tol_m)
    elif structure == "auger":
        sols = _ik_auger(arm, p, seed, tol_m)
    else:
        sols = _ik_numeric(arm, p, seed, tol_m)
    if not within_limits_only:
        return sols
    good = [s for s in sols if s.within_limits]
    if good:
        return good
    first = _violations(arm, sols[0].q)[0]
    lines: list[str] = []
    for s in sols:
        label = f"elbow {s.elbow:+d}: " if s.elbow else ""
        lines.extend(label + v for v in s.violations)
    raise JointLimitError(p, first[0], first[1], first[2], first[3], lines)
