"""The activities of the one vehicle, back to back: no gaps, no overlaps.

Each activity starts when the previous one ends; :class:`Timeline` builds them that way and
:meth:`Timeline.check` proves it (the tests call it on every plan).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

from pydantic import JsonValue

from planner.errors import PlannerError

__all__ = ["KINDS", "Activity", "ActivityKind", "Timeline"]

ActivityKind = Literal[
    "drive", "arm_move", "thread_tool", "auger", "retract", "deposit", "unload", "ablation", "wait"
]
KINDS: tuple[str, ...] = (
    "drive",
    "arm_move",
    "thread_tool",
    "auger",
    "retract",
    "deposit",
    "unload",
    "ablation",
    "wait",
)


@dataclass(frozen=True)
class Activity:
    """One thing the vehicle (or its arm) does.

    Attributes:
        kind: one of :data:`KINDS`.
        start_s, end_s: mission time, s (0 = leaving the base on the first trip).
        trip: trip index (0-based).
        sample_id: the point it serves (None for drives between points, unloading).
        verified: checked by forward simulation (True for fixed service times).
        label: what it does.
        ref: name of its trajectory CSV in ``trajectories/`` ("" if none).
        detail: extra figures (route length, binding limit, contact force ...).
    """

    kind: str
    start_s: float
    end_s: float
    trip: int
    sample_id: str | None
    verified: bool
    label: str
    ref: str = ""
    detail: dict[str, JsonValue] = field(default_factory=dict)

    @property
    def duration_s(self) -> float:
        """end − start, s."""
        return self.end_s - self.start_s

    def to_json(self) -> dict[str, JsonValue]:
        """plan.json form."""
        out: dict[str, JsonValue] = {
            "kind": self.kind,
            "start_s": self.start_s,
            "end_s": self.end_s,
            "trip": self.trip,
            "sample_id": self.sample_id,
            "verified": self.verified,
            "label": self.label,
        }
        if self.ref:
            out["trajectory"] = self.ref
        if self.detail:
            out["detail"] = self.detail
        return out


@dataclass
class Timeline:
    """Append-only list of activities; each starts where the last ended."""

    activities: list[Activity] = field(default_factory=list)

    @property
    def now_s(self) -> float:
        """End of the last activity, s."""
        return self.activities[-1].end_s if self.activities else 0.0

    def add(
        self,
        kind: str,
        duration_s: float,
        trip: int,
        sample_id: str | None,
        verified: bool,
        label: str,
        ref: str = "",
        detail: dict[str, JsonValue] | None = None,
    ) -> Activity:
        """Append an activity of ``duration_s`` (≥ 0) starting now."""
        if kind not in KINDS:
            raise PlannerError(f"activity kind {kind!r} is not one of {KINDS}")
        if not duration_s >= 0.0:
            raise PlannerError(f"activity {label!r} has a negative or NaN duration {duration_s}")
        start = self.now_s
        act = Activity(
            kind,
            start,
            start + float(duration_s),
            trip,
            sample_id,
            verified,
            label,
            ref,
            dict(detail or {}),
        )
        self.activities.append(act)
        return act

    def check(self, tol_s: float = 1e-9) -> None:
        """Raise unless the activities are contiguous, ordered and of known kinds."""
        prev = 0.0
        for k, a in enumerate(self.activities):
            if a.kind not in KINDS:
                raise PlannerError(f"activity {k} has unknown kind {a.kind!r}")
            if abs(a.start_s - prev) > tol_s:
                raise PlannerError(f"activity {k} starts at {a.start_s}, the previous ended {prev}")
            if a.end_s < a.start_s:
                raise PlannerError(f"activity {k} ends before it starts")
            prev = a.end_s

    def to_json(self) -> list[JsonValue]:
        """plan.json ``activities``."""
        return [a.to_json() for a in self.activities]
