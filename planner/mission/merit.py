"""Figures of merit of a plan: samples per hour and where the time goes (by activity kind), for
``plan.json``, the headline, the report and the study summary.

:func:`figures_of_merit` takes plain inputs (activity kinds and durations), so it serves a
:class:`~planner.mission.plan.MissionPlan` (``figures_of_merit_of(plan)``) and a batch row alike.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from planner.mission.plan import MissionPlan

__all__ = ["FiguresOfMerit", "figures_of_merit", "figures_of_merit_of"]


@dataclass(frozen=True)
class FiguresOfMerit:
    """Attributes:
    samples: samples taken (ablation: spots).
    duration_s: mission time, s.
    samples_per_hour: samples / (duration_s / 3600); 0 for an empty mission.
    time_by_kind_s: activity kind -> total time, s (every kind given, in that order).
    share_by_kind: activity kind -> time / duration_s (0..1).
    """

    samples: int
    duration_s: float
    samples_per_hour: float
    time_by_kind_s: dict[str, float]
    share_by_kind: dict[str, float]

    def to_json(self) -> dict[str, object]:
        """Plain-JSON form (SI)."""
        return {
            "samples": self.samples,
            "duration_s": self.duration_s,
            "samples_per_hour": self.samples_per_hour,
            "time_by_kind_s": dict(self.time_by_kind_s),
            "share_by_kind": dict(self.share_by_kind),
        }

    def headline(self, top: int = 3) -> str:
        """``14.3 samples/h; drive 50 %, unload 40 %, ...`` (the ``top`` largest kinds)."""
        parts = sorted(self.share_by_kind.items(), key=lambda kv: -kv[1])[:top]
        shares = ", ".join(f"{k} {100 * v:.0f} %" for k, v in parts if v > 0)
        return f"{self.samples_per_hour:.1f} samples/h" + (f"; {shares}" if shares else "")


def figures_of_merit(
    activities: Iterable[tuple[str, float]],
    samples: int,
    duration_s: float,
    kinds: Sequence[str] = (),
) -> FiguresOfMerit:
    """From ``(kind, duration_s)`` of every activity, the number of samples taken and the
    mission time (s). ``kinds`` fixes the kinds listed (zeros included) and their order.

    Raises:
        ValueError: a negative duration or sample count (a bug in the caller).
    """
    if samples < 0 or not duration_s >= 0.0:
        raise ValueError(f"samples {samples} and duration_s {duration_s} must be ≥ 0")
    by_kind: dict[str, float] = dict.fromkeys(kinds, 0.0)
    for kind, dt in activities:
        if dt < 0.0:
            raise ValueError(f"activity {kind!r} has a negative duration {dt}")
        by_kind[kind] = by_kind.get(kind, 0.0) + float(dt)
    share = {k: (v / duration_s if duration_s > 0.0 else 0.0) for k, v in by_kind.items()}
    rate = samples / (duration_s / 3600.0) if duration_s > 0.0 else 0.0
    return FiguresOfMerit(samples, float(duration_s), rate, by_kind, share)


def figures_of_merit_of(plan: MissionPlan) -> FiguresOfMerit:
    """:func:`figures_of_merit` of a plan: its timeline, the samples it takes, its duration."""
    from planner.mission.timeline import KINDS

    return figures_of_merit(
        ((a.kind, a.duration_s) for a in plan.timeline.activities),
        len(plan.samples),
        plan.total_duration_s,
        KINDS,
    )
