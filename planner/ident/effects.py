"""The old-format effect names of ``planner discrepancy``'s library path (``diagnose_dataset``).

These are the keys of the arm model's ``effects`` (:data:`planner.sim.joint.EFFECT_PARAMETERS`),
``none`` first. The fitting itself is the workflow's (:mod:`planner.ident.verdict`, candidates
:data:`planner.ident.models.EFFECTS`); :data:`planner.ident.discrepancy.EFFECT_OF_CANDIDATE` maps
each old name to the candidate that fits it. The old fitter's ``Candidate``, ``Hints`` and
``CANDIDATES`` went with the old path: nothing used them.
"""

from __future__ import annotations

from planner.sim.joint import EFFECT_PARAMETERS

__all__ = ["EFFECT_NAMES"]

EFFECT_NAMES: tuple[str, ...] = (
    "none",
    "stribeck",
    "position_ripple",
    "backlash",
    "armature_inductance",
    "gravity",
    "joint_compliance",
)
"""Every answer ``planner discrepancy``'s library path can give, ``none`` first."""

_REMOVED = ("CANDIDATES", "Candidate", "Hints")

if set(EFFECT_NAMES[1:]) != set(EFFECT_PARAMETERS):  # pragma: no cover - a programming error
    raise RuntimeError("planner.ident.effects and planner.sim.joint disagree on effect names")


def __getattr__(name: str) -> object:
    # the old fitter's names: say where their job went instead of a bare AttributeError
    if name in _REMOVED:
        raise AttributeError(
            f"planner.ident.effects.{name} was removed with the old discrepancy fitter; the "
            "candidates are planner.ident.models.EFFECTS (names: EFFECT_OF_CANDIDATE in "
            "planner.ident.discrepancy)"
        )
    raise AttributeError(f"module 'planner.ident.effects' has no attribute {name!r}")
