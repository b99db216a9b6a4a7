"""One arm move as a request and its answer document: what ``planner trajectory --json`` writes
and what ``POST /v1/trajectory`` answers, built in one place.

The goal is given once, as joints or as a tool-tip position (by inverse kinematics), and the
via points all as joints or all as tool tips; tool-tip points become joints on the elbow branch
nearest the point before. An infeasible move is an answer (``feasible: false`` and the binding
constraint), not an exception.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from planner.errors import InfeasibleError, InputError
from planner.machines.schema import ArmModel
from planner.trajectory.api import METHODS, plan_move, plan_tool_move
from planner.trajectory.path import as_joint_vector, joints_for_tool_points
from planner.trajectory.result import MoveResult

__all__ = ["GRID_POINTS_RANGE", "MoveAnswer", "answer_move"]

GRID_POINTS_RANGE = (4, 5000)
"""Allowed toppra segment counts (inclusive)."""


@dataclass(frozen=True)
class MoveAnswer:
    """The answer to one move request.

    Attributes:
        document: the JSON document (``planner trajectory --json``): ``feasible``, ``robot`` and
            :meth:`MoveResult.to_json`, or ``feasible: false`` with ``error`` {constraint,
            where, message, hint}.
        result: the planned move (None when infeasible).
        error: the infeasibility (None when planned).
    """

    document: dict[str, object]
    result: MoveResult | None
    error: InfeasibleError | None


def answer_move(
    arm: ArmModel,
    q_from: Sequence[float],
    q_to: Sequence[float] | None = None,
    *,
    tool_to: Sequence[float] | None = None,
    via: Sequence[Sequence[float]] | None = None,
    via_tool: Sequence[Sequence[float]] | None = None,
    method: str = "toppra",
    payload_kg: float | None = None,
    verify: bool = True,
    grid_points: int = 100,
    voltage_headroom: float = 0.0,
    current_headroom: float = 0.02,
    path_shape: str = "auto",
) -> MoveAnswer:
    """Plan one rest-to-rest move (``plan_move``) and build its answer document.

    Args:
        arm: the arm.
        q_from: start joints, shape (n,), m|rad.
        q_to: goal joints, shape (n,), m|rad; or ``tool_to``: the goal tool-tip position in
            the arm's base frame, shape (3,), m.
        via: joint via points, shape (V, n), m|rad; or ``via_tool``: tool-tip via points,
            shape (V, 3), m.
        method, payload_kg, verify, grid_points, voltage_headroom, current_headroom,
            path_shape: as :func:`~planner.trajectory.api.plan_move`.

    Raises:
        InputError: unknown method, grid points out of range, the goal given twice or not at
            all, joint and tool-tip via points mixed, wrong vector lengths, unreachable points.
    """
    if method not in METHODS:
        raise InputError(f"method {method!r} is unknown", f"choose one of {', '.join(METHODS)}")
    lo, hi = GRID_POINTS_RANGE
    if not lo <= grid_points <= hi:
        raise InputError(f"grid_points must be in [{lo}, {hi}], got {grid_points}")
    if (q_to is None) == (tool_to is None):
        raise InputError(
            "give the goal once: as joints (to) or as a tool-tip position (to_tool)",
            "e.g. to = 0.3,0.2,0.5 or to_tool = 0.9,0.1,0.4",
        )
    if via and via_tool:
        raise InputError(
            "joint via points and tool-tip via points cannot be mixed",
            "give every via point as joints or every one as a tool tip",
        )
    q0 = as_joint_vector(arm, q_from, "from")
    joint_vias = [as_joint_vector(arm, v, "via") for v in (via or [])]
    tool_vias = [_point(p, "via_tool") for p in (via_tool or [])]
    try:
        if tool_to is not None:
            # the library solves the tool-tip points by IK, each on the elbow branch nearest
            # the point before
            res = plan_tool_move(
                arm,
                q0,
                _point(tool_to, "to_tool"),
                tool_vias or None,
                q_via=joint_vias or None,
                method=method,
                payload_kg=payload_kg,
                verify=verify,
                grid_points=grid_points,
                voltage_headroom=voltage_headroom,
                current_headroom=current_headroom,
                path_shape=path_shape,
            )
        else:
            vias = (
                [np.asarray(q, float) for q in joints_for_tool_points(arm, np.array(tool_vias), q0)]
                if tool_vias
                else joint_vias
            )
            q1 = as_joint_vector(arm, q_to if q_to is not None else [], "to")
            res = plan_move(
                arm,
                q0,
                q1,
                via=vias or None,
                method=method,
                payload_kg=payload_kg,
                verify=verify,
                grid_points=grid_points,
                voltage_headroom=voltage_headroom,
                current_headroom=current_headroom,
                path_shape=path_shape,
            )
    except InfeasibleError as exc:
        doc: dict[str, object] = {
            "feasible": False,
            "verified": False,
            "method": method,
            "robot": arm.name,
            "error": {
                "constraint": exc.constraint,
                "where": exc.where,
                "message": exc.message,
                "hint": exc.hint,
            },
        }
        return MoveAnswer(doc, None, exc)
    return MoveAnswer({"feasible": True, "robot": arm.name, **res.to_json()}, res, None)


def _point(p: Sequence[float], name: str) -> list[float]:
    v = [float(x) for x in p]
    if len(v) != 3 or not all(np.isfinite(v)):
        raise InputError(f"{name} must be 3 finite numbers x, y, z in m, got {list(p)}")
    return v
