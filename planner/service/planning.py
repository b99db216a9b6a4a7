"""The one adapter between the service and the planning library.

Every call the service makes into the mission, trajectory, routing and machines stages is in
this module, through their public functions; the rest of :mod:`planner.service` never imports
them. Everything here runs in a worker process (forked warm from the batch pool's warm-up,
:mod:`planner.batch.warm`) or on a Dask worker, never in the server's event loop. Answers are
the CLI's JSON documents, serialised by the CLI's own writer (NaN and inf become null).

Inputs arrive staged (:mod:`planner.service.staging`): ``{relative path: bytes}``, written to a
content-addressed scratch folder before the library reads them, so the library only ever sees
files the server has already confined to ``--data-root``.
"""

from __future__ import annotations

import json
import os
import time
from collections import OrderedDict
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

from pydantic import JsonValue

from planner.procs import die_with_parent

if TYPE_CHECKING:
    from planner.mission import MissionPlan

__all__ = [
    "check_mission",
    "die_with_parent",
    "model_answer",
    "route_answer",
    "run_mission",
    "run_packed_mission",
    "trajectory_answer",
    "validate_mission",
    "warm",
]

MISSION_FILE = "mission.yaml"
_PROGRESS = {"scheduling": (0.15, 0.15), "arm moves": (0.2, 0.5), "routing": (0.5, 0.85)}
"""Fraction of a mission done over each stage plan_mission reports, from its start to the
last of its counted items (legs routed, distinct arm moves planned): routing and the arm moves
take most of the time. The arm moves finish after the routing when worker processes plan them;
the fraction never goes back."""


class _JobProgress:
    """``plan_mission``'s progress (:class:`planner.mission.plan.Progress`) as the job's
    ``progress(fraction, stage)``, monotone, and only when it moves by 1 % or the stage
    changes (each report is a database write)."""

    def __init__(self, say: Callable[[float, str], None]) -> None:
        self.say = say
        self.fraction = 0.0
        self.stage = ""

    def __call__(self, stage: str, done: int | None = None, total: int | None = None) -> None:
        lo, hi = _PROGRESS.get(stage, (0.3, 0.3))
        frac = lo + (hi - lo) * done / total if done is not None and total else lo
        frac = max(self.fraction, frac)
        if stage == self.stage and frac < self.fraction + 0.01:
            return
        self.fraction, self.stage = frac, stage
        self.say(frac, stage if total is None else f"{stage} ({done}/{total})")


def warm() -> None:
    """Import the planning stack and load the compiled kernels: the batch pool's warm-up."""
    import planner.batch.warm  # noqa: F401  (importing it warms up)


class _readable_errors:
    """Re-raise an input error with the staged files named as the user gave them."""

    def __init__(self, folder: Path | None) -> None:
        self.folder = folder

    def __enter__(self) -> None:
        return None

    def __exit__(self, tp: object, exc: BaseException | None, tb: object) -> None:
        from planner.errors import InfeasibleError, InputError, PlannerError
        from planner.service.staging import readable

        if self.folder is None or not isinstance(exc, PlannerError):
            return
        if isinstance(exc, InfeasibleError):
            return
        raise InputError(readable(str(exc), self.folder)) from None


def _json_bytes(doc: object) -> bytes:
    from planner.jsonio import write_json

    return write_json(doc, None).encode()


# --------------------------------------------------------------------------- staged files

_SCRATCH: dict[str, Path] = {}


def _materialise(files: Mapping[str, bytes], scratch: Path, digest: str) -> Path:
    """The staged files written once under ``scratch/<digest>/`` (content-addressed)."""
    from planner.service.staging import write_staged

    folder = scratch / digest
    if _SCRATCH.get(digest) == folder and folder.is_dir():
        return folder
    tmp = scratch / f".{digest}.{os.getpid()}.{time.time_ns()}"
    write_staged(files, tmp)
    try:
        tmp.rename(folder)
    except OSError:  # another worker wrote the same content first
        import shutil

        shutil.rmtree(tmp, ignore_errors=True)
    _SCRATCH[digest] = folder
    _evict(scratch)
    return folder


_SCRATCH_KEEP = 64
"""Staged folders kept in the scratch area (the oldest go first)."""


def _evict(scratch: Path) -> None:
    import shutil

    dirs = [d for d in scratch.iterdir() if d.is_dir() and len(d.name) == 64]
    if len(dirs) <= _SCRATCH_KEEP:
        return
    dirs.sort(key=lambda d: d.stat().st_mtime)
    for d in dirs[: len(dirs) - _SCRATCH_KEEP]:
        _SCRATCH.pop(d.name, None)
        shutil.rmtree(d, ignore_errors=True)


class _Lru(OrderedDict[str, Any]):
    def __init__(self, size: int) -> None:
        super().__init__()
        self.size = size

    def get_or(self, key: str, make: Callable[[], Any]) -> Any:
        if key in self:
            self.move_to_end(key)
            return self[key]
        value = make()
        self[key] = value
        while len(self) > self.size:
            self.popitem(last=False)
        return value


_ARMS = _Lru(16)
_SITES = _Lru(4)
_VEHICLES = _Lru(8)


def _model_ref(ref: str, folder: Path | None) -> str:
    """The file of a staged machine reference: a bundled model's own file (never a file of that
    name in the working directory, which the loader would also try), or the staged copy.

    Raises:
        ModelFileError: not a bundled name (the loader's message and the bundled names).
    """
    from planner.errors import ModelFileError
    from planner.machines import bundled_models, models_dir
    from planner.service.staging import is_bundled_name

    if is_bundled_name(ref):
        if ref not in bundled_models():
            raise ModelFileError(
                ref,
                "",
                "no such model file or bundled model",
                f"bundled models are: {', '.join(bundled_models())}; or give a path to a "
                ".yaml file in the server's data root",
            )
        return str(models_dir() / f"{ref}.yaml")
    if folder is None:
        raise ModelFileError(ref, "", "the model file was not staged")
    return str(folder / ref)


# --------------------------------------------------------------------------- synchronous


def trajectory_answer(
    robot: str,
    files: Mapping[str, bytes],
    digest: str,
    scratch: Path,
    params: Mapping[str, Any],
    samples: bool,
) -> bytes:
    """``POST /v1/trajectory``: the document of ``planner trajectory --json`` and, when
    ``samples``, the trajectory at 1 kHz (``trajectory``: ``time_s`` (T,), s; ``q``, ``qd``,
    ``qdd``, ``voltage_V``, ``current_A`` (T, n), joint order, SI).

    Raises:
        InputError: bad robot or request (the CLI's message).
    """
    from planner.machines import load_arm
    from planner.trajectory.request import answer_move

    folder = _materialise(files, scratch, digest) if files else None
    with _readable_errors(folder):
        ref = _model_ref(robot, folder)
        arm = _ARMS.get_or(f"{digest}:{ref}", lambda: load_arm(ref))
        ans = answer_move(arm, **params)
    text = _json_bytes(ans.document)
    if not (samples and ans.result is not None):
        return text
    # The samples (16 columns at 1 kHz) go in by json.dumps of plain lists: the CLI's writer
    # walks every number in Python, 100x slower; non-finite values become null all the same.
    tr = ans.result.trajectory
    traj = {
        "rate_hz": 1000.0,
        "time_s": _finite_list(tr.time_s),
        "q": _finite_list(tr.q),
        "qd": _finite_list(tr.qd),
        "qdd": _finite_list(tr.qdd),
        "voltage_V": _finite_list(tr.voltage_V),
        "current_A": _finite_list(tr.current_A),
    }
    head = text.rstrip()
    assert head.endswith(b"}") and len(ans.document) > 0  # a non-empty JSON object
    return head[:-1].rstrip() + b',\n  "trajectory": ' + json.dumps(traj).encode() + b"\n}"


def _finite_list(a: Any) -> Any:
    import numpy as np

    arr = np.asarray(a, dtype=float)
    if np.isfinite(arr).all():
        return arr.tolist()
    obj = arr.astype(object)
    obj[~np.isfinite(arr)] = None
    return obj.tolist()


def route_answer(
    files: Mapping[str, bytes],
    digest: str,
    scratch: Path,
    site_map: str,
    terrain: str | None,
    vehicle: str,
    start: tuple[float, float, float],
    goal: tuple[float, float, float],
    options: Mapping[str, Any],
) -> bytes:
    """``POST /v1/route``: the document of ``planner route --json`` (``RouteResult.to_json``).

    The site's distance field and terrain are kept per staged site (4 most recent).

    Raises:
        InputError: unreadable site, terrain or vehicle.
    """
    from planner.machines import load_vehicle
    from planner.routing.route import GeoPose, plan_route, prepare_site
    from planner.routing.site import load_site

    folder = _materialise(files, scratch, digest)
    site_key = f"{digest}:{site_map}:{terrain}"
    with _readable_errors(folder):
        ctx = _SITES.get_or(
            site_key,
            lambda: prepare_site(
                load_site(folder / site_map),
                terrain_path=None if terrain is None else folder / terrain,
            ),
        )
        vref = _model_ref(vehicle, folder)
        model = _VEHICLES.get_or(f"{digest}:{vref}", lambda: load_vehicle(vref))
        result = plan_route(ctx, GeoPose(*start), GeoPose(*goal), model, **options)
    return _json_bytes(result.to_json())


def validate_mission(files: Mapping[str, bytes], digest: str, scratch: Path) -> dict[str, object]:
    """Read and validate a staged mission (schema only: what a submission is checked for).

    Raises:
        MissionError: the mission file's fields (the CLI's message).
    """
    from planner.mission import load_mission

    folder = _materialise(files, scratch, digest)
    with _readable_errors(folder), _cwd(folder):
        m = load_mission(folder / MISSION_FILE)
    return {"name": m.name, "mode": m.mode, "points": len(m.points)}


def check_mission(files: Mapping[str, bytes], digest: str, scratch: Path) -> dict[str, object]:
    """``POST /v1/check``: what ``planner check`` checks (schema, site, points, machines) as
    JSON: ``valid``, the mission's name, mode, points, machines, and the points with no valid
    vehicle stop (``valid`` is false when there are any).

    Raises:
        InputError: the CLI's message.
    """
    from planner.mission import load_mission, prepare_mission

    folder = _materialise(files, scratch, digest)
    with _readable_errors(folder), _cwd(folder):
        mission = load_mission(folder / MISSION_FILE)
        prep = prepare_mission(mission)
    no_stop = [s.point_id for s in prep.stops if not s.candidates]
    return {
        "valid": not no_stop,
        "name": mission.name,
        "mode": mission.mode,
        "points": len(mission.points),
        "arm": prep.arm.name,
        "vehicle": prep.vehicle.name,
        "points_without_stop": no_stop,
    }


def model_answer(
    ref: str, files: Mapping[str, bytes], digest: str, scratch: Path, full: bool
) -> bytes:
    """``GET /v1/models/{name}``: the document of ``planner model NAME --json [--full]``.

    Raises:
        ModelFileError: unknown model or a bad file.
    """
    from planner.machines import load_model
    from planner.machines.summary import model_document

    folder = _materialise(files, scratch, digest) if files else None
    with _readable_errors(folder):
        return _json_bytes(model_document(load_model(_model_ref(ref, folder)), full))


class _cwd:
    """Run with the working directory in a staged folder: a machine name the loader also
    tries as a path relative to it then only finds staged files."""

    def __init__(self, folder: Path) -> None:
        self.folder = folder
        self.old = ""

    def __enter__(self) -> None:
        self.old = os.getcwd()
        os.chdir(self.folder)

    def __exit__(self, *exc: object) -> None:
        os.chdir(self.old)


# --------------------------------------------------------------------------- missions


def _summary(plan: MissionPlan) -> str:
    verdict = (
        "feasible, verified"
        if plan.verified
        else ("feasible, NOT fully verified" if plan.feasible else "NOT feasible")
    )
    return (
        f"{plan.mission.name}: {verdict}; {plan.total_duration_s:.0f} s, {len(plan.trips)} "
        f"trips, {len(plan.samples)} samples; binding: {plan.binding_constraint} "
        f"({plan.binding_where})"
    )


def _write_atomic(path: Path, data: bytes) -> None:
    tmp = path.with_name(path.name + ".part")
    with tmp.open("wb") as fh:
        fh.write(data)
        fh.flush()
        os.fsync(fh.fileno())
    tmp.replace(path)


def run_mission(
    input_dir: Path,
    attempt_dir: Path,
    progress: Callable[[float, str], None] | None = None,
    workers: int = 1,
) -> dict[str, JsonValue]:
    """Plan the staged mission in ``input_dir``; write ``attempt_dir/out/`` (plan.json,
    plan.geojson, report.html, trajectories/) and then ``attempt_dir/outcome.json``, the
    attempt's commit mark. Returns the outcome: ``feasible``, ``verified``,
    ``total_duration_s``, ``binding_constraint``, ``summary``, or ``error`` (a mission that
    cannot be planned: bad input, or an internal error, named without a traceback).
    """
    from planner.errors import PlannerError
    from planner.mission import load_mission, plan_mission, write_outputs
    from planner.service.staging import readable

    say = progress or (lambda _f, _s: None)
    attempt_dir.mkdir(parents=True, exist_ok=True)
    outcome: dict[str, JsonValue]
    try:
        with _cwd(input_dir):
            say(0.05, "preparing")
            mission = load_mission(input_dir / MISSION_FILE)
            plan = plan_mission(mission, progress=_JobProgress(say), workers=workers)
            say(0.9, "writing outputs")
            write_outputs(plan, attempt_dir / "out")  # plan.geojson included
        outcome = {
            "feasible": bool(plan.feasible),
            "verified": bool(plan.verified),
            "total_duration_s": float(plan.total_duration_s),
            "binding_constraint": plan.binding_constraint,
            "summary": _summary(plan),
            "error": None,
        }
    except PlannerError as exc:
        outcome = {"error": readable(str(exc), input_dir)}
    except Exception as exc:  # a bug: named, without a traceback
        outcome = {"error": readable(f"internal error: {type(exc).__name__}: {exc}", input_dir)}
    _write_atomic(attempt_dir / "outcome.json", json.dumps(outcome).encode())
    return outcome


def run_packed_mission(
    files: Mapping[str, bytes],
) -> tuple[dict[str, JsonValue], dict[str, bytes]]:
    """A mission job on a Dask worker: the staged inputs in, ``(outcome, {path in out/: bytes})``
    back (the worker shares no folder with the server)."""
    import shutil
    import tempfile

    from planner.service.staging import write_staged

    tmp = Path(tempfile.mkdtemp(prefix="planner-job-"))
    try:
        write_staged(files, tmp / "input")
        outcome = run_mission(tmp / "input", tmp / "attempt")
        out = tmp / "attempt" / "out"
        packed = (
            {str(p.relative_to(out)): p.read_bytes() for p in out.rglob("*") if p.is_file()}
            if out.is_dir()
            else {}
        )
        return outcome, packed
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
