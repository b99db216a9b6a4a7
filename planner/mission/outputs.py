"""Writing a plan: ``plan.json``, ``trajectories/`` (one CSV per distinct arm move and per leg)
and ``report.html``, into an output folder the tool owns (:mod:`planner.outputs`)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from planner.jsonio import write_json
from planner.mission.legs import LegPlan
from planner.mission.plan import MissionPlan
from planner.outputs import publish_dir

__all__ = ["write_outputs", "write_trajectories"]


def write_outputs(
    plan: MissionPlan, out_dir: Path, report: bool = True, force: bool = False
) -> Path:
    """Write ``plan.json``, ``trajectories/`` and (``report``) ``report.html`` to ``out_dir``.

    Through :func:`planner.outputs.publish_dir`: everything is written to a temporary folder
    beside ``out_dir`` first, then published; only files an earlier plan output wrote (its
    marker lists them) are replaced or removed, a non-empty folder that is not a plan output
    is refused unless ``force`` (and even then no file in it is removed or overwritten).
    Returns ``out_dir``.

    Raises:
        planner.outputs.OutputFolderError: ``out_dir`` is a file, or a foreign folder.
    """

    def write(tmp: Path) -> None:
        write_trajectories(plan, tmp / "trajectories")
        write_json(plan.to_json(), tmp / "plan.json")
        if report:
            # imported here: matplotlib loads only when a report is written
            from planner.mission.report import write_report

            write_report(plan, tmp / "report.html")

    publish_dir(Path(out_dir), "plan", write, force=force)
    return Path(out_dir)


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
