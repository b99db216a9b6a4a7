"""The CLI starts light (``planner --help`` imports no stage), its lazy command table says what the
commands say, ``--json PATH|-`` means the same in every command, ``-v``/``-q`` set the
``planner`` logger only, and no other library's logger is changed (toppra's included).

Timings are printed by ``benchmarks/cli_startup.py``; the test checks what they come from (the
modules imported), which does not depend on the machine's load."""

from __future__ import annotations

import json
import logging
import os
import subprocess
import sys
from pathlib import Path

import pytest
import typer
import typer.main
from typer.testing import CliRunner

from planner.cli.common import configure_logging, normalise_json_flag
from planner.cli.main import COMMANDS, LazyGroup, app
from planner.cli.progress import StageProgress

ROOT = Path(__file__).resolve().parents[1]
RUNNER = CliRunner()
HEAVY = (
    "numpy", "scipy", "matplotlib", "toppra", "pinocchio", "casadi", "pandas", "numba",
    "rasterio", "shapely", "pyproj", "ompl", "planner.mission", "planner.ident",
    "planner.trajectory", "planner.sim", "planner.routing", "planner.dynamics",
)  # fmt: skip


def _modules_after(args: list[str]) -> set[str]:
    code = (  # the entry ends the process (os._exit) after the exit handlers: list them there
        "import atexit, sys\n"
        "atexit.register(lambda: print('\\n'.join(sorted(sys.modules)), file=sys.stderr))\n"
        "from planner.cli.main import main\n"
        f"sys.argv = ['planner', *{args!r}]\n"
        "main()\n"
    )
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    res = subprocess.run(
        [sys.executable, "-c", code], cwd=ROOT, env=env, capture_output=True, text=True
    )
    return set(res.stderr.split())


def test_help_imports_no_stage_and_no_numerics() -> None:
    mods = _modules_after(["--help"])
    assert "planner.cli.main" in mods
    loaded = sorted(m for m in mods for h in HEAVY if m == h or m.startswith(h + "."))
    assert loaded == [], f"planner --help imported {loaded}"
    assert not any(m.startswith("planner.cli.") and m.endswith("_cmd") for m in mods)


def test_a_command_imports_only_its_own_module() -> None:
    mods = _modules_after(["model", "--help"])
    assert "planner.cli.model_cmd" in mods
    assert "planner.cli.ident_cmd" not in mods and "planner.ident" not in mods
    assert "toppra" not in mods and "matplotlib" not in mods


def test_command_table_matches_the_commands() -> None:
    group = typer.main.get_command(app)
    assert isinstance(group, LazyGroup)
    ctx = typer.Context(group)
    for name, (module, short) in COMMANDS.items():
        cmd = group.get_command(ctx, name)
        assert cmd is not None, name
        assert cmd.get_short_help_str(limit=1000) == short, (
            f"COMMANDS[{name!r}] differs from the docstring of {module}: update the table"
        )
    # every command a module registers is in the table
    for module in {m for m, _ in COMMANDS.values()}:
        sub = typer.Typer()
        sub.callback()(lambda: None)
        __import__(f"planner.cli.{module}", fromlist=["register"]).register(sub)
        names = set(typer.main.get_group(sub).commands)
        assert names <= set(COMMANDS), f"{module} registers {names - set(COMMANDS)}"


def test_root_help_lists_every_command_and_the_options() -> None:
    res = RUNNER.invoke(app, ["--help"])
    assert res.exit_code == 0
    for name in COMMANDS:
        assert name in res.output
    assert "--verbose" in res.output and "--quiet" in res.output
    res = RUNNER.invoke(app, ["chek", "x"])
    assert res.exit_code == 2 and "No such command" in res.output and "'check'" in res.output


@pytest.mark.parametrize(
    ("argv", "want"),
    [
        (["model", "x", "--json"], ["model", "x", "--json", "-"]),
        (["model", "x", "--json", "--full"], ["model", "x", "--json", "-", "--full"]),
        (["model", "x", "--json", "-"], ["model", "x", "--json", "-"]),
        (["model", "x", "--json", "o.json"], ["model", "x", "--json", "o.json"]),
        (["a", "--", "--json"], ["a", "--", "--json"]),
    ],
)
def test_bare_json_means_stdout(argv: list[str], want: list[str]) -> None:
    assert normalise_json_flag(argv) == want


def test_json_convention_in_every_command(tmp_path: Path) -> None:
    mission = str(ROOT / "missions" / "auger_3x3.yaml")
    study = str(ROOT / "missions" / "studies" / "auger_drill_screen.yaml")
    for args in (
        ["model", "auger_arm", "--json", "-"],
        ["model", "auger_arm", "--json"],
        ["check", mission, "--json", "-"],
        ["batch", study, "--dry-run", "--json", "-"],
        ["export-urdf", "auger_arm", "--out", str(tmp_path / "a.urdf"), "--json", "-"],
    ):
        res = RUNNER.invoke(app, args)
        assert res.exit_code == 0, (args, res.output)
        json.loads(res.stdout)  # stdout holds the JSON and nothing else
    out = tmp_path / "sub" / "check.json"
    res = RUNNER.invoke(app, ["check", mission, "--json", str(out)])
    assert res.exit_code == 0 and "valid" in res.stdout
    assert json.loads(out.read_text())["points"] == 9


def test_verbosity_sets_the_planner_logger_only() -> None:
    root_level = logging.getLogger().level
    others = {n: logging.getLogger(n).level for n in ("toppra", "numba", "matplotlib", "rasterio")}
    log = logging.getLogger("planner")
    try:
        for flags, level in (([], logging.WARNING), (["-v"], logging.INFO),
                             (["-vv"], logging.DEBUG), (["-q"], logging.ERROR)):  # fmt: skip
            res = RUNNER.invoke(app, [*flags, "model", "auger_arm", "--json", "-"])
            assert res.exit_code == 0, res.output
            assert log.level == level
        handlers = [h for h in log.handlers if type(h).__name__ == "_StderrHandler"]
        assert len(handlers) == 1  # added once, however many commands run
        assert logging.getLogger().level == root_level
        assert {n: logging.getLogger(n).level for n in others} == others
    finally:
        configure_logging()


def test_info_messages_reach_stderr_with_v(capsys: pytest.CaptureFixture[str]) -> None:
    try:
        configure_logging(1)
        with StageProgress("m", enabled=False) as bar:
            bar("routing", 1, 3)
            bar("routing", 2, 3)  # same stage: logged once
        err = capsys.readouterr().err
        assert err.count("m: routing") == 1 and "INFO planner.cli" in err
        configure_logging(0, quiet=True)
        logging.getLogger("planner.x").warning("hidden")
        assert "hidden" not in capsys.readouterr().err
    finally:
        configure_logging()


def test_toppra_logger_is_left_alone() -> None:
    tl = logging.getLogger("toppra")
    tl.setLevel(logging.DEBUG)  # a user who wants toppra's messages
    try:
        from planner.machines import load_arm
        from planner.trajectory import plan_move

        assert tl.level == logging.DEBUG  # importing the backend changed nothing
        plan_move(load_arm("auger_arm"), [0.1, 0.1, 0.0], [0.2, 0.2, 1.0], verify=False)
        assert tl.level == logging.DEBUG  # quieted during our calls only, then restored
    finally:
        tl.setLevel(logging.NOTSET)


def test_console_entry_ends_fast_with_the_status_and_flushed_output(tmp_path: Path) -> None:
    """``planner`` ends with os._exit after the exit handlers: the exit status is the
    command's, everything printed is there, and a handler registered with atexit still runs."""
    code = (
        "import atexit, sys\n"
        "atexit.register(lambda: print('handler ran', file=sys.stderr))\n"
        "from planner.cli.main import main\n"
        "sys.argv = ['planner'] + sys.argv[1:]\n"
        "main()\n"
    )
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    missing = tmp_path / "nope.yaml"
    res = subprocess.run(
        [sys.executable, "-c", code, "check", str(missing)],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
    )
    assert res.returncode == 2
    assert f"{missing}" in res.stderr and "handler ran" in res.stderr
    res = subprocess.run(
        [sys.executable, "-c", code, "check", "missions/auger_3x3.yaml", "--json", "-"],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
    )
    assert res.returncode == 0, res.stderr
    assert json.loads(res.stdout)["valid"] is True
    assert "handler ran" in res.stderr
