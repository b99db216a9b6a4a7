"""Writing a plan: ``plan.json``, ``trajectories/`` (one CSV per distinct arm move and per leg)
and ``report.html``, replacing the output folder whole or not at all."""

from __future__ import annotations

import shutil
import time
from pathlib import Path

import numpy as np

from planner.jsonio import write_json
from planner.mission.legs import LegPlan
from planner.mission.plan import MissionPlan

__all__ = ["write_outputs", "write_trajectories"]


def write_outputs(plan: MissionPlan, out_dir: Path, report: bool = True) -> Path:
    """Write ``plan.json``, ``trajectories/`` and (``report``) ``report.html`` to ``out_dir``.

    Everything goes to a temporary folder beside ``out_dir`` first, which then replaces
    ``out_dir`` in two renames; an earlier output is never left half overwritten (if writing
    fails, the old folder is untouched and the temporary one removed). Returns ``out_dir``.
    """
    out_dir = Path(out_dir)
    parent = out_dir.resolve().parent
    parent.mkdir(parents=True, exist_ok=True)
    tmp = parent / f".{out_dir.name}.tmp-{time.time_ns()}"
    old = parent / f".{out_dir.name}.old-{time.time_ns()}"
    try:
        tmp.mkdir()
        write_trajectories(plan, tmp / "trajectories")
        write_json(plan.to_json(), tmp / "plan.json")
        if report:
            # imported here: matplotlib loads only when a report is written
            from planner.mission.report import write_report

            write_report(plan, tmp / "report.html")
        if out_dir.exists():
            out_dir.rename(old)
        tmp.rename(out_dir)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        if old.exists() and not out_dir.exists():
            old.rename(out_dir)
        raise
    shutil.rmtree(old, ignore_errors=True)
    return out_dir


def write_trajectories(plan: MissionPlan, folder: Path) -> None:
    """``move_<key>.csv`` for each distinct arm move and ``leg_<index>.csv`` for each leg, into
    ``folder`` (created)."""
    folder.mkdir(parents=True, exist_ok=True)
    for key, mv in plan.moves.items():
        mv.result.write_csv(folder / f"move_{key}.csv")
    for leg in plan.legs:
        _write_leg_csv(plan, leg, folder / f"leg_{leg.index:03d}.csv")


def _write_leg_csv(plan: MissionPlan, leg: LegPlan, path: Path) -> None:
    if leg.route is not None:
        leg.route.write_csv(path)
        return
    # a leg that does not move: its two poses
    prep = plan.prepared
    xy = leg.path_xy_m
    lines = ["x_m,y_m,yaw_rad,lon_deg,lat_deg"]
    if prep is not None and len(xy):
        lon, lat = prep.site.frame.to_lonlat(xy[:, 0], xy[:, 1])
        for (x, y, yaw), lo, la in zip(xy, np.atleast_1d(lon), np.atleast_1d(lat), strict=True):
            lines.append(f"{x:.3f},{y:.3f},{yaw:.6f},{lo:.8f},{la:.8f}")
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
