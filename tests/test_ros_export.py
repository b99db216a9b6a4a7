"""ROS 2 exports of an arm move: the JointTrajectory YAML/JSON and the rosbag2 (MCAP and SQLite)
read back with rosbags hold the same samples as the trajectory CSV; efforts are Km·i·n."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import yaml
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore
from typer.testing import CliRunner

from planner.cli.main import app
from planner.errors import InputError
from planner.export.ros import (
    RosTrajectory,
    joint_trajectory_dict,
    ros_trajectory,
    write_rosbag,
)
from planner.machines import load_arm
from planner.trajectory import plan_move

ARGS = ["--robot", "trailer_arm", "--from", "0.1,0.2,0.3", "--to", "0.3,0.5,0.6", "--no-verify"]


@pytest.fixture(scope="module")
def exported(tmp_path_factory: pytest.TempPathFactory) -> Path:
    d = tmp_path_factory.mktemp("ros")
    res = CliRunner().invoke(
        app,
        [
            "trajectory", *ARGS, "--json", str(d / "move.json"), "--csv", str(d / "move.csv"),
            "--ros", str(d / "move.yaml"), "--ros-bag", str(d / "bag"),
        ],
    )  # fmt: skip
    assert res.exit_code == 0, res.output
    return d


def _csv(d: Path) -> tuple[list[str], np.ndarray]:
    lines = (d / "move.csv").read_text().splitlines()
    return lines[0].split(","), np.loadtxt(lines[1:], delimiter=",")


def test_bag_reads_back_with_the_csv_samples(exported: Path) -> None:
    head, csv = _csv(exported)
    n = 3
    assert head[: 1 + 2 * n] == ["time_s", "q1", "q2", "q3", "qd1", "qd2", "qd3"]
    typestore = get_typestore(Stores.ROS2_HUMBLE)
    states, trajs = [], []
    with AnyReader([exported / "bag"], default_typestore=typestore) as reader:
        topics = {c.topic: c.msgtype for c in reader.connections}
        assert topics == {
            "/trailer_arm/joint_trajectory": "trajectory_msgs/msg/JointTrajectory",
            "/trailer_arm/joint_states": "sensor_msgs/msg/JointState",
        }
        for conn, stamp, raw in reader.messages():
            msg = reader.deserialize(raw, conn.msgtype)
            (trajs if conn.msgtype.endswith("JointTrajectory") else states).append((stamp, msg))
    assert len(states) == len(csv) and len(trajs) == 1
    names = ["shoulder", "upper_arm", "forearm"]
    t_bag = np.array([s.header.stamp.sec + 1e-9 * s.header.stamp.nanosec for _, s in states])
    assert np.allclose(t_bag, csv[:, 0], rtol=0, atol=1e-6)  # the CSV keeps µs
    assert np.allclose([stamp * 1e-9 for stamp, _ in states], t_bag, rtol=0, atol=1e-9)
    q = np.array([s.position for _, s in states])
    qd = np.array([s.velocity for _, s in states])
    # the CSV keeps 9 significant digits
    assert np.allclose(q, csv[:, 1 : 1 + n], rtol=1e-8, atol=1e-12)
    assert np.allclose(qd, csv[:, 1 + n : 1 + 2 * n], rtol=1e-8, atol=1e-9)
    assert all(list(s.name) == names for _, s in states)
    jt = trajs[0][1]
    assert list(jt.joint_names) == names
    pts = jt.points
    assert len(pts) == len(csv)
    tf = np.array([p.time_from_start.sec + 1e-9 * p.time_from_start.nanosec for p in pts])
    assert np.allclose(tf, csv[:, 0], rtol=0, atol=1e-6)
    qdd = np.array([p.accelerations for p in pts])
    assert np.allclose(qdd, csv[:, 1 + 2 * n : 1 + 3 * n], rtol=1e-8, atol=1e-8)
    assert np.array_equal(np.array([p.positions for p in pts]), q)


def test_joint_trajectory_yaml_is_message_shaped(exported: Path) -> None:
    doc = yaml.safe_load((exported / "move.yaml").read_text())
    assert set(doc) == {"header", "joint_names", "points"}
    assert doc["joint_names"] == ["shoulder", "upper_arm", "forearm"]
    _, csv = _csv(exported)
    assert len(doc["points"]) == len(csv)
    p0, last = doc["points"][0], doc["points"][-1]
    assert set(p0) == {"positions", "velocities", "accelerations", "effort", "time_from_start"}
    assert p0["time_from_start"] == {"sec": 0, "nanosec": 0}
    assert isinstance(last["time_from_start"]["nanosec"], int)
    assert 0 <= last["time_from_start"]["nanosec"] < 1_000_000_000
    t_last = last["time_from_start"]["sec"] + 1e-9 * last["time_from_start"]["nanosec"]
    assert t_last == pytest.approx(csv[-1, 0], abs=1e-6)
    assert p0["positions"] == pytest.approx(list(csv[0, 1:4]), rel=1e-8)
    summary = json.loads((exported / "move.json").read_text())
    assert t_last == pytest.approx(summary["duration_s"], abs=2e-3)


def test_effort_is_motor_torque_through_the_transmission() -> None:
    arm = load_arm("trailer_arm")
    res = plan_move(arm, [0.1, 0.2, 0.3], [0.3, 0.5, 0.6], verify=False)
    ros = ros_trajectory(res, arm)
    assert ros.effort is not None
    j = arm.joints[0]
    want = res.trajectory.current_A[:, 0] * j.motor.Km_Nm_per_A.v * j.motor_rad_per_joint_unit
    assert np.allclose(ros.effort[:, 0], want, rtol=1e-12)
    # the ball screw: at the start, the force is mostly the reflected rotor inertia's
    # (541 kg) times the acceleration, far above the 122 kg of links'
    k = int(np.argmax(np.abs(res.trajectory.qdd[:, 0])))
    assert abs(ros.effort[k, 0]) > 300.0 * abs(res.trajectory.qdd[k, 0])
    doc = joint_trajectory_dict(ros, stride=100)
    assert len(doc["points"]) == len(range(0, ros.time_s.size, 100)) + (
        (ros.time_s.size - 1) % 100 != 0
    )


def test_sqlite_bag_and_rewrite_rules(tmp_path: Path) -> None:
    t = np.linspace(0.0, 0.01, 11)
    q = np.column_stack([t, 2 * t])
    ros = RosTrajectory(("a", "b"), t, q, np.ones_like(q), np.zeros_like(q))
    out = write_rosbag(ros, tmp_path / "bag", storage="sqlite3", start_time_ns=10**18)
    assert any(p.suffix == ".db3" for p in out.iterdir())
    write_rosbag(ros, tmp_path / "bag")  # a bag we wrote: replaced
    assert any(p.suffix == ".mcap" for p in out.iterdir())
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "notes.txt").write_text("keep me")
    with pytest.raises(InputError, match="not a bag planner wrote"):
        write_rosbag(ros, mine)
    assert (mine / "notes.txt").read_text() == "keep me"
    # a file added to a bag we wrote is kept, and the bag is not replaced
    (out / "notes.txt").write_text("mine")
    with pytest.raises(InputError, match=r"did not write: notes\.txt"):
        write_rosbag(ros, out)
    assert (out / "notes.txt").read_text() == "mine" and any(
        p.suffix == ".mcap" for p in out.iterdir()
    )
    with pytest.raises(ValueError, match="increase"):
        RosTrajectory(("a",), np.array([0.0, 0.0]), np.zeros((2, 1)), np.zeros((2, 1)),
                      np.zeros((2, 1)))  # fmt: skip


def test_yaml_reads_back_as_the_message_dict_for_any_floats(tmp_path: Path) -> None:
    """The directly formatted YAML reads back (PyYAML, YAML 1.1) as joint_trajectory_dict, for
    values whose repr has no dot (1e-05, 5e-324, -3e+20), non-finite efforts and any stride."""
    import math

    import numpy as np

    from planner.export.ros import RosTrajectory, joint_trajectory_dict, write_joint_trajectory

    rng = np.random.default_rng(11)
    for trial in range(12):
        T, n = int(rng.integers(1, 60)), int(rng.integers(1, 4))
        t = np.concatenate([[0.0], np.cumsum(rng.random(T - 1) * 1e-3 + 1e-7)])

        def values(T: int = T, n: int = n) -> np.ndarray:
            a = rng.normal(size=(T, n)) * 10.0 ** rng.integers(-9, 9, size=(T, n))
            a.flat[: min(a.size, 4)] = [1e-05, 5e-324, -3e20, 2.0][: min(a.size, 4)]
            return a

        effort = None if trial % 3 == 0 else values()
        if effort is not None and effort.size > 2:
            effort.flat[1:3] = [math.nan, -math.inf]
        traj = RosTrajectory(
            tuple(f"j{i}" for i in range(n)), t, values(), values(), values(), effort, "base"
        )
        for stride in (1, 4):
            path = write_joint_trajectory(traj, tmp_path / f"m{trial}_{stride}.yaml", stride)
            got = yaml.safe_load(path.read_text())
            want = joint_trajectory_dict(traj, stride)
            assert got["joint_names"] == want["joint_names"]
            assert got["header"] == want["header"]
            assert len(got["points"]) == len(want["points"])
            for g, w in zip(got["points"], want["points"], strict=True):
                assert g["time_from_start"] == w["time_from_start"]
                for key in ("positions", "velocities", "accelerations", "effort"):
                    assert all(isinstance(v, float) for v in g[key]), key
                    np.testing.assert_array_equal(g[key], w[key])  # NaN equals NaN here
