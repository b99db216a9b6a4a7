"""Single-joint plant, drive, sensor and sampled controller, integrated from the physics.

Everything is stated on the motor shaft (SI): angles rad, speeds rad/s, torques N·m, inertias
kg·m². The load's coordinate is carried as its motor-side equivalent ``theta_l = N·q`` with
``N`` the transmission ratio (motor rad per joint rad, or per joint m for a ball screw:
``N = 2π / lead``); a load-side value is reflected by ``/ N`` for torques and ``/ N²`` for
inertias. Nothing here imports ``planner``.

Integration: fixed-step RK4 at ``substep_s`` with the plant input held over each sample period
(zero-order hold, the controller runs once per sample). Dry friction is a switch model: a mass
at rest stays exactly at rest while the net torque on it is within its static level; a moving
mass whose speed reaches or crosses zero inside a substep is stopped there and re-tested for
break-away on the next substep. Friction sense is frozen over a substep, so the model has no
regularisation constant and the break-away happens at the static level itself (to within one
substep of the input).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

__all__ = [
    "Controller",
    "Friction",
    "Plant",
    "Record",
    "Sensor",
    "simulate",
]

FloatArray = NDArray[np.float64]
TWO_PI = 2.0 * math.pi
INPUT_KINDS = ("voltage", "current", "torque", "force")
COUPLINGS = ("rigid", "spring", "backlash")
GRAVITY_KINDS = ("none", "constant", "cosine")
SPEED_ESTIMATES = ("two_sample_average", "backward_difference")


@dataclass(frozen=True)
class Friction:
    """Friction on one inertia, motor-side equivalent.

    Torque opposing motion in sense ``s = ±1`` at speed ``w`` (rad/s)::

        f(w, s) = s·(Fc_s + (Fs_s − Fc_s)·exp(−(|w|/ws)^δ) + Fq·w²) + Fv_s·w

    (Stribeck when ``Fs > Fc``, speed-dependent viscous when ``Fq > 0``). At rest the mass sticks
    while the other torques stay within ``Fs_s`` of the sense they push.

    Attributes:
        coulomb_pos_Nm, coulomb_neg_Nm: Coulomb level moving in + / − (both ≥ 0), N·m.
        viscous_pos_Nm_s_per_rad, viscous_neg_Nm_s_per_rad: viscous slope by sense, N·m·s/rad.
        static_pos_Nm, static_neg_Nm: break-away level by sense (≥ Coulomb), N·m; ``None``: the
            Coulomb level (no Stribeck dip).
        stribeck_speed_rad_per_s: speed scale ``ws`` of the Stribeck dip, rad/s.
        stribeck_exponent: ``δ`` (2: Gaussian, 1: exponential).
        quadratic_Nm_s2_per_rad2: ``Fq``, the speed-dependent part of viscous friction.
    """

    coulomb_pos_Nm: float = 0.0
    coulomb_neg_Nm: float = 0.0
    viscous_pos_Nm_s_per_rad: float = 0.0
    viscous_neg_Nm_s_per_rad: float = 0.0
    static_pos_Nm: float | None = None
    static_neg_Nm: float | None = None
    stribeck_speed_rad_per_s: float = 1.0
    stribeck_exponent: float = 2.0
    quadratic_Nm_s2_per_rad2: float = 0.0

    @staticmethod
    def symmetric(coulomb_Nm: float, viscous_Nm_s_per_rad: float) -> Friction:
        """Coulomb + viscous, the same in both senses, break-away at the Coulomb level."""
        return Friction(coulomb_Nm, coulomb_Nm, viscous_Nm_s_per_rad, viscous_Nm_s_per_rad)

    def static(self, sense: float) -> float:
        """Break-away level (N·m, ≥ 0) for a push in ``sense``."""
        if sense > 0:
            return self.coulomb_pos_Nm if self.static_pos_Nm is None else self.static_pos_Nm
        return self.coulomb_neg_Nm if self.static_neg_Nm is None else self.static_neg_Nm

    def torque(self, w: float, sense: float) -> float:
        """Signed friction torque (N·m) opposing motion in ``sense`` at speed ``w`` (rad/s)."""
        if sense > 0:
            fc, fv = self.coulomb_pos_Nm, self.viscous_pos_Nm_s_per_rad
        else:
            fc, fv = self.coulomb_neg_Nm, self.viscous_neg_Nm_s_per_rad
        level = fc
        fs = self.static(sense)
        if fs != fc:
            level += (fs - fc) * math.exp(
                -((abs(w) / self.stribeck_speed_rad_per_s) ** self.stribeck_exponent)
            )
        if self.quadratic_Nm_s2_per_rad2:
            level += self.quadratic_Nm_s2_per_rad2 * w * w
        return sense * level + fv * w

    def plus(self, other: Friction) -> Friction:
        """Friction of two rigidly joined masses (the Stribeck speed and exponent of ``self``)."""
        return Friction(
            self.coulomb_pos_Nm + other.coulomb_pos_Nm,
            self.coulomb_neg_Nm + other.coulomb_neg_Nm,
            self.viscous_pos_Nm_s_per_rad + other.viscous_pos_Nm_s_per_rad,
            self.viscous_neg_Nm_s_per_rad + other.viscous_neg_Nm_s_per_rad,
            self.static(1.0) + other.static(1.0),
            self.static(-1.0) + other.static(-1.0),
            self.stribeck_speed_rad_per_s,
            self.stribeck_exponent,
            self.quadratic_Nm_s2_per_rad2 + other.quadratic_Nm_s2_per_rad2,
        )


@dataclass(frozen=True)
class Plant:
    """Drive, motor, transmission and load of one joint (motor-side SI, see the module doc).

    Attributes:
        ratio: transmission ratio ``N``, motor rad per joint rad (gear) or per joint m (ball
            screw, ``2π/lead``); 1 for a direct drive.
        J_motor_kg_m2: rotor and motor-side parts.
        J_load_kg_m2: load inertia reflected to the motor (``J_l/N²`` or ``M/N²``).
        friction_motor, friction_load: friction on each side, motor-side equivalent (load-side
            torques ``/ N``).
        coupling: ``rigid``; ``spring`` (stiffness and damping between the two inertias, the
            joint's compliance); ``backlash`` (a dead zone of total play ``backlash_rad``, then a
            stiff contact of ``stiffness`` and ``damping``).
        stiffness_Nm_per_rad, damping_Nm_s_per_rad: coupling, motor-side.
        backlash_rad: total play, motor-side rad (half each side of centre).
        gravity: ``none``; ``constant`` (a vertical prismatic axis: ``−G``); ``cosine`` (an
            unbalanced revolute load: ``−G·cos(q + φ)`` with ``q = theta_l/N``).
        gravity_Nm, gravity_phase_rad: ``G`` (motor side) and ``φ``.
        ripple_Nm, ripple_cycles_per_rev, ripple_phase_rad: a position-periodic motor torque
            ``A·sin(n·theta_m + φ)`` (cogging / commutation ripple).
        input_kind: ``voltage`` (armature voltage = gain·u), ``current`` (current = gain·u, A/V),
            ``torque`` / ``force`` (joint-side generalised force = gain·u, motor torque
            ``gain·u/N``).
        drive_gain: the drive's true gain (V/V, A/V, N·m/V or N/V).
        input_offset: an offset added to the command before the drive, command units (V).
        drive_limit: the drive's true saturation of the command (after the offset), V; ``None``
            for none.
        Km_Nm_per_A, Kb_V_s_per_rad, Ra_ohm, La_H: motor constants; ``La_H = 0`` makes the
            current algebraic.
        current_loop_time_constant_s: first-order current loop of a current drive (0: ideal).
    """

    ratio: float
    J_motor_kg_m2: float
    J_load_kg_m2: float
    friction_motor: Friction
    friction_load: Friction
    input_kind: str = "voltage"
    drive_gain: float = 1.0
    input_offset: float = 0.0
    drive_limit: float | None = None
    Km_Nm_per_A: float = 0.0
    Kb_V_s_per_rad: float = 0.0
    Ra_ohm: float = 1.0
    La_H: float = 0.0
    current_loop_time_constant_s: float = 0.0
    coupling: str = "rigid"
    stiffness_Nm_per_rad: float = 0.0
    damping_Nm_s_per_rad: float = 0.0
    backlash_rad: float = 0.0
    gravity: str = "none"
    gravity_Nm: float = 0.0
    gravity_phase_rad: float = 0.0
    ripple_Nm: float = 0.0
    ripple_cycles_per_rev: float = 0.0
    ripple_phase_rad: float = 0.0

    def __post_init__(self) -> None:
        if self.input_kind not in INPUT_KINDS:
            raise ValueError(f"input_kind {self.input_kind!r} not in {INPUT_KINDS}")
        if self.coupling not in COUPLINGS:
            raise ValueError(f"coupling {self.coupling!r} not in {COUPLINGS}")
        if self.gravity not in GRAVITY_KINDS:
            raise ValueError(f"gravity {self.gravity!r} not in {GRAVITY_KINDS}")
        if self.J_motor_kg_m2 <= 0 or self.J_load_kg_m2 < 0 or self.ratio <= 0:
            raise ValueError("inertias and ratio must be positive")


@dataclass(frozen=True)
class Sensor:
    """Position sensor.

    Attributes:
        counts_per_rev: encoder counts per revolution of the shaft it sits on (after
            quadrature); 0 for an ideal sensor.
        side: ``motor`` (on the motor shaft) or ``load`` (on the joint, after the transmission
            and any backlash or compliance).
        report: ``motor`` (motor rad) or ``joint`` (joint rad or m, ``/ N``), the quantity the
            log holds. A motor encoder on a ball screw reports the carriage in m (EMPS).
    """

    counts_per_rev: int = 2000
    side: str = "motor"
    report: str = "motor"

    def read(self, theta_m: float, theta_l: float, ratio: float) -> float:
        """Measured position: motor rad (report motor) or joint rad / m (report joint)."""
        angle = theta_m if self.side == "motor" else theta_l / ratio
        if self.counts_per_rev:
            step = TWO_PI / self.counts_per_rev
            angle = math.floor(angle / step) * step
        if self.side == "motor" and self.report == "joint":
            return angle / ratio
        if self.side == "load" and self.report == "motor":
            return angle * ratio
        return angle


@dataclass(frozen=True)
class Controller:
    """Sampled position controller on the measured position ``y`` (the sensor's report units).

    ``u = sat(kv·(kp·e + ki·Σe·Ts − v))`` with ``e = r − y`` and ``v`` the speed estimate:
    ``two_sample_average`` ``(y_k − y_{k−2})/(2·Ts)`` (the mean of the last two backward
    differences, as EMPS) or ``backward_difference`` ``(y_k − y_{k−1})/Ts``. This is the cascade
    form of EMPS (kp 1/s, kv V per unit/s); a plain PD ``Kp·e − Kd·v`` is ``kv = Kd``,
    ``kp = Kp/Kd``.
    """

    kp: float
    kv: float
    ki: float = 0.0
    output_limit: float | None = None
    speed_estimate: str = "two_sample_average"

    def __post_init__(self) -> None:
        if self.speed_estimate not in SPEED_ESTIMATES:
            raise ValueError(f"speed_estimate {self.speed_estimate!r} not in {SPEED_ESTIMATES}")


@dataclass
class Record:
    """One simulated run, every array shape (n,) in sample order (from the first recorded sample).

    Attributes:
        time_s: sample times, s.
        command: recorded plant command (controller output or open-loop input, with the
            recording's noise), command units (V).
        position: measured position in the sensor's report units (rad or m).
        reference: the controller's reference in the same units, or ``None`` (open loop).
        theta_m_rad, omega_m_rad_per_s, theta_l_rad, omega_l_rad_per_s: true motor and load
            (motor-side equivalent) angle and speed at each sample.
        current_A: armature current (voltage or current drives), A; zeros for force/torque.
        applied: the command the drive acted on (after offset, noise and saturation), V.
    """

    time_s: FloatArray
    command: FloatArray
    position: FloatArray
    reference: FloatArray | None
    theta_m_rad: FloatArray
    omega_m_rad_per_s: FloatArray
    theta_l_rad: FloatArray
    omega_l_rad_per_s: FloatArray
    current_A: FloatArray
    applied: FloatArray
    extra: dict[str, FloatArray] = field(default_factory=dict)


class _Model:
    """The plant's right-hand side with frozen friction senses (0: that mass is stuck)."""

    def __init__(self, p: Plant) -> None:
        self.p = p
        self.rigid = p.coupling == "rigid"
        self.fm = p.friction_motor.plus(p.friction_load) if self.rigid else p.friction_motor
        self.fl = p.friction_load
        self.Jm = p.J_motor_kg_m2 + (p.J_load_kg_m2 if self.rigid else 0.0)
        self.Jl = p.J_load_kg_m2
        self.sticky_m = self.fm.static(1.0) > 0 or self.fm.static(-1.0) > 0
        self.sticky_l = self.fl.static(1.0) > 0 or self.fl.static(-1.0) > 0
        self.has_current_state = (p.input_kind == "voltage" and p.La_H > 0) or (
            p.input_kind == "current" and p.current_loop_time_constant_s > 0
        )

    def drive(self, cur: float, wm: float, ua: float) -> tuple[float, float]:
        """(motor torque N·m, d(current)/dt A/s) for the applied command ``ua``."""
        p = self.p
        if p.input_kind == "voltage":
            v = p.drive_gain * ua
            if p.La_H > 0:
                return p.Km_Nm_per_A * cur, (v - p.Ra_ohm * cur - p.Kb_V_s_per_rad * wm) / p.La_H
            return p.Km_Nm_per_A * (v - p.Kb_V_s_per_rad * wm) / p.Ra_ohm, 0.0
        if p.input_kind == "current":
            i_cmd = p.drive_gain * ua
            tc = p.current_loop_time_constant_s
            if tc > 0:
                return p.Km_Nm_per_A * cur, (i_cmd - cur) / tc
            return p.Km_Nm_per_A * i_cmd, 0.0
        return p.drive_gain * ua / p.ratio, 0.0

    def current(self, cur: float, wm: float, ua: float) -> float:
        """Armature current (A) when it is algebraic (no current state)."""
        p = self.p
        if p.input_kind == "voltage" and p.La_H <= 0:
            return (p.drive_gain * ua - p.Kb_V_s_per_rad * wm) / p.Ra_ohm
        if p.input_kind == "current" and p.current_loop_time_constant_s <= 0:
            return p.drive_gain * ua
        return cur

    def motor_extra(self, tm: float) -> float:
        p = self.p
        if p.ripple_Nm:
            return p.ripple_Nm * math.sin(p.ripple_cycles_per_rev * tm + p.ripple_phase_rad)
        return 0.0

    def load_extra(self, tl: float) -> float:
        p = self.p
        if p.gravity == "constant":
            return -p.gravity_Nm
        if p.gravity == "cosine":
            return -p.gravity_Nm * math.cos(tl / p.ratio + p.gravity_phase_rad)
        return 0.0

    def coupling_torque(self, tm: float, wm: float, tl: float, wl: float) -> float:
        """Torque the motor side exerts on the load side (N·m)."""
        p = self.p
        d = tm - tl
        dd = wm - wl
        if p.coupling == "spring":
            return p.stiffness_Nm_per_rad * d + p.damping_Nm_s_per_rad * dd
        half = 0.5 * p.backlash_rad
        if d > half:
            t = p.stiffness_Nm_per_rad * (d - half) + p.damping_Nm_s_per_rad * dd
            return t if t > 0 else 0.0  # a contact pushes, never pulls
        if d < -half:
            t = p.stiffness_Nm_per_rad * (d + half) + p.damping_Nm_s_per_rad * dd
            return t if t < 0 else 0.0
        return 0.0

    def push(self, y: tuple[float, float, float, float, float], ua: float) -> tuple[float, float]:
        """Non-friction torque on the motor and on the load mass at the state ``y``."""
        tm, wm, tl, wl, cur = y
        tau, _ = self.drive(cur, wm, ua)
        tau += self.motor_extra(tm)
        if self.rigid:
            return tau + self.load_extra(tm), 0.0
        tc = self.coupling_torque(tm, wm, tl, wl)
        return tau - tc, tc + self.load_extra(tl)

    def rhs(
        self, y: tuple[float, float, float, float, float], ua: float, sm: float, sl: float
    ) -> tuple[float, float, float, float, float]:
        tm, wm, tl, wl, cur = y
        tau, dcur = self.drive(cur, wm, ua)
        tau += self.motor_extra(tm)
        if self.rigid:
            if sm == 0.0:
                return 0.0, 0.0, 0.0, 0.0, dcur
            acc = (tau + self.load_extra(tm) - self.fm.torque(wm, sm)) / self.Jm
            return wm, acc, wm, acc, dcur
        tc = self.coupling_torque(tm, wm, tl, wl)
        if sm == 0.0:
            dtm = dwm = 0.0
        else:
            dtm, dwm = wm, (tau - tc - self.fm.torque(wm, sm)) / self.Jm
        if sl == 0.0:
            dtl = dwl = 0.0
        else:
            dtl, dwl = wl, (tc + self.load_extra(tl) - self.fl.torque(wl, sl)) / self.Jl
        return dtm, dwm, dtl, dwl, dcur


def _sense(w: float) -> float:
    return 1.0 if w > 0 else (-1.0 if w < 0 else 0.0)


def simulate(
    plant: Plant,
    sensor: Sensor,
    *,
    sample_period_s: float,
    n_samples: int,
    rng: np.random.Generator,
    command: FloatArray | None = None,
    reference: FloatArray | None = None,
    controller: Controller | None = None,
    record_from: int = 0,
    input_noise: float = 0.0,
    drive_noise: float = 0.0,
    substep_s: float = 1e-4,
    theta0_rad: float = 0.0,
    time0_s: float = 0.0,
) -> Record:
    """Simulate one run.

    Args:
        plant, sensor: the joint and its position sensor.
        sample_period_s: the log's (and controller's) period, s.
        n_samples: samples simulated in all, including the ``record_from`` not recorded.
        rng: noise generator (seeded by the caller).
        command: open-loop command, shape (n_samples,), V (held over each period); in closed
            loop, an excitation added to the controller's output before its limit.
        reference: closed-loop reference, shape (n_samples,), sensor report units.
        controller: closed loop when given (then ``reference`` is required).
        record_from: the first recorded sample (> 0: the recording starts mid-run).
        input_noise: std of the noise on the recorded open-loop command, V.
        drive_noise: std of a noise added to the command the drive acts on, V.
        substep_s: the largest integration step, s.
        theta0_rad: initial motor (and load) angle, rad (the joint at rest).
        time0_s: the clock at the first simulated sample.
    """
    closed = controller is not None
    if closed and reference is None:
        raise ValueError("a closed-loop run needs a reference")
    if not closed and command is None:
        raise ValueError("an open-loop run needs a command")
    model = _Model(plant)
    m = max(1, math.ceil(sample_period_s / substep_s - 1e-9))
    h = sample_period_s / m
    half_gap = 0.5 * plant.backlash_rad if plant.coupling == "backlash" else 0.0
    # the load rests against the contact it would fall onto, so a run starts with no jerk
    y = (theta0_rad, 0.0, theta0_rad - (half_gap if plant.gravity != "none" else 0.0), 0.0, 0.0)
    stuck_m, stuck_l = model.sticky_m, model.sticky_l
    n = n_samples
    out_u = np.empty(n)
    out_ua = np.empty(n)
    out_y = np.empty(n)
    states = np.empty((n, 5))
    integ = 0.0
    hist: list[float] = []
    for k in range(n):
        tm, wm, tl, wl, cur = y
        meas = sensor.read(tm, tl if not model.rigid else tm, plant.ratio)
        out_y[k] = meas
        if closed:
            assert controller is not None and reference is not None
            hist.append(meas)
            if controller.speed_estimate == "two_sample_average":
                v = (meas - hist[-3]) / (2 * sample_period_s) if len(hist) >= 3 else 0.0
            else:
                v = (meas - hist[-2]) / sample_period_s if len(hist) >= 2 else 0.0
            if len(hist) > 3:
                hist.pop(0)
            e = reference[k] - meas
            integ += e * sample_period_s
            u = controller.kv * (controller.kp * e + controller.ki * integ - v)
            if command is not None:  # excitation added at the plant input (EMPS pulses)
                u += float(command[k])
            if controller.output_limit is not None:
                u = min(max(u, -controller.output_limit), controller.output_limit)
            out_u[k] = u
            ua = u
        else:
            assert command is not None
            ua = float(command[k])
            out_u[k] = ua + (rng.normal(0.0, input_noise) if input_noise else 0.0)
        if drive_noise:
            ua += rng.normal(0.0, drive_noise)
        ua += plant.input_offset
        if plant.drive_limit is not None:
            ua = min(max(ua, -plant.drive_limit), plant.drive_limit)
        out_ua[k] = ua
        states[k] = (tm, wm, tl if not model.rigid else tm, wl if not model.rigid else wm, 0.0)
        states[k, 4] = (
            model.current(cur, wm, ua) if plant.input_kind in ("voltage", "current") else 0.0
        )
        for _ in range(m):
            y, stuck_m, stuck_l = _substep(model, y, ua, h, stuck_m, stuck_l)
    sl = slice(record_from, n)
    t = time0_s + sample_period_s * np.arange(n)
    return Record(
        time_s=t[sl].copy(),
        command=out_u[sl].copy(),
        position=out_y[sl].copy(),
        reference=None if reference is None else np.asarray(reference, dtype=float)[sl].copy(),
        theta_m_rad=states[sl, 0].copy(),
        omega_m_rad_per_s=states[sl, 1].copy(),
        theta_l_rad=states[sl, 2].copy(),
        omega_l_rad_per_s=states[sl, 3].copy(),
        current_A=states[sl, 4].copy(),
        applied=out_ua[sl].copy(),
    )


def _substep(
    model: _Model,
    y: tuple[float, float, float, float, float],
    ua: float,
    h: float,
    stuck_m: bool,
    stuck_l: bool,
) -> tuple[tuple[float, float, float, float, float], bool, bool]:
    """One RK4 step of length ``h`` with the stick/slip switching of both masses.

    A mass without dry friction (static level 0 both ways) never sticks.
    """
    tm, wm, tl, wl, cur = y
    two = not model.rigid
    push: tuple[float, float] | None = None
    if stuck_m or (two and stuck_l) or wm == 0.0 or (two and wl == 0.0):
        push = model.push(y, ua)
    # motor (or the rigid joint)
    if stuck_m:
        assert push is not None
        pm = push[0]
        if pm != 0.0 and abs(pm) > model.fm.static(_sense(pm)):
            stuck_m, sm = False, _sense(pm)  # break-away in the sense of the push
        else:
            sm = 0.0
    else:
        sm = _sense(wm) or (_sense(push[0]) if push is not None else 0.0) or 1.0
    sl = 0.0
    if two:
        if stuck_l:
            assert push is not None
            pl = push[1]
            if pl != 0.0 and abs(pl) > model.fl.static(_sense(pl)):
                stuck_l, sl = False, _sense(pl)
        else:
            sl = _sense(wl) or (_sense(push[1]) if push is not None else 0.0) or 1.0
    f = model.rhs
    k1 = f(y, ua, sm, sl)
    y2 = tuple(a + 0.5 * h * b for a, b in zip(y, k1, strict=True))
    k2 = f(y2, ua, sm, sl)  # type: ignore[arg-type]
    y3 = tuple(a + 0.5 * h * b for a, b in zip(y, k2, strict=True))
    k3 = f(y3, ua, sm, sl)  # type: ignore[arg-type]
    y4 = tuple(a + h * b for a, b in zip(y, k3, strict=True))
    k4 = f(y4, ua, sm, sl)  # type: ignore[arg-type]
    tm, wm, tl, wl, cur = (
        a + h / 6.0 * (b1 + 2 * b2 + 2 * b3 + b4)
        for a, b1, b2, b3, b4 in zip(y, k1, k2, k3, k4, strict=True)
    )
    # a speed that reaches or crosses zero stops a mass with dry friction there
    if sm != 0.0 and wm * sm <= 0.0 and model.sticky_m:
        wm = 0.0
        stuck_m = True
    if not two:
        tl, wl = tm, wm
    elif sl != 0.0 and wl * sl <= 0.0 and model.sticky_l:
        wl = 0.0
        stuck_l = True
    return (tm, wm, tl, wl, cur), stuck_m, stuck_l
