"""The seed's identification (chapter 7): friction and gravity from steady-state step speeds.

For each step run (one voltage plateau, from rest), the steady-state motor speed v_ss is the
slope of a straight line fitted to the encoder angle over the last 40 % of the plateau. For each
sense of motion a line V = V_A + slope·v_ss is fitted through the steps (the seed's regression
"extrapolated to the null velocity"), and

- (7.4)  η_f = (Km/Ra)·V_A, the Coulomb friction of that sense (signed as table 7.1);
- (7.7)  η_v = (slope − Kb)·Km/Ra, with slope in V per rad/s (the seed prints ``1/slope`` because
  its figures plot speed against voltage);
- (7.8–7.10) for a vertical joint (ball screw) or a dead band that does not straddle 0 V:
  TR·G = ½(V_A,up + V_A,down)·Km/Ra and η_f = ±½(V_A,up − V_A,down)·Km/Ra;
- stiction is the mean magnitude of the two Coulomb levels, as the seed takes it (7.11).

The time lag of the steady line behind the step also gives a first inertia estimate,
I_eq ≈ lag·(η_v + Kb·Km/Ra), used to start the discrepancy workflow's fit.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import asdict, dataclass

import numpy as np
from numpy.typing import NDArray

from planner.errors import DatasetError
from planner.ident.logs import JointDataset, Run

__all__ = [
    "OZ_IN_PER_NM",
    "Chapter7Result",
    "StepRun",
    "find_plateaus",
    "find_step",
    "identify_chapter7",
    "table_rows",
]

FloatArray = NDArray[np.float64]

OZ_IN_PER_NM = 1.0 / 7.0615518e-3
_MIN_STEPS_PER_SENSE = 2


@dataclass(frozen=True)
class StepRun:
    """One step run as the chapter-7 method sees it.

    Attributes:
        run: CSV file name.
        voltage_V: plateau voltage (mean of the logged samples on the plateau), V.
        steady_speed_rad_per_s: v_ss, motor side, rad/s (0 when it did not keep moving).
        t_on_s, t_off_s: start and end of the plateau, s.
        lag_s: time the steady line lags the step, s (NaN when not measurable).
        used: whether the step entered the fit; ``note`` says why not.
        speed_se_rad_per_s, voltage_se_V: standard errors of v_ss and of the plateau voltage
            (they weight the step in the fit).
    """

    run: str
    voltage_V: float
    steady_speed_rad_per_s: float
    t_on_s: float
    t_off_s: float
    lag_s: float
    used: bool
    note: str
    speed_se_rad_per_s: float = 0.0
    voltage_se_V: float = 0.0


@dataclass(frozen=True)
class Chapter7Result:
    """Table 7.1 for one joint, at the motor shaft (SI).

    Attributes:
        joint: joint name.
        coulomb_pos_Nm, coulomb_neg_Nm: Coulomb friction (table 7.1 signs: neg ≤ 0).
        viscous_pos_Nm_s_per_rad, viscous_neg_Nm_s_per_rad: viscous damping.
        stiction_Nm: mean magnitude of the Coulomb levels (seed 7.11).
        gravity_torque_Nm: TR·G, or None when the joint has no gravity load (7.3).
        dead_band_pos_V, dead_band_neg_V: V_A of each sense (zero-speed intercepts), V.
        slope_pos_V_s_per_rad, slope_neg_V_s_per_rad: dV/dv_ss of each sense.
        inertia_kg_m2: I_eq estimate from the step lags (NaN when none was measurable).
        steps: every step run found, used or not.
    """

    joint: str
    coulomb_pos_Nm: float
    coulomb_neg_Nm: float
    viscous_pos_Nm_s_per_rad: float
    viscous_neg_Nm_s_per_rad: float
    stiction_Nm: float
    gravity_torque_Nm: float | None
    dead_band_pos_V: float
    dead_band_neg_V: float
    slope_pos_V_s_per_rad: float
    slope_neg_V_s_per_rad: float
    inertia_kg_m2: float
    steps: tuple[StepRun, ...]

    def to_json(self) -> dict[str, object]:
        """The ``planner identify --json`` document (SI, plus oz-in for the torques)."""
        out: dict[str, object] = {k: v for k, v in asdict(self).items() if k not in ("steps",)}
        for key in ("coulomb_pos_Nm", "coulomb_neg_Nm", "stiction_Nm", "gravity_torque_Nm"):
            val = getattr(self, key)
            out[key.replace("_Nm", "_oz_in")] = None if val is None else val * OZ_IN_PER_NM
        for key in ("viscous_pos_Nm_s_per_rad", "viscous_neg_Nm_s_per_rad"):
            out[key.replace("_Nm_s_per_rad", "_oz_in_s_per_rad")] = (
                getattr(self, key) * OZ_IN_PER_NM
            )
        out["steps"] = [asdict(s) for s in self.steps]
        return out


def _noise_std(v: FloatArray) -> float:
    """White-noise level of a logged signal, from its second differences (robust MAD)."""
    if v.size < 10:
        return 0.0
    d2 = np.diff(v, 2)
    return float(1.4826 * np.median(np.abs(d2 - np.median(d2))) / math.sqrt(6.0))


def find_plateaus(run: Run, min_samples: int = 20) -> list[tuple[int, int, float, bool]]:
    """Every voltage plateau of a run: (first index, last index, mean voltage V, from rest).

    A run may hold one step or several levels (a staircase, a step up then down): the voltage
    is cut at its jumps — changes of the 5-sample median larger than 10 noise levels (the noise
    measured from the run's own second differences) and 2 % of the peak — and each piece long
    enough whose samples stay within max(5 noise levels, 1 % of its level) of its median, at a
    level above the noise, is a plateau. ``from rest`` says the previous piece was at 0 V (only
    then does the lag behind the step measure the inertia). Ramps and chirps give none.
    """
    from scipy.ndimage import median_filter

    v = run.voltage_V
    peak = float(np.max(np.abs(v)))
    if peak <= 0.0 or v.size < min_samples:
        return []
    sigma = _noise_std(v)
    vm = median_filter(v, size=5, mode="nearest")
    jump = np.abs(np.diff(vm)) > max(10.0 * sigma, 0.02 * peak)
    edges = [0, *(int(k) + 1 for k in np.flatnonzero(jump)), v.size]
    out: list[tuple[int, int, float, bool]] = []
    prev_level: float | None = None
    guard = 3  # samples after a jump the median filter smears
    for a, b in itertools.pairwise(edges):
        if b - a < min_samples + guard:
            if b - a > guard:
                prev_level = float(np.median(v[a:b]))
            continue
        seg = v[a + (guard if a > 0 else 0) : b]
        level = float(np.median(seg))
        tol = max(5.0 * sigma, 0.01 * abs(level), 1e-6)
        inside = np.abs(seg - level) <= tol
        quiet = abs(level) <= max(5.0 * sigma, 0.1 * peak) if sigma > 0 else abs(level) < 1e-9
        if inside.mean() >= 0.97 and not quiet:
            first = a + (guard if a > 0 else 0)
            if a > 0:
                first = a  # the plateau starts at the jump
            from_rest = prev_level is not None and abs(prev_level) <= max(5.0 * sigma, 0.1 * peak)
            out.append((first, b - 1, float(np.mean(seg[inside])), from_rest))
        prev_level = level
    return out


def find_step(run: Run) -> tuple[int, int, float] | None:
    """The first voltage plateau of a run that starts from rest: (first, last, mean V), or None
    (see :func:`find_plateaus`)."""
    for first, last, level, from_rest in find_plateaus(run):
        if from_rest:
            return first, last, level
    return None


def _steady(run: Run, first: int, last: int, quantum: float) -> tuple[float, float, str, float]:
    """(v_ss rad/s, lag s, note, standard error of v_ss) from the last 40 % of the plateau."""
    n = last - first + 1
    a = first + int(0.6 * n)
    t = run.time_s[a : last + 1]
    q = run.motor_angle_rad[a : last + 1]
    if t.size < 10:
        return 0.0, math.nan, "plateau too short for a steady-state window", math.inf
    slope, icpt = np.polyfit(t, q, 1)
    resid = q - (slope * t + icpt)
    # quantised samples: never less than a count's uniform error
    sd = max(float(np.std(resid)), quantum / math.sqrt(12.0))
    se = sd / (math.sqrt(t.size) * max(float(np.std(t)), 1e-12))
    half = t.size // 2
    s1 = np.polyfit(t[:half], q[:half], 1)[0]
    s2 = np.polyfit(t[half:], q[half:], 1)[0]
    span = float(t[-1] - t[0])
    resolution = 4.0 * quantum / span
    if abs(slope) < resolution:
        return 0.0, math.nan, "no steady motion in the window (stopped or stick-slip)", se
    if abs(s2 - s1) > max(0.05 * abs(slope), 2.0 * resolution):
        return float(slope), math.nan, "speed still changing at the end of the plateau", se
    q0 = float(run.motor_angle_rad[first])
    t_cross = (q0 - icpt) / slope
    lag = float(t_cross - run.time_s[first])
    return float(slope), lag, "", se


def identify_chapter7(ds: JointDataset) -> Chapter7Result:
    """Identify friction (and gravity where it applies) by the seed's chapter-7 method.

    Raises:
        DatasetError: fewer than two moving steps in a sense of motion (naming dataset.yaml).
    """
    steps: list[StepRun] = []
    for run in ds.runs:
        for first, last, volts, from_rest in find_plateaus(run):
            v_ss, lag, note, se = _steady(run, first, last, ds.angle_quantum_rad)
            plateau = run.voltage_V[first : last + 1]
            v_se = float(np.std(plateau)) / math.sqrt(plateau.size)
            if not from_rest:
                lag = math.nan  # the lag behind a step measures the inertia only from rest
            steps.append(
                StepRun(
                    run=run.name,
                    voltage_V=volts,
                    steady_speed_rad_per_s=v_ss,
                    t_on_s=float(run.time_s[first]),
                    t_off_s=float(run.time_s[last]),
                    lag_s=lag,
                    used=not note,
                    note=note,
                    speed_se_rad_per_s=se,
                    voltage_se_V=v_se,
                )
            )
    km_ra = ds.motor.Km_Nm_per_A / ds.motor.Ra_ohm
    kb = ds.motor.Kb_V_s_per_rad
    fits: dict[int, tuple[float, float]] = {}
    for sense in (1, -1):
        pts = [s for s in steps if s.used and s.steady_speed_rad_per_s * sense > 0.0]
        if len(pts) < _MIN_STEPS_PER_SENSE or len({round(p.voltage_V, 3) for p in pts}) < 2:
            word = "positive" if sense > 0 else "negative"
            raise DatasetError(
                str(ds.manifest),
                f"too few moving steps: {len(pts)} step run(s) reached a steady speed in the "
                f"{word} sense, the chapter-7 fit needs at least {_MIN_STEPS_PER_SENSE} at "
                "different voltages",
                "add step runs (one voltage plateau from rest, long enough to settle)",
            )
        vel = np.array([p.steady_speed_rad_per_s for p in pts])
        volt = np.array([p.voltage_V for p in pts])
        slope, intercept = np.polyfit(vel, volt, 1)
        # each step weighted by its own uncertainty (short plateaus of a staircase count less):
        # σ² = σ_V² + (dV/dv · σ_v)², from the plateau's noise and the steady window's fit
        sig = np.sqrt(
            np.array([p.voltage_se_V for p in pts]) ** 2
            + (slope * np.array([p.speed_se_rad_per_s for p in pts])) ** 2
        )
        if np.all(np.isfinite(sig)) and np.all(sig > 0):
            slope, intercept = np.polyfit(vel, volt, 1, w=1.0 / sig)
        fits[sense] = (float(intercept), float(slope))
    va_pos, slope_pos = fits[1]
    va_neg, slope_neg = fits[-1]
    gravity: float | None = None
    if ds.transmission_kind == "ball_screw" or va_pos * va_neg > 0.0:
        gravity = 0.5 * (va_pos + va_neg) * km_ra
        fc = 0.5 * (va_pos - va_neg) * km_ra
        c_pos, c_neg = fc, -fc
    else:
        c_pos, c_neg = va_pos * km_ra, va_neg * km_ra
    visc_pos = (slope_pos - kb) * km_ra
    visc_neg = (slope_neg - kb) * km_ra
    lags = []
    for s in steps:
        if s.used and math.isfinite(s.lag_s) and s.lag_s > 0.0:
            visc = visc_pos if s.steady_speed_rad_per_s > 0 else visc_neg
            lags.append(s.lag_s * (max(visc, 0.0) + kb * km_ra))
    inertia = float(np.median(lags)) if lags else math.nan
    return Chapter7Result(
        joint=ds.joint,
        coulomb_pos_Nm=c_pos,
        coulomb_neg_Nm=c_neg,
        viscous_pos_Nm_s_per_rad=visc_pos,
        viscous_neg_Nm_s_per_rad=visc_neg,
        stiction_Nm=0.5 * (c_pos - c_neg),
        gravity_torque_Nm=gravity,
        dead_band_pos_V=va_pos,
        dead_band_neg_V=va_neg,
        slope_pos_V_s_per_rad=slope_pos,
        slope_neg_V_s_per_rad=slope_neg,
        inertia_kg_m2=inertia,
        steps=tuple(steps),
    )


def table_rows(res: Chapter7Result) -> list[tuple[str, str, str, str]]:
    """Rows (parameter, symbol, SI, oz-in) of a Table 7.1-style table."""

    def fmt(x: float | None, scale: float, digits: int) -> str:
        return "-----" if x is None else f"{x * scale:.{digits}f}"

    return [
        (
            "Coulomb friction +",
            "η_fp",
            fmt(res.coulomb_pos_Nm, 1, 5) + " N·m",
            fmt(res.coulomb_pos_Nm, OZ_IN_PER_NM, 4) + " oz-in",
        ),
        (
            "Coulomb friction −",
            "η_fn",
            fmt(res.coulomb_neg_Nm, 1, 5) + " N·m",
            fmt(res.coulomb_neg_Nm, OZ_IN_PER_NM, 4) + " oz-in",
        ),
        (
            "Viscous damping +",
            "η_vp",
            fmt(res.viscous_pos_Nm_s_per_rad, 1, 7) + " N·m·s/rad",
            fmt(res.viscous_pos_Nm_s_per_rad, OZ_IN_PER_NM, 5) + " oz-in·s/rad",
        ),
        (
            "Viscous damping −",
            "η_vn",
            fmt(res.viscous_neg_Nm_s_per_rad, 1, 7) + " N·m·s/rad",
            fmt(res.viscous_neg_Nm_s_per_rad, OZ_IN_PER_NM, 5) + " oz-in·s/rad",
        ),
        (
            "Stiction",
            "(η_fp−η_fn)/2",
            fmt(res.stiction_Nm, 1, 5) + " N·m",
            fmt(res.stiction_Nm, OZ_IN_PER_NM, 4) + " oz-in",
        ),
        (
            "Gravity torque",
            "TR·G",
            fmt(res.gravity_torque_Nm, 1, 5) + " N·m",
            fmt(res.gravity_torque_Nm, OZ_IN_PER_NM, 4) + " oz-in",
        ),
    ]
