"""The joint-space reference a simulated controller tracks."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numba import njit
from numpy.typing import NDArray

from planner.errors import InputError

__all__ = ["ArmReference", "checked_2d"]

FloatArray = NDArray[np.float64]


def checked_2d(x: object, name: str, rows: int, cols: int) -> FloatArray:
    """``x`` as a finite float array of shape (rows, cols) (a 1-D x for one column).

    Raises:
        InputError: another shape, or non-finite numbers, naming ``name``.
    """
    a = np.asarray(x, dtype=float)
    if a.ndim == 1 and cols == 1:
        a = a[:, None]
    if a.shape != (rows, cols):
        raise InputError(f"{name} must have shape ({rows}, {cols}), got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise InputError(f"{name} must be finite numbers")
    return a


@dataclass(frozen=True)
class ArmReference:
    """A joint-space reference to track, sampled at increasing times.

    Attributes:
        time_s: sample times, shape (T,), s, strictly increasing.
        q: positions, shape (T, n), m|rad.
        qd: velocities, shape (T, n), m/s|rad/s.
        qdd: accelerations, shape (T, n), m/s²|rad/s².
        voltage_ff_V: optional feedforward voltage per sample, shape (T, n), V (e.g. a plan's
            own voltages); None: the simulator computes it from the inverse model.
    """

    time_s: FloatArray
    q: FloatArray
    qd: FloatArray
    qdd: FloatArray
    voltage_ff_V: FloatArray | None = None

    def __post_init__(self) -> None:
        t = np.asarray(self.time_s, dtype=float).reshape(-1)
        if t.size < 1 or not np.all(np.isfinite(t)):
            raise InputError("ArmReference.time_s must be a non-empty series of finite times")
        if t.size > 1 and not np.all(np.diff(t) > 0.0):
            raise InputError("ArmReference.time_s must be strictly increasing")
        q = np.asarray(self.q, dtype=float)
        if q.ndim != 2 or q.shape[0] != t.size:
            raise InputError(f"ArmReference.q must have shape ({t.size}, n), got {q.shape}")
        n = q.shape[1]
        object.__setattr__(self, "time_s", t)
        object.__setattr__(self, "q", checked_2d(q, "ArmReference.q", t.size, n))
        object.__setattr__(self, "qd", checked_2d(self.qd, "ArmReference.qd", t.size, n))
        object.__setattr__(self, "qdd", checked_2d(self.qdd, "ArmReference.qdd", t.size, n))
        if self.voltage_ff_V is not None:
            v = checked_2d(self.voltage_ff_V, "ArmReference.voltage_ff_V", t.size, n)
            object.__setattr__(self, "voltage_ff_V", v)

    @property
    def dof(self) -> int:
        """Number of joints."""
        return int(self.q.shape[1])

    @classmethod
    def hold(cls, q: FloatArray | Sequence[float], duration_s: float) -> ArmReference:
        """A reference that holds ``q`` (n,), m|rad, still for ``duration_s``."""
        qv = np.asarray(q, dtype=float).reshape(1, -1)
        z = np.zeros_like(qv)
        return cls(
            time_s=np.array([0.0, float(duration_s)]),
            q=np.vstack([qv, qv]),
            qd=np.vstack([z, z]),
            qdd=np.vstack([z, z]),
        )

    def sample(self, t_s: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Reference at times ``t_s`` (K,): q, qd, qdd each (K, n).

        Cubic Hermite in q (from qd) and in qd (from qdd), linear in qdd. Before the first
        sample it is the first sample; after the last it holds the last position at rest.
        """
        t = np.asarray(t_s, dtype=float)
        T = self.time_s
        if T.size == 1:
            k = t.size
            return (
                np.repeat(self.q, k, axis=0),
                np.zeros((k, self.dof)),
                np.zeros((k, self.dof)),
            )
        tt = np.ascontiguousarray(t.reshape(-1), dtype=float)
        j = np.clip(np.searchsorted(T, np.clip(tt, T[0], T[-1]), side="right") - 1, 0, T.size - 2)
        return _hermite(
            T,
            np.ascontiguousarray(self.q),
            np.ascontiguousarray(self.qd),
            np.ascontiguousarray(self.qdd),
            tt,
            j.astype(np.int64),
        )


@njit(cache=True, error_model="numpy")
def _hermite(
    T: np.ndarray, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray, t: np.ndarray, seg: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:meth:`ArmReference.sample` at times ``t`` (K,) in segments ``seg`` (K,) of the samples
    (T,), q, qd, qdd (T, n): cubic Hermite in q and qd, linear in qdd, held outside (compiled:
    the vectorised numpy form allocates some 20 arrays of K × n, ≈ 1 ms a move)."""
    K, n = t.size, q.shape[1]
    oq, oqd, oqdd = np.empty((K, n)), np.empty((K, n)), np.empty((K, n))
    t_first, t_last = T[0], T[-1]
    for k in range(K):
        tk = t[k]
        if tk > t_last:
            for i in range(n):
                oq[k, i], oqd[k, i], oqdd[k, i] = q[-1, i], 0.0, 0.0
            continue
        if tk < t_first:
            for i in range(n):
                oq[k, i], oqd[k, i], oqdd[k, i] = q[0, i], qd[0, i], 0.0
            continue
        j = seg[k]
        dt = T[j + 1] - T[j]
        s = (tk - T[j]) / dt
        s2 = s * s
        s3 = s2 * s
        h00 = 2 * s3 - 3 * s2 + 1
        h10 = s3 - 2 * s2 + s
        h01 = -2 * s3 + 3 * s2
        h11 = s3 - s2
        for i in range(n):
            oq[k, i] = (
                h00 * q[j, i] + h10 * dt * qd[j, i] + h01 * q[j + 1, i] + h11 * dt * qd[j + 1, i]
            )
            oqd[k, i] = (
                h00 * qd[j, i]
                + h10 * dt * qdd[j, i]
                + h01 * qd[j + 1, i]
                + h11 * dt * qdd[j + 1, i]
            )
            oqdd[k, i] = (1 - s) * qdd[j, i] + s * qdd[j + 1, i]
    return oq, oqd, oqdd
