"""The seed's closed-form arm dynamics, symbolically in CasADi (for the optimiser).

Two structures are covered, recognised from the joint types and the modified D-H rows:

- ``"PRR"``, the trailer manipulator (table 5.1): a prismatic joint along z1, then two revolute
  joints whose axes are parallel to it (α1 ∈ {0°, 180°}, α2 = 0°), gravity along the prismatic
  axis. Joint forces (B.22)–(B.24), with the M22 term of (6.2)/(B.23) (+2 l2 xc3 C3 − 2 l2 yc3 S3;
  (C.14) is garbled) and the Coriolis term −2 m3 l2 (xc3 S3 + yc3 C3) θ̇2 θ̇3 in τ2 as (B.23) has it
  ((6.4) misplaces it in row 3).
- ``"PPR"``, the auger arm (table 8.1): two prismatic joints with perpendicular axes (cos α1 = 0),
  then a revolute joint coaxial with the second one (α2 = 0°). (8.11)–(8.13) hold when the centre
  of mass of link 3 (with tool and payload) lies on the spindle axis. Written here in the general
  form that reduces to them then: with c = (xc3, yc3) the off-axis centre, e the direction of
  joint 1 in frame {2} and R(θ3) the rotation about z3,
  ``M13 = m3 eᵀR(θ3)[−yc3, xc3]``, ``M33 = I3,33 + m3(xc3² + yc3²)``,
  ``h1 = m3 eᵀR(θ3)[−xc3, −yc3] θ̇3²``, and gravity in any direction
  (``G = −[m123 gᵀz1, m23 gᵀz2, m3 g2ᵀR(θ3)[−yc3, xc3]]``, which is (8.13) for g along −z2).

Link 3's parameters are the composite of link 3, the tool and the payload (a point mass at the
tool tip): mass summed, centre of mass the mass-weighted mean, inertia about that centre by the
parallel-axis theorem. ``I_{i,33}`` is the zz inertia about the link's centre of mass, frame {i}
axes, as in (B.13). Joint units: m for prismatic joints, rad for revolute ones; forces N, torques
N·m. The motors' reflected inertia is not included (as in B.22–B.24); add it for (6.29).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Literal

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from planner.dynamics.rigid_body import dh_transform, inertia_matrix, resolve_payload_kg
from planner.errors import InputError
from planner.machines.schema import ArmModel

__all__ = [
    "ClosedFormDynamics",
    "ClosedFormParams",
    "LinkParameters",
    "casadi_dynamics",
    "closed_form_params",
    "composite_last_link",
    "resolve_payload_kg",
]

FloatArray = NDArray[np.float64]
Structure = Literal["PRR", "PPR"]
_TOL = 1e-9


@dataclass(frozen=True)
class LinkParameters:
    """Rigid-body parameters of one link in its joint frame {i}.

    Attributes:
        mass_kg: mass, kg.
        com_m: centre of mass in frame {i}, shape (3,), m, [x, y, z].
        inertia_com_kg_m2: inertia about the centre of mass, frame {i} axes, shape (3, 3), kg·m².
    """

    mass_kg: float
    com_m: FloatArray
    inertia_com_kg_m2: FloatArray

    @property
    def izz_about_axis_kg_m2(self) -> float:
        """Inertia about the joint axis z_i: I_zz + m (xc² + yc²), kg·m²."""
        x, y = float(self.com_m[0]), float(self.com_m[1])
        return float(self.inertia_com_kg_m2[2, 2]) + self.mass_kg * (x * x + y * y)


def _link(mass: float, com: list[float], six: list[float]) -> LinkParameters:
    return LinkParameters(
        mass_kg=float(mass),
        com_m=np.asarray(com, dtype=float),
        inertia_com_kg_m2=inertia_matrix(six),
    )


def composite_last_link(arm: ArmModel, payload_kg: float | None = None) -> LinkParameters:
    """The last link with the tool and the payload (point mass at the tool tip) as one body.

    Mass summed; centre the mass-weighted mean (the link's own centre if all masses are zero);
    inertia about that centre, last-joint axes: Σ (I_k + m_k (|r_k|² E − r_k r_kᵀ)),
    r_k = c_k − c (parallel-axis theorem).
    """
    m_pay = resolve_payload_kg(arm, payload_kg)
    last = arm.joints[-1].link
    tool = arm.tool
    parts = [
        _link(last.mass_kg.v, last.com_m.vec, last.inertia_kg_m2.vec),
        _link(tool.mass_kg.v, tool.com_m.vec, tool.inertia_kg_m2.vec),
        _link(m_pay, tool.tip_m.vec, [0.0] * 6),
    ]
    m = sum(p.mass_kg for p in parts)
    if m <= 0.0:
        return LinkParameters(0.0, parts[0].com_m.copy(), np.zeros((3, 3)))
    c = sum((p.mass_kg * p.com_m for p in parts), np.zeros(3)) / m
    inertia = np.zeros((3, 3))
    for p in parts:
        r = p.com_m - c
        inertia += p.inertia_com_kg_m2 + p.mass_kg * (float(r @ r) * np.eye(3) - np.outer(r, r))
    return LinkParameters(float(m), c, inertia)


@dataclass(frozen=True)
class ClosedFormParams:
    """The numbers the closed forms use (SI), with the structure they belong to.

    Attributes:
        structure: "PRR" (B.22–B.24) or "PPR" (8.11–8.13, generalised to an off-axis link 3).
        links: the three links' parameters; the third is the composite of link 3 + tool + payload.
        l2_m: a of D-H row 3 (the seed's l2; PRR only, 0 for PPR).
        theta3_offset_rad: constant θ of D-H row 3, added to the joint-3 variable.
        gravity_in_frame2_m_per_s2: gravity in frame {2} axes, shape (3,), m/s².
        gravity_along_z1_m_per_s2: gᵀz1 (z1, the joint-1 axis), m/s².
        z1_in_frame2: the joint-1 axis in frame {2} axes, shape (3,) (PPR's e).
    """

    structure: Structure
    links: tuple[LinkParameters, LinkParameters, LinkParameters]
    l2_m: float
    theta3_offset_rad: float
    gravity_in_frame2_m_per_s2: FloatArray
    gravity_along_z1_m_per_s2: float
    z1_in_frame2: FloatArray


def _row(arm: ArmModel, i: int) -> tuple[float, float, float, float]:
    dh = arm.joints[i].dh
    return dh.a_m.v, dh.alpha_rad.v, dh.d_m.v, dh.theta_rad.v


def _structure(arm: ArmModel) -> Structure:
    types = "".join("P" if j.type == "prismatic" else "R" for j in arm.joints)
    covered = "the seed's closed forms cover PRR (table 5.1) and PPR (table 8.1) arms"
    if types not in ("PRR", "PPR"):
        raise InputError(
            f"{arm.name}: no closed-form dynamics for a {types} arm ({covered})",
            "use planner.dynamics.RigidBody (pinocchio) for this arm",
        )
    alpha1 = _row(arm, 1)[1]
    alpha2 = _row(arm, 2)[1]
    if not (abs(math.sin(alpha2)) < _TOL and math.cos(alpha2) > 0.0):
        raise InputError(
            f"{arm.name}: joint 3's D-H twist α2 = {math.degrees(alpha2):g}° is not 0° "
            f"({covered}, with joint 3's axis along joint 2's)",
            "use planner.dynamics.RigidBody (pinocchio) for this arm",
        )
    if types == "PRR" and abs(math.sin(alpha1)) > _TOL:
        raise InputError(
            f"{arm.name}: joint 2's D-H twist α1 = {math.degrees(alpha1):g}° is not 0° or 180° "
            f"({covered}: (B.22)–(B.24) need the revolute axes parallel to the prismatic one)",
            "use planner.dynamics.RigidBody (pinocchio) for this arm",
        )
    if types == "PPR" and abs(math.cos(alpha1)) > _TOL:
        raise InputError(
            f"{arm.name}: joint 2's D-H twist α1 = {math.degrees(alpha1):g}° is not ±90° "
            f"({covered}: (8.11)–(8.13) need the two prismatic axes perpendicular)",
            "use planner.dynamics.RigidBody (pinocchio) for this arm",
        )
    return "PRR" if types == "PRR" else "PPR"


def closed_form_params(arm: ArmModel, payload_kg: float | None = None) -> ClosedFormParams:
    """Recognise the arm's structure and collect the closed forms' parameters.

    Raises:
        InputError: an arm that is not 3-DOF PRR/PPR with the seed's axis layout, a PRR arm with
            gravity not along its prismatic axis (joints 2 and 3 would carry gravity torques that
            B.22–B.24 lack), or a bad payload.
    """
    if arm.dof != 3:
        raise InputError(
            f"{arm.name}: no closed-form dynamics for a {arm.dof}-joint arm "
            "(the seed's closed forms are for 3-joint PRR and PPR arms)",
            "use planner.dynamics.RigidBody (pinocchio) for this arm",
        )
    structure = _structure(arm)
    j1, j2 = arm.joints[0].link, arm.joints[1].link
    links = (
        _link(j1.mass_kg.v, j1.com_m.vec, j1.inertia_kg_m2.vec),
        _link(j2.mass_kg.v, j2.com_m.vec, j2.inertia_kg_m2.vec),
        composite_last_link(arm, payload_kg),
    )
    T01 = dh_transform(*_row(arm, 0))
    T12 = dh_transform(*_row(arm, 1))
    R02 = T01[:3, :3] @ T12[:3, :3]
    g = np.asarray(arm.gravity_m_per_s2.vec, dtype=float)
    z1 = T01[:3, 2]
    g_z1 = float(g @ z1)
    if structure == "PRR":
        off_axis = float(np.linalg.norm(g - g_z1 * z1))
        if off_axis > _TOL * max(1.0, float(np.linalg.norm(g))):
            raise InputError(
                f"{arm.name}: gravity {g.tolist()} m/s² is not along joint 1's axis "
                f"{z1.round(12).tolist()} ({off_axis:.3g} m/s² across it); (B.22)–(B.24) assume "
                "a level trailer",
                "use planner.dynamics.RigidBody (pinocchio), which handles any gravity direction",
            )
    return ClosedFormParams(
        structure=structure,
        links=links,
        l2_m=_row(arm, 2)[0] if structure == "PRR" else 0.0,
        theta3_offset_rad=_row(arm, 2)[3],
        gravity_in_frame2_m_per_s2=R02.T @ g,
        gravity_along_z1_m_per_s2=g_z1,
        z1_in_frame2=T12[:3, :3].T @ np.array([0.0, 0.0, 1.0]),
    )


# Expressions: q, qd, qdd are 3-vectors of SX, MX or DM. Left untyped: casadi's annotations type
# SX, MX and DM apart, and its overloads refuse the mixes these forms build (a DM constant or
# DM zeros beside SX/MX symbols), so a union or a constrained TypeVar only adds false errors.
Expr = Any


def _prr(p: ClosedFormParams, q: Expr, qd: Expr) -> tuple[Expr, Expr, Expr]:
    """(B.22)–(B.24) split into M(q), h(q, q̇) (Coriolis + centrifugal) and G."""
    l1, l2_, l3 = p.links
    m1, m2, m3 = l1.mass_kg, l2_.mass_kg, l3.mass_kg
    xc2, yc2 = float(l2_.com_m[0]), float(l2_.com_m[1])
    xc3, yc3 = float(l3.com_m[0]), float(l3.com_m[1])
    I2, I3 = float(l2_.inertia_com_kg_m2[2, 2]), float(l3.inertia_com_kg_m2[2, 2])
    L2 = p.l2_m
    th3 = q[2] + p.theta3_offset_rad
    C3, S3 = ca.cos(th3), ca.sin(th3)
    M11 = m1 + m2 + m3
    M22 = (
        m2 * (xc2**2 + yc2**2)
        + m3 * (xc3**2 + 2 * L2 * xc3 * C3 - 2 * L2 * yc3 * S3 + yc3**2 + L2**2)
        + I2
        + I3
    )
    M23 = m3 * (xc3**2 + L2 * xc3 * C3 - L2 * yc3 * S3 + yc3**2) + I3
    M33 = m3 * (xc3**2 + yc3**2) + I3
    M = ca.vertcat(
        ca.horzcat(M11, 0, 0),
        ca.horzcat(0, M22, M23),
        ca.horzcat(0, M23, M33),
    )
    H23 = m3 * L2 * (xc3 * S3 + yc3 * C3)
    h = ca.vertcat(
        0,
        -2 * H23 * qd[1] * qd[2] - H23 * qd[2] ** 2,
        H23 * qd[1] ** 2,
    )
    # (B.22): τ1 = m123 (d̈1 + g) for gravity −g z1; in general −m123 gᵀz1.
    G = ca.vertcat(-M11 * p.gravity_along_z1_m_per_s2, 0, 0)
    return M, h, G


def _ppr(p: ClosedFormParams, q: Expr, qd: Expr) -> tuple[Expr, Expr, Expr]:
    """(8.11)–(8.13), generalised to link 3's centre off the spindle axis (module docstring)."""
    l1, l2_, l3 = p.links
    m1, m2, m3 = l1.mass_kg, l2_.mass_kg, l3.mass_kg
    xc, yc = float(l3.com_m[0]), float(l3.com_m[1])
    ex, ey = float(p.z1_in_frame2[0]), float(p.z1_in_frame2[1])
    gx, gy, gz = (float(v) for v in p.gravity_in_frame2_m_per_s2)
    th3 = q[2] + p.theta3_offset_rad
    C, S = ca.cos(th3), ca.sin(th3)
    # R(θ3)[−yc, xc]: d/dθ3 of link 3's centre in frame {2}; R(θ3)[−xc, −yc]: its derivative.
    vx, vy = -C * yc - S * xc, -S * yc + C * xc
    ax, ay = -C * xc + S * yc, -S * xc - C * yc
    M13 = m3 * (ex * vx + ey * vy)
    M = ca.vertcat(
        ca.horzcat(m1 + m2 + m3, 0, M13),
        ca.horzcat(0, m2 + m3, 0),
        ca.horzcat(M13, 0, l3.izz_about_axis_kg_m2),
    )
    h = ca.vertcat(m3 * (ex * ax + ey * ay) * qd[2] ** 2, 0, 0)
    G = ca.vertcat(
        -(m1 + m2 + m3) * p.gravity_along_z1_m_per_s2,
        -(m2 + m3) * gz,  # z2 is frame {2}'s own z axis
        -m3 * (gx * vx + gy * vy),
    )
    return M, h, G


@dataclass(frozen=True)
class ClosedFormDynamics:
    """The closed-form dynamics τ = M(q) q̈ + h(q, q̇) + g(q) of one arm with one payload.

    q, q̇, q̈: shape (3,) in joint order, m|rad, m/s|rad/s, m/s²|rad/s². τ: N|N·m.

    Attributes:
        structure: "PRR" or "PPR".
        arm_name: the arm's name.
        payload_kg: payload at the tool tip the forms were built with, kg.
        params: the numbers used (see :class:`ClosedFormParams`).
        M: casadi Function q → M (3×3).
        h: casadi Function (q, qd) → Coriolis + centrifugal vector (3×1).
        g: casadi Function q → generalised gravity (3×1).
        tau: casadi Function (q, qd, qdd) → joint forces/torques (3×1).
    """

    structure: Structure
    arm_name: str
    payload_kg: float
    params: ClosedFormParams
    M: ca.Function
    h: ca.Function
    g: ca.Function
    tau: ca.Function

    def _terms(self, q: Expr, qd: Expr) -> tuple[Expr, Expr, Expr]:
        form: Callable[[ClosedFormParams, Expr, Expr], tuple[Expr, Expr, Expr]]
        form = _prr if self.structure == "PRR" else _ppr
        return form(self.params, q, qd)

    def mass_matrix_expr(self, q: Expr) -> Expr:
        """M(q) as an expression of ``q`` (SX or MX 3-vector; no Function call overhead)."""
        return self._terms(q, ca.DM.zeros(3))[0]

    def bias_expr(self, q: Expr, qd: Expr) -> Expr:
        """h(q, q̇) + g(q) (everything but M q̈) as an expression."""
        _, h, G = self._terms(q, qd)
        return h + G

    def gravity_expr(self, q: Expr) -> Expr:
        """g(q) as an expression."""
        return self._terms(q, ca.DM.zeros(3))[2]

    def tau_expr(self, q: Expr, qd: Expr, qdd: Expr) -> Expr:
        """τ(q, q̇, q̈) as an expression (SX or MX)."""
        M, h, G = self._terms(q, qd)
        return ca.mtimes(M, qdd) + h + G

    def tau_numpy(self, q: FloatArray, qd: FloatArray, qdd: FloatArray) -> FloatArray:
        """τ for numeric states, shape (3,), N|N·m."""
        return np.asarray(self.tau(q, qd, qdd), dtype=float).reshape(-1)


def casadi_dynamics(arm: ArmModel, payload_kg: float | None = None) -> ClosedFormDynamics:
    """Build the seed's closed-form dynamics of ``arm`` as casadi Functions.

    Args:
        arm: a 3-joint PRR (table 5.1 layout) or PPR (table 8.1 layout) arm.
        payload_kg: point mass at the tool tip, kg (default: the arm's ``payload.default_kg``).

    Raises:
        InputError: a structure the closed forms do not cover (use ``RigidBody``), or a bad
            payload.
    """
    p = closed_form_params(arm, payload_kg)
    q = ca.SX.sym("q", 3)
    qd = ca.SX.sym("qd", 3)
    qdd = ca.SX.sym("qdd", 3)
    form = _prr if p.structure == "PRR" else _ppr
    M, h, G = form(p, q, qd)
    tau = ca.mtimes(M, qdd) + h + G
    return ClosedFormDynamics(
        structure=p.structure,
        arm_name=arm.name,
        payload_kg=resolve_payload_kg(arm, payload_kg),
        params=p,
        M=ca.Function("M", [q], [M], ["q"], ["M"]),
        h=ca.Function("h", [q, qd], [h], ["q", "qd"], ["h"]),
        g=ca.Function("g", [q], [G], ["q"], ["g"]),
        tau=ca.Function("tau", [q, qd, qdd], [tau], ["q", "qd", "qdd"], ["tau"]),
    )
