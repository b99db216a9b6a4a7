"""The report's figures as PNG files: the map of the routes, the Gantt chart of the timeline and
the joint voltages and currents of one arm cycle against the motor limits (``make demo`` writes
them for the README). The drawings are the report's own (:mod:`planner.mission.report`)."""

from __future__ import annotations

import base64
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from planner.mission.plan import MissionPlan

__all__ = ["FIGURE_NAMES", "write_figures"]

FIGURE_NAMES = ("map.png", "gantt.png", "motor_limits.png")
"""File names :func:`write_figures` writes (the last only when the plan has a simulated cycle)."""


def write_figures(plan: MissionPlan, out_dir: Path) -> list[Path]:
    """Write the report's map, Gantt chart and motor-limit plot as PNG files into ``out_dir``
    (created if needed; only these names are written). Returns the files written."""
    from planner.mission import report

    out_dir.mkdir(parents=True, exist_ok=True)
    images = [("map.png", report._map_figure(plan)), ("gantt.png", report._gantt_figure(plan))]
    elec = report._electrical_figure(plan)
    if elec is not None:
        images.append(("motor_limits.png", elec[0]))
    written = []
    for name, data in images:
        path = out_dir / name
        path.write_bytes(base64.b64decode(data))
        written.append(path)
    return written
