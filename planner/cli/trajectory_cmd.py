"""``planner trajectory``: a time-optimal arm move under the motor limits, verified by simulation.

Exit codes: 0 planned and verified; 1 infeasible or not verified (the reason is in the JSON);
2 bad input.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import numpy as np
import typer

from planner.cli.common import EXIT_INFEASIBLE, JsonOption, cli_errors, emit_json, say
from planner.errors import InputError
from planner.trajectory.api import METHODS, resolve_arm
from planner.trajectory.request import answer_move
from planner.trajectory.result import MoveResult

__all__ = ["parse_joints", "register", "write_plot"]


def parse_joints(text: str, option: str, n: int) -> list[float]:
    """``"q1,q2,q3"`` → floats (SI: m and rad).

    Raises:
        InputError: not n comma-separated numbers.
    """
    return _parse_numbers(text, option, n, "joint values in m and rad", "the arm has")


def parse_point(text: str, option: str) -> list[float]:
    """``"x,y,z"`` → a tool-tip position in the arm's base frame, m.

    Raises:
        InputError: not 3 comma-separated numbers.
    """
    return _parse_numbers(text, option, 3, "tool-tip coordinates x,y,z in m", "a point has")


def _parse_numbers(text: str, option: str, n: int, what: str, has: str) -> list[float]:
    parts = [p.strip() for p in text.split(",") if p.strip()]
    try:
        values = [float(p) for p in parts]
    except ValueError:
        raise InputError(
            f"{option} {text!r} is not a list of numbers",
            f"give {n} comma-separated {what}, e.g. 0.1,0.2,0.3",
        ) from None
    if len(values) != n:
        noun = "joints" if "joint" in what else "coordinates"
        raise InputError(
            f"{option} {text!r} has {len(values)} values, {has} {n} {noun}",
            f"give {n} comma-separated {what}",
        )
    return values


def write_plot(result: MoveResult, path: Path) -> None:
    """Each joint's planned voltage and current against its limits (PNG, matplotlib Agg)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    tr = result.trajectory
    n = tr.dof
    fig, axes = plt.subplots(2, n, figsize=(4.2 * n, 6.0), sharex=True, squeeze=False)
    for j in range(n):
        name = result.joint_names[j]
        for row, (series, limit, label, unit) in enumerate(
            (
                (tr.voltage_V[:, j], result.voltage_limit_V[j], "voltage", "V"),
                (tr.current_A[:, j], result.current_limit_A[j], "current", "A"),
            )
        ):
            ax = axes[row][j]
            ax.plot(tr.time_s, series, lw=1.2, label=f"planned {label}")
            ax.axhline(limit, color="r", ls="--", lw=1.0, label="limit")
            ax.axhline(-limit, color="r", ls="--", lw=1.0)
            ax.set_ylabel(f"{label} ({unit})")
            ax.set_title(f"{name}: {label}")
            ax.grid(True, alpha=0.3)
            if row == 1:
                ax.set_xlabel("time (s)")
            if j == 0:
                ax.legend(loc="best", fontsize=8)
    fig.suptitle(
        f"{result.method}: {result.duration_s:.3f} s, verified={result.verified}", fontsize=11
    )
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def register(app: typer.Typer) -> None:
    """Add the ``trajectory`` command to the CLI."""

    @app.command("trajectory")
    @cli_errors
    def trajectory(
        robot: Annotated[str, typer.Option("--robot", help="bundled arm name or model file")],
        q_from: Annotated[str, typer.Option("--from", help="start joints q1,q2,q3 (m, rad)")],
        json_out: JsonOption = None,
        q_to: Annotated[
            str | None, typer.Option("--to", help="goal joints q1,q2,q3 (m, rad)")
        ] = None,
        tool_to: Annotated[
            str | None,
            typer.Option(
                "--to-tool", help="goal as a tool-tip position x,y,z (m, base frame), by IK"
            ),
        ] = None,
        csv_out: Annotated[
            Path | None, typer.Option("--csv", help="trajectory CSV at 1 kHz")
        ] = None,
        ros_out: Annotated[
            Path | None,
            typer.Option(
                "--ros",
                help="ROS 2 JointTrajectory (joint_names, points with positions, velocities, "
                "accelerations, effort, time_from_start) as .yaml or .json",
            ),
        ] = None,
        ros_bag: Annotated[
            Path | None,
            typer.Option(
                "--ros-bag",
                help="rosbag2 folder (MCAP): the JointTrajectory and a JointState per sample",
            ),
        ] = None,
        via: Annotated[
            list[str] | None,
            typer.Option("--via", help="joint via point q1,q2,q3 (repeat for more)"),
        ] = None,
        via_tool: Annotated[
            list[str] | None,
            typer.Option(
                "--via-tool", help="tool-tip via point x,y,z (m, base frame; repeat), by IK"
            ),
        ] = None,
        method: Annotated[
            str, typer.Option("--method", help="toppra | ocp | ruckig | compare")
        ] = "toppra",
        payload_kg: Annotated[
            float | None, typer.Option("--payload-kg", help="payload at the tool tip, kg")
        ] = None,
        plot: Annotated[
            Path | None, typer.Option("--plot", help="PNG of voltages and currents")
        ] = None,
        verify: Annotated[
            bool, typer.Option("--verify/--no-verify", help="simulate the plan")
        ] = True,
        grid_points: Annotated[int, typer.Option("--grid-points", help="toppra segments")] = 100,
        voltage_headroom: Annotated[
            float, typer.Option("--voltage-headroom", help="fraction of V_max kept free")
        ] = 0.0,
        current_headroom: Annotated[
            float, typer.Option("--current-headroom", help="fraction of I_peak kept free")
        ] = 0.02,
        path_shape: Annotated[
            str,
            typer.Option(
                "--path-shape", help="auto (also try re-timed joint paths) | line (straight)"
            ),
        ] = "auto",
    ) -> None:
        """Plan a time-optimal rest-to-rest arm move under the motor limits and verify it."""
        if method not in METHODS:
            raise InputError(
                f"--method {method!r} is unknown", f"choose one of {', '.join(METHODS)}"
            )
        if grid_points < 4 or grid_points > 5000:
            raise InputError(f"--grid-points must be in [4, 5000], got {grid_points}")
        arm = resolve_arm(robot)
        n = arm.dof
        q0 = parse_joints(q_from, "--from", n)
        if (q_to is None) == (tool_to is None):
            raise InputError(
                "give the goal once: --to (joints) or --to-tool (a tool-tip position)",
                "e.g. --to 0.3,0.2,0.5 or --to-tool 0.9,0.1,0.4",
            )
        if via and via_tool:
            raise InputError(
                "--via and --via-tool cannot be mixed",
                "give every via point as joints (--via) or every one as a tool tip (--via-tool)",
            )
        ans = answer_move(
            arm,
            q0,
            None if q_to is None else parse_joints(str(q_to), "--to", n),
            tool_to=None if tool_to is None else parse_point(tool_to, "--to-tool"),
            via=[parse_joints(v, "--via", n) for v in (via or [])],
            via_tool=[parse_point(v, "--via-tool") for v in (via_tool or [])],
            method=method,
            payload_kg=payload_kg,
            verify=verify,
            grid_points=grid_points,
            voltage_headroom=voltage_headroom,
            current_headroom=current_headroom,
            path_shape=path_shape,
        )
        emit_json(ans.document, json_out)
        if ans.error is not None or ans.result is None:
            raise ans.error or InputError("no move planned")
        res = ans.result
        if csv_out is not None:
            res.write_csv(csv_out)
        if ros_out is not None or ros_bag is not None:
            from planner.export.ros import ros_trajectory, write_joint_trajectory, write_rosbag

            ros = ros_trajectory(res, arm)
            if ros_out is not None:
                write_joint_trajectory(ros, ros_out)
            if ros_bag is not None:
                write_rosbag(ros, ros_bag, namespace=arm.name)
        if plot is not None:
            write_plot(res, plot)
        v = np.round(res.max_voltage_V, 2).tolist()
        say(
            f"{res.method}: {res.duration_s:.4f} s, verified={res.verified}, "
            f"max |V| {v} V, tracking {1e3 * res.max_tracking_error_m:.3g} mm",
            json_out,
        )
        if verify and not res.verified:
            for viol in res.violations:
                typer.echo(f"violation: {viol.message}", err=True)
            raise typer.Exit(EXIT_INFEASIBLE)
