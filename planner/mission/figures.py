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


def _ours(path: Path) -> bool:
    """An existing PNG that matplotlib wrote (so a figure of ours, or one like it)."""
    with path.open("rb") as fh:
        head = fh.read(512)
    return head.startswith(b"\x89PNG") and b"Matplotlib" in head


def write_figures(plan: MissionPlan, out_dir: Path) -> list[Path]:
    """Write the report's map, Gantt chart and motor-limit plot as PNG files into ``out_dir``
    (created if needed; only these names are written). Returns the files written.

    Raises:
        InputError: one of the names exists and is not a matplotlib PNG (not ours to replace).
    """
    from planner.errors import InputError
    from planner.mission import report

    for name in FIGURE_NAMES:
        if (out_dir / name).exists() and not _ours(out_dir / name):
            raise InputError(
                f"{out_dir / name} exists and was not written by planner",
                "choose another folder with --figures; nothing was changed",
            )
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
