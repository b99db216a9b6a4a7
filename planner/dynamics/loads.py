"""Loads the environment applies to an arm: joint-side loads and tool-tip forces.

:data:`ExternalLoad` and :data:`ToolForce` are the callables the planner
(:mod:`planner.trajectory`) and the simulator (:mod:`planner.sim`) take; :class:`TabulatedLoad`
is an external load in a declared form (gains times piecewise-linear functions of one joint
position and of time, times a smoothed sign of one joint velocity) that the compiled simulator
evaluates itself, without calling back into Python per substep.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from planner.errors import InputError

__all__ = [
    "PACKED_FLOAT_COLUMNS",
    "PACKED_INT_COLUMNS",
    "ContactTerm",
    "ExternalLoad",
    "LoadTerm",
    "TabulatedLoad",
    "ToolForce",
]

PACKED_INT_COLUMNS = 8
"""Columns of :meth:`TabulatedLoad.packed`'s integer rows."""
PACKED_FLOAT_COLUMNS = 6
"""Columns of :meth:`TabulatedLoad.packed`'s float rows."""

FloatArray = NDArray[np.float64]

ExternalLoad = Callable[[float, FloatArray, FloatArray], FloatArray | Sequence[float]]
"""``load(t_s, q, qd) -> (n,)``: joint-side force/torque (N|N·m) the environment applies to the
joints, positive along +q. ``q`` (n,) m|rad, ``qd`` (n,) m/s|rad/s."""

ToolForce = Callable[[float, FloatArray, FloatArray], FloatArray | Sequence[float]]
"""``force(t_s, p_tool_in_base_m, v_tool_in_base_m_per_s) -> (3,)``: force (N, base axes) the
environment applies on the tool tip; it reaches the joints as Jᵀ·F."""


def _pwl(x: float, xs: tuple[float, ...], ys: tuple[float, ...]) -> float:
    """Piecewise-linear through (xs, ys), held constant beyond the ends (as the kernel's)."""
    if x <= xs[0]:
        return ys[0]
    if x >= xs[-1]:
        return ys[-1]
    i = 0
    while xs[i + 1] <= x:
        i += 1
    return ys[i] + (x - xs[i]) * (ys[i + 1] - ys[i]) / (xs[i + 1] - xs[i])


def _pwl_array(x: FloatArray, xs: tuple[float, ...], ys: tuple[float, ...]) -> FloatArray:
    """:func:`_pwl` for an array of x (same formula, so the same numbers to rounding)."""
    xa, ya = np.asarray(xs, dtype=float), np.asarray(ys, dtype=float)
    if xa.size < 2:
        return np.full(x.shape, ya[0])
    i = np.clip(np.searchsorted(xa, x, side="right") - 1, 0, xa.size - 2)
    y = ya[i] + (x - xa[i]) * (ya[i + 1] - ya[i]) / (xa[i + 1] - xa[i])
    return np.where(x <= xa[0], ya[0], np.where(x >= xa[-1], ya[-1], y))


@dataclass(frozen=True)
class LoadTerm:
    """One term of a :class:`TabulatedLoad`: ``out[joint] += gain · P · S · R`` with

    - P = the piecewise-linear function through (``position_knots``, ``position_values``) of
      ``q[position_joint]`` (joint units), constant beyond the end knots; 1 without knots;
    - S = tanh(q̇[velocity_joint] / ``velocity_scale``) (a smoothed sign of the motion, scale
      in joint units per s); 1 when ``velocity_scale`` is None. With ``velocity_sense`` ±1 the
      term acts only while s·q̇ > 0 (e.g. soil that resists the tool going in, not out);
    - R = the piecewise-linear function through (``time_knots_s``, ``time_values``) of the
      time, s; 1 without knots.

    Attributes:
        joint: index of the joint the force/torque acts on (joint order).
        gain: amplitude, N|N·m, signed along +q.
    """

    joint: int
    gain: float
    position_joint: int = 0
    position_knots: tuple[float, ...] = ()
    position_values: tuple[float, ...] = ()
    velocity_joint: int = 0
    velocity_scale: float | None = None
    velocity_sense: float = 0.0
    time_knots_s: tuple[float, ...] = ()
    time_values: tuple[float, ...] = ()


@dataclass(frozen=True)
class ContactTerm:
    """A unilateral spring–damper on one joint (the ground met by a joint that moves the tool
    along the ground's normal): with the penetration x = ``sense``·(``surface_q`` − q[joint])
    (joint units) and its rate ẋ, while x > 0 the joint gets
    ``out[joint] += sense · max(0, stiffness·x + damping·ẋ)`` (the ground pushes, never pulls).

    Attributes:
        joint: index of the joint (joint order).
        surface_q: the joint's position where the tool meets the ground, m|rad.
        sense: +1 when +q moves the tool out of the ground, −1 when into it.
        stiffness: N/m | N·m/rad at the joint; damping: N·s/m | N·m·s/rad at the joint.
    """

    joint: int
    surface_q: float
    sense: float
    stiffness: float
    damping: float


@dataclass(frozen=True)
class TabulatedLoad:
    """An ``ExternalLoad`` in a declared form: a sum of :class:`LoadTerm` s, each a gain times
    piecewise-linear functions of one joint position and of time and a smoothed sign of one
    joint velocity, and of :class:`ContactTerm` s (unilateral spring–dampers on one joint). It
    is a callable ``load(t_s, q, qd) -> (n,)`` like any external load (the Python engine calls
    it), and its form lets the compiled engine evaluate it itself, with no call back into Python
    per substep (see :class:`planner.sim.ArmSimulator`).

    Attributes:
        dof: number of joints n.
        terms: the product terms.
        contacts: the unilateral contacts.

    Raises:
        InputError: a joint index out of range, knots that are not strictly increasing or do
            not match their values, non-finite numbers, a scale ≤ 0, a sense not in
            {−1, 0, 1} (a contact's: ±1) or a negative contact stiffness or damping.
    """

    dof: int
    terms: tuple[LoadTerm, ...]
    contacts: tuple[ContactTerm, ...] = ()

    def __post_init__(self) -> None:
        n = int(self.dof)
        for k, c in enumerate(self.contacts):
            where = f"TabulatedLoad.contacts[{k}]"
            if not 0 <= int(c.joint) < n:
                raise InputError(f"{where}.joint = {c.joint} is not a joint index 0…{n - 1}")
            if c.sense not in (-1.0, 1.0):
                raise InputError(f"{where}.sense must be -1 or 1, got {c.sense}")
            for name in ("surface_q", "stiffness", "damping"):
                v = float(getattr(c, name))
                if not math.isfinite(v) or (name != "surface_q" and v < 0.0):
                    raise InputError(f"{where}.{name} must be a finite number ≥ 0, got {v}")
        for k, term in enumerate(self.terms):
            where = f"TabulatedLoad.terms[{k}]"
            for name in ("joint", "position_joint", "velocity_joint"):
                idx = getattr(term, name)
                if not 0 <= int(idx) < n:
                    raise InputError(f"{where}.{name} = {idx} is not a joint index 0…{n - 1}")
            for kn, vn in (("position_knots", "position_values"), ("time_knots_s", "time_values")):
                xs, ys = getattr(term, kn), getattr(term, vn)
                if len(xs) != len(ys):
                    raise InputError(f"{where}: {kn} and {vn} must have the same length")
                if not all(math.isfinite(float(v)) for v in (*xs, *ys)):
                    raise InputError(f"{where}: {kn} and {vn} must be finite numbers")
                if any(b <= a for a, b in itertools.pairwise(xs)):
                    raise InputError(f"{where}.{kn} must be strictly increasing")
            if not math.isfinite(float(term.gain)):
                raise InputError(f"{where}.gain must be a finite number, got {term.gain}")
            sc = term.velocity_scale
            if sc is not None and not (math.isfinite(float(sc)) and sc > 0.0):
                raise InputError(f"{where}.velocity_scale must be > 0 (or None), got {sc}")
            if term.velocity_sense not in (-1.0, 0.0, 1.0):
                raise InputError(
                    f"{where}.velocity_sense must be -1, 0 or 1, got {term.velocity_sense}"
                )

    def __call__(self, t_s: float, q: FloatArray, qd: FloatArray) -> FloatArray:
        """Joint-side loads (n,), N|N·m, at time t_s (s) and state q, qd (n,)."""
        out = [0.0] * self.dof
        for term in self.terms:
            f = term.gain
            if term.position_knots:
                f *= _pwl(float(q[term.position_joint]), term.position_knots, term.position_values)
            if term.velocity_scale is not None:
                v = float(qd[term.velocity_joint])
                s = term.velocity_sense
                f = 0.0 if s != 0.0 and s * v <= 0.0 else f * math.tanh(v / term.velocity_scale)
            if term.time_knots_s:
                f *= _pwl(float(t_s), term.time_knots_s, term.time_values)
            out[term.joint] += f
        for c in self.contacts:
            x = c.sense * (c.surface_q - float(q[c.joint]))
            if x > 0.0:
                xd = -c.sense * float(qd[c.joint])
                out[c.joint] += c.sense * max(c.stiffness * x + c.damping * xd, 0.0)
        return np.array(out)

    def evaluate(self, t_s: FloatArray, q: FloatArray, qd: FloatArray) -> FloatArray:
        """The loads along a series: times (K,), s, states (K, n) → (K, n), N|N·m."""
        t = np.asarray(t_s, dtype=float).reshape(-1)
        out = np.zeros((t.size, self.dof))
        for term in self.terms:
            f = np.full(t.size, float(term.gain))
            if term.position_knots:
                x = q[:, term.position_joint]
                f = f * _pwl_array(x, term.position_knots, term.position_values)
            if term.velocity_scale is not None:
                v = qd[:, term.velocity_joint]
                s = term.velocity_sense
                off = (s * v <= 0.0) if s != 0.0 else np.zeros(t.size, dtype=bool)
                f = np.where(off, 0.0, f * np.tanh(v / term.velocity_scale))
            if term.time_knots_s:
                f = f * _pwl_array(t, term.time_knots_s, term.time_values)
            out[:, term.joint] += f
        for c in self.contacts:
            x = c.sense * (c.surface_q - q[:, c.joint])
            xd = -c.sense * qd[:, c.joint]
            f = np.maximum(c.stiffness * x + c.damping * xd, 0.0)
            out[:, c.joint] += c.sense * np.where(x > 0.0, f, 0.0)
        return out

    def packed(self) -> tuple[NDArray[np.int64], FloatArray, FloatArray, FloatArray]:
        """The form as the compiled kernel reads it: integer rows (m, 8) [joint, position
        joint, velocity joint, position knots offset, count, time knots offset, count, kind],
        float rows (m, 6) [gain, velocity scale (0: none), sense, stiffness, damping, surface
        q], knots and values concatenated. Kind 0 is a :class:`LoadTerm`, kind 1 a
        :class:`ContactTerm` (its joint in the first three columns, its sense in column 2 of
        the floats)."""
        m = len(self.terms)
        li = np.zeros((m + len(self.contacts), PACKED_INT_COLUMNS), dtype=np.int64)
        lf = np.zeros((m + len(self.contacts), PACKED_FLOAT_COLUMNS))
        for k, c in enumerate(self.contacts):
            li[m + k, :3] = (c.joint, c.joint, c.joint)
            li[m + k, 7] = 1
            lf[m + k] = (1.0, 0.0, c.sense, c.stiffness, c.damping, c.surface_q)
        xs: list[float] = []
        ys: list[float] = []
        for k, term in enumerate(self.terms):
            li[k, :3] = (term.joint, term.position_joint, term.velocity_joint)
            li[k, 3:5] = (len(xs), len(term.position_knots))
            xs += [float(v) for v in term.position_knots]
            ys += [float(v) for v in term.position_values]
            li[k, 5:7] = (len(xs), len(term.time_knots_s))
            xs += [float(v) for v in term.time_knots_s]
            ys += [float(v) for v in term.time_values]
            sc = term.velocity_scale
            lf[k, :3] = (term.gain, 0.0 if sc is None else sc, term.velocity_sense)
        return li, lf, np.asarray(xs, dtype=float), np.asarray(ys, dtype=float)
