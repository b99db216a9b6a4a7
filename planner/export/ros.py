"""Arm moves for ROS 2: a ``trajectory_msgs/msg/JointTrajectory``-shaped YAML or JSON file, and a
rosbag2 (MCAP or SQLite) with the same trajectory, written by ``rosbags`` (pure Python, no ROS
install needed).

Units are ROS's (REP 103), which are SI: positions in m (prismatic) or rad (revolute),
velocities m/s | rad/s, accelerations m/s² | rad/s², efforts N | N·m.

``effort`` is the motor's electromagnetic torque referred to the joint, ``Km · i · N`` (``N``:
motor rad per joint unit, the ball screw's 2π/lead or the harmonic drive's ratio), from the
current the inverse model needs: what an effort-controlled joint would be commanded. It
includes what the transmission loses (friction, efficiency) and the rotor's own inertia, so it is
not the rigid-body torque a URDF-only model computes; the difference is that loss.

The bag holds, on ``/<arm>/joint_trajectory``, one JointTrajectory message (stamped at
``start_time_ns``), and on ``/<arm>/joint_states`` one ``sensor_msgs/msg/JointState`` per sample
(position, velocity, effort; header stamp = start + t). Bag format: rosbag2 metadata version 8
(ROS 2 Iron and later read it; the ``.mcap`` inside also opens alone in Foxglove and in
``ros2 bag`` with the MCAP plugin).
"""

from __future__ import annotations

import json
import re
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Literal

import numpy as np
from numpy.typing import NDArray
from pydantic import JsonValue

from planner.errors import InputError

if TYPE_CHECKING:
    from rosbags.typesys.store import Msg

    from planner.machines import ArmModel
    from planner.trajectory.result import MoveResult

__all__ = [
    "BAG_MARKER",
    "RosTrajectory",
    "joint_trajectory_dict",
    "read_rosbag_states",
    "ros_trajectory",
    "write_joint_trajectory",
    "write_rosbag",
]

FloatArray = NDArray[np.float64]

BAG_MARKER = "planner.export.ros"
"""``custom_data`` key of bags this module writes: only such a bag is replaced by a rewrite."""


@dataclass(frozen=True)
class RosTrajectory:
    """A joint trajectory as ROS 2 sees it.

    Attributes:
        joint_names: joint names, in the order of the columns, (n,).
        time_s: time from start of each sample, shape (T,), s, increasing, starting at 0.
        positions: shape (T, n), m | rad.
        velocities: shape (T, n), m/s | rad/s.
        accelerations: shape (T, n), m/s² | rad/s².
        effort: shape (T, n), N | N·m, or None (not known).
        frame_id: header frame of the messages ("" in JointTrajectory is usual).
    """

    joint_names: tuple[str, ...]
    time_s: FloatArray
    positions: FloatArray
    velocities: FloatArray
    accelerations: FloatArray
    effort: FloatArray | None = None
    frame_id: str = ""

    def __post_init__(self) -> None:
        n = len(self.joint_names)
        t = np.asarray(self.time_s)
        arrays = [self.positions, self.velocities, self.accelerations]
        if self.effort is not None:
            arrays.append(self.effort)
        if t.ndim != 1 or any(np.shape(a) != (t.size, n) for a in arrays):
            raise ValueError(f"arrays must be (T,) and (T, {n}); got time {t.shape}")
        if t.size and (t[0] < 0.0 or np.any(np.diff(t) <= 0.0)):
            raise ValueError("time_s must start at ≥ 0 and increase strictly")


def ros_trajectory(result: MoveResult, arm: ArmModel) -> RosTrajectory:
    """The planned trajectory of ``result`` (a move of ``arm``) with joint names and efforts
    ``Km · i · N`` (see the module docstring)."""
    tr = result.trajectory
    km = np.array([j.motor.Km_Nm_per_A.v for j in arm.joints])
    ratio = np.array([j.motor_rad_per_joint_unit for j in arm.joints])
    return RosTrajectory(
        tuple(result.joint_names),
        np.asarray(tr.time_s, float),
        np.asarray(tr.q, float),
        np.asarray(tr.qd, float),
        np.asarray(tr.qdd, float),
        np.asarray(tr.current_A, float) * km * ratio,
    )


def _stamp(t_s: float) -> dict[str, int]:
    ns = round(t_s * 1e9)
    return {"sec": ns // 1_000_000_000, "nanosec": ns % 1_000_000_000}


def _every(traj: RosTrajectory, stride: int) -> NDArray[np.intp]:
    """Sample indices kept at ``stride``: every stride-th, and always the last one."""
    if stride < 1:
        raise InputError(f"stride {stride} must be ≥ 1")
    idx = np.arange(0, traj.time_s.size, stride)
    if traj.time_s.size and idx[-1] != traj.time_s.size - 1:
        idx = np.append(idx, traj.time_s.size - 1)
    return idx


def joint_trajectory_dict(traj: RosTrajectory, stride: int = 1) -> dict[str, JsonValue]:
    """The trajectory as a ``trajectory_msgs/msg/JointTrajectory`` (as ``ros2 topic echo``
    prints it): ``header``, ``joint_names``, ``points`` with ``positions``, ``velocities``,
    ``accelerations``, ``effort`` ([] if unknown) and ``time_from_start {sec, nanosec}``.
    ``stride`` keeps every stride-th sample (and the last)."""
    pts: list[JsonValue] = []
    for k in _every(traj, stride):
        pts.append(
            {
                "positions": [float(v) for v in traj.positions[k]],
                "velocities": [float(v) for v in traj.velocities[k]],
                "accelerations": [float(v) for v in traj.accelerations[k]],
                "effort": [] if traj.effort is None else [float(v) for v in traj.effort[k]],
                "time_from_start": {**_stamp(float(traj.time_s[k]))},
            }
        )
    return {
        "header": {"stamp": {"sec": 0, "nanosec": 0}, "frame_id": traj.frame_id},
        "joint_names": list(traj.joint_names),
        "points": pts,
    }


# a value (after "[" or ", ") whose repr has no dot: 1e-05; field names and the integer
# stamps never match
_BARE_EXPONENT = re.compile(r"([\[ ]-?\d+)(e[-+]\d+)")
_NAN = re.compile(r"(?<![\w.])nan(?!\w)")
_INF = re.compile(r"(?<![\w.])(-?)inf(?!\w)")


def _yaml_text(traj: RosTrajectory, stride: int) -> str:
    """:func:`joint_trajectory_dict`'s document as block YAML with flow lists, formatted
    directly from the arrays (one %-format per point; ``yaml.safe_dump`` takes minutes on a
    mission's moves, a dict per point a tenth of a second); it reads back equal.

    Floats are Python's shortest round-trip ``repr``, made YAML 1.1 floats (PyYAML and ROS's
    launch tools read a float only with a dot): ``1e-05`` → ``1.0e-05``, ``nan`` → ``.nan``,
    ``inf`` → ``.inf``.
    """
    n = len(traj.joint_names)
    idx = _every(traj, stride)
    values = "[" + ", ".join(["%r"] * n) + "]" if n else "[]"
    effort = "[]" if traj.effort is None else values
    point = (
        f"- positions: {values}\n  velocities: {values}\n  accelerations: {values}\n"
        f"  effort: {effort}\n  time_from_start: {{sec: %d, nanosec: %d}}\n"
    )
    cols = [traj.positions[idx], traj.velocities[idx], traj.accelerations[idx]]
    if traj.effort is not None:
        cols.append(traj.effort[idx])
    ns = [round(t * 1e9) for t in np.asarray(traj.time_s, float)[idx].tolist()]
    stamps = np.array([divmod(v, 1_000_000_000) for v in ns], dtype=np.int64).reshape(-1, 2)
    data = np.column_stack([np.asarray(c, float) for c in cols])
    rows = data.tolist() if n else []
    body = "".join(
        [point % (*row, *st) for row, st in zip(rows, stamps.tolist(), strict=True)]
        if n
        else [point % tuple(st) for st in stamps.tolist()]
    )
    body = _BARE_EXPONENT.sub(r"\1.0\2", body)
    if not np.isfinite(data).all():
        body = _INF.sub(r"\1.inf", _NAN.sub(".nan", body))
    head = [
        "header:",
        "  stamp: {sec: 0, nanosec: 0}",
        f"  frame_id: {json.dumps(traj.frame_id)}",
        "joint_names: [" + ", ".join(json.dumps(name) for name in traj.joint_names) + "]",
        "points:" if idx.size else "points: []",
    ]
    return "\n".join(head) + "\n" + body


def write_joint_trajectory(traj: RosTrajectory, path: str | Path, stride: int = 1) -> Path:
    """Write :func:`joint_trajectory_dict` as YAML (``.yaml``/``.yml``, loadable by
    ``ros2 topic pub --yaml`` style tools) or JSON (any other suffix), atomically."""
    p = Path(path)
    if stride < 1:
        raise InputError(f"stride {stride} must be ≥ 1")
    if p.suffix.lower() in (".yaml", ".yml"):
        text = _yaml_text(traj, stride)
    else:
        text = json.dumps(joint_trajectory_dict(traj, stride), indent=1) + "\n"
    p.parent.mkdir(parents=True, exist_ok=True)
    tmp = p.with_name(p.name + ".tmp")
    tmp.write_text(text, encoding="utf-8")
    tmp.replace(p)
    return p


def _is_our_bag(path: Path) -> bool:
    meta = path / "metadata.yaml"
    if not meta.is_file():
        return False
    import yaml

    try:
        doc = yaml.safe_load(meta.read_text(encoding="utf-8"))
        custom = doc["rosbag2_bagfile_information"].get("custom_data") or {}
    except (yaml.YAMLError, KeyError, TypeError, AttributeError, OSError):
        return False
    return isinstance(custom, dict) and BAG_MARKER in custom


def _bag_files(path: Path) -> list[str]:
    """The storage files a bag's metadata.yaml lists (relative names)."""
    import yaml

    try:
        doc = yaml.safe_load((path / "metadata.yaml").read_text(encoding="utf-8"))
        rel = doc["rosbag2_bagfile_information"].get("relative_file_paths") or []
    except (yaml.YAMLError, KeyError, TypeError, AttributeError, OSError):
        return []
    return [str(r) for r in rel if isinstance(r, str) and "/" not in r and r not in ("", "..")]


def write_rosbag(
    traj: RosTrajectory,
    path: str | Path,
    namespace: str = "arm",
    storage: Literal["mcap", "sqlite3"] = "mcap",
    start_time_ns: int = 0,
    states: bool = True,
) -> Path:
    """Write ``traj`` as a rosbag2 folder at ``path`` (see the module docstring for topics).

    A folder this function wrote before is replaced; any other existing path is refused.

    Args:
        namespace: topic namespace (``/<namespace>/joint_trajectory``, ``.../joint_states``).
        storage: ``mcap`` (one ``.mcap`` file) or ``sqlite3`` (``.db3``).
        start_time_ns: bag time of the first sample, ns since the epoch (0: deterministic).
        states: also write one JointState per sample.

    Raises:
        InputError: ``path`` exists and is not a bag this function wrote, or a bad namespace.
    """
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    p = Path(path)
    ns = namespace.strip("/")
    if not ns or not all(part.replace("_", "a").isalnum() for part in ns.split("/")):
        raise InputError(f"ROS namespace {namespace!r}", "use letters, digits, '_' and '/'")
    if p.exists():
        if not _is_our_bag(p):
            raise InputError(
                f"{p} exists and is not a bag planner wrote",
                "give a new folder name (a rosbag2 is a folder); nothing was changed",
            )
        # remove only what the bag writer wrote (metadata.yaml and the bag's own storage
        # files it lists); a file someone added to the folder is kept, and the bag refused
        ours = {p / "metadata.yaml", *(p / f for f in _bag_files(p))}
        extra = [q.name for q in p.iterdir() if q not in ours]
        if extra:
            raise InputError(
                f"{p} holds files planner did not write: {', '.join(sorted(extra))}",
                "move them out or give a new folder name; nothing was changed",
            )
        for q in ours:
            q.unlink(missing_ok=True)
        p.rmdir()
    ts = get_typestore(Stores.ROS2_HUMBLE)
    jt_t = ts.types["trajectory_msgs/msg/JointTrajectory"]
    jtp_t = ts.types["trajectory_msgs/msg/JointTrajectoryPoint"]
    js_t = ts.types["sensor_msgs/msg/JointState"]
    header_t = ts.types["std_msgs/msg/Header"]
    time_t = ts.types["builtin_interfaces/msg/Time"]
    dur_t = ts.types["builtin_interfaces/msg/Duration"]

    def stamp(ns_total: int) -> Msg:
        return time_t(sec=ns_total // 1_000_000_000, nanosec=ns_total % 1_000_000_000)

    names = list(traj.joint_names)
    effort = traj.effort
    points = []
    for k in range(traj.time_s.size):
        d = _stamp(float(traj.time_s[k]))
        points.append(
            jtp_t(
                positions=np.ascontiguousarray(traj.positions[k], dtype=np.float64),
                velocities=np.ascontiguousarray(traj.velocities[k], dtype=np.float64),
                accelerations=np.ascontiguousarray(traj.accelerations[k], dtype=np.float64),
                effort=np.zeros(0) if effort is None else np.ascontiguousarray(effort[k], float),
                time_from_start=dur_t(sec=d["sec"], nanosec=d["nanosec"]),
            )
        )
    msg = jt_t(
        header=header_t(stamp=stamp(start_time_ns), frame_id=traj.frame_id),
        joint_names=names,
        points=points,
    )
    plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
    p.parent.mkdir(parents=True, exist_ok=True)
    with Writer(p, version=8, storage_plugin=plugin) as w:
        w.set_custom_data(BAG_MARKER, "1")
        c_jt = w.add_connection(f"/{ns}/joint_trajectory", jt_t.__msgtype__, typestore=ts)
        w.write(c_jt, start_time_ns, ts.serialize_cdr(msg, jt_t.__msgtype__))
        if states:
            c_js = w.add_connection(f"/{ns}/joint_states", js_t.__msgtype__, typestore=ts)
            for k in range(traj.time_s.size):
                t_ns = start_time_ns + round(float(traj.time_s[k]) * 1e9)
                js = js_t(
                    header=header_t(stamp=stamp(t_ns), frame_id=traj.frame_id),
                    name=names,
                    position=np.ascontiguousarray(traj.positions[k], dtype=np.float64),
                    velocity=np.ascontiguousarray(traj.velocities[k], dtype=np.float64),
                    effort=np.zeros(0)
                    if effort is None
                    else np.ascontiguousarray(effort[k], dtype=np.float64),
                )
                w.write(c_js, t_ns, ts.serialize_cdr(js, js_t.__msgtype__))
    return p


def read_rosbag_states(path: str | Path, topic_suffix: str = "joint_states") -> list[object]:
    """The JointState messages of a bag (deserialised), in order: for checks and tests."""
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    out: list[object] = []
    with AnyReader([Path(path)], default_typestore=get_typestore(Stores.ROS2_HUMBLE)) as reader:
        conns = [c for c in reader.connections if c.topic.endswith(topic_suffix)]
        for conn, _t, raw in reader.messages(connections=conns):
            out.append(reader.deserialize(raw, conn.msgtype))
    return out
