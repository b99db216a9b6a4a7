"""``report.html``: one self-contained page (figures inlined as base64 PNG, no external assets).

It shows the verdict and the figures of the plan, a map of the routes, a Gantt chart of the
timeline, and the simulated (verification) joint voltages and currents of one full arm cycle
against the motor limits (downsampled to 20 ms blocks that keep each block's extreme),
followed by tables of the trips, the samples, the violations and every distinct arm move.
"""

from __future__ import annotations

import base64
import contextlib
import html
import io
import os
import pickle
from pathlib import Path
from typing import TYPE_CHECKING

import matplotlib

matplotlib.use("Agg")
import matplotlib.image as mpl_image
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from shapely.geometry.base import BaseGeometry

from planner.mission.cycle import TRACE_BLOCK_S, PlannedMove
from planner.mission.results import StopRecord
from planner.mission.timeline import KINDS
from planner.procs import set_parent_death_signal

if TYPE_CHECKING:
    from planner.mission.plan import MissionPlan

__all__ = ["render_report", "write_report"]

_COLORS = {
    "drive": "#4c72b0",
    "arm_move": "#55a868",
    "thread_tool": "#8172b2",
    "auger": "#c44e52",
    "retract": "#dd8452",
    "deposit": "#937860",
    "unload": "#8c8c8c",
    "ablation": "#da8bc3",
    "wait": "#ccb974",
}


_DPI = 90
_PAD_IN = 0.1
"""Resolution of the figures, dots per inch, and the margin kept around what they show, in."""


def _png(fig: Figure) -> str:
    """``fig`` as base64 PNG, drawn once and cut to what it shows (as savefig's
    ``bbox_inches="tight"``, which lays the figure out twice: 40 % of the report's time)."""
    fig.set_dpi(_DPI)
    canvas = FigureCanvasAgg(fig)
    canvas.draw()
    rgba = np.asarray(canvas.buffer_rgba())
    h, w = rgba.shape[:2]
    bb = fig.get_tightbbox(canvas.get_renderer()).padded(_PAD_IN)
    x0, x1 = max(0, int(bb.x0 * _DPI)), min(w, int(np.ceil(bb.x1 * _DPI)))
    y0, y1 = max(0, int(h - bb.y1 * _DPI)), min(h, int(np.ceil(h - bb.y0 * _DPI)))
    rgba = rgba[y0:y1, x0:x1]
    buf = io.BytesIO()
    # matplotlib's own writer (PIL), which also names matplotlib in the file as savefig does
    # (planner.mission.figures reads that)
    mpl_image.imsave(buf, np.ascontiguousarray(rgba), format="png")
    plt.close(fig)
    return base64.b64encode(buf.getvalue()).decode("ascii")


def _poly(ax: Axes, geom: BaseGeometry, color: str, alpha: float) -> None:
    polys = list(geom.geoms) if hasattr(geom, "geoms") else [geom]
    for p in polys:
        if p.is_empty:
            continue
        x, y = p.exterior.xy
        ax.fill(x, y, color=color, alpha=alpha)


def _map_figure(plan: MissionPlan) -> str:
    prep = plan.prepared
    fig, ax = plt.subplots(figsize=(9, 6.5))
    if prep is not None:
        site = prep.site
        x, y = site.boundary.exterior.xy
        ax.plot(x, y, color="k", lw=1.2, label="boundary")
        for z in site.obstacles:
            _poly(ax, z.polygon, color="#555555", alpha=0.8)
        for z in site.hazards:
            _poly(ax, z.polygon, color="#f0a030", alpha=0.35)
        if site.base is not None:
            _poly(ax, site.base.polygon, color="#60b060", alpha=0.4)
        cmap = plt.get_cmap("tab10")
        for leg in plan.legs:
            xy = leg.path_xy_m
            style = "-" if leg.feasible else ":"
            ax.plot(xy[:, 0], xy[:, 1], style, color=cmap(leg.trip % 10), lw=1.4)
        pts = prep.points_xy_m
        ax.scatter(pts[:, 0], pts[:, 1], marker="x", color="crimson", zorder=5, label="points")
        for p, (px, py) in zip(prep.mission.points, pts, strict=True):
            ax.annotate(p.id, (px, py), textcoords="offset points", xytext=(4, 4), fontsize=8)
        bx, by, _ = prep.base_pose
        ax.scatter([bx], [by], marker="s", color="green", zorder=5, label="base")
        from planner.mission.poses import footprint

        towing = prep.mission.mode == "trailer_ablation"
        for stop in plan.stops.values():
            fp = footprint(prep.vehicle, (stop.x_m, stop.y_m, _yaw(plan, stop)), towing)
            fx, fy = fp.exterior.xy
            ax.plot(fx, fy, color="navy", lw=0.8)
    ax.set_aspect("equal")
    ax.set_xlabel("east, m (local frame)")
    ax.set_ylabel("north, m")
    ax.set_title("Routes by trip (dotted: no route found), stops and points")
    ax.legend(loc="best", fontsize=8)
    return _png(fig)


def _yaw(plan: MissionPlan, stop: StopRecord) -> float:
    prep = plan.prepared
    assert prep is not None  # only called with a prepared plan
    return prep.site.frame.yaw_from_heading(stop.lon_deg, stop.lat_deg, stop.heading_deg)


def _gantt_figure(plan: MissionPlan) -> str:
    fig, ax = plt.subplots(figsize=(11, 3.8))
    rows = {k: i for i, k in enumerate(KINDS)}
    # one collection of bars per kind (a bar artist per activity took ~5 ms each: seconds
    # for a mission of hundreds of samples)
    by_kind: dict[str, list[tuple[float, float, bool]]] = {}
    for a in plan.timeline.activities:
        by_kind.setdefault(a.kind, []).append(
            (a.start_s / 60.0, max(a.duration_s, 1e-3) / 60.0, a.verified)
        )
    for kind, bars in by_kind.items():
        ax.broken_barh(
            [(x, w) for x, w, _ in bars],
            (rows[kind] - 0.35, 0.7),
            facecolors=_COLORS[kind],
            edgecolors=["none" if ok else "red" for _, _, ok in bars],
            linewidths=[0.0 if ok else 1.0 for _, _, ok in bars],
        )
    ax.set_xlim(left=0.0)
    ax.set_ylim(len(KINDS) - 0.5, -0.5)  # first kind on top (as barh's inverted axis had it)
    for t in plan.trips:
        ax.axvline(t.end_s / 60.0, color="k", lw=0.5, ls="--")
    ax.set_yticks(range(len(KINDS)), KINDS)
    ax.set_xlabel("mission time, min")
    ax.set_title("Timeline of the vehicle (dashed: end of a trip; red edge: not verified)")
    return _png(fig)


def _cycle_moves(plan: MissionPlan, sample_id: str) -> list[tuple[float, PlannedMove]]:
    """(start time, move) of the arm moves of one sample's cycle, in order."""
    out = []
    for a in plan.timeline.activities:
        if a.sample_id != sample_id or not a.ref.startswith("trajectories/move_"):
            continue
        key = a.ref.removeprefix("trajectories/move_").removesuffix(".csv")
        mv = plan.moves.get(key)
        if mv is not None:
            out.append((a.start_s, mv))
    return out


def _featured_sample(plan: MissionPlan) -> str | None:
    """The sample whose cycle the figure shows: the hardest drilling (largest soil torque,
    then the deepest); without drilling, the cycle whose simulated currents come closest to
    the motors' peak (ties: the first)."""
    drills = [(s, s.drill) for s in plan.samples if s.drill is not None]
    if drills:
        best = max(drills, key=lambda sd: (sd[1].torque_Nm, sd[0].depth_m))
        return best[0].id
    best_ratio, best_id = -1.0, None
    for smp in plan.samples:
        ratio = 0.0
        for _, mv in _cycle_moves(plan, smp.id):
            tr = mv.simulation
            if tr is not None and tr.time_s.size:
                ratio = max(ratio, float(np.max(tr.current_abs_A / tr.current_max_A)))
        if ratio > best_ratio:
            best_ratio, best_id = ratio, smp.id
    return best_id


def _electrical_figure(plan: MissionPlan) -> tuple[str, str] | None:
    """Voltages and currents over one full cycle against the limits: the simulated
    (verification) traces where the moves were simulated, else the planned ones."""
    if not plan.samples or not plan.moves:
        return None
    sid = _featured_sample(plan)
    acts = _cycle_moves(plan, sid) if sid is not None else []
    if not acts:
        return None
    # the ablation dwell is a hold whose contact force is simulated on its own: not plotted
    acts = [(t0, mv) for t0, mv in acts if mv.kind != "ablation"]
    if not acts:
        return None
    simulated = all(mv.simulation is not None or mv.duration_s == 0.0 for _, mv in acts)
    ts, Vs, Is = [], [], []
    for start, mv in acts:
        tr = mv.simulation
        if simulated and tr is not None:
            ts.append(start + tr.time_s)
            Vs.append(tr.voltage_V)
            Is.append(tr.current_abs_A)
        elif not simulated:
            pt = mv.result.trajectory
            dt = float(pt.time_s[1] - pt.time_s[0]) if pt.time_s.size > 1 else TRACE_BLOCK_S
            step = max(1, round(TRACE_BLOCK_S / dt))
            ts.append(start + pt.time_s[::step])
            Vs.append(pt.voltage_V[::step])
            Is.append(np.abs(pt.current_A[::step]))
    if not ts:
        return None
    t = np.concatenate(ts)
    V = np.vstack(Vs)
    current = np.vstack(Is)
    t = t - acts[0][0]
    res0 = acts[0][1].result
    names = list(res0.joint_names)
    vplan = np.asarray(res0.voltage_limit_V, float)
    iplan = np.asarray(res0.current_limit_A, float)
    tr0 = next((mv.simulation for _, mv in acts if mv.simulation is not None), None)
    vmax = tr0.voltage_max_V if tr0 is not None else vplan
    imax = tr0.current_max_A if tr0 is not None else iplan
    n = V.shape[1]
    fig, axes = plt.subplots(2, n, figsize=(12, 5), sharex=True, squeeze=False)
    what = "simulated" if simulated else "planned"
    for j in range(n):
        ax = axes[0, j]
        ax.plot(t, V[:, j], lw=0.7)
        for sign in (1.0, -1.0):
            ax.axhline(sign * vmax[j], color="r", lw=0.8)
            ax.axhline(sign * vplan[j], color="r", ls="--", lw=0.6)
        ax.set_title(f"{names[j]}: voltage, V")
        ax = axes[1, j]
        ax.plot(t, current[:, j], lw=0.7, color="tab:orange")
        ax.axhline(imax[j], color="r", lw=0.8)
        ax.axhline(iplan[j], color="r", ls="--", lw=0.6)
        ax.set_ylim(bottom=0.0)
        ax.set_title(f"{names[j]}: |current|, A")
        ax.set_xlabel("time in the cycle, s")
    fig.suptitle(
        f"{what.capitalize()} motor voltage and |current| over the cycle of {sid} "
        f"(red: V_max / I_peak; dashed: the planning limits)"
    )
    note = (
        f"Sample {sid} (the hardest drilling, or the cycle closest to the current peak). "
        f"Traces of the verification's forward simulation (1 kHz controller with the soil "
        f"loads), each point the extreme of a {1000 * TRACE_BLOCK_S:.0f} ms block."
        if simulated
        else f"Sample {sid}: planned (inverse-model) voltages and currents; the moves were not "
        "simulated (planning.verify is off)."
    )
    return _png(fig), note


def _table(rows: list[list[object]], head: list[str]) -> str:
    h = "".join(f"<th>{html.escape(str(x))}</th>" for x in head)
    body = "".join(
        "<tr>" + "".join(f"<td>{html.escape(_fmt(x))}</td>" for x in r) + "</tr>" for r in rows
    )
    return f"<table><thead><tr>{h}</tr></thead><tbody>{body}</tbody></table>"


def _fmt(x: object) -> str:
    if isinstance(x, float):
        if abs(x) < 1e-9:  # numerical dust of a joint that does not move
            return "0"
        return f"{x:.3g}" if abs(x) < 1000 else f"{x:.0f}"
    if isinstance(x, list):
        return ", ".join(_fmt(v) for v in x)
    return str(x)


def render_report(plan: MissionPlan) -> str:
    """The report as one HTML string (images inlined)."""
    return _html(plan, _map_figure(plan), _gantt_figure(plan), _electrical_figure(plan))


def _render_forked(plan: MissionPlan) -> str:
    """:func:`render_report`, with the map and the Gantt chart drawn in a forked process while
    this one draws the electrical figure (each about half of the drawing); what the forked
    process fails to draw, this one draws. Only in a process whose other threads hold no lock
    the drawing needs (the report's writer, :mod:`~planner.mission.report_writer`)."""
    r, w = os.pipe()
    pid = os.fork()
    if pid == 0:  # the child: draw, send, end (never returns into the caller's code)
        code = 1
        try:
            os.close(r)
            set_parent_death_signal()
            data = pickle.dumps((_map_figure(plan), _gantt_figure(plan)))
            with os.fdopen(w, "wb") as fh:
                fh.write(data)
            code = 0
        finally:
            os._exit(code)
    os.close(w)
    try:
        elec = _electrical_figure(plan)
    finally:
        with os.fdopen(r, "rb") as fh:
            data = fh.read()
        _, status = os.waitpid(pid, 0)
    drawn = None
    if status == 0 and data:
        with contextlib.suppress(Exception):  # a broken message: drawn here instead
            drawn = pickle.loads(data)
    if not (
        isinstance(drawn, tuple) and len(drawn) == 2 and all(isinstance(x, str) for x in drawn)
    ):
        drawn = (_map_figure(plan), _gantt_figure(plan))
    return _html(plan, drawn[0], drawn[1], elec)


def _html(plan: MissionPlan, map_png: str, gantt_png: str, elec: tuple[str, str] | None) -> str:
    """The report's page from its figures (base64 PNG; ``elec``: the electrical figure and
    its note, or None)."""
    m = plan.mission
    verdict = (
        "feasible and verified"
        if plan.verified
        else ("feasible, not fully verified" if plan.feasible else "NOT feasible")
    )
    imgs = [("Map", map_png), ("Timeline", gantt_png)]
    notes = {"Map": "", "Timeline": ""}
    if elec is not None:
        imgs.append(("Joint voltages and currents", elec[0]))
        notes["Joint voltages and currents"] = elec[1]
    fig_html = "".join(
        f"<h2>{html.escape(title)}</h2><img alt='{html.escape(title)}' "
        f"src='data:image/png;base64,{data}'/>"
        + (f"<p>{html.escape(notes[title])}</p>" if notes.get(title) else "")
        for title, data in imgs
    )
    fom = plan.figures_of_merit()
    summary = _table(
        [
            ["mission", m.name],
            ["mode", m.mode],
            ["verdict", verdict],
            [
                "total duration",
                f"{plan.total_duration_s:.0f} s ({plan.total_duration_s / 60:.1f} min)",
            ],
            ["samples per hour", f"{fom.samples_per_hour:.1f} ({fom.samples} samples)"],
            [
                "time by activity",
                ", ".join(
                    f"{k} {t:.0f} s ({100 * fom.share_by_kind[k]:.0f} %)"
                    for k, t in sorted(fom.time_by_kind_s.items(), key=lambda kv: -kv[1])
                    if t > 0
                ),
            ],
            ["trips", len(plan.trips)],
            ["points", len(m.points)],
            ["binding constraint", f"{plan.binding_constraint} — {plan.binding_where}"],
            ["schedule", "" if plan.schedule is None else plan.schedule.method],
            [
                "arm-move cache",
                f"{plan.cache.get('hits', 0)} hits, {plan.cache.get('misses', 0)} planned",
            ],
        ],
        ["", ""],
    )
    trips = _table(
        [[t.index, t.start_s, t.end_s, ", ".join(t.sample_ids)] for t in plan.trips],
        ["trip", "start, s", "end, s", "samples"],
    )
    viol = (
        _table(
            [[v.constraint, v.where, v.message] for v in plan.violations],
            ["constraint", "where", "message"],
        )
        if plan.violations
        else "<p>none</p>"
    )
    moves = _table(
        [
            [
                key,
                mv.kind,
                mv.label,
                mv.duration_s,
                [float(v) for v in mv.result.max_voltage_V],
                [float(v) for v in mv.result.max_current_A],
                ""
                if mv.result.binding is None
                else f"{mv.result.binding.constraint} ({mv.result.binding.joint})",
                mv.verified,
            ]
            for key, mv in plan.moves.items()
        ],
        [
            "move",
            "kind",
            "what",
            "duration, s",
            "max |V|, V",
            "max |I|, A",
            "binding",
            "verified",
        ],
    )
    lim = next((mv.simulation for mv in plan.moves.values() if mv.simulation is not None), None)
    moves_note = (
        "max |V| and |I| are the simulated (verification) extremes"
        + (
            f"; V_max {_fmt([float(v) for v in lim.voltage_max_V])} V, I_peak "
            f"{_fmt([float(v) for v in lim.current_max_A])} A"
            if lim is not None
            else ""
        )
        if lim is not None
        else "max |V| and |I| are the planned (inverse-model) extremes: not simulated"
    )
    drills = [(s, s.drill) for s in plan.samples if s.drill is not None]
    drill_html = (
        _table(
            [
                [
                    s.id,
                    s.depth_m,
                    d.torque_Nm,
                    d.thrust_N,
                    d.spindle_speed_rad_per_s,
                    f"{d.binding} ({d.binding_joint})",
                    d.duration_s,
                    d.max_torque_Nm,
                ]
                for s, d in drills
            ],
            [
                "sample",
                "depth, m",
                "soil torque, N·m",
                "thrust, N",
                "spindle in soil, rad/s",
                "drilling limited by",
                "drill move, s",
                "max soil torque, N·m",
            ],
        )
        if drills
        else ""
    )
    style = (
        "body{font-family:sans-serif;max-width:1200px;margin:1em auto;color:#222}"
        "table{border-collapse:collapse;margin:.5em 0}td,th{border:1px solid #ccc;padding:2px 6px;"
        "font-size:13px;text-align:left}img{max-width:100%}"
    )
    return (
        "<!DOCTYPE html><html><head><meta charset='utf-8'>"
        f"<title>{html.escape(m.name)}: mission plan</title><style>{style}</style></head><body>"
        f"<h1>{html.escape(m.name)}</h1><p>{html.escape(m.description)}</p>{summary}"
        f"{fig_html}<h2>Trips</h2>{trips}<h2>Violations</h2>{viol}"
        + (f"<h2>Drilling</h2>{drill_html}" if drill_html else "")
        + f"<h2>Arm moves (each planned once)</h2><p>{html.escape(moves_note)}</p>{moves}"
        "</body></html>\n"
    )


def write_report(plan: MissionPlan, path: Path, forked: bool = False) -> Path:
    """Write :func:`render_report` to ``path``; ``forked``: half the figures drawn in a forked
    process (the same page; only from a single-threaded process, where ``fork`` exists)."""
    text = _render_forked(plan) if forked and hasattr(os, "fork") else render_report(plan)
    path.write_text(text, encoding="utf-8")
    return path
