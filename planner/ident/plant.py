"""A joint plant in joint-side SI driven by force (or torque), open or closed loop.

Used by the identification of described logs (:mod:`planner.ident.fit`,
:mod:`planner.ident.verdict`). Coordinates are the joint's (m or rad); the force is the one the
drive puts on the joint (N or N·m). Rigid model (the IDM of the EMPS benchmark, with the
asymmetric friction of Janot et al. 2017 and stiction)::

    M·q̈ = F_applied − Fc,s − Fv,s·q̇ − b_emf·q̇ − offset      moving in sense s

with F_applied = (1 + gain_error)·sat(F_cmd) (sat: the drive's limit). At rest the joint holds
while |F − offset| ≤ Fs (break-away) and leaves in the sense of the force otherwise; a speed that
crosses zero inside a substep stops the joint there.

Effects (each with its own parameters in :class:`PlantParams`):

- ``stribeck``: friction Fc,s + excess·exp(−|q̇/v_s|^δ) (``exponent`` δ, default 2: the
  Gaussian curve; 1 is the exponential one of Bo and Pavelescu); the break-away is Fc,s + excess;
- ``speed_viscous``: an extra viscous force Fv2·q̇·|q̇| (friction growing faster than linear);
- ``input_offset`` / ``input_gain``: the drive's offset and gain error on the logged input;
- ``saturation``: the drive clips its force at ±F_sat;
- ``backlash``: two bodies (the motor side ``motor_fraction`` of the mass, the load the rest)
  with a dead zone of total width ``gap`` in the coupling (a stiff critically damped contact);
  ``load_friction_share`` of the friction acts on the load (default all of it), the rest on the
  motor, and the encoder may sit on either side;
- ``compliance``: two bodies joined by a spring-damper (``stiffness``, ``damping``);
  ``load_friction_share`` of the friction on the load (default none: screw and bearings);
- ``position_ripple``: a load force A·sin(2π·q/period + φ);
- ``gravity`` (revolute only): A·sin(q + φ);
- ``drive_lag``: the force follows its target with a first-order lag τ (armature L/R of a voltage
  drive, exact with the back-EMF acting through the current; a current loop's bandwidth).

Closed loop (:class:`LoopParams`): at each sample the controller reads the (quantised) encoder,
estimates the speed as the description says, computes u (logged input units) with the
reference and the measured external excitation, clips it at its limit and the drive applies
``gain·u`` until the next sample. Semi-implicit Euler with substeps.

The open-loop input between samples (``linear_input``): held over each sample period (False,
zero-order hold: a command from a DAC or a digital drive), or interpolated linearly between
sample k and k + 1 (True: a sampled measurement of a continuous signal, such as a supply's
voltage; each substep takes the interpolant's mean over it, the last sample is held). The
drive's saturation, gain error and offset act on the interpolated input. A closed loop's input
is the controller's own held output whatever this says.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np
from numba import njit
from numpy.typing import NDArray

__all__ = ["LoopParams", "PlantParams", "PlantRun", "simulate_plant", "simulate_windows"]

FloatArray = NDArray[np.float64]
_NP = 32
_CONTACT_HZ = 150.0


@dataclass(frozen=True)
class PlantParams:
    """Joint-side plant parameters, SI (m or rad; N or N·m).

    Attributes:
        mass: total inertia M moved by the drive (kg or kg·m²).
        coulomb_pos, coulomb_neg: Coulomb friction magnitudes moving + / − (≥ 0).
        viscous_pos, viscous_neg: viscous friction by sense (≥ 0).
        stiction: break-away force at rest (≥ 0; with Stribeck the break-away is Fc + excess).
        offset: constant load force (the IDM's offset; gravity of a vertical screw).
        back_emf_damping: known damping of a voltage drive (n²·Km·Kb/Ra), 0 for force drives.
        effects: effect name → parameters (see the module docstring).
    """

    mass: float
    coulomb_pos: float
    coulomb_neg: float
    viscous_pos: float
    viscous_neg: float
    stiction: float = 0.0
    offset: float = 0.0
    back_emf_damping: float = 0.0
    effects: dict[str, dict[str, float]] = field(default_factory=dict)

    def replace(self, **changes: object) -> PlantParams:
        """A copy with some fields changed."""
        return replace(self, **changes)  # type: ignore[arg-type]

    def pack(self, sensor_on_motor: bool) -> FloatArray:
        """The flat vector the kernel reads, shape (32,)."""
        p = np.zeros(_NP)
        p[0:8] = (
            self.mass,
            self.coulomb_pos,
            self.coulomb_neg,
            self.viscous_pos,
            self.viscous_neg,
            max(self.stiction, 0.0),
            self.offset,
            self.back_emf_damping,
        )
        e = self.effects
        if "stribeck" in e:
            p[8] = e["stribeck"]["excess"]
            p[9] = max(e["stribeck"]["speed"], 1e-12)
            p[27] = e["stribeck"].get("exponent", 2.0)
        if "speed_viscous" in e:
            p[10] = e["speed_viscous"]["coefficient"]
        if "input_gain" in e:
            p[11] = e["input_gain"]["gain_error"]
        if "input_offset" in e:
            p[12] = e["input_offset"]["offset"]
        if "saturation" in e:
            p[13] = max(e["saturation"]["limit"], 1e-12)
        mode = 0
        frac = 0.25
        if "compliance" in e:
            mode = 1
            c = e["compliance"]
            frac = c.get("motor_fraction", 0.5)
            p[16] = c["stiffness"]
            p[17] = c["damping"]
            p[19] = c.get("load_friction_share", 0.0)
        if "backlash" in e:
            mode = 2
            b = e["backlash"]
            frac = b.get("motor_fraction", 0.25)
            mm = frac * self.mass
            ml = self.mass - mm
            jr = mm * ml / self.mass
            w_c = 2.0 * math.pi * _CONTACT_HZ
            p[16] = jr * w_c**2
            p[17] = 2.0 * jr * w_c
            p[18] = max(b["gap"], 0.0)
            p[19] = b.get("load_friction_share", 1.0)
        p[14] = mode
        p[15] = frac * self.mass
        if "position_ripple" in e:
            r = e["position_ripple"]
            p[20:23] = (r["amplitude"], max(r["period"], 1e-12), r["phase"])
        if "gravity" in e:
            g = e["gravity"]
            p[23:25] = (g["amplitude"], g["phase"])
        if "drive_lag" in e:
            p[26] = max(e["drive_lag"]["time_constant_s"], 0.0)
        p[25] = 0.0 if sensor_on_motor or mode == 0 else 1.0
        return p

    def substeps(self, dt_s: float) -> int:
        """Substeps per sample that keep the stiff couplings stable."""
        p = self.pack(True)
        n = 4
        if p[14] > 0:
            mm = p[15]
            ml = self.mass - mm
            jr = mm * ml / self.mass
            w_n = math.sqrt(max(p[16], 1e-12) / jr)
            n = max(n, math.ceil(dt_s * w_n / 0.2), math.ceil(dt_s * p[17] / jr / 0.5))
        return int(min(n, 400))


@dataclass(frozen=True)
class LoopParams:
    """The closed loop, in joint-side SI.

    Attributes:
        cascade: u = kv·(kp·e + ki·∫e − q̇_est) (True) or u = kp·e − kd·q̇_est + ki·∫e.
        kp, kd_or_kv, ki: gains (per joint unit of position).
        two_sample_average: the speed estimate averages q over two samples before the
            backward difference (EMPS); False: plain backward difference.
        output_limit: clip of u, logged input units (0: none).
        gain: joint-side force per logged input unit.
        quantum: the encoder count the controller reads, joint side (0: exact).
    """

    cascade: bool
    kp: float
    kd_or_kv: float
    ki: float
    two_sample_average: bool
    output_limit: float
    gain: float
    quantum: float

    def pack(self) -> FloatArray:
        """Shape (8,)."""
        return np.array(
            [
                1.0 if self.cascade else 0.0,
                self.kp,
                self.kd_or_kv,
                self.ki,
                1.0 if self.two_sample_average else 0.0,
                self.output_limit,
                self.gain,
                self.quantum,
            ]
        )


@njit(cache=True, nogil=True)
def _friction(v: float, p: FloatArray, sgn: float) -> float:  # pragma: no cover - compiled
    f = p[1] + p[3] * v if sgn > 0.0 else -p[2] + p[4] * v
    if p[8] != 0.0:
        x = abs(v) / p[9]
        f += sgn * p[8] * math.exp(-(x * x if p[27] == 2.0 else x ** p[27]))
    if p[10] != 0.0:
        f += p[10] * v * abs(v)
    return f


@njit(cache=True, nogil=True)
def _body_step(
    v: float, m: float, drive: float, share: float, bemf: float, p: FloatArray, h: float
) -> float:  # pragma: no cover - compiled
    """One substep of a body carrying ``share`` of the friction (stick-slip, viscous and
    back-EMF implicit): its new speed."""
    if share <= 0.0:
        return (m * v + h * drive) / (m + h * bemf)
    if v == 0.0:
        fs = p[5]
        if p[8] != 0.0:
            fs = 0.5 * (p[1] + p[2]) + p[8]
        if drive > share * max(fs, p[1]):
            sgn = 1.0
        elif drive < -share * max(fs, p[2]):
            sgn = -1.0
        else:
            return 0.0
    else:
        sgn = 1.0 if v > 0.0 else -1.0
    visc = p[3] if sgn > 0.0 else p[4]
    fr_expl = share * (_friction(v, p, sgn) - visc * v)
    v_new = (m * v + h * (drive - fr_expl)) / (m + h * (share * visc + bemf))
    if v_new * sgn <= 0.0:
        return 0.0
    return v_new


@njit(cache=True, nogil=True)
def _drive(f_cmd: float, f_sat: float, g_err: float, u_off: float) -> float:  # pragma: no cover
    """The force the drive applies for the commanded ``f_cmd``: clipped at ``±f_sat`` (0: no
    limit), then its gain error and offset."""
    f = f_cmd
    if f_sat > 0.0:
        if f > f_sat:
            f = f_sat
        elif f < -f_sat:
            f = -f_sat
    return (1.0 + g_err) * f + u_off


@njit(cache=True, nogil=True)
def _kernel(
    cmd: FloatArray,
    ref: FloatArray,
    ext: FloatArray,
    closed: bool,
    lp: FloatArray,
    dt: float,
    n_sub: int,
    p: FloatArray,
    x0: FloatArray,
    out: FloatArray,
    xf: FloatArray,
    linear: bool,
    cmd_after: float,
) -> None:  # pragma: no cover - compiled
    """``linear`` (open loop only): the input interpolated between samples, toward
    ``cmd_after`` after the last sample (NaN: the last sample held)."""
    m_tot = p[0]
    off = p[6]
    b_emf = p[7]
    g_err = p[11]
    u_off = p[12]
    f_sat = p[13]
    mode = int(p[14])
    two = mode != 0
    mm = p[15] if two else m_tot
    ml = m_tot - p[15]
    k_c, c_c, gap = p[16], p[17], p[18]
    share_l = p[19]
    r_a, r_per, r_ph, g_a, g_ph = p[20], p[21], p[22], p[23], p[24]
    sense_load = p[25] > 0.5
    half = 0.5 * gap
    h = dt / n_sub
    qm, vm, ql, vl = x0[0], x0[1], x0[2], x0[3]
    tau = p[26]
    lag_decay = math.exp(-h / tau) if tau > 0.0 else 0.0
    fa = x0[6]
    if not two:
        ql = qm
        vl = vm
    integ = 0.0
    qs_prev = x0[4]
    qf_prev = x0[4]
    n = cmd.shape[0]
    lin = linear and not closed
    for k in range(n):
        q_sens = ql if sense_load else qm
        v_sens = vl if sense_load else vm
        out[k, 0] = q_sens
        out[k, 1] = v_sens
        if closed:
            qz = lp[7]
            qs = math.floor(q_sens / qz + 0.5) * qz if qz > 0.0 else q_sens
            if k == 0:
                qs_prev = qs
                qf_prev = qs
            qf = 0.5 * (qs + qs_prev) if lp[4] > 0.5 else qs
            dq = (qf - qf_prev) / dt if k > 0 else x0[5]
            qf_prev = qf
            qs_prev = qs
            e = ref[k] - qs
            integ += e * dt
            if lp[0] > 0.5:
                u = lp[2] * (lp[1] * e + lp[3] * integ - dq)
            else:
                u = lp[1] * e - lp[2] * dq + lp[3] * integ
            u += ext[k]
            if lp[5] > 0.0:
                if u > lp[5]:
                    u = lp[5]
                elif u < -lp[5]:
                    u = -lp[5]
            f_cmd = lp[6] * u
        else:
            f_cmd = cmd[k]
        out[k, 2] = f_cmd
        f_app = _drive(f_cmd, f_sat, g_err, u_off)
        out[k, 3] = f_app
        if tau > 0.0 and fa != fa:  # NaN: start at the steady drive force
            fa = f_app - b_emf * vm
        c0 = f_cmd
        dc = 0.0
        if lin:
            c1 = cmd[k + 1] if k + 1 < n else cmd_after
            if c1 == c1:
                dc = (c1 - c0) / n_sub
        for j in range(n_sub):
            if lin:
                # the interpolant's mean over substep j, through the drive as above
                f_app = _drive(c0 + dc * (j + 0.5), f_sat, g_err, u_off)
            if tau > 0.0:
                # the drive's lag (armature L/R, current-loop bandwidth): the force follows
                # its target f_app − b_emf·v exponentially; back-EMF acts through it
                target = f_app - b_emf * vm
                fa = target + (fa - target) * lag_decay
                f_use = fa
                be = 0.0
            else:
                f_use = f_app
                be = b_emf
            # loads on the friction body (b) and on the other body
            tc = 0.0
            if two:
                d = qm - ql
                contact = True
                e2 = d
                if gap > 0.0:
                    if d > half:
                        e2 = d - half
                    elif d < -half:
                        e2 = d + half
                    else:
                        e2 = 0.0
                        contact = False
                tc = k_c * e2
                if contact:
                    tc += c_c * (vm - vl)
            q_load = ql if two else qm
            load = off
            if r_a != 0.0:
                load += r_a * math.sin(2.0 * math.pi * q_load / r_per + r_ph)
            if g_a != 0.0:
                load += g_a * math.sin(q_load + g_ph)
            if two:
                # each body carries its share of the friction (load: share_l, motor: the rest)
                vm_new = _body_step(vm, mm, f_use - tc, 1.0 - share_l, be, p, h)
                vl_new = _body_step(vl, ml, tc - load, share_l, 0.0, p, h)
                vm, vl = vm_new, vl_new
                qm += h * vm
                ql += h * vl
            else:
                vm = _body_step(vm, m_tot, f_use - load, 1.0, be, p, h)
                qm += h * vm
    xf[0] = qm
    xf[1] = vm
    xf[2] = ql if two else qm
    xf[3] = vl if two else vm
    xf[4] = fa


@njit(cache=True, nogil=True)
def _kernel_windows(
    cmd: FloatArray,
    dt: float,
    n_sub: int,
    p: FloatArray,
    starts: NDArray[np.int64],
    q0s: FloatArray,
    v0s: FloatArray,
    out: FloatArray,
    linear: bool,
) -> None:  # pragma: no cover - compiled
    n = cmd.shape[0]
    x = np.zeros(7)
    xf = np.zeros(5)
    lp = np.zeros(8)
    sense_load = p[25] > 0.5
    for w in range(starts.shape[0]):
        a = starts[w]
        b = starts[w + 1] if w + 1 < starts.shape[0] else n
        x[6] = xf[4] if w > 0 else math.nan
        if w == 0:
            x[0] = q0s[0]
            x[1] = v0s[0]
            x[2] = q0s[0]
            x[3] = v0s[0]
        else:
            # the measured body restarts from the data; the other keeps its deflection
            dq = xf[2] - xf[0]
            dv = xf[3] - xf[1]
            if sense_load:
                x[2] = q0s[w]
                x[3] = v0s[w]
                x[0] = q0s[w] - dq
                x[1] = v0s[w] - dv
            else:
                x[0] = q0s[w]
                x[1] = v0s[w]
                x[2] = q0s[w] + dq
                x[3] = v0s[w] + dv
        after = cmd[b] if b < n else math.nan
        _kernel(
            cmd[a:b], cmd[a:b], cmd[a:b], False, lp, dt, n_sub, p, x, out[a:b], xf, linear, after
        )


def simulate_windows(
    params: PlantParams,
    dt_s: float,
    force_cmd: FloatArray,
    starts: NDArray[np.int64],
    q0s: FloatArray,
    v0s: FloatArray,
    *,
    sensor_on_motor: bool = True,
    substeps: int | None = None,
    linear_input: bool = False,
) -> FloatArray:
    """Open-loop prediction restarted at each index of ``starts`` (shape (m,), from 0) from the
    measured position ``q0s`` and speed ``v0s`` (shape (m,)); a two-body model keeps its
    deflection across restarts. ``linear_input``: the input interpolated between samples (the
    module docstring), across the restarts too. Returns the sensed position, shape (n,)."""
    n = force_cmd.size
    out = np.empty((n, 4))
    n_sub = params.substeps(dt_s) if substeps is None else substeps
    _kernel_windows(
        np.ascontiguousarray(force_cmd, dtype=np.float64),
        dt_s,
        n_sub,
        params.pack(sensor_on_motor),
        np.ascontiguousarray(starts, dtype=np.int64),
        np.ascontiguousarray(q0s, dtype=np.float64),
        np.ascontiguousarray(v0s, dtype=np.float64),
        out,
        linear_input,
    )
    return out[:, 0].copy()


@dataclass(frozen=True)
class PlantRun:
    """A simulated run, every array shape (n,).

    Attributes:
        position: the encoder's body position (m or rad).
        speed: its speed.
        force_cmd: the commanded force (gain·u in closed loop, the logged force in open loop).
        force_applied: what the drive applied (saturation, gain error, offset).
    """

    position: FloatArray
    speed: FloatArray
    force_cmd: FloatArray
    force_applied: FloatArray


def simulate_plant(
    params: PlantParams,
    dt_s: float,
    *,
    force_cmd: FloatArray | None = None,
    reference: FloatArray | None = None,
    excitation: FloatArray | None = None,
    loop: LoopParams | None = None,
    q0: float = 0.0,
    v0: float = 0.0,
    sensor_on_motor: bool = True,
    substeps: int | None = None,
    linear_input: bool = False,
) -> PlantRun:
    """Simulate one run: open loop from ``force_cmd`` (shape (n,), joint side) or closed loop
    from ``reference`` (shape (n,), joint side) with ``excitation`` (added to the controller
    output, logged input units) through ``loop``. Starts at q0 with speed v0 (both bodies).
    ``linear_input`` (open loop only): ``force_cmd`` interpolated between samples instead of
    held (the module docstring); a closed loop's output is held."""
    closed = loop is not None and reference is not None
    if closed and reference is not None:
        n = reference.size
    elif force_cmd is not None:
        n = force_cmd.size
    else:
        raise ValueError("simulate_plant needs force_cmd, or reference and loop")
    cmd = np.ascontiguousarray(
        force_cmd if force_cmd is not None else np.zeros(n), dtype=np.float64
    )
    ref = np.ascontiguousarray(
        reference if reference is not None else np.zeros(n), dtype=np.float64
    )
    ext = np.ascontiguousarray(
        excitation if excitation is not None else np.zeros(n), dtype=np.float64
    )
    lp = loop.pack() if loop is not None else np.zeros(8)
    x0 = np.array([q0, v0, q0, v0, q0, v0, math.nan])
    out = np.empty((n, 4))
    n_sub = params.substeps(dt_s) if substeps is None else substeps
    xf = np.empty(5)
    _kernel(
        cmd,
        ref,
        ext,
        closed,
        lp,
        dt_s,
        n_sub,
        params.pack(sensor_on_motor),
        x0,
        out,
        xf,
        linear_input,
        math.nan,
    )
    return PlantRun(out[:, 0].copy(), out[:, 1].copy(), out[:, 2].copy(), out[:, 3].copy())
