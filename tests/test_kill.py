"""A ``planner plan`` stopped mid-planning leaves no process behind (SIGKILL, SIGTERM,
Ctrl-C), and a temporary folder left by a killed run is removed by the next run.

Processes of a run are found by a token in their environment (inherited by every process a
run starts: forked workers, fork servers, resource trackers), read from /proc.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import signal
import subprocess
import sys
import time
import uuid
from pathlib import Path

import pytest
import yaml

from planner.data import example_mission, missions_dir

pytestmark = pytest.mark.skipif(not Path("/proc/self/environ").exists(), reason="needs Linux /proc")

ROOT = Path(__file__).resolve().parents[1]  # the repository: on the children's path
TOKEN_VAR = "PLANNER_KILL_TEST"


def _procs_with(token: str) -> list[int]:
    """Pids of live processes whose environment holds ``TOKEN_VAR=token``."""
    needle = f"{TOKEN_VAR}={token}".encode()
    out = []
    for d in Path("/proc").iterdir():
        if not d.name.isdigit():
            continue
        try:
            env = (d / "environ").read_bytes()
            state = (d / "stat").read_text().rsplit(")", 1)[1].split()[0]
        except OSError:
            continue
        if state != "Z" and needle in env.split(b"\0"):
            out.append(int(d.name))
    return out


def _start(mission: Path, out: Path, token: str, workers: int = 2) -> subprocess.Popen[bytes]:
    env = dict(os.environ, **{TOKEN_VAR: token})
    env["PYTHONPATH"] = str(ROOT) + os.pathsep + env.get("PYTHONPATH", "")
    return subprocess.Popen(
        [
            *(sys.executable, "-m", "planner.cli.main", "plan", str(mission)),
            *("--out", str(out), "--workers", str(workers)),
        ],
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        start_new_session=True,
    )


def _wait_gone(token: str, timeout_s: float = 5.0) -> list[int]:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        left = _procs_with(token)
        if not left:
            return []
        time.sleep(0.05)
    return _procs_with(token)


def _cleanup(token: str) -> None:
    for pid in _procs_with(token):
        with contextlib.suppress(ProcessLookupError):
            os.kill(pid, signal.SIGKILL)


def _mission(tmp_path: Path, n_points: int, verify: bool) -> Path:
    data = yaml.safe_load(example_mission("auger_3x3").read_text(encoding="utf-8"))
    sites = missions_dir() / "sites"
    data["site"] = {"map": str(sites / "hanford_200w.geojson")}
    data["points"] = data["points"][:n_points]
    data["planning"] = {"route_max_iterations": 200, "verify": verify, "seed": 0}
    p = tmp_path / "mission.yaml"
    p.write_text(yaml.safe_dump(data, sort_keys=False), encoding="utf-8")
    return p


@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGTERM, signal.SIGINT])
def test_no_worker_outlives_a_stopped_plan(tmp_path: Path, sig: int) -> None:
    mission = _mission(tmp_path, 3, verify=True)  # verified moves: planned in worker processes
    token = uuid.uuid4().hex
    proc = _start(mission, tmp_path / "out", token)
    try:
        # wait until the pool's workers exist (mid-planning)
        deadline = time.monotonic() + 120.0
        while time.monotonic() < deadline and proc.poll() is None:
            if len([p for p in _procs_with(token) if p != proc.pid]) >= 1:
                break
            time.sleep(0.05)
        assert proc.poll() is None, "the plan finished before its workers were seen"
        assert [p for p in _procs_with(token) if p != proc.pid], "no worker process started"
        time.sleep(0.5)  # the workers are planning moves now
        os.kill(proc.pid, sig)
        proc.wait(timeout=30)
        left = _wait_gone(token)
        assert not left, f"processes left after {signal.Signals(sig).name}: {left}"
        expected = {signal.SIGKILL: -signal.SIGKILL, signal.SIGTERM: 143, signal.SIGINT: 130}
        err = proc.stderr.read().decode(errors="replace") if proc.stderr else ""
        assert proc.returncode == expected[sig], err[-2000:]
        if sig != signal.SIGKILL:  # a handled signal: the run cleans up itself
            assert not [p for p in tmp_path.iterdir() if ".tmp-" in p.name]
            assert "Traceback" not in err
            assert "internal error" not in err
    finally:
        _cleanup(token)
        if proc.poll() is None:
            proc.kill()
        proc.wait()


def test_temp_folder_of_a_killed_run_is_removed_by_the_next(tmp_path: Path) -> None:
    mission = _mission(tmp_path, 1, verify=False)
    out = tmp_path / "out"
    token = uuid.uuid4().hex
    caught = None
    for _attempt in range(3):  # the writing window is short: try again if it was missed
        proc = _start(mission, out, token, workers=1)
        try:
            while proc.poll() is None:
                temps = [p for p in tmp_path.iterdir() if p.name.startswith(".out.tmp-")]
                if temps:
                    os.kill(proc.pid, signal.SIGKILL)
                    caught = temps[0]
                    break
                time.sleep(0.002)
            proc.wait(timeout=30)
        finally:
            _cleanup(token)
        if caught is not None:
            break
        shutil.rmtree(out, ignore_errors=True)  # finished first: again from an empty folder
    if caught is None:
        pytest.skip("the run's writing window was never caught (machine too fast)")
    assert not _wait_gone(token)
    assert caught.is_dir(), "the killed run's temporary folder is expected to remain"
    proc = _start(mission, out, uuid.uuid4().hex, workers=1)
    assert proc.wait(timeout=120) == 0, proc.stderr.read() if proc.stderr else ""
    assert not caught.exists(), "the next run did not remove the killed run's temp folder"
    assert (out / "plan.json").is_file()
    assert not [p for p in tmp_path.iterdir() if ".tmp-" in p.name]


@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGTERM])
def test_no_batch_worker_outlives_a_stopped_study(tmp_path: Path, sig: int) -> None:
    """The batch pool's workers fork from a fork server, not from the study's process:
    they still end with it."""
    tests = Path(__file__).resolve().parent
    study = {
        "name": "kill_test",
        "case_function": "batch_case_fns:drill_or_fail",
        "axes": [
            {"path": "case.soil_torque_Nm", "values": [1.0, 2.0, 3.0, 4.0, 5.0, 6.0]},
            {"path": "case.delay_s", "values": [2.0]},
        ],
    }
    p = tmp_path / "study.yaml"
    p.write_text(yaml.safe_dump(study, sort_keys=False), encoding="utf-8")
    token = uuid.uuid4().hex
    env = dict(os.environ, **{TOKEN_VAR: token})
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT), str(tests), env.get("PYTHONPATH", "")])
    cmd = [sys.executable, "-m", "planner.cli.main", "batch", str(p)]
    cmd += ["--out", str(tmp_path / "out"), "--workers", "2", "--no-progress"]
    proc = subprocess.Popen(
        cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, start_new_session=True
    )
    try:
        deadline = time.monotonic() + 120.0
        # the study process, its fork server and two workers (and a resource tracker)
        while time.monotonic() < deadline and proc.poll() is None:
            if len(_procs_with(token)) >= 4:
                break
            time.sleep(0.05)
        assert proc.poll() is None and len(_procs_with(token)) >= 4, "workers not seen"
        time.sleep(0.5)
        os.kill(proc.pid, sig)
        proc.wait(timeout=30)
        left = _wait_gone(token)
        assert not left, f"processes left after {signal.Signals(sig).name}: {left}"
    finally:
        _cleanup(token)
        if proc.poll() is None:
            proc.kill()
        proc.wait()


def test_an_interrupt_wrapped_by_an_import_is_still_an_interrupt() -> None:
    """Ctrl-C while a class body is being created (an import in progress) reaches the CLI as
    ``RuntimeError: Error calling __set_name__`` on Python < 3.12: still exit 130, no
    "internal error"."""
    import typer
    from typer.testing import CliRunner

    from planner.cli.common import cli_errors

    class Interrupts:
        def __set_name__(self, owner: type, name: str) -> None:
            raise KeyboardInterrupt

    def body() -> None:
        type("Imported", (), {"attr": Interrupts()})

    app = typer.Typer()
    app.command()(cli_errors(body))
    result = CliRunner().invoke(app, [])
    assert result.exit_code == 130, result.output
    assert "internal error" not in result.output


def test_a_worker_ends_on_sigterm_even_with_the_parents_handler_inherited() -> None:
    """A worker forked while ``stop_workers_on_signals`` is active inherits its Python
    handler; the pool initializer resets it, so SIGTERM ends the worker at once instead of
    raising inside the pool's result pipe (which blocked the pool's shutdown)."""
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor

    from planner.procs import die_with_parent, stop_workers_on_signals

    with stop_workers_on_signals():
        pool = ProcessPoolExecutor(
            1,
            mp_context=mp.get_context("fork"),
            initializer=die_with_parent,
            initargs=(os.getpid(),),
        )
        try:
            pid = pool.submit(os.getpid).result(timeout=30)
            handlers = pool.submit(_handlers).result(timeout=30)
            assert handlers == (signal.SIG_DFL, signal.SIG_IGN)
            os.kill(pid, signal.SIGTERM)
            deadline = time.monotonic() + 10
            while time.monotonic() < deadline and Path(f"/proc/{pid}/stat").exists():
                stat = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
                if stat == "Z":
                    break
                time.sleep(0.02)
            else:
                pass
            assert not Path(f"/proc/{pid}/stat").exists() or stat == "Z"
        finally:
            pool.shutdown(wait=True, cancel_futures=True)


def _handlers() -> tuple[object, object]:
    return signal.getsignal(signal.SIGTERM), signal.getsignal(signal.SIGINT)


def test_an_interrupt_inside_a_deferred_block_is_raised_when_it_ends() -> None:
    """SIGINT between making a temporary folder and arming its removal waits for the block's
    end (planner.outputs), then is raised: never lost, never in the window."""
    from planner.procs import received_signal, signals_deferred, stop_workers_on_signals

    reached = []
    with pytest.raises(KeyboardInterrupt), stop_workers_on_signals():
        with signals_deferred():
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(0.05)  # the handler runs here, between two bytecodes
            reached.append("end of block")
        reached.append("after the block")
    assert reached == ["end of block"]
    assert received_signal() == signal.SIGINT


def test_an_interrupt_swallowed_where_it_was_raised_is_raised_again() -> None:
    """Python drops an exception raised in some contexts (a fork hook, a finaliser: "Exception
    ignored in ..."); the interrupt is raised again when the protected block ends."""
    from planner.procs import stop_workers_on_signals

    with pytest.raises(KeyboardInterrupt), stop_workers_on_signals():
        try:
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(0.05)
        except KeyboardInterrupt:
            pass  # swallowed, as such a context does
