"""Writing a plan: ``plan.json``, ``plan.geojson`` (legs, stops, samples, zones, radio range for
QGIS), ``trajectories/`` (per distinct arm move a CSV and a ROS 2 JointTrajectory YAML, per leg
a CSV) and ``report.html``, into an output folder the tool owns (:mod:`planner.outputs`).

Columns of the CSVs (units in the names): legs :data:`planner.routing.route.LEG_CSV_COLUMNS`
(the same for every leg, from t = 0); arm moves ``time_s, q1..qn, qd1..qdn, qdd1..qddn,
V1..Vn`` (:meth:`planner.trajectory.result.MoveResult.write_csv`)."""

from __future__ import annotations

import multiprocessing as mp
import os
import sys
import threading
from collections.abc import Callable
from functools import partial
from pathlib import Path

import numpy as np

from planner.export.ros import ros_trajectory, write_joint_trajectory
from planner.gis import write_plan_geojson
from planner.jsonio import write_json
from planner.mission.geo import plan_geometry
from planner.mission.kept_moves import KeptCsvs
from planner.mission.legs import LegPlan
from planner.mission.moves import PlannedMove
from planner.mission.plan import MissionPlan
from planner.mission.report_writer import ReportWriter
from planner.outputs import publish_dir
from planner.procs import die_with_parent, join_background_imports
from planner.routing.route import write_leg_csv

__all__ = ["ROS_STRIDE", "write_outputs", "write_trajectories"]

ROS_STRIDE = 10
"""Every 10th sample of a move's 1 kHz trajectory (and its last) goes to its ROS YAML: 100 Hz
waypoints, each with position, velocity and acceleration, which joint_trajectory_controller's
quintic interpolation follows within the planned motion; the 1 kHz samples are in the CSV."""


def write_outputs(
    plan: MissionPlan,
    out_dir: Path,
    report: bool = True,
    force: bool = False,
    forked: bool = False,
    kept_csvs: KeptCsvs | None = None,
    report_writer: ReportWriter | None = None,
) -> Path:
    """Write ``plan.json``, ``plan.geojson``, ``trajectories/`` and (``report``)
    ``report.html`` to ``out_dir``.

    ``forked``: write the arm moves' 1 kHz CSVs and the report in two forked processes while
    this one writes the rest (the command line does; a server's threads should not fork). The files
    are the same; what such a process fails to write, this one writes.

    ``kept_csvs``: the move CSVs kept by earlier plans (copied instead of formatted again;
    the ones formatted are kept there). When every one is kept, they are copied here.

    ``report_writer``: a process forked earlier that writes the report
    (:mod:`~planner.mission.report_writer`), used instead of forking one here.

    Through :func:`planner.outputs.publish_dir`: everything is written to a temporary folder
    beside ``out_dir`` first, then published; only files an earlier plan output wrote (its
    marker lists them) are replaced or removed, a non-empty folder that is not a plan output
    is refused unless ``force`` (and even then no file in it is removed or overwritten).
    Returns ``out_dir``.

    Raises:
        planner.outputs.OutputFolderError: ``out_dir`` is a file, or a foreign folder.
    """

    def write(tmp: Path) -> None:
        # Split in three of about equal weight on the bundled mission (0.3–0.6 s CPU each):
        # the report and the 1 kHz move CSVs in the forked processes, the rest here.
        kept = _kept_csv_paths(plan, kept_csvs)
        csvs = partial(_write_move_csvs, kept_csvs=kept_csvs, kept=kept)
        parts: list[tuple[Callable[[MissionPlan, Path], object], Path]] = []
        all_kept = kept_csvs is not None and all(p.is_file() for p in kept.values())
        if not all_kept:
            parts.append((csvs, tmp / "trajectories"))
        if report:
            parts.append((_write_report, tmp / "report.html"))
        started: list[
            tuple[Callable[[MissionPlan, Path], object], Path, mp.process.BaseProcess | None]
        ] = []
        try:
            for fn, path in parts:
                proc = None
                if fn is _write_report and report_writer is not None:
                    proc = report_writer.send(plan, path)
                if proc is None and forked:
                    proc = _start(fn, plan, path)
                started.append((fn, path, proc))
            write_json(plan.to_json(), tmp / "plan.json")
            write_plan_geojson(plan_geometry(plan), tmp / "plan.geojson")
            _write_ros_and_legs(plan, tmp / "trajectories")
            if all_kept:
                csvs(plan, tmp / "trajectories")
            for fn, path, proc in started:
                if not _joined(proc):
                    fn(plan, path)
        except BaseException:
            # interrupted or failed: the writers end before the temporary folder is removed
            # (one still writing there would leave it behind)
            for _fn, _path, proc in started:
                _stop(proc)
            raise

    publish_dir(Path(out_dir), "plan", write, force=force)
    return Path(out_dir)


def _write_report(plan: MissionPlan, path: Path) -> None:
    # imported here: matplotlib loads only when a report is written
    from planner.mission.report import write_report

    write_report(plan, path)


def _child(
    fn: Callable[[MissionPlan, Path], object], plan: MissionPlan, path: Path, parent_pid: int
) -> None:
    """In a forked process: ``fn(plan, path)``, printing nothing (the parent owns the terminal:
    its stream locks may have been held by another thread at the fork)."""
    die_with_parent(parent_pid)
    # left open: a traceback on failure goes there too, and the process ends with os._exit
    sys.stdout = sys.stderr = open(os.devnull, "w", encoding="utf-8")  # noqa: SIM115
    fn(plan, path)


def _start(
    fn: Callable[[MissionPlan, Path], object], plan: MissionPlan, path: Path
) -> mp.process.BaseProcess | None:
    """A forked process running ``fn(plan, path)``, or None where one cannot be forked (no
    fork, a daemon process, not the main thread)."""
    if (
        "fork" not in mp.get_all_start_methods()
        or mp.current_process().daemon
        or threading.current_thread() is not threading.main_thread()
    ):
        return None
    join_background_imports()  # no fork while another thread imports
    proc = mp.get_context("fork").Process(
        target=_child, args=(fn, plan, path, os.getpid()), daemon=True
    )
    proc.start()
    return proc


def _stop(proc: mp.process.BaseProcess | None) -> None:
    """Kill a process of :func:`_start` and wait for it."""
    if proc is not None and proc.pid is not None:
        proc.kill()
        proc.join()


def _joined(proc: mp.process.BaseProcess | None) -> bool:
    """Wait for a process of :func:`_start`; True if it did its part (exit 0)."""
    if proc is None:
        return False
    proc.join()  # on an interrupt, write() stops it
    return proc.exitcode == 0


def write_trajectories(plan: MissionPlan, folder: Path) -> None:
    """``move_<key>.csv`` (1 kHz) and ``move_<key>.ros.yaml`` (a
    ``trajectory_msgs/JointTrajectory`` at 100 Hz, :data:`ROS_STRIDE`; :mod:`planner.export.ros`)
    for each distinct arm move and ``leg_<index>.csv`` for each leg,
    into ``folder`` (created)."""
    _write_move_csvs(plan, folder)
    _write_ros_and_legs(plan, folder)


def _kept_csv_paths(plan: MissionPlan, kept_csvs: KeptCsvs | None) -> dict[str, Path]:
    """Where ``kept_csvs`` keeps each move's CSV, by move key (empty without)."""
    if kept_csvs is None:
        return {}
    return {key: kept_csvs.path(_csv_arrays(mv)) for key, mv in plan.moves.items()}


def _csv_arrays(mv: PlannedMove) -> tuple[np.ndarray, ...]:
    """The arrays a move's CSV is formatted from (:meth:`MoveResult.write_csv`)."""
    tr = mv.result.trajectory
    return (tr.time_s, tr.q, tr.qd, tr.qdd, tr.voltage_V)


def _write_move_csvs(
    plan: MissionPlan,
    folder: Path,
    kept_csvs: KeptCsvs | None = None,
    kept: dict[str, Path] | None = None,
) -> None:
    folder.mkdir(parents=True, exist_ok=True)
    for key, mv in plan.moves.items():
        path = folder / f"move_{key}.csv"
        if kept_csvs is not None and kept and kept_csvs.copy_to(kept[key], path):
            continue
        mv.result.write_csv(path)
        if kept_csvs is not None and kept:
            kept_csvs.keep(kept[key], path)


def _write_ros_and_legs(plan: MissionPlan, folder: Path) -> None:
    folder.mkdir(parents=True, exist_ok=True)
    arm = plan.prepared.arm if plan.prepared is not None else None
    if arm is not None:
        for key, mv in plan.moves.items():
            traj = ros_trajectory(mv.result, arm)
            write_joint_trajectory(traj, folder / f"move_{key}.ros.yaml", stride=ROS_STRIDE)
    for leg in plan.legs:
        _write_leg_csv(plan, leg, folder / f"leg_{leg.index:03d}.csv")


def _write_leg_csv(plan: MissionPlan, leg: LegPlan, path: Path) -> None:
    if leg.route is not None:
        leg.route.write_csv(path)
        return
    # a leg that does not move (its ends coincide): its two poses, standing, at t = 0
    prep = plan.prepared
    xy = leg.path_xy_m if prep is not None else np.zeros((0, 3))
    n = len(xy)
    if prep is not None and n:
        x, y, yaw = xy[:, 0], xy[:, 1], xy[:, 2]
        lon, lat = prep.site.frame.to_lonlat(x, y)
        lon, lat = np.atleast_1d(lon).astype(float), np.atleast_1d(lat).astype(float)
        heading = np.array(
            [
                prep.site.frame.heading_from_yaw(a, b, w)
                for a, b, w in zip(lon, lat, yaw, strict=True)
            ]
        )
    else:
        x = y = yaw = lon = lat = heading = np.zeros(0)
    zeros = np.zeros(n)
    write_leg_csv(
        path, zeros, zeros, x, y, yaw, lon, lat, heading, zeros, zeros, np.ones(n), ("stop",) * n
    )
