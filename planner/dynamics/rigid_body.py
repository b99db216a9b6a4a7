"""Rigid-body dynamics of an arm from pinocchio, built from its description.

A small typed adapter: pinocchio is untyped, so everything that leaves this module is a numpy
array with a documented shape and unit. Joint space is the arm's own: metres for prismatic
joints, radians for revolute ones, in the order of ``ArmModel.joints``.

The model is built from Craig's modified D-H rows (the seed's convention, tables 5.1 and 8.1):
frame {i} = frame {i-1} · RotX(α_{i-1}) · TransX(a_{i-1}) · RotZ(θ_i) · TransZ(d_i). The tool
(end effector) and the payload are extra bodies fixed to the last joint; the payload is a point
mass at the tool tip.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from planner.dynamics.kinematics import dh_transform
from planner.errors import InputError
from planner.machines.schema import ArmModel

__all__ = ["RigidBody", "dh_transform", "inertia_matrix", "resolve_payload_kg"]

FloatArray = NDArray[np.float64]


def inertia_matrix(six: list[float]) -> FloatArray:
    """3×3 inertia tensor (kg·m²) from ``[Ixx, Iyy, Izz, Ixy, Ixz, Iyz]``."""
    ixx, iyy, izz, ixy, ixz, iyz = six
    return np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])


def resolve_payload_kg(arm: ArmModel, payload_kg: float | None) -> float:
    """The payload to use, kg: ``payload_kg`` or the arm's default, checked against capacity.

    Raises:
        InputError: a negative or non-finite payload, or one above the arm's capacity.
    """
    m = arm.payload.default_kg.v if payload_kg is None else float(payload_kg)
    if not np.isfinite(m) or m < 0.0:
        raise InputError(f"payload_kg must be ≥ 0, got {m}")
    cap = arm.payload.capacity_kg.v
    if m > cap:
        raise InputError(
            f"payload {m:g} kg exceeds {arm.name}'s capacity of {cap:g} kg",
            "reduce the payload or override payload.capacity_kg in a model file of your own",
        )
    return m


@dataclass(frozen=True)
class _Built:
    model: pin.Model
    tool_frame: int


def _se3(T: FloatArray) -> pin.SE3:
    return pin.SE3(np.ascontiguousarray(T[:3, :3]), np.ascontiguousarray(T[:3, 3]))


def _build(arm: ArmModel, payload_kg: float, with_armature: bool) -> _Built:
    model = pin.Model()
    model.name = arm.name
    g = np.asarray(arm.gravity_m_per_s2.vec, dtype=float)
    model.gravity = pin.Motion(np.concatenate([g, np.zeros(3)]))
    parent = 0
    for j in arm.joints:
        # Constant part of the row; the joint variable then moves along / about the new z.
        if j.type == "prismatic":
            T = dh_transform(j.dh.a_m.v, j.dh.alpha_rad.v, j.dh.d_m.v, j.dh.theta_rad.v)
            jm = pin.JointModelPZ()
        else:
            T = dh_transform(j.dh.a_m.v, j.dh.alpha_rad.v, j.dh.d_m.v, j.dh.theta_rad.v)
            jm = pin.JointModelRZ()
        jid = model.addJoint(parent, jm, _se3(T), j.name)
        link = j.link
        model.appendBodyToJoint(
            jid,
            pin.Inertia(
                link.mass_kg.v,
                np.asarray(link.com_m.vec),
                inertia_matrix(link.inertia_kg_m2.vec),
            ),
            pin.SE3.Identity(),
        )
        model.lowerPositionLimit[jid - 1] = j.lower.v
        model.upperPositionLimit[jid - 1] = j.upper.v
        parent = jid
    last = parent
    tool = arm.tool
    model.appendBodyToJoint(
        last,
        pin.Inertia(
            tool.mass_kg.v, np.asarray(tool.com_m.vec), inertia_matrix(tool.inertia_kg_m2.vec)
        ),
        pin.SE3.Identity(),
    )
    tip = np.asarray(tool.tip_m.vec)
    if payload_kg > 0.0:
        model.appendBodyToJoint(
            last, pin.Inertia(payload_kg, tip, np.zeros((3, 3))), pin.SE3.Identity()
        )
    fid = model.addFrame(
        pin.Frame("tool_tip", last, 0, pin.SE3(np.eye(3), tip), pin.FrameType.OP_FRAME)
    )
    if with_armature:
        # Motor-side inertia reflected to the joint: (J_rotor + J_extra) · n² (6.29: I_eq).
        arm_vec = np.array(
            [
                (j.motor.J_rotor_kg_m2.v + j.transmission.J_extra_kg_m2.v)
                * j.motor_rad_per_joint_unit**2
                for j in arm.joints
            ]
        )
        model.armature = arm_vec
    return _Built(model=model, tool_frame=fid)


class RigidBody:
    """Pinocchio model of an arm with its tool and a payload.

    Args:
        arm: the arm description.
        payload_kg: point mass at the tool tip, kg (default: the arm's ``payload.default_kg``).
        with_armature: add the reflected motor inertia (J_rotor + J_extra)·n² to the mass matrix
            diagonal, as the integrated model (6.29) does. Off, the model is the links alone, as in
            the seed's closed forms (B.22–B.24, 8.11–8.13).

    Raises:
        InputError: a negative payload or one above the arm's capacity.
    """

    def __init__(
        self, arm: ArmModel, payload_kg: float | None = None, with_armature: bool = False
    ) -> None:
        m = resolve_payload_kg(arm, payload_kg)
        self.arm = arm
        self.payload_kg = m
        built = _build(arm, m, with_armature)
        self._model = built.model
        self._data = built.model.createData()
        self._tool = built.tool_frame
        self.nq: int = int(built.model.nq)

    @property
    def pinocchio_model(self) -> pin.Model:
        """The underlying ``pinocchio.Model`` (untyped; for export and advanced use)."""
        return self._model

    def _vec(self, x: FloatArray | list[float], name: str) -> FloatArray:
        v = np.asarray(x, dtype=float).reshape(-1)
        if v.shape != (self.nq,):
            raise InputError(f"{name} must have {self.nq} values, got {v.shape[0]}")
        return v

    def rnea(
        self,
        q: FloatArray,
        qd: FloatArray,
        qdd: FloatArray,
        f_tool_in_base_N: FloatArray | None = None,
    ) -> FloatArray:
        """Joint forces/torques (N or N·m, shape (n,)) for state q (m|rad), qd, qdd.

        ``f_tool_in_base_N`` (shape (3,), N, base-frame axes) is a force the environment exerts
        *on* the tool tip; the joints must then also supply −Jᵀ f (the seed's +JᵀF in 6.6 with
        F the force the tool exerts on the environment).
        """
        q, qd, qdd = self._vec(q, "q"), self._vec(qd, "qd"), self._vec(qdd, "qdd")
        tau = np.array(pin.rnea(self._model, self._data, q, qd, qdd))
        if f_tool_in_base_N is not None:
            J = self.tool_jacobian(q)
            tau = tau - J.T @ np.asarray(f_tool_in_base_N, dtype=float)
        return tau

    def mass_matrix(self, q: FloatArray) -> FloatArray:
        """Joint-space mass matrix M(q), shape (n, n), SI (kg, kg·m, kg·m²)."""
        M = np.array(pin.crba(self._model, self._data, self._vec(q, "q")))
        return np.triu(M) + np.triu(M, 1).T

    def bias(self, q: FloatArray, qd: FloatArray) -> FloatArray:
        """C(q, q̇)·q̇ + g(q), shape (n,), N or N·m."""
        return np.array(
            pin.nonLinearEffects(self._model, self._data, self._vec(q, "q"), self._vec(qd, "qd"))
        )

    def gravity(self, q: FloatArray) -> FloatArray:
        """Generalised gravity g(q), shape (n,), N or N·m."""
        return np.array(pin.computeGeneralizedGravity(self._model, self._data, self._vec(q, "q")))

    def forward_dynamics(self, q: FloatArray, qd: FloatArray, tau: FloatArray) -> FloatArray:
        """Joint accelerations (m/s² | rad/s², shape (n,)) under joint forces ``tau`` (ABA)."""
        return np.array(
            pin.aba(
                self._model,
                self._data,
                self._vec(q, "q"),
                self._vec(qd, "qd"),
                self._vec(tau, "tau"),
            )
        )

    def T_base_from_tool(self, q: FloatArray) -> FloatArray:
        """Pose of the tool-tip frame in the base frame {0}, shape (4, 4), metres."""
        pin.framesForwardKinematics(self._model, self._data, self._vec(q, "q"))
        return np.array(self._data.oMf[self._tool].homogeneous)

    def p_tool_in_base_m(self, q: FloatArray) -> FloatArray:
        """Tool-tip position in the base frame {0}, shape (3,), metres."""
        return self.T_base_from_tool(q)[:3, 3]

    def tool_jacobian(self, q: FloatArray) -> FloatArray:
        """Linear Jacobian of the tool tip, base-frame axes, shape (3, n): ṗ = J q̇."""
        q = self._vec(q, "q")
        pin.computeJointJacobians(self._model, self._data, q)
        pin.updateFramePlacements(self._model, self._data)
        J6 = pin.getFrameJacobian(
            self._model, self._data, self._tool, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
        )
        return np.array(J6[:3, :])

    def potential_energy(self, q: FloatArray) -> float:
        """Gravitational potential energy of all bodies, J (zero at the base origin)."""
        return float(pin.computePotentialEnergy(self._model, self._data, self._vec(q, "q")))

    def kinetic_energy(self, q: FloatArray, qd: FloatArray) -> float:
        """Kinetic energy of all bodies (and reflected motor inertia, if built with it), J."""
        qd = self._vec(qd, "qd")
        M = self.mass_matrix(q)
        return 0.5 * float(qd @ M @ qd)
