"""Which points a mission cannot reach, and why, found before any route is searched.

The routing stage keeps every pose of the vehicle (its rear-axle midpoint) within the radio
range or tether length of the operator's station (the centroid of the site's ``base``
feature; ``planner.routing.site.Site.station_xy_m``). A point whose every stop candidate lies
beyond that range can be reached by no leg, whatever the search does; saying "no stop ...
without hitting the site limits" or "lower the safety margins" for it blames the wrong
constraint. :func:`comms_unreachable` finds these points from the geometry alone (no routing),
so ``planner check`` says it too, and :func:`no_stop_cause` words the headline of any point left
without a stop. :func:`keep_points` is what lets the plan go on with the points that remain.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:  # the mission stage's own types; no import cycle at run time
    from planner.mission.poses import StopSearch
    from planner.mission.prepare import Prepared

__all__ = ["Unreachable", "comms_unreachable", "keep_points", "no_stop_cause"]


@dataclass(frozen=True)
class Unreachable:
    """A point out of comms reach.

    Attributes:
        point_id: the point.
        distance_m: from the operator's station to the point, m.
        nearest_stop_m: from the station to the nearest stop candidate of the point, m (the
            point's own distance when it has no candidate).
        range_m: the radio range or tether length, m.
        kind: "radio" or "tether".
    """

    point_id: str
    distance_m: float
    nearest_stop_m: float
    range_m: float
    kind: str

    @property
    def constraint(self) -> str:
        """Name of the binding constraint in plan.json: ``comms_range``."""
        return "comms_range"

    @property
    def message(self) -> str:
        """ "B1 is 262 m from the base, beyond the 150 m radio range" (and the fix)."""
        what = "radio range" if self.kind == "radio" else "tether length"
        return (
            f"{self.point_id} is {_m(self.distance_m)} m from the base, beyond the "
            f"{_m(self.range_m)} m {what}; move the point closer, or set comms.range_m if the "
            f"{'radio reaches' if self.kind == 'radio' else 'tether is'} further"
        )


def _m(x: float) -> str:
    return f"{x:.0f}" if abs(x) >= 10 else f"{x:.3g}"


def comms_unreachable(prep: Prepared) -> list[Unreachable]:
    """The points of ``prep`` whose every stop candidate is beyond the comms range, in the
    mission's order (none when the site has no operator station: no comms limit)."""
    station = prep.site.station_xy_m
    if station is None or not math.isfinite(prep.comms_range_m):
        return []
    sx, sy = station
    out = []
    for i, pt in enumerate(prep.mission.points):
        px, py = (float(v) for v in prep.points_xy_m[i])
        d_point = math.hypot(px - sx, py - sy)
        cands = prep.stops[i].candidates if i < len(prep.stops) else ()
        d_stop = min((math.hypot(c.x_m - sx, c.y_m - sy) for c in cands), default=d_point)
        if d_stop > prep.comms_range_m:
            out.append(
                Unreachable(pt.id, d_point, d_stop, prep.comms_range_m, prep.mission.comms.kind)
            )
    return out


def no_stop_cause(prep: Prepared, search: StopSearch) -> tuple[str, str]:
    """(constraint, message) for a point left with no stop candidate: ``comms_range`` when the
    comms range refused its stops (or the point is beyond it), else ``stop_pose`` naming the
    counts of what refused the headings."""
    by_id = {u.point_id: u for u in comms_unreachable(prep)}
    unreachable = by_id.get(search.point_id)
    refused = {k: v for k, v in search.refused.items() if v}
    comms = sum(v for k, v in refused.items() if "comms" in k)
    if unreachable is not None or (refused and comms == sum(refused.values())):
        if unreachable is None:
            i = next(k for k, p in enumerate(prep.mission.points) if p.id == search.point_id)
            station = prep.site.station_xy_m or (0.0, 0.0)
            px, py = (float(v) for v in prep.points_xy_m[i])
            d = math.hypot(px - station[0], py - station[1])
            unreachable = Unreachable(
                search.point_id, d, d, prep.comms_range_m, prep.mission.comms.kind
            )
        return unreachable.constraint, unreachable.message
    why = ", ".join(f"{k}: {v}" for k, v in refused.items())
    return (
        "stop_pose",
        f"no vehicle stop puts the point in the arm's reach without hitting the site limits or "
        f"another point (headings refused by {why}); move the point or other points, or lower "
        f"safety margins",
    )


def keep_points(prep: Prepared, keep: list[int]) -> Prepared:
    """``prep`` with only the points at indices ``keep`` (in order): the mission, their local
    positions and their stop searches. The rest of ``prep`` (site, machines, base) is shared."""
    from dataclasses import replace

    m = prep.mission
    mission = m.model_copy(update={"points": [m.points[i] for i in keep]})
    return replace(
        prep,
        mission=mission,
        points_xy_m=np.asarray(prep.points_xy_m[keep], float).reshape(len(keep), 2),
        stops=[prep.stops[i] for i in keep],
    )
