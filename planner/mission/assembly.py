"""Timeline assembly and binding attribution.

The schedule's trips, the routed legs and the planned cycles become one contiguous
:class:`~planner.mission.timeline.Timeline`, with a record per trip and per sample; then the
verdict says which constraint binds (:func:`binding_of`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

from pydantic import JsonValue

from planner.errors import Violation
from planner.mission.cycle import CycleResult, PlannedMove
from planner.mission.jobs import drill_record
from planner.mission.legs import LegPlan
from planner.mission.prepare import Prepared
from planner.mission.results import SampleRecord, TripRecord
from planner.mission.scheduler import Schedule
from planner.mission.timeline import Timeline

__all__ = ["VERIFY_ONLY", "Assembly", "assemble_timeline", "binding_of"]

VERIFY_ONLY = frozenset({"tracking", "route_verification"})
"""Constraints that make a plan unverified but not infeasible (the motion exists)."""


@dataclass
class Assembly:
    """The assembled mission.

    Attributes:
        timeline: every activity, back to back.
        sources: per activity (same order), the leg or move it comes from (None for fixed
            service times).
        trips, samples: their records, in mission time order.
        moves: the distinct arm moves, by cache key.
    """

    timeline: Timeline = field(default_factory=Timeline)
    sources: list[LegPlan | PlannedMove | None] = field(default_factory=list)
    trips: list[TripRecord] = field(default_factory=list)
    samples: list[SampleRecord] = field(default_factory=list)
    moves: dict[str, PlannedMove] = field(default_factory=dict)

    def add_leg(self, leg: LegPlan, trip: int) -> None:
        """Append a drive leg."""
        self.timeline.add(
            "drive",
            leg.duration_s,
            trip,
            None,
            leg.verified,
            f"drive {leg.from_id} → {leg.to_id}",
            f"trajectories/leg_{leg.index:03d}.csv",
            {"leg": leg.index, "length_m": leg.length_m, "routed": leg.route is not None},
        )
        self.sources.append(leg)

    def add_move(self, mv: PlannedMove, trip: int, pid: str) -> None:
        """Append an arm move of point ``pid``."""
        self.moves.setdefault(mv.cache_key, mv)
        detail: dict[str, JsonValue] = {"cache_hit": mv.cache_hit}
        if mv.result.binding is not None:
            detail["binding"] = mv.result.binding.to_json()
        if mv.contact:
            detail["contact"] = dict(mv.contact)
        self.timeline.add(
            mv.kind,
            mv.duration_s,
            trip,
            pid,
            mv.verified,
            mv.label,
            f"trajectories/move_{mv.cache_key}.csv",
            detail,
        )
        self.sources.append(mv)

    def add_service(
        self, kind: str, duration_s: float, trip: int, pid: str | None, label: str
    ) -> None:
        """Append a fixed service time (settling, unloading)."""
        self.timeline.add(kind, duration_s, trip, pid, True, label)
        self.sources.append(None)


def assemble_timeline(
    prep: Prepared, sched: Schedule, legs: Sequence[LegPlan], cycles: dict[int, CycleResult]
) -> Assembly:
    """The mission's timeline: per trip, the leg to each point, the vehicle settling, the
    point's cycle (when it could be planned), the leg home and the unloading.

    Args:
        prep: the prepared mission.
        sched: the trips (point indices in mission order).
        legs: every leg, in trip order (``len(trip) + 1`` per trip).
        cycles: the planned cycle of each point index (missing: not planned).
    """
    mission = prep.mission
    auger = mission.mode == "onboard_auger"
    ids = [p.id for p in mission.points]
    out = Assembly()
    tl = out.timeline
    leg_iter = iter(legs)
    settle = mission.service.settle_s
    for ti, trip in enumerate(sched.trips):
        t_start = tl.now_s
        for i in trip:
            out.add_leg(next(leg_iter), ti)
            pid = ids[i]
            s_start = tl.now_s
            if settle > 0:
                out.add_service("wait", settle, ti, pid, "vehicle settles at the stop")
            cy = cycles.get(i)
            if cy is not None:
                for mv in cy.moves:
                    out.add_move(mv, ti, pid)
            out.samples.append(
                SampleRecord(
                    id=pid,
                    trip=ti,
                    start_s=s_start,
                    end_s=tl.now_s,
                    depth_m=mission.points[i].depth_m if auger else 0.0,
                    verified=cy is not None and cy.verified,
                    tool_slot=trip.index(i) if auger else None,
                    drill=None
                    if cy is None or cy.drill is None
                    else drill_record(mission, i, cy, cy.drill),
                )
            )
        out.add_leg(next(leg_iter), ti)
        if auger:
            out.add_service("unload", mission.service.unload_s, ti, None, "unload the samples")
            out.add_service(
                "unload",
                mission.service.tool_liner_change_s,
                ti,
                None,
                "fit clean tools and empty liners",
            )
        elif mission.service.unload_s > 0:
            out.add_service("unload", mission.service.unload_s, ti, None, "secure the trailer")
        out.trips.append(
            TripRecord(index=ti, start_s=t_start, end_s=tl.now_s, sample_ids=[ids[i] for i in trip])
        )
    tl.check()
    return out


def binding_of(violations: Sequence[Violation], assembly: Assembly) -> tuple[str | None, str]:
    """(binding constraint, where) of a plan.

    With violations: the first that makes the plan infeasible (else the first). Without: the
    limit that binds over the largest share of the planned motion time — per drive leg the
    routing stage's speed limit at each path sample, per arm move the trajectory stage's
    binding limit; fixed service times (unloading, settling, the ablation dwell) are not limits
    and are left out.
    """
    if violations:
        hard = [v for v in violations if v.constraint not in VERIFY_ONLY] or list(violations)
        return hard[0].constraint, hard[0].where
    share: dict[str, float] = {}
    where: dict[str, str] = {}
    tl = assembly.timeline
    for a, src in zip(tl.activities, assembly.sources, strict=True):
        if isinstance(src, LegPlan):
            labels = tuple(src.route.binding) if src.route is not None else ()
            if labels:
                for lab in set(labels):
                    key = f"drive:{lab}"
                    frac = labels.count(lab) / len(labels)
                    share[key] = share.get(key, 0.0) + a.duration_s * frac
                    where.setdefault(key, "drive legs")
            else:
                share["drive:travel_time"] = share.get("drive:travel_time", 0.0) + a.duration_s
                where.setdefault("drive:travel_time", "drive legs")
        elif isinstance(src, PlannedMove) and src.result.binding is not None:
            b = src.result.binding
            key = f"arm:{b.constraint}"
            share[key] = share.get(key, 0.0) + a.duration_s * float(b.share)
            where.setdefault(key, f"joint {b.joint}")
    if not share:
        return None, ""
    key = max(share, key=lambda k: share[k])
    total = tl.now_s or 1.0
    return key, f"{where[key]} ({100.0 * share[key] / total:.0f} % of the mission time)"
