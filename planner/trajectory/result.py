"""Results of trajectory planning: the sampled trajectory, the binding limits, the verdict.

All arrays are SI, time-major: shape (T,) for time, (T, n) for per-joint series in the order of
``ArmModel.joints`` (joint units: m for prismatic joints, rad for revolute ones).
"""

from __future__ import annotations

import csv
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray
from pydantic import JsonValue

from planner.errors import Violation

if TYPE_CHECKING:
    from planner.trajectory.verify import SimResult

__all__ = ["CSV_RATE_HZ", "Binding", "JointTrajectory", "MoveResult", "Violation"]

FloatArray = NDArray[np.float64]

CSV_RATE_HZ = 1000.0
"""Sample rate of :meth:`MoveResult.write_csv` and of every planned :class:`JointTrajectory`."""


@dataclass(frozen=True)
class JointTrajectory:
    """A time-parametrised joint trajectory sampled at a fixed rate.

    Attributes:
        time_s: sample times, shape (T,), s, starting at 0.
        q: joint positions, shape (T, n), m|rad.
        qd: joint velocities, shape (T, n), m/s|rad/s.
        qdd: joint accelerations, shape (T, n), m/s²|rad/s².
        voltage_V: motor terminal voltage the inverse model needs, shape (T, n), V.
        current_A: motor current the inverse model needs, shape (T, n), A.
    """

    time_s: FloatArray
    q: FloatArray
    qd: FloatArray
    qdd: FloatArray
    voltage_V: FloatArray
    current_A: FloatArray

    @property
    def duration_s(self) -> float:
        """Time of the last sample, s."""
        return float(self.time_s[-1]) if self.time_s.size else 0.0

    @property
    def dof(self) -> int:
        """Number of joints."""
        return int(self.q.shape[1])


@dataclass(frozen=True)
class Binding:
    """A limit that is active (within 2 % of its planning value) during part of a move.

    Attributes:
        constraint: ``"voltage"``, ``"current"`` or ``"speed"`` (the no-load speed).
        joint: name of the joint whose limit it is.
        time_s: first time the limit is active, s.
        until_s: last time it is active, s.
        share: fraction of the move's duration during which it is the tightest active limit.
    """

    constraint: str
    joint: str
    time_s: float
    until_s: float
    share: float

    def to_json(self) -> dict[str, JsonValue]:
        """Plain-JSON form."""
        return {
            "constraint": self.constraint,
            "joint": self.joint,
            "time_s": self.time_s,
            "until_s": self.until_s,
            "share": self.share,
        }


@dataclass(frozen=True)
class MoveResult:
    """One planned (and, unless asked not to, simulated) arm move.

    Attributes:
        duration_s: planned duration, s.
        method: ``"toppra"``, ``"ocp"`` or ``"ruckig"``.
        verified: True when the forward simulation with the realistic controller stayed within
            every limit and the tool tip within ``tracking_tolerance_m`` of the plan.
        trajectory: the plan sampled at :data:`CSV_RATE_HZ`.
        joint_names: joint names in trajectory column order.
        max_voltage_V: per joint, the largest |V| of the simulated execution (of the plan's
            inverse model when not simulated), shape (n,), V.
        max_current_A: per joint, the largest |i|, same source, shape (n,), A.
        rms_current_A: per joint, RMS current over the move, shape (n,), A.
        continuous_current_A: per joint, the motor's continuous (thermal) rating, shape (n,), A.
        max_tracking_error_m: largest tool-tip distance between simulation and plan, m (NaN when
            not simulated).
        max_joint_error: per joint, largest |q_sim − q_plan|, shape (n,), m|rad (NaN if not
            simulated).
        binding: the limit active for the largest share of the move (None for a zero move).
        bindings: every active limit.
        compute_time_s: planning time (parametrisation and sampling), s.
        verify_time_s: simulation time, s (0 when not simulated).
        violations: what the simulated execution exceeded (empty when verified).
        iterations: iterations of the √x convexification (toppra) or solver (OCP).
        voltage_limit_V, current_limit_A: the limits the plan was made to, shape (n,).
        extra: method-specific figures (e.g. ``toppra_duration_s`` and ``ocp_duration_s`` for
            ``compare``).
        simulation: the verification's simulated run (``planner.sim.SimResult``; None when
            not simulated). Not part of :meth:`to_json`.
    """

    duration_s: float
    method: str
    verified: bool
    trajectory: JointTrajectory
    joint_names: list[str]
    max_voltage_V: FloatArray
    max_current_A: FloatArray
    rms_current_A: FloatArray
    continuous_current_A: FloatArray
    max_tracking_error_m: float
    max_joint_error: FloatArray
    binding: Binding | None
    bindings: list[Binding]
    compute_time_s: float
    verify_time_s: float
    violations: list[Violation]
    iterations: int
    voltage_limit_V: FloatArray
    current_limit_A: FloatArray
    simulated: bool = False
    extra: dict[str, object] = field(default_factory=dict)
    simulation: SimResult | None = None

    def to_json(self) -> dict[str, object]:
        """Summary as plain JSON types (the CLI's ``--json``); the samples are in the CSV."""
        out: dict[str, object] = {
            "duration_s": self.duration_s,
            "method": self.method,
            "verified": self.verified,
            "simulated": self.simulated,
            "joints": list(self.joint_names),
            "max_voltage_V": _f(self.max_voltage_V),
            "max_current_A": _f(self.max_current_A),
            "rms_current_A": _f(self.rms_current_A),
            "continuous_current_A": _f(self.continuous_current_A),
            "rms_over_continuous": _f(self.rms_current_A / self.continuous_current_A),
            "voltage_limit_V": _f(self.voltage_limit_V),
            "current_limit_A": _f(self.current_limit_A),
            "max_tracking_error_m": float(self.max_tracking_error_m),
            "max_joint_error": _f(self.max_joint_error),
            "binding": None if self.binding is None else self.binding.to_json(),
            "bindings": [b.to_json() for b in self.bindings],
            "compute_time_s": self.compute_time_s,
            "verify_time_s": self.verify_time_s,
            "iterations": self.iterations,
            "violations": [v.to_json() for v in self.violations],
            "samples": int(self.trajectory.time_s.size),
            "q_start": _f(self.trajectory.q[0]),
            "q_end": _f(self.trajectory.q[-1]),
        }
        out.update(self.extra)
        return out

    def write_csv(self, path: Path | str) -> Path:
        """Write the trajectory at 1 kHz: ``time_s, q1..qn, qd1..qdn, qdd1..qddn, V1..Vn``.

        The file is written beside its destination and renamed, so a reader never sees half a
        file. Returns the path written.
        """
        path = Path(path)
        tr = self.trajectory
        n = tr.dof
        header = (
            ["time_s"]
            + [f"q{i + 1}" for i in range(n)]
            + [f"qd{i + 1}" for i in range(n)]
            + [f"qdd{i + 1}" for i in range(n)]
            + [f"V{i + 1}" for i in range(n)]
        )
        data = np.column_stack([tr.time_s, tr.q, tr.qd, tr.qdd, tr.voltage_V])
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(path.name + ".tmp")
        # One %-format per row over Python floats: the same text as csv.writer with an
        # f-string per value (CRLF rows, no quoting of numbers), about 3× faster.
        row_fmt = "%.6f" + ",%.9g" * (data.shape[1] - 1) + "\r\n"
        with tmp.open("w", newline="", encoding="utf-8") as fh:
            csv.writer(fh).writerow(header)
            fh.write("".join([row_fmt % tuple(row) for row in data.tolist()]))
        tmp.replace(path)
        return path


def _f(a: FloatArray) -> list[float]:
    return [float(x) for x in np.asarray(a, dtype=float).reshape(-1)]
