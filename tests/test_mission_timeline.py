"""The timeline: activities back to back, of known kinds."""

from __future__ import annotations

import pytest

from planner.errors import PlannerError
from planner.mission import (
    Timeline,
)


def test_timeline_refuses_unknown_kinds_and_gaps() -> None:
    tl = Timeline()
    tl.add("drive", 3.0, 0, None, True, "x")
    tl.add("auger", 2.0, 0, "p", True, "y")
    tl.check()
    with pytest.raises(PlannerError):
        tl.add("fly", 1.0, 0, None, True, "z")
    from dataclasses import replace

    tl.activities[1] = replace(tl.activities[1], start_s=3.5)
    with pytest.raises(PlannerError, match="starts at"):
        tl.check()
