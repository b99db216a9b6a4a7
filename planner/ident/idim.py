"""Inverse-dynamics identification (IDIM) of a joint from described logs, as a bounded QP.

The standard method of robot identification (Gautier 1997; the EMPS benchmark's IDIM-LS,
Janot, Gautier & Brunot 2019, section 3):

1. the measured position is filtered by a zero-phase Butterworth low-pass (order 4, both
   directions: ``scipy.signal.filtfilt``) at f_q = 5·f_dyn, and differentiated twice by central
   differences; f_dyn is the natural frequency of the highest mode of the system — for a closed
   loop, that of the loop with the fitted mass (√(g·kv·kp/M)/2π for the cascade PD), for an
   open-loop drive its mechanical pole (b/M)/2π — found by a fixed-point iteration from a first
   guess of f_s/50;
2. each column of the observation matrix and the force are low-pass filtered and decimated
   ("parallel filtering", ``scipy.signal.decimate``, zero phase) by n_d = round(0.8·f_nyq /
   (2·f_dyn)), and the edges (where the filters and differences have not settled) dropped;
3. force = M·q̈ + Fv±·q̇ + Fc±·sign(q̇) + offset + the linear terms of the effects, solved as a
   least-squares QP with OSQP under M > 0 and friction ≥ 0 (``osqp``).

Two friction structures are fitted: ``symmetric`` (M, Fv, Fc, offset: the benchmark's nominal
IDIM) and ``asymmetric`` (M, Fv+, Fv−, Fc+, Fc−: its improved model). With asymmetric
Coulomb levels a constant offset is collinear with Fc+ − Fc− wherever the joint moves (the two
sign indicators add up to one), so the asymmetric structure carries no offset, as in the
benchmark; the offset is the symmetric structure's.

Samples where the filtered speed is below the speed resolution (the joint at rest: the force is
held by stiction, not by the IDM) are left out, as are samples where the drive saturates.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TypeAlias

import numpy as np
import osqp
import scipy.sparse as sp
from numpy.typing import NDArray
from scipy.signal import butter, decimate, filtfilt

from planner.errors import DatasetError
from planner.ident.description import LogRun, LogSet

__all__ = [
    "IdimColumn",
    "IdimResult",
    "Signals",
    "StribeckColumn",
    "derivatives",
    "idim",
    "natural_frequency_hz",
]

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class StribeckColumn:
    """The Stribeck term's column sign(q̇)·exp(−|q̇/speed|^exponent) at a fixed characteristic
    speed and shape: linear in the excess (its coefficient, ≥ 0), so a grid of speeds and shapes
    fits the friction curve on measured states (the output-error fit then refines all three)."""

    speed: float
    exponent: float = 2.0

    @property
    def name(self) -> str:
        return "stribeck"


IdimColumn: TypeAlias = str | StribeckColumn
"""An extra column of the observation matrix: ``"speed_viscous"`` (q̇·|q̇|), ``"offset"`` (1), or
a :class:`StribeckColumn`."""


@dataclass(frozen=True)
class Signals:
    """Filtered position and its derivatives of one run, shape (n,) each (joint-side SI)."""

    q: FloatArray
    dq: FloatArray
    ddq: FloatArray


def derivatives(q: FloatArray, dt_s: float, cutoff_hz: float) -> Signals:
    """Zero-phase Butterworth (order 4) at ``cutoff_hz``, then central differences."""
    nyq = 0.5 / dt_s
    wn = min(cutoff_hz / nyq, 0.95)
    b, a = butter(4, wn)
    pad = min(3 * max(len(a), len(b)) * 10, q.size - 1)
    qf = np.asarray(filtfilt(b, a, q, padlen=pad), dtype=np.float64)
    dq = np.gradient(qf, dt_s)
    ddq = np.gradient(dq, dt_s)
    return Signals(qf, dq, ddq)


@dataclass(frozen=True)
class IdimResult:
    """An IDIM fit, joint-side SI.

    Attributes:
        structure: ``symmetric`` or ``asymmetric``.
        names: parameter names in the order of ``values``.
        values: the estimates.
        std: their standard deviations (from the residual variance, as the benchmark's).
        at_bound: names of the parameters the QP left on a bound.
        relative_error: ‖y − Φθ‖/‖y‖ of the decimated force.
        rms_error: RMS of that residual (force units).
        cutoff_hz, f_dyn_hz, decimation: the filtering used.
        samples: rows of the decimated system.
        condition_number: of the (column-scaled) observation matrix.
        columns: the extra columns' names (effects' linear terms).
    """

    structure: str
    names: tuple[str, ...]
    values: tuple[float, ...]
    std: tuple[float, ...]
    at_bound: tuple[str, ...]
    relative_error: float
    rms_error: float
    cutoff_hz: float
    f_dyn_hz: float
    decimation: int
    samples: int
    condition_number: float

    def get(self, name: str, default: float = 0.0) -> float:
        """A parameter's value by name."""
        return self.values[self.names.index(name)] if name in self.names else default

    def to_json(self) -> dict[str, object]:
        """The IDIM part of ``planner identify --json``."""
        return {
            "structure": self.structure,
            "parameters": dict(zip(self.names, self.values, strict=True)),
            "std": dict(zip(self.names, self.std, strict=True)),
            "at_bound": list(self.at_bound),
            "relative_error": self.relative_error,
            "rms_error": self.rms_error,
            "cutoff_hz": self.cutoff_hz,
            "f_dyn_hz": self.f_dyn_hz,
            "decimation": self.decimation,
            "samples": self.samples,
            "condition_number": self.condition_number,
        }


def natural_frequency_hz(ls: LogSet, mass: float, damping: float) -> float:
    """f_dyn: the closed loop's natural frequency, or the open-loop mechanical pole, Hz."""
    c = ls.controller
    g = ls.input_gain
    if c is not None:
        cascade = c.resolved_form == "cascade"
        # gains on a motor-side angle act n times stronger on the joint coordinate
        n = ls.motor_rad_per_joint_unit if c.gains_side == "motor" else 1.0
        stiff = g * (c.kv or 0.0) * n * c.kp if cascade else g * c.kp * n
        if stiff > 0 and mass > 0:
            return math.sqrt(stiff / mass) / (2.0 * math.pi)
    b = damping + ls.back_emf_damping
    return max(b / max(mass, 1e-12), 1e-3) / (2.0 * math.pi)


def _speed_resolution(ls: LogSet, dt_s: float, cutoff_hz: float) -> float:
    # one count over the filter's time scale, never below one count per 100 samples
    return ls.position_quantum * max(cutoff_hz, 1.0 / (100.0 * dt_s))


def _rows(
    ls: LogSet,
    run: LogRun,
    structure: str,
    cutoff_hz: float,
    nd: int,
    extra: tuple[IdimColumn, ...],
    offset: float = 0.0,
) -> tuple[FloatArray, FloatArray]:
    dt = run.dt_s
    s = derivatives(run.position, dt, cutoff_hz)
    v, a = s.dq, s.ddq
    cols = [a]
    if structure == "symmetric":
        cols += [v, np.sign(v), np.ones_like(v)]
    else:
        pos = v > 0.0
        cols += [
            np.where(pos, v, 0.0),
            np.where(pos, 0.0, v),
            pos.astype(np.float64),
            -(~pos).astype(np.float64),
        ]
    for name in extra:
        if isinstance(name, StribeckColumn):
            x = np.abs(v) / max(name.speed, 1e-300)
            cols.append(np.sign(v) * np.exp(-(x**name.exponent)))
        elif name == "speed_viscous":
            cols.append(v * np.abs(v))
        elif name == "offset":
            cols.append(np.ones_like(v))
        else:
            raise ValueError(f"unknown IDIM column {name}")
    phi = np.column_stack(cols)
    u = run.input_raw
    y = run.force - ls.back_emf_damping * v - offset
    valid = np.abs(v) > _speed_resolution(ls, dt, cutoff_hz)
    if ls.saturation is not None:
        valid &= np.abs(u) < 0.999 * ls.saturation
    border = max(50, round(2.0 / (cutoff_hz * dt)))
    if run.n <= 2 * border + 4 * nd:
        return np.empty((0, phi.shape[1])), np.empty(0)
    valid[:border] = False
    valid[-border:] = False
    if nd > 1:
        # parallel filtering of every column then one sample of nd (decimate's own
        # anti-alias filter, both directions); the rest mask decimated with the same phase
        phi_d = np.column_stack(
            [decimate(phi[:, j], nd, ftype="iir", zero_phase=True) for j in range(phi.shape[1])]
        )
        y_d = decimate(y, nd, ftype="iir", zero_phase=True)
        keep = valid[::nd][: y_d.size]
        # a decimated sample is kept only if the samples it summarises were all valid
        win = np.convolve(valid.astype(float), np.ones(nd) / nd, mode="same")[::nd][: y_d.size]
        keep &= win > 0.999
        return phi_d[keep], y_d[keep]
    return phi[valid], y[valid]


def _solve_qp(
    phi: FloatArray, y: FloatArray, lower: FloatArray, upper: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """min ‖Φθ − y‖² with lower ≤ θ ≤ upper, columns scaled to unit norm. (θ, scale)."""
    scale = np.linalg.norm(phi, axis=0)
    scale[scale == 0.0] = 1.0
    a = phi / scale
    p_mat = sp.csc_matrix(a.T @ a)
    q_vec = -(a.T @ y)
    k = phi.shape[1]
    solver = osqp.OSQP()
    solver.setup(
        P=sp.triu(p_mat, format="csc"),
        q=q_vec,
        A=sp.identity(k, format="csc"),
        l=lower * scale,
        u=upper * scale,
        eps_abs=1e-10,
        eps_rel=1e-10,
        max_iter=200000,
        polishing=False,
        verbose=False,
    )
    res = solver.solve(raise_error=False)
    x = np.asarray(res.x, dtype=np.float64)
    if not np.all(np.isfinite(x)):
        x = np.linalg.lstsq(a, y, rcond=None)[0]
        x = np.clip(x, lower * scale, upper * scale)
    return x / scale, scale


def idim(
    ls: LogSet,
    runs: tuple[LogRun, ...],
    structure: str = "asymmetric",
    extra: tuple[IdimColumn, ...] = (),
    *,
    f_dyn_hz: float | None = None,
    offset: float = 0.0,
) -> IdimResult:
    """Fit the IDM to ``runs`` (see the module docstring); ``offset`` is a known constant
    force taken off the measured one first (the asymmetric structure cannot fit it).

    Raises:
        DatasetError: no run with enough moving samples.
    """
    dt = runs[0].dt_s
    nyq = 0.5 / dt
    # open loop: a drive's mechanical pole is slow, but its logs carry the input's steps; a
    # hundredth of the sampling rate keeps the decimated rows many and the sign(q̇) columns
    # sharp (the rate was chosen for the rig's dynamics)
    floor_hz = 0.0 if ls.controller is not None else nyq / 50.0
    f_dyn = f_dyn_hz if f_dyn_hz is not None else max(nyq / 25.0, floor_hz)
    result: IdimResult | None = None
    for _ in range(5 if f_dyn_hz is None else 1):
        cutoff = min(5.0 * f_dyn, 0.8 * nyq)
        nd = max(1, round(0.8 * nyq / (2.0 * f_dyn)))
        parts = [_rows(ls, r, structure, cutoff, nd, extra, offset) for r in runs]
        phi = np.concatenate([p[0] for p in parts], axis=0)
        y = np.concatenate([p[1] for p in parts])
        k = phi.shape[1]
        if y.size < 3 * k and nd > 1 and f_dyn_hz is None:
            # too few decimated rows (short or mostly resting runs): a wider band
            f_dyn = min(4.0 * f_dyn, nyq / 5.0)
            continue
        if y.size < 3 * k:
            raise DatasetError(
                str(ls.path),
                f"too few moving samples for the inverse-dynamics fit ({y.size} rows)",
                "the runs must move the joint",
            )
        if structure == "symmetric":
            names = ["mass", "viscous", "coulomb", "offset"]
            lo = [1e-12, 0.0, 0.0, -np.inf]
        else:
            names = ["mass", "viscous_pos", "viscous_neg", "coulomb_pos", "coulomb_neg"]
            lo = [1e-12, 0.0, 0.0, 0.0, 0.0]
        for e in extra:
            name = e if isinstance(e, str) else e.name
            names.append(name)
            lo.append(-np.inf if name == "offset" else 0.0)
        lower = np.array(lo)
        upper = np.full(k, np.inf)
        theta, scale = _solve_qp(phi, y, lower, upper)
        resid = y - phi @ theta
        cov = float(np.var(resid)) * np.linalg.pinv((phi / scale).T @ (phi / scale))
        std = np.sqrt(np.maximum(np.diag(cov), 0.0)) / scale
        tol = 1e-9 * np.maximum(np.abs(theta), 1.0)
        at = tuple(
            n
            for n, t, lo_ in zip(names, theta, lower, strict=True)
            if math.isfinite(lo_) and abs(t - lo_) <= tol[names.index(n)] + 1e-12
        )
        damping = theta[1] if structure == "symmetric" else 0.5 * (theta[1] + theta[2])
        result = IdimResult(
            structure=structure,
            names=tuple(names),
            values=tuple(float(t) for t in theta),
            std=tuple(float(s) for s in std),
            at_bound=at,
            relative_error=float(np.linalg.norm(resid)) / max(float(np.linalg.norm(y)), 1e-30),
            rms_error=float(np.sqrt(np.mean(resid**2))),
            cutoff_hz=cutoff,
            f_dyn_hz=f_dyn,
            decimation=nd,
            samples=int(y.size),
            condition_number=float(np.linalg.cond(phi / scale)),
        )
        if f_dyn_hz is not None:
            break
        new = natural_frequency_hz(ls, max(theta[0], 1e-12), max(damping, 0.0))
        new = float(np.clip(max(new, floor_hz), 0.2, nyq / 10.0))
        if abs(new - f_dyn) < 0.02 * f_dyn:
            break
        f_dyn = new
    if result is None:
        raise DatasetError(
            str(ls.path),
            "too few moving samples for the inverse-dynamics fit",
            "the runs must move the joint",
        )
    return result
