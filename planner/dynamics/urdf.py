"""URDF export of an arm description, for ROS tools, MoveIt, Drake or any URDF reader.

The tree is ``world`` → ``base_link`` (fixed; rotated so that the model's gravity points along
−z of ``world``, as URDF readers assume) → one link per joint (``<joint>_link``, the joint's
origin being the constant part of its modified D-H row, its axis z) → the tool (fixed, with its
own inertia) → ``tool_tip`` (fixed, at the tip) → ``payload`` (fixed point mass at the tip).
Continuous revolute joints are written as ``continuous``. Joint effort and velocity limits are
the motor's peak torque and no-load speed taken through the transmission (peak torque × 1/TR ×
efficiency, no-load speed × TR). Numbers are written with 17 significant digits so that a
reader rebuilds the same dynamics bit for bit.

What a URDF cannot say, and how it is written (see also the README, "URDF for MoveIt and
Drake"):

- **Rotor inertia.** The motor-side inertia Jm = J_rotor + J_extra (screw, wave generator)
  reaches the joint as the reflected inertia Jm·n² (n: motor rad per joint unit; 541 kg on the
  trailer arm's ball screw against 122 kg of moving links). It is not a link property: it adds to
  the joint's own diagonal of the mass matrix only ("armature"). Each joint gets a
  ``<transmission>`` (ros2_control ``SimpleTransmission``, ``mechanicalReduction`` n) whose
  ``<actuator>`` carries ``<drake:rotor_inertia value="Jm"/>`` and ``<drake:gear_ratio
  value="n"/>``: Drake's parser turns them into the JointActuator's reflected inertia Jm·n².
  Pinocchio users set ``model.armature`` to the values in the ``planner:reflected_inertia``
  comment of each joint (or use :class:`planner.dynamics.RigidBody` with ``with_armature``).
  ``reflected_inertia_in_links=True`` also adds it to the link where that is exact (the first
  joint: a revolute one about its own axis, a prismatic one whose axis is level), so readers that
  know only links see it; elsewhere it would add false gravity and coupling, and is not done.
- **Friction.** ``<dynamics damping friction>``: the identified viscous and Coulomb friction at
  the motor shaft taken to the joint (damping = viscous·n², friction = Coulomb·n; the larger of
  the two senses of motion, since URDF has one value).
- **Voltage.** The effort limit is the peak torque at stall; back-EMF lowers the torque available
  as the speed rises, which no URDF field can say. :func:`moveit_joint_limits` gives velocity and
  acceleration bounds under which the motor limits hold (MoveIt's ``joint_limits.yaml``).
- **Shapes.** Simple visual and collision shapes (assumed, for display and coarse collision
  checks only): a cylinder along each link from its joint to the next, a sphere at the link's
  centre of mass where that segment is shorter than 1 cm, a cylinder for the tool to its tip.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from planner.dynamics.closed_form import resolve_payload_kg
from planner.dynamics.rigid_body import dh_transform
from planner.errors import InputError
from planner.machines.schema import ArmModel

__all__ = [
    "DRAKE_NS",
    "LINK_RADIUS_M",
    "R_world_from_base",
    "arm_urdf",
    "moveit_joint_limits",
    "rpy_from_matrix",
    "write_moveit_limits",
    "write_urdf",
]

FloatArray = NDArray[np.float64]

DRAKE_NS = "http://drake.mit.edu"
"""XML namespace of Drake's URDF extensions (``drake:rotor_inertia``, ``drake:gear_ratio``)."""
LINK_RADIUS_M = 0.03
"""assumed: radius of the display/collision cylinders (no shape data in the seed)."""
SPEED_FRACTION = 0.5
"""assumed: :func:`moveit_joint_limits` caps each joint at this share of its no-load speed, so
that back-EMF leaves half the stall torque for acceleration."""

MOVEIT_HEADER = "# MoveIt joint limits of"
"""First words of every ``joint_limits.yaml`` this module writes (only those are rewritten)."""

ET.register_namespace("drake", DRAKE_NS)


def _f(x: float) -> str:
    return f"{float(x) + 0.0:.17g}"  # + 0.0: no "-0"


def _vec(v: FloatArray | list[float]) -> str:
    return " ".join(_f(x) for x in v)


def rpy_from_matrix(R: FloatArray) -> FloatArray:
    """URDF roll-pitch-yaw (R = Rz(yaw)·Ry(pitch)·Rx(roll)), shape (3,), rad, from R (3×3)."""
    R = np.asarray(R, dtype=float)
    cp = math.hypot(R[2, 1], R[2, 2])
    pitch = math.atan2(-R[2, 0], cp)
    if cp > 1e-9:
        return np.array([math.atan2(R[2, 1], R[2, 2]), pitch, math.atan2(R[1, 0], R[0, 0])])
    # Gimbal lock (pitch = ±90°): only roll ∓ yaw is defined; take yaw = 0.
    roll = math.atan2(R[0, 1], R[1, 1]) if pitch > 0 else math.atan2(-R[0, 1], R[1, 1])
    return np.array([roll, pitch, 0.0])


def R_world_from_base(gravity_in_base_m_per_s2: FloatArray | list[float]) -> FloatArray:
    """The rotation (3×3) taking the model's gravity direction to −z of the URDF world."""
    g = np.asarray(gravity_in_base_m_per_s2, dtype=float)
    n = float(np.linalg.norm(g))
    if n == 0.0:
        return np.eye(3)
    a, b = g / n, np.array([0.0, 0.0, -1.0])
    c = float(a @ b)
    if c > 1.0 - 1e-15:
        return np.eye(3)
    if c < -1.0 + 1e-15:
        return np.diag([1.0, -1.0, -1.0])  # half a turn about x
    k = np.cross(a, b)
    s = float(np.linalg.norm(k))
    k = k / s
    K = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    return np.eye(3) + s * K + (1.0 - c) * (K @ K)  # Rodrigues


def _origin(parent: ET.Element, T: FloatArray) -> None:
    ET.SubElement(parent, "origin", xyz=_vec(T[:3, 3]), rpy=_vec(rpy_from_matrix(T[:3, :3])))


def _link(
    robot: ET.Element,
    name: str,
    mass_kg: float | None = None,
    com_m: list[float] | None = None,
    six: list[float] | None = None,
) -> None:
    link = ET.SubElement(robot, "link", name=name)
    if mass_kg is None:
        return
    inertial = ET.SubElement(link, "inertial")
    ET.SubElement(inertial, "origin", xyz=_vec(com_m or [0.0] * 3), rpy="0 0 0")
    ET.SubElement(inertial, "mass", value=_f(mass_kg))
    ixx, iyy, izz, ixy, ixz, iyz = six or [0.0] * 6
    ET.SubElement(
        inertial,
        "inertia",
        ixx=_f(ixx),
        ixy=_f(ixy),
        ixz=_f(ixz),
        iyy=_f(iyy),
        iyz=_f(iyz),
        izz=_f(izz),
    )


def _fixed(robot: ET.Element, name: str, parent: str, child: str, T: FloatArray) -> None:
    joint = ET.SubElement(robot, "joint", name=name, type="fixed")
    ET.SubElement(joint, "parent", link=parent)
    ET.SubElement(joint, "child", link=child)
    _origin(joint, T)


def _rot_z_to(v: FloatArray) -> FloatArray:
    """A rotation (3×3) taking +z to the direction of ``v`` (3,)."""
    return R_world_from_base(-np.asarray(v, dtype=float)).T


def _shape(
    link: ET.Element, T: FloatArray, geometry: tuple[str, dict[str, str]], rgba: str
) -> None:
    for tag in ("visual", "collision"):
        el = ET.SubElement(link, tag)
        _origin(el, T)
        geom = ET.SubElement(el, "geometry")
        ET.SubElement(geom, geometry[0], geometry[1])
        if tag == "visual":
            mat = ET.SubElement(el, "material", name=f"planner_{rgba.replace(' ', '_')}")
            ET.SubElement(mat, "color", rgba=rgba)


def _segment(link: ET.Element, p_m: FloatArray, com_m: FloatArray, rgba: str) -> None:
    """A cylinder from the link origin to ``p_m`` (3,), or a sphere at the CoM if too short."""
    p = np.asarray(p_m, dtype=float)
    L = float(np.linalg.norm(p))
    T = np.eye(4)
    if L < 0.01:
        T[:3, 3] = com_m
        _shape(link, T, ("sphere", {"radius": _f(LINK_RADIUS_M)}), rgba)
        return
    T[:3, :3] = _rot_z_to(p)
    T[:3, 3] = 0.5 * p
    _shape(link, T, ("cylinder", {"radius": _f(LINK_RADIUS_M), "length": _f(L)}), rgba)


def _reflected_in_link_is_exact(arm: ArmModel, k: int) -> bool:
    """True when adding joint k's reflected inertia to its link changes nothing but M[k, k]: the
    first joint, revolute (inertia about its own axis) or prismatic with a level axis (no
    gravity on the added mass)."""
    if k != 0:
        return False
    if arm.joints[0].type == "revolute":
        return True
    R = R_world_from_base(arm.gravity_m_per_s2.vec)
    j = arm.joints[0]
    T = dh_transform(j.dh.a_m.v, j.dh.alpha_rad.v, j.dh.d_m.v, j.dh.theta_rad.v)
    axis_world = R @ T[:3, 2]
    return abs(float(axis_world[2])) < 1e-9


def arm_urdf(
    arm: ArmModel,
    payload_kg: float | None = None,
    shapes: bool = True,
    reflected_inertia_in_links: bool = False,
) -> str:
    """The URDF of ``arm`` with a payload (kg, default the arm's ``payload.default_kg``).

    Args:
        shapes: write the simple visual and collision shapes.
        reflected_inertia_in_links: also add the reflected rotor inertia to the link where
            that is exact (see the module docstring); the transmissions carry it always.

    Raises:
        InputError: a negative payload or one above the arm's capacity.
    """
    from planner.dynamics.actuator import ActuatorSet

    m_pay = resolve_payload_kg(arm, payload_kg)
    act = ActuatorSet(arm)
    reflected = act.armature_joint
    robot = ET.Element("robot", name=arm.name)
    robot.append(
        ET.Comment(
            f" generated by planner from the machine description {arm.name!r}; SI units; "
            f"payload {m_pay:g} kg at the tool tip; world z is up (model gravity "
            f"{arm.gravity_m_per_s2.vec} m/s^2 in base_link) "
        )
    )
    _link(robot, "world")
    T = np.eye(4)
    T[:3, :3] = R_world_from_base(arm.gravity_m_per_s2.vec)
    _fixed(robot, "world_to_base", "world", "base_link", T)
    _link(robot, "base_link")
    parent = "base_link"
    in_links: list[str] = []
    for k, j in enumerate(arm.joints):
        child = f"{j.name}_link"
        kind = "prismatic" if j.type == "prismatic" else "revolute"
        if j.continuous and j.type == "revolute":
            kind = "continuous"
        joint = ET.SubElement(robot, "joint", name=j.name, type=kind)
        ET.SubElement(joint, "parent", link=parent)
        ET.SubElement(joint, "child", link=child)
        _origin(joint, dh_transform(j.dh.a_m.v, j.dh.alpha_rad.v, j.dh.d_m.v, j.dh.theta_rad.v))
        ET.SubElement(joint, "axis", xyz="0 0 1")
        n = j.motor_rad_per_joint_unit
        effort = j.motor.tau_peak_Nm.v * n * j.transmission.efficiency.v
        velocity = j.motor.no_load_speed_rad_per_s.v / n
        limits = {"effort": _f(effort), "velocity": _f(velocity)}
        if kind != "continuous":
            limits = {"lower": _f(j.lower.v), "upper": _f(j.upper.v), **limits}
        ET.SubElement(joint, "limit", limits)
        damping = max(j.friction.viscous_pos_Nm_s_per_rad.v, j.friction.viscous_neg_Nm_s_per_rad.v)
        coulomb = max(j.friction.coulomb_pos_Nm.v, -j.friction.coulomb_neg_Nm.v)
        ET.SubElement(joint, "dynamics", damping=_f(damping * n * n), friction=_f(coulomb * n))
        unit = "kg" if j.type == "prismatic" else "kg m^2"
        joint.append(
            ET.Comment(
                f" planner:reflected_inertia {_f(reflected[k])} {unit} (rotor + transmission "
                f"{_f(act.J_motor_kg_m2[k])} kg m^2 x n^2, n = {_f(n)}): pinocchio "
                "model.armature; Drake reads it from the transmission below "
            )
        )
        link = j.link
        mass, com = link.mass_kg.v, np.asarray(link.com_m.vec, dtype=float)
        six = list(link.inertia_kg_m2.vec)
        if reflected_inertia_in_links and _reflected_in_link_is_exact(arm, k):
            in_links.append(j.name)
            if j.type == "revolute":
                six[2] += float(reflected[k])  # about the joint axis (z); massless: no shift
            else:  # a point mass at the CoM: the link only translates along a level axis
                mass += float(reflected[k])
        _link(robot, child, mass, list(com), six)
        if shapes:
            nxt = arm.joints[k + 1].dh if k + 1 < len(arm.joints) else None
            p_next = (
                dh_transform(nxt.a_m.v, nxt.alpha_rad.v, nxt.d_m.v, nxt.theta_rad.v)[:3, 3]
                if nxt is not None
                else np.zeros(3)
            )
            link_el = robot.findall("link")[-1]
            _segment(link_el, p_next, com, "0.6 0.6 0.65 1")
        parent = child
    tool = arm.tool
    _fixed(robot, "tool_mount", parent, tool.name, np.eye(4))
    _link(robot, tool.name, tool.mass_kg.v, tool.com_m.vec, tool.inertia_kg_m2.vec)
    if shapes:
        _segment(
            robot.findall("link")[-1],
            np.asarray(tool.tip_m.vec, dtype=float),
            np.asarray(tool.com_m.vec, dtype=float),
            "0.85 0.45 0.1 1",
        )
    T_tip = np.eye(4)
    T_tip[:3, 3] = tool.tip_m.vec
    _fixed(robot, "tool_tip_joint", tool.name, "tool_tip", T_tip)
    _link(robot, "tool_tip")
    _fixed(robot, "payload_mount", "tool_tip", "payload", np.eye(4))
    if m_pay > 0.0:
        _link(robot, "payload", m_pay, [0.0] * 3, [0.0] * 6)
    else:
        _link(robot, "payload")
    for k, j in enumerate(arm.joints):
        tr = ET.SubElement(robot, "transmission", name=f"{j.name}_transmission")
        ET.SubElement(tr, "type").text = "transmission_interface/SimpleTransmission"
        tj = ET.SubElement(tr, "joint", name=j.name)
        ET.SubElement(tj, "hardwareInterface").text = "hardware_interface/EffortJointInterface"
        actuator = ET.SubElement(tr, "actuator", name=f"{j.name}_motor")
        ET.SubElement(actuator, "mechanicalReduction").text = _f(act.n[k])
        if j.name not in in_links:
            ET.SubElement(actuator, f"{{{DRAKE_NS}}}rotor_inertia", value=_f(act.J_motor_kg_m2[k]))
            ET.SubElement(actuator, f"{{{DRAKE_NS}}}gear_ratio", value=_f(act.n[k]))
    ET.indent(robot, space="  ")
    return '<?xml version="1.0"?>\n' + ET.tostring(robot, encoding="unicode") + "\n"


def write_urdf(
    arm: ArmModel,
    path: Path,
    payload_kg: float | None = None,
    shapes: bool = True,
    reflected_inertia_in_links: bool = False,
) -> Path:
    """Write :func:`arm_urdf` to ``path`` (folders created); returns the path."""
    text = arm_urdf(arm, payload_kg, shapes, reflected_inertia_in_links)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text, encoding="utf-8")
    return path


def _corners(v: FloatArray) -> FloatArray:
    """Every sign combination of ``v`` (n,): shape (2**n, n)."""
    n = v.size
    signs = np.array([[1.0 if (k >> b) & 1 else -1.0 for b in range(n)] for k in range(2**n)])
    return signs * v


def moveit_joint_limits(
    arm: ArmModel,
    payload_kg: float | None = None,
    speed_fraction: float = SPEED_FRACTION,
    samples: int = 256,
    seed: int = 0,
) -> dict[str, object]:
    """MoveIt's ``joint_limits.yaml`` for ``arm``: per joint, velocity and acceleration bounds
    under which the motor's voltage and peak current hold anywhere in the joint ranges.

    Velocity: ``speed_fraction`` of the joint's no-load speed. Acceleration: the largest
    common share of each joint's stall-to-``speed_fraction`` torque left after friction,
    gravity and velocity-product terms, over ``samples`` configurations (seeded, ``seed``) with
    every joint at ±its velocity bound and accelerating at ±its bound at once (the rigid-body
    terms by pinocchio, the reflected rotor inertia on the diagonal). A MoveIt / TOTG
    trajectory inside these boxes is within the motor limits; it is slower than
    ``planner trajectory``, which plans to the limits themselves.

    Returns:
        ``{"default_velocity_scaling_factor": 1.0, "default_acceleration_scaling_factor":
        1.0, "joint_limits": {name: {has_position_limits, min_position, max_position,
        has_velocity_limits, max_velocity, has_acceleration_limits, max_acceleration,
        has_effort_limits, max_effort}}}`` (SI: m, rad, s, N, N·m).
    """
    from planner.dynamics.actuator import ActuatorSet
    from planner.dynamics.rigid_body import RigidBody

    if not 0.0 < speed_fraction < 1.0:
        raise ValueError(f"speed_fraction must be in (0, 1), got {speed_fraction}")
    act = ActuatorSet(arm)
    rb = RigidBody(arm, payload_kg)  # links only: the rotor inertia is added below
    n_dof = len(arm.joints)
    v_lim = speed_fraction * act.joint_speed_limit()
    w = act.n * v_lim  # motor speed at the velocity bound, rad/s
    tau_avail = np.minimum(act.Km * act.I_peak_A, act.Km * (act.V_max_V - act.Kb * w) / act.Ra)
    fric = np.maximum(
        act.coulomb_pos_Nm + act.viscous_pos * w, -act.coulomb_neg_Nm + act.viscous_neg * w
    )
    rng = np.random.default_rng(seed)
    lo = np.array([-math.pi if j.continuous else j.lower.v for j in arm.joints])
    hi = np.array([math.pi if j.continuous else j.upper.v for j in arm.joints])
    qs = lo + (hi - lo) * rng.random((samples, n_dof))
    qs = np.vstack([qs, lo, hi])
    corners = _corners(v_lim)
    # Motor torque needed, per unit acceleration vector a: Jm·n·a_j + (Σ_k |M_jk| a_k)/(n η),
    # plus what does not scale with a: (|g_j| + |c_j|)/(n η) + friction.
    M_abs = np.zeros((n_dof, n_dof))
    fixed = np.zeros(n_dof)
    for q in qs:
        M_abs = np.maximum(M_abs, np.abs(rb.mass_matrix(q)))
        g = rb.gravity(q)
        c = max((np.abs(rb.bias(q, qd) - g) for qd in corners), key=lambda x: float(x.sum()))
        fixed = np.maximum(fixed, (np.abs(g) + c) / (act.n * act.efficiency))
    margin = tau_avail - fric - fixed  # motor torque left for acceleration, N·m
    if np.any(margin <= 0.0):
        bad = [arm.joints[k].name for k in np.flatnonzero(margin <= 0.0)]
        raise ValueError(f"joints {bad} cannot hold their load at {speed_fraction:.0%} speed")
    # a_j = s·margin_j / (Jm n + M_jj/(n η)) per joint, then one s ≤ 1 for the couplings.
    diag = act.J_motor_kg_m2 * act.n + np.diag(M_abs) / (act.n * act.efficiency)
    a = margin / diag
    need = act.J_motor_kg_m2 * act.n * a + (M_abs @ a) / (act.n * act.efficiency)
    a = a * min(1.0, float(np.min(margin / need)))
    effort = np.array([j.motor.tau_peak_Nm.v for j in arm.joints]) * act.n * act.efficiency
    limits: dict[str, object] = {}
    for k, j in enumerate(arm.joints):
        limits[j.name] = {
            "has_position_limits": not j.continuous,
            "min_position": float(j.lower.v),
            "max_position": float(j.upper.v),
            "has_velocity_limits": True,
            "max_velocity": float(v_lim[k]),
            "has_acceleration_limits": True,
            "max_acceleration": float(a[k]),
            "has_effort_limits": True,
            "max_effort": float(effort[k]),
        }
    return {
        "default_velocity_scaling_factor": 1.0,
        "default_acceleration_scaling_factor": 1.0,
        "joint_limits": limits,
    }


def write_moveit_limits(arm: ArmModel, path: Path, payload_kg: float | None = None) -> Path:
    """Write :func:`moveit_joint_limits` as YAML to ``path`` (with a header saying where the
    numbers come from); returns the path.

    Raises:
        InputError: ``path`` exists and is not a file this function wrote.
    """
    import yaml

    doc = moveit_joint_limits(arm, payload_kg)
    head = (
        f"{MOVEIT_HEADER} {arm.name}, written by planner (SI: m, rad, s, N, N*m).\n"
        f"# max_velocity: {SPEED_FRACTION:g} x no-load speed; max_acceleration: what the motor's\n"
        "# peak current and supply voltage leave at that speed after friction, gravity and the\n"
        "# reflected rotor inertia, anywhere in the joint ranges (planner.dynamics.urdf).\n"
    )
    if path.exists() and not path.read_text(encoding="utf-8").startswith(MOVEIT_HEADER):
        raise InputError(
            f"{path} exists and was not written by planner",
            "give another path with --moveit-limits; nothing was changed",
        )
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(head + yaml.safe_dump(doc, sort_keys=False), encoding="utf-8")
    return path
