"""The seed's closed-form rigid-body dynamics as compiled (numba) kernels on a packed array.

The parameters of :func:`planner.dynamics.closed_form.closed_form_params` (PRR trailer arm
B.22–B.24, PPR auger arm 8.11–8.13, generalised to an off-axis link 3) packed into one float
array ``rb`` (:data:`RB_SIZE`,) whose rows are the ``RB_*`` constants; :func:`mass_batch` and
:func:`bias_batch` evaluate M(q) and h(q, q̇) + g(q) for a batch of states. The planner's path
dynamics (:mod:`planner.trajectory.constraints`) and the compiled simulator
(:mod:`planner.sim.arm_kernel`) both use them; :func:`closed_form_packed` packs them for one
rigid body, checked against pinocchio.

- ``PRR``: M(q) depends on q3 only; h from H23 = m3·l2·(xc3·S3 + yc3·C3); G = (−m123·gᵀz1, 0, 0).
- ``PPR``: M constant but for M13(θ3), h1 = m3·eᵀR(θ3)[−xc3, −yc3]·θ̇3², G with link 3's
  off-axis term.
"""

from __future__ import annotations

import math
import weakref

import numpy as np
from numba import njit
from numpy.typing import NDArray

from planner.dynamics.closed_form import closed_form_params
from planner.dynamics.rigid_body import RigidBody
from planner.errors import InputError

__all__ = [
    "CODE_PPR",
    "CODE_PRR",
    "RB_SIZE",
    "bias_batch",
    "bias_into",
    "closed_form_packed",
    "mass_batch",
    "mass_into",
]

FloatArray = NDArray[np.float64]

# --- rigid-body closed-form parameters rb (RB_SIZE,)
RB_CODE, RB_M1, RB_M2, RB_M3, RB_XC2, RB_YC2, RB_XC3, RB_YC3, RB_I2, RB_I3 = range(10)
RB_L2, RB_OFF, RB_GZ1, RB_EX, RB_EY, RB_GX, RB_GY, RB_GZ, RB_IZZ3 = range(10, 19)
RB_SIZE = 19
CODE_PRR, CODE_PPR = 0.0, 1.0


@njit(cache=True, error_model="numpy")
def mass_into(rb: np.ndarray, q: np.ndarray, M: np.ndarray) -> None:
    """M(q) (3, 3) of the closed form (no rotors) into ``M``."""
    m1, m2, m3 = rb[RB_M1], rb[RB_M2], rb[RB_M3]
    th3 = q[2] + rb[RB_OFF]
    C, S = math.cos(th3), math.sin(th3)
    if rb[RB_CODE] == CODE_PRR:
        xc2, yc2, xc3, yc3 = rb[RB_XC2], rb[RB_YC2], rb[RB_XC3], rb[RB_YC3]
        I2, I3, L2 = rb[RB_I2], rb[RB_I3], rb[RB_L2]
        M[0, 0] = m1 + m2 + m3
        M[0, 1] = M[1, 0] = M[0, 2] = M[2, 0] = 0.0
        M[1, 1] = (
            m2 * (xc2**2 + yc2**2)
            + m3 * (xc3**2 + 2 * L2 * xc3 * C - 2 * L2 * yc3 * S + yc3**2 + L2**2)
            + I2
            + I3
        )
        M[1, 2] = M[2, 1] = m3 * (xc3**2 + L2 * xc3 * C - L2 * yc3 * S + yc3**2) + I3
        M[2, 2] = m3 * (xc3**2 + yc3**2) + I3
    else:
        xc, yc, ex, ey = rb[RB_XC3], rb[RB_YC3], rb[RB_EX], rb[RB_EY]
        vx, vy = -C * yc - S * xc, -S * yc + C * xc
        M13 = m3 * (ex * vx + ey * vy)
        M[0, 0] = m1 + m2 + m3
        M[0, 1] = M[1, 0] = M[1, 2] = M[2, 1] = 0.0
        M[0, 2] = M[2, 0] = M13
        M[1, 1] = m2 + m3
        M[2, 2] = rb[RB_IZZ3]


@njit(cache=True, error_model="numpy")
def bias_into(rb: np.ndarray, q: np.ndarray, qd: np.ndarray, out: np.ndarray) -> None:
    """h(q, q̇) + G(q) (3,) of the closed form (Coriolis, centrifugal, gravity) into ``out``."""
    m1, m2, m3 = rb[RB_M1], rb[RB_M2], rb[RB_M3]
    th3 = q[2] + rb[RB_OFF]
    C, S = math.cos(th3), math.sin(th3)
    if rb[RB_CODE] == CODE_PRR:
        H23 = m3 * rb[RB_L2] * (rb[RB_XC3] * S + rb[RB_YC3] * C)
        out[0] = -(m1 + m2 + m3) * rb[RB_GZ1]
        out[1] = -2 * H23 * qd[1] * qd[2] - H23 * qd[2] ** 2
        out[2] = H23 * qd[1] ** 2
    else:
        xc, yc = rb[RB_XC3], rb[RB_YC3]
        vx, vy = -C * yc - S * xc, -S * yc + C * xc
        ax, ay = -C * xc + S * yc, -S * xc - C * yc
        out[0] = m3 * (rb[RB_EX] * ax + rb[RB_EY] * ay) * qd[2] ** 2 - (m1 + m2 + m3) * rb[RB_GZ1]
        out[1] = -(m2 + m3) * rb[RB_GZ]
        out[2] = -m3 * (rb[RB_GX] * vx + rb[RB_GY] * vy)


@njit(cache=True, error_model="numpy")
def mass_batch(rb: np.ndarray, q: np.ndarray) -> np.ndarray:
    """M(q) of the closed form for states q (K, 3): (K, 3, 3), kg|kg·m (no rotors)."""
    out = np.empty((q.shape[0], 3, 3))
    for k in range(q.shape[0]):
        mass_into(rb, q[k], out[k])
    return out


@njit(cache=True, error_model="numpy")
def bias_batch(rb: np.ndarray, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
    """h(q, q̇) + G(q) of the closed form for states (K, 3): (K, 3), N|N·m."""
    out = np.empty((q.shape[0], 3))
    for k in range(q.shape[0]):
        bias_into(rb, q[k], qd[k], out[k])
    return out


_CLOSED_FORM_CACHE: weakref.WeakKeyDictionary[RigidBody, tuple[FloatArray | None, str]] = (
    weakref.WeakKeyDictionary()
)


def closed_form_packed(rigid: RigidBody) -> tuple[FloatArray | None, str]:
    """The closed-form parameters of ``rigid`` as the compiled kernels read them
    (RB_SIZE,), or None and why they do not apply.

    They apply to the seed's two structures
    (:func:`planner.dynamics.closed_form.closed_form_params`) and only if M and h + g equal
    pinocchio's (to 1e-9 relative) at a few seeded states, so any model feature the closed
    forms ignore shows. Computed once per rigid body.
    """
    hit = _CLOSED_FORM_CACHE.get(rigid)
    if hit is not None:
        return hit
    arm = rigid.arm
    try:
        p = closed_form_params(arm, rigid.payload_kg)
    except InputError as exc:
        out: tuple[FloatArray | None, str] = (None, f"no closed-form dynamics ({exc})")
        _CLOSED_FORM_CACHE[rigid] = out
        return out
    l1, l2, l3 = p.links
    rb = np.zeros(RB_SIZE)
    rb[RB_CODE] = CODE_PRR if p.structure == "PRR" else CODE_PPR
    rb[RB_M1], rb[RB_M2], rb[RB_M3] = l1.mass_kg, l2.mass_kg, l3.mass_kg
    rb[RB_XC2], rb[RB_YC2] = l2.com_m[0], l2.com_m[1]
    rb[RB_XC3], rb[RB_YC3] = l3.com_m[0], l3.com_m[1]
    rb[RB_I2] = l2.inertia_com_kg_m2[2, 2]
    rb[RB_I3] = l3.inertia_com_kg_m2[2, 2]
    rb[RB_L2], rb[RB_OFF] = p.l2_m, p.theta3_offset_rad
    rb[RB_GZ1] = p.gravity_along_z1_m_per_s2
    rb[RB_EX], rb[RB_EY] = p.z1_in_frame2[0], p.z1_in_frame2[1]
    rb[RB_GX], rb[RB_GY], rb[RB_GZ] = p.gravity_in_frame2_m_per_s2
    rb[RB_IZZ3] = l3.izz_about_axis_kg_m2
    rng = np.random.default_rng(0)
    continuous = np.array([j.continuous for j in arm.joints], dtype=bool)
    lo = np.where(continuous, -math.pi, [j.lower.v for j in arm.joints])
    hi = np.where(continuous, math.pi, [j.upper.v for j in arm.joints])
    qs = lo + (hi - lo) * rng.random((4, arm.dof))
    qds = rng.normal(size=(4, arm.dof))
    Ms = mass_batch(rb, qs)
    bs = bias_batch(rb, qs, qds)
    out = (rb, "")
    for k in range(qs.shape[0]):
        M_ref = rigid.mass_matrix(qs[k])
        b_ref = rigid.bias(qs[k], qds[k])
        scale_M = max(1.0, float(np.max(np.abs(M_ref))))
        scale_b = max(1.0, float(np.max(np.abs(b_ref))))
        if np.max(np.abs(Ms[k] - M_ref)) > 1e-9 * scale_M or (
            np.max(np.abs(bs[k] - b_ref)) > 1e-9 * scale_b
        ):
            out = (None, "the closed-form dynamics do not match the pinocchio model of this arm")
            break
    _CLOSED_FORM_CACHE[rigid] = out
    return out
