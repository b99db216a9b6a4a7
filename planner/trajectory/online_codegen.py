"""Straight-line Python generated for :class:`planner.trajectory.online.OnlineMotion`.

Two kinds, both compiled once per motion and called in its 1 kHz step:

- :func:`sx_to_python`: a casadi SX Function (the motor-derived limits) as Python on floats,
  the same operations in the same order, without casadi's call overhead (≈ 10 µs);
  :func:`_casadi_call` is the fallback with the same interface;
- :func:`_follow_test` and :func:`_region_test`: the step's tracking-tolerance and
  limits'-region decisions for an n-joint arm, unrolled (the indexed loops cost ≈ 0.4 µs more,
  measured).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import cast

import casadi as ca
import numpy as np

__all__ = ["sx_to_python"]

_SX_BINARY = {
    ca.OP_ADD: "{0} + {1}",
    ca.OP_SUB: "{0} - {1}",
    ca.OP_MUL: "{0} * {1}",
    ca.OP_DIV: "{0} / {1}",
    ca.OP_POW: "{0} ** {1}",
    ca.OP_CONSTPOW: "{0} ** {1}",
    ca.OP_FMIN: "min({0}, {1})",
    ca.OP_FMAX: "max({0}, {1})",
    ca.OP_ATAN2: "_m.atan2({0}, {1})",
    ca.OP_HYPOT: "_m.hypot({0}, {1})",
    ca.OP_COPYSIGN: "_m.copysign({0}, {1})",
    ca.OP_LT: "float({0} < {1})",
    ca.OP_LE: "float({0} <= {1})",
    ca.OP_EQ: "float({0} == {1})",
    ca.OP_NE: "float({0} != {1})",
    ca.OP_IF_ELSE_ZERO: "({1} if {0} else 0.0)",
}
_SX_UNARY = {
    ca.OP_ASSIGN: "{0}",
    ca.OP_NEG: "-{0}",
    ca.OP_SQ: "{0} * {0}",
    ca.OP_TWICE: "2.0 * {0}",
    ca.OP_INV: "1.0 / {0}",
    ca.OP_SQRT: "_m.sqrt({0})",
    ca.OP_SIN: "_m.sin({0})",
    ca.OP_COS: "_m.cos({0})",
    ca.OP_TAN: "_m.tan({0})",
    ca.OP_EXP: "_m.exp({0})",
    ca.OP_LOG: "_m.log({0})",
    ca.OP_TANH: "_m.tanh({0})",
    ca.OP_FABS: "abs({0})",
    ca.OP_SIGN: "(0.0 if {0} == 0.0 else _m.copysign(1.0, {0}))",
}


def _casadi_call(f: ca.Function) -> Callable[..., tuple[list[float], ...]]:
    """``f`` called through casadi, with :func:`sx_to_python`'s interface (≈ 10 µs slower)."""

    def call(*args: Sequence[float]) -> tuple[list[float], ...]:
        out = f(*[list(a) for a in args])
        outs = out if isinstance(out, tuple | list) else (out,)
        return tuple(np.asarray(o, dtype=float).ravel(order="F").tolist() for o in outs)

    return call


def sx_to_python(f: ca.Function) -> Callable[..., tuple[list[float], ...]]:
    """Straight-line Python (floats, ``math``) for a casadi SX Function of vector inputs.

    The returned function takes one sequence of floats per input and returns one list per output
    (its nonzeros, column-major). It computes what ``f`` computes, in the same order of
    operations, without casadi's call overhead (≈ 10 µs): for the few hundred operations of a
    3-joint arm's limits it runs in a few µs. Division by zero raises ``ZeroDivisionError``
    where casadi would give ±inf.

    Raises:
        NotImplementedError: an operation outside the arithmetic set translated here.
    """
    n_in = [f.nnz_in(i) for i in range(f.n_in())]
    outs = [["0.0"] * f.nnz_out(i) for i in range(f.n_out())]
    lines = [f"def _fn({', '.join(f'x{i}' for i in range(len(n_in)))}):"]
    for i, nn in enumerate(n_in):
        if nn:
            names = ", ".join(f"i{i}_{k}" for k in range(nn))
            lines.append(f"    ({names},) = x{i}")
    for k in range(f.n_instructions()):
        op = f.instruction_id(k)
        ins = f.instruction_input(k)
        o = f.instruction_output(k)
        if op == ca.OP_INPUT:
            lines.append(f"    w{o[0]} = i{ins[0]}_{ins[1]}")
        elif op == ca.OP_OUTPUT:
            name = f"o{o[0]}_{o[1]}"
            lines.append(f"    {name} = w{ins[0]}")
            outs[o[0]][o[1]] = name
        elif op == ca.OP_CONST:
            c = float(f.instruction_constant(k))
            lines.append(
                f"    w{o[0]} = {c!r}" if math.isfinite(c) else f"    w{o[0]} = float('{c}')"
            )
        elif op in _SX_BINARY:
            lines.append(f"    w{o[0]} = " + _SX_BINARY[op].format(f"w{ins[0]}", f"w{ins[1]}"))
        elif op in _SX_UNARY:
            lines.append(f"    w{o[0]} = " + _SX_UNARY[op].format(f"w{ins[0]}"))
        else:
            raise NotImplementedError(f"casadi operation {op} in {f.name()}")
    lines.append("    return (" + "".join("[" + ", ".join(o) + "], " for o in outs) + ")")
    namespace: dict[str, object] = {"_m": math}
    exec(compile("\n".join(lines), f"<{f.name()}>", "exec"), namespace)
    fn = namespace["_fn"]
    assert callable(fn)  # our own generated code, not user input
    return fn


def _follow_test(n: int, joints: Sequence[tuple[int, float]], dt_s: float) -> Callable[..., int]:
    """``track(ql, vl, al, sp, tol, ref)``, straight-line Python for an n-joint arm: what a
    step does with the measured state lists (n,) given the last set point ``sp = (q, q̇, q̈)``
    (lists (n,)), the tolerances ``tol`` (3n,: position, velocity, acceleration) and the
    configuration ``ref`` (n,) the limits in use were derived at.

    0: the state is not within ``|x − s| ≤ t`` of the set point on every value (a NaN fails),
    re-plan from it; otherwise the plan is followed and 1: the set point is in the limits'
    region, 2: it is not (some joint of ``joints`` (index, refresh distance) has ``|q − ref| >
    distance``), 3: the next set point ``q + q̇·dt_s`` will not be. State lists of another
    length raise ``ValueError`` (the unpacking). Why generated: the indexed loops cost
    ≈ 0.4 µs more (measured), an eighth of the 1 kHz step's budget."""
    names = [[f"{p}{i}" for i in range(n)] for p in ("q", "v", "a")]
    tols = [f"t{k}" for k in range(3 * n)]
    near = [
        f"abs({names[r][i]} - {s}[{i}]) <= {tols[r * n + i]}"
        for r, s in enumerate(("sq", "sv", "sa"))
        for i in range(n)
    ]
    lines = [
        "def _track(ql, vl, al, sp, tol, ref):",
        "    sq, sv, sa = sp",
        "    if not (ql == sq and vl == sv and al == sa):",
        *(f"        {', '.join(names[r])}, = {x}" for r, x in enumerate(("ql", "vl", "al"))),
        f"        {', '.join(tols)}, = tol",
        f"        if not ({' and '.join(near)}):",
        "            return 0",
    ]
    if joints:
        now = [f"abs(sq[{i}] - ref[{i}]) > {d!r}" for i, d in joints]
        nxt = [f"abs(sq[{i}] + sv[{i}] * {dt_s!r} - ref[{i}]) > {d!r}" for i, d in joints]
        lines += [
            f"    if {' or '.join(now)}:",
            "        return 2",
            f"    if {' or '.join(nxt)}:",
            "        return 3",
        ]
    lines.append("    return 1")
    return cast(Callable[..., int], _compiled("_track", lines))


def _region_test(joints: Sequence[tuple[int, float]]) -> Callable[..., bool]:
    """``leaves(q, ref)`` for lists (n,): some joint of ``joints`` (index, refresh distance)
    has ``|q − ref| > distance`` (straight-line, the distances as literals)."""
    now = [f"abs(q[{i}] - ref[{i}]) > {d!r}" for i, d in joints] or ["False"]
    return cast(
        Callable[..., bool],
        _compiled("_leaves", ["def _leaves(q, ref):", f"    return {' or '.join(now)}"]),
    )


def _compiled(name: str, lines: list[str]) -> Callable[..., object]:
    namespace: dict[str, object] = {}
    exec(compile("\n".join(lines), f"<online {name}>", "exec"), namespace)
    fn = namespace[name]
    assert callable(fn)  # our own generated code, not user input
    return fn
