"""What a simulated run of an arm returns: time series, friction events, the energy ledger."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from planner.errors import InputError
from planner.sim.controller import ControllerGains

__all__ = ["EnergyLedger", "SimEvent", "SimResult"]

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class EnergyLedger:
    """Where the energy of a run went, per joint (n,) unless said otherwise, J.

    ``electrical_in_J + external_work_J = copper_J + magnetic_J + conversion_J + friction_J +
    transmission_J + impact_J + (kinetic_end_J − kinetic_start_J) + (potential_end_J −
    potential_start_J)`` up to the integrator's error (:attr:`residual_J`). ``conversion_J`` is
    (Kb − Km)·i·θ̇m: a motor whose catalogue Km and Kb differ is not quite lossless.
    Kinetic energy includes the rotors' ½·Jm·θ̇m²; kinetic/potential/impact/residual are totals.
    """

    electrical_in_J: FloatArray
    copper_J: FloatArray
    magnetic_J: FloatArray
    conversion_J: FloatArray
    friction_J: FloatArray
    transmission_J: FloatArray
    external_work_J: FloatArray
    impact_J: float
    kinetic_start_J: float
    kinetic_end_J: float
    potential_start_J: float
    potential_end_J: float

    @property
    def residual_J(self) -> float:
        """Energy in minus energy accounted for, J (0 for an exact integrator)."""
        inflow = float(np.sum(self.electrical_in_J) + np.sum(self.external_work_J))
        out = float(
            np.sum(self.copper_J)
            + np.sum(self.magnetic_J)
            + np.sum(self.conversion_J)
            + np.sum(self.friction_J)
            + np.sum(self.transmission_J)
        )
        out += self.impact_J + self.kinetic_end_J - self.kinetic_start_J
        out += self.potential_end_J - self.potential_start_J
        return inflow - out


@dataclass(frozen=True)
class SimEvent:
    """A change of the friction regime: ``kind`` is "stick", "breakaway" or "limit".

    Attributes:
        time_s: when, s (inside a step: at the crossing).
        joint: joint index; joint_name: its name.
        kind: "stick" (velocity crossed zero and stiction held), "breakaway" (stiction
            exceeded), "limit" (hit an end stop).
    """

    time_s: float
    joint: int
    joint_name: str
    kind: str


@dataclass(frozen=True)
class SimResult:
    """Time series of a simulated run, sample k at ``time_s[k]``; (T, n) in joint order.

    Attributes:
        time_s: sample times, (T,), s.
        q, qd: joint positions (m|rad) and velocities (m/s|rad/s) at the samples.
        motor_angle_rad: θm, motor radians: n·q (zero at q = 0), or for a two-body joint
            (backlash, compliance) the rotor's own angle.
        encoder_counts: whole encoder counts floor(θm / (2π/counts_per_rev)), int64.
        current_A: armature current averaged over [t_k, t_{k+1}) (the last sample: the
            current at that instant), A; Σ V·i·Δt is the electrical energy.
        voltage_V: terminal voltage applied (held) over [t_k, t_{k+1}), V.
        p_tool_in_base_m: tool-tip position, (T, 3), m, base axes.
        stuck: joint held by stiction (or an end stop) at the sample, bool.
        current_abs_max_A: largest |i| inside [t_k, t_{k+1}), A.
        current_sq_mean_A2: mean of i² over [t_k, t_{k+1}), A² (for RMS current).
        saturated: the controller clipped the voltage at ±V_max (False in open loop).
        q_ref, p_ref_in_base_m, tool_error_m: tracking runs only — the reference at the samples
            (T, n), its tool tip (T, 3) and |p − p_ref| (T,), m; None in open loop.
        events: stick, breakaway and end-stop events in time order.
        energy: the energy ledger of the whole run.
        joint_names: names, in order.
        dt_s: integration substep used, s.
        gains: the controller gains (tracking runs), else None.
        motor_speed_rad_per_s: rotor speeds θ̇m (T, n), rad/s (n·q̇ for rigid joints; the
            rotor's own speed for two-body joints, see
            :class:`planner.dynamics.effects.ArmEffects`).
    """

    time_s: FloatArray
    q: FloatArray
    qd: FloatArray
    motor_angle_rad: FloatArray
    encoder_counts: NDArray[np.int64]
    current_A: FloatArray
    voltage_V: FloatArray
    p_tool_in_base_m: FloatArray
    stuck: NDArray[np.bool_]
    current_abs_max_A: FloatArray
    current_sq_mean_A2: FloatArray
    saturated: NDArray[np.bool_]
    events: tuple[SimEvent, ...]
    energy: EnergyLedger
    joint_names: tuple[str, ...]
    dt_s: float
    q_ref: FloatArray | None = None
    p_ref_in_base_m: FloatArray | None = None
    tool_error_m: FloatArray | None = None
    gains: ControllerGains | None = None
    motor_speed_rad_per_s: FloatArray | None = None

    def rms_current_A(self, start_s: float | None = None, end_s: float | None = None) -> FloatArray:
        """RMS armature current over [start_s, end_s] (default: the whole run), (n,), A."""
        t = self.time_s
        if t.size < 2:
            return np.abs(self.current_A[0]).astype(float)
        dt = np.diff(t)
        lo = t[0] if start_s is None else start_s
        hi = t[-1] if end_s is None else end_s
        sel = (t[:-1] >= lo - 1e-12) & (t[1:] <= hi + 1e-12)
        if not np.any(sel):
            raise InputError(f"no samples between {lo} s and {hi} s")
        w = dt[sel][:, None]
        return np.sqrt(np.sum(self.current_sq_mean_A2[:-1][sel] * w, axis=0) / np.sum(w))

    @property
    def max_tool_error_m(self) -> float:
        """Largest tool-tip tracking error, m (nan in open loop)."""
        if self.tool_error_m is None:
            return float("nan")
        return float(np.max(self.tool_error_m))

    def events_of(self, joint: int, kind: str | None = None) -> list[SimEvent]:
        """The events of one joint (optionally of one kind)."""
        return [e for e in self.events if e.joint == joint and (kind is None or e.kind == kind)]
