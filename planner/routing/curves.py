"""Reeds–Shepp and Dubins shortest paths for a car of minimum turning radius ρ, as segments.

OMPL's Python bindings give the length of these paths but not their segments (which way each
arc turns, which are driven in reverse), and the planner needs those for its time cost, for
cusps and for the curvature the steering must follow. So the words are solved here, from the
formulas of Reeds & Shepp (1990, section 8) and Shkel & Lumelsky (2001), and every candidate is
checked by integrating it to its end pose; the tests compare the lengths with OMPL's
``ReedsSheppStateSpace.distance`` / ``DubinsStateSpace.distance``.

Frames: poses are (x, y, yaw) in the site's local metric frame, x east, y north, yaw from +x
anticlockwise, rad. A segment is ``(kind, length_m)`` with kind ``"L"``, ``"R"`` or ``"S"`` and a
signed length: negative means driven in reverse. ``"L"`` always means the steering is turned left
(positive curvature), whichever way the vehicle moves.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

__all__ = ["CurvePath", "Segment", "dubins", "reeds_shepp", "sample_segments"]

Segment = tuple[str, float]
_PI = math.pi
_TWO_PI = 2.0 * math.pi
_ZERO = 10.0 * 2.220446049250313e-16
_END_TOL = 1e-7  # normalised units: a candidate word must land on the goal to this


@dataclass(frozen=True)
class CurvePath:
    """A Reeds–Shepp or Dubins path from ``start``.

    Attributes:
        start: (x_m, y_m, yaw_rad) in the local frame.
        radius_m: turning radius of the arcs.
        segments: ``(kind, signed length_m)``, in driving order; zero-length ones removed.
    """

    start: tuple[float, float, float]
    radius_m: float
    segments: tuple[Segment, ...]

    @property
    def length_m(self) -> float:
        """Total driven length, m."""
        return float(sum(abs(length) for _, length in self.segments))

    @property
    def cusps(self) -> int:
        """Number of changes of driving direction."""
        signs = [math.copysign(1.0, length) for _, length in self.segments]
        return sum(1 for a, b in itertools.pairwise(signs) if a != b)

    def end(self) -> tuple[float, float, float]:
        """End pose (x_m, y_m, yaw_rad) by integrating the segments exactly."""
        return _integrate(self.start, self.radius_m, self.segments)


def _mod_pi(x: float) -> float:
    # to (-π, π], as the formulas expect
    v = math.fmod(x, _TWO_PI)
    if v < -_PI:
        v += _TWO_PI
    elif v > _PI:
        v -= _TWO_PI
    return v


def _mod_2pi(x: float) -> float:
    return x - _TWO_PI * math.floor(x / _TWO_PI)


def _polar(x: float, y: float) -> tuple[float, float]:
    return math.hypot(x, y), math.atan2(y, x)


def _step(pose: tuple[float, float, float], kind: str, v: float) -> tuple[float, float, float]:
    # one segment of normalised length v (radius 1)
    x, y, th = pose
    if kind == "L":
        return x + math.sin(th + v) - math.sin(th), y - math.cos(th + v) + math.cos(th), th + v
    if kind == "R":
        return x - math.sin(th - v) + math.sin(th), y + math.cos(th - v) - math.cos(th), th - v
    return x + v * math.cos(th), y + v * math.sin(th), th


def _integrate(
    start: tuple[float, float, float], radius: float, segments: Sequence[Segment]
) -> tuple[float, float, float]:
    p = (0.0, 0.0, start[2])
    for kind, length in segments:
        p = _step(p, kind, length / radius)
    return start[0] + radius * p[0], start[1] + radius * p[1], p[2]


# --- Reeds–Shepp base words (all in their "L+" form), (x, y, φ) of the goal in the start frame


def _lsl(x: float, y: float, phi: float) -> tuple[float, ...] | None:
    u, t = _polar(x - math.sin(phi), y - 1.0 + math.cos(phi))
    if t >= -_ZERO:
        v = _mod_pi(phi - t)
        if v >= -_ZERO:
            return t, u, v
    return None


def _lsr(x: float, y: float, phi: float) -> tuple[float, ...] | None:
    u1, t1 = _polar(x + math.sin(phi), y - 1.0 - math.cos(phi))
    u1 *= u1
    if u1 < 4.0:
        return None
    u = math.sqrt(u1 - 4.0)
    t = _mod_pi(t1 + math.atan2(2.0, u))
    v = _mod_pi(t - phi)
    return (t, u, v) if t >= -_ZERO and v >= -_ZERO else None


def _lrl(x: float, y: float, phi: float) -> tuple[float, ...] | None:
    u1, theta = _polar(x - math.sin(phi), y - 1.0 + math.cos(phi))
    if u1 > 4.0:
        return None
    u = -2.0 * math.asin(0.25 * u1)
    t = _mod_pi(theta + 0.5 * u + _PI)
    v = _mod_pi(phi - t + u)
    return (t, u, v) if t >= -_ZERO and u <= _ZERO else None


def _tau_omega(u: float, v: float, xi: float, eta: float, phi: float) -> tuple[float, float]:
    delta = _mod_pi(u - v)
    a = math.sin(u) - math.sin(delta)
    b = math.cos(u) - math.cos(delta) - 1.0
    t1 = math.atan2(eta * a - xi * b, xi * a + eta * b)
    t2 = 2.0 * (math.cos(delta) - math.cos(v) - math.cos(u)) + 3.0
    tau = _mod_pi(t1 + _PI) if t2 < 0 else _mod_pi(t1)
    return tau, _mod_pi(tau - u + v - phi)


def _lrlr_a(x: float, y: float, phi: float) -> tuple[float, ...] | None:
    xi, eta = x + math.sin(phi), y - 1.0 - math.cos(phi)
    rho = 0.25 * (2.0 + math.hypot(xi, eta))
    if rho > 1.0:
        return None
    u = math.acos(rho)
    t, v = _tau_omega(u, -u, xi, eta, phi)
    return (t, u, -u, v) if t >= -_ZERO and v <= _ZERO else None


def _lrlr_b(x: float, y: float, phi: float) -> tuple[float, ...] | None:
    xi, eta = x + math.sin(phi), y - 1.0 - math.cos(phi)
    rho = (20.0 - xi * xi - eta * eta) / 16.0
    if not 0.0 <= rho <= 1.0:
        return None
    u = -math.acos(rho)
    if u < -0.5 * _PI:
        return None
    t, v = _tau_omega(u, u, xi, eta, phi)
    return (t, u, u, v) if t >= -_ZERO and v >= -_ZERO else None


def _lrsl(x: float, y: float, phi: float) -> tuple[float, ...] | None:
    rho, theta = _polar(x - math.sin(phi), y - 1.0 + math.cos(phi))
    if rho < 2.0:
        return None
    r = math.sqrt(rho * rho - 4.0)
    u = 2.0 - r
    t = _mod_pi(theta + math.atan2(r, -2.0))
    v = _mod_pi(phi - 0.5 * _PI - t)
    ok = t >= -_ZERO and u <= _ZERO and v <= _ZERO
    return (t, -0.5 * _PI, u, v) if ok else None


def _lrsr(x: float, y: float, phi: float) -> tuple[float, ...] | None:
    xi, eta = x + math.sin(phi), y - 1.0 - math.cos(phi)
    rho, theta = _polar(-eta, xi)
    if rho < 2.0:
        return None
    t, u = theta, 2.0 - rho
    v = _mod_pi(t + 0.5 * _PI - phi)
    ok = t >= -_ZERO and u <= _ZERO and v <= _ZERO
    return (t, -0.5 * _PI, u, v) if ok else None


def _lrslr(x: float, y: float, phi: float) -> tuple[float, ...] | None:
    xi, eta = x + math.sin(phi), y - 1.0 - math.cos(phi)
    rho, _ = _polar(xi, eta)
    if rho < 2.0:
        return None
    u = 4.0 - math.sqrt(rho * rho - 4.0)
    if u > _ZERO:
        return None
    t = _mod_pi(math.atan2((4.0 - u) * xi - 2.0 * eta, -2.0 * xi + (u - 4.0) * eta))
    v = _mod_pi(t - phi)
    return (t, -0.5 * _PI, u, -0.5 * _PI, v) if t >= -_ZERO and v >= -_ZERO else None


_Word = Callable[[float, float, float], tuple[float, ...] | None]
# (base word, its letters, whether the "backwards" variant of the word family exists)
_RS_FAMILIES: tuple[tuple[_Word, str, bool], ...] = (
    (_lsl, "LSL", False),
    (_lsr, "LSR", False),
    (_lrl, "LRL", True),
    (_lrlr_a, "LRLR", False),
    (_lrlr_b, "LRLR", False),
    (_lrsl, "LRSL", True),
    (_lrsr, "LRSR", True),
    (_lrslr, "LRSLR", False),
)
_SWAP = str.maketrans("LR", "RL")


def _candidates_rs(x: float, y: float, phi: float) -> list[list[Segment]]:
    out: list[list[Segment]] = []
    xb = x * math.cos(phi) + y * math.sin(phi)
    yb = x * math.sin(phi) - y * math.cos(phi)
    for word, letters, has_backward in _RS_FAMILIES:
        variants = [(x, y, False)] + ([(xb, yb, True)] if has_backward else [])
        for gx, gy, backward in variants:
            # identity, timeflip, reflect, timeflip + reflect
            for flip, reflect in ((False, False), (True, False), (False, True), (True, True)):
                ax = -gx if flip else gx
                ay = -gy if reflect else gy
                aphi = -phi if flip != reflect else phi
                sol = word(ax, ay, aphi)
                if sol is None:
                    continue
                lengths = [-s if flip else s for s in sol]
                kinds = letters.translate(_SWAP) if reflect else letters
                segs = list(zip(kinds, lengths, strict=True))
                out.append(segs[::-1] if backward else segs)
    return out


def _candidates_dubins(x: float, y: float, phi: float) -> list[list[Segment]]:
    d = math.hypot(x, y)
    th = math.atan2(y, x)
    a = _mod_2pi(-th)
    b = _mod_2pi(phi - th)
    sa, sb, ca, cb = math.sin(a), math.sin(b), math.cos(a), math.cos(b)
    cab = math.cos(a - b)
    out: list[list[Segment]] = []
    p2 = 2.0 + d * d - 2.0 * cab + 2.0 * d * (sa - sb)
    if p2 >= 0:
        tmp = math.atan2(cb - ca, d + sa - sb)
        out.append([("L", _mod_2pi(tmp - a)), ("S", math.sqrt(p2)), ("L", _mod_2pi(b - tmp))])
    p2 = 2.0 + d * d - 2.0 * cab + 2.0 * d * (sb - sa)
    if p2 >= 0:
        tmp = math.atan2(ca - cb, d - sa + sb)
        out.append([("R", _mod_2pi(a - tmp)), ("S", math.sqrt(p2)), ("R", _mod_2pi(tmp - b))])
    p2 = -2.0 + d * d + 2.0 * cab + 2.0 * d * (sa + sb)
    if p2 >= 0:
        p = math.sqrt(p2)
        tmp = math.atan2(-ca - cb, d + sa + sb) - math.atan2(-2.0, p)
        out.append([("L", _mod_2pi(tmp - a)), ("S", p), ("R", _mod_2pi(tmp - b))])
    p2 = d * d - 2.0 + 2.0 * cab - 2.0 * d * (sa + sb)
    if p2 >= 0:
        p = math.sqrt(p2)
        tmp = math.atan2(ca + cb, d - sa - sb) - math.atan2(2.0, p)
        out.append([("R", _mod_2pi(a - tmp)), ("S", p), ("L", _mod_2pi(b - tmp))])
    c = (6.0 - d * d + 2.0 * cab + 2.0 * d * (sa - sb)) / 8.0
    if abs(c) <= 1.0:
        p = _mod_2pi(_TWO_PI - math.acos(c))
        t = _mod_2pi(a - math.atan2(ca - cb, d - sa + sb) + 0.5 * p)
        out.append([("R", t), ("L", p), ("R", _mod_2pi(a - b - t + p))])
    c = (6.0 - d * d + 2.0 * cab + 2.0 * d * (sb - sa)) / 8.0
    if abs(c) <= 1.0:
        p = _mod_2pi(_TWO_PI - math.acos(c))
        t = _mod_2pi(-a - math.atan2(ca - cb, d + sa - sb) + 0.5 * p)
        out.append([("L", t), ("R", p), ("L", _mod_2pi(b - a - t + p))])
    return out


def _shortest(
    start: tuple[float, float, float],
    goal: tuple[float, float, float],
    radius_m: float,
    solver: Callable[[float, float, float], list[list[Segment]]],
) -> CurvePath:
    dx, dy = goal[0] - start[0], goal[1] - start[1]
    c, s = math.cos(start[2]), math.sin(start[2])
    x, y = (c * dx + s * dy) / radius_m, (-s * dx + c * dy) / radius_m
    phi = goal[2] - start[2]
    best: list[Segment] | None = None
    best_len = math.inf
    for segs in solver(x, y, phi):
        length = sum(abs(v) for _, v in segs)
        if length >= best_len:
            continue
        ex, ey, eth = _integrate((0.0, 0.0, 0.0), 1.0, segs)
        if abs(ex - x) + abs(ey - y) + abs(_mod_pi(eth - phi)) > _END_TOL * (1.0 + length):
            continue  # a word whose formula does not hold here (degenerate branch)
        best, best_len = segs, length
    if best is None:  # cannot happen for RS/Dubins; keeps the type honest
        raise ValueError(f"no path found from {start} to {goal}")
    kept = tuple((k, v * radius_m) for k, v in best if abs(v) * radius_m > 1e-12)
    return CurvePath(start=start, radius_m=radius_m, segments=kept)


def reeds_shepp(
    start: tuple[float, float, float], goal: tuple[float, float, float], radius_m: float
) -> CurvePath:
    """Shortest Reeds–Shepp path (forward and reverse) from ``start`` to ``goal`` (x, y, yaw)."""
    return _shortest(start, goal, radius_m, _candidates_rs)


def dubins(
    start: tuple[float, float, float], goal: tuple[float, float, float], radius_m: float
) -> CurvePath:
    """Shortest forward-only Dubins path from ``start`` to ``goal`` (x, y, yaw)."""
    return _shortest(start, goal, radius_m, _candidates_dubins)


def sample_segments(
    start: tuple[float, float, float],
    radius_m: float,
    segments: Sequence[Segment],
    step_m: float,
) -> dict[str, NDArray[np.float64]]:
    """Sample a segment chain at most ``step_m`` apart, both ends included.

    Returns:
        arrays of shape (N,): ``s`` cumulative driven length (m, ≥ 0), ``x``, ``y`` (m, local
        frame), ``yaw`` (rad, unwrapped), ``kappa`` (steering curvature, 1/m, left > 0; at a
        segment joint the value of the segment that ends there), ``direction`` (+1 forward,
        −1 reverse, of the motion arriving at the sample; the first sample takes the first
        segment's).
    """
    xs, ys, ths, ss, ks, ds_ = [start[0]], [start[1]], [start[2]], [0.0], [0.0], [1.0]
    x0, y0, th0, s0 = start[0], start[1], start[2], 0.0
    first = True
    for kind, length in segments:
        n = max(1, math.ceil(abs(length) / step_m - 1e-9))
        u = np.linspace(0.0, length, n + 1)[1:]
        kappa = 1.0 / radius_m if kind == "L" else (-1.0 / radius_m if kind == "R" else 0.0)
        if kind == "S":
            x = x0 + u * math.cos(th0)
            y = y0 + u * math.sin(th0)
            th = np.full_like(u, th0)
        else:
            dth = u * kappa
            th = th0 + dth
            x = x0 + (np.sin(th) - math.sin(th0)) / kappa
            y = y0 - (np.cos(th) - math.cos(th0)) / kappa
        direction = 1.0 if length >= 0 else -1.0
        if first:
            ks[0], ds_[0] = kappa, direction
            first = False
        xs.extend(x.tolist())
        ys.extend(y.tolist())
        ths.extend(th.tolist())
        ss.extend((s0 + np.abs(u)).tolist())
        ks.extend([kappa] * n)
        ds_.extend([direction] * n)
        x0, y0, th0, s0 = float(x[-1]), float(y[-1]), float(th[-1]), s0 + abs(length)
    return {
        "s": np.asarray(ss),
        "x": np.asarray(xs),
        "y": np.asarray(ys),
        "yaw": np.asarray(ths),
        "kappa": np.asarray(ks),
        "direction": np.asarray(ds_),
    }
