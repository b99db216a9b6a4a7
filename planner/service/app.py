"""The HTTP API (FastAPI): routes, error answers, and the server's life cycle.

Every answer is JSON (except the report, the CSVs and the web page). Errors are
``{"error": "<the CLI's one-line message>", "status": N}``: 400 a request that cannot be read or
is refused (syntax, a path outside the data root), 401 no or a wrong token, 404 unknown job or
file, 409 a job in the wrong state for the request, 413 a body over the limit, 422 a readable
document that is not valid (the field and the fix), 429 the queue or the workers are full
(with ``Retry-After``), 500 a bug (named, never a traceback). An infeasible plan or move is an
answer (``feasible: false`` and why), not an error.
"""

from __future__ import annotations

import asyncio
import logging
import re
import time
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Literal

from fastapi import Depends, FastAPI, Query, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import FileResponse, HTMLResponse, JSONResponse, Response
from fastapi.security import HTTPAuthorizationCredentials, HTTPBearer
from fastapi.staticfiles import StaticFiles
from pydantic import BaseModel, ConfigDict, Field, JsonValue, field_validator
from starlette.concurrency import run_in_threadpool
from starlette.exceptions import HTTPException as StarletteHTTPException

from planner.errors import InputError, PlannerError
from planner.service import planning
from planner.service.auth import Guard
from planner.service.jobs import FINISHED, Job, JobStore, QueueFull
from planner.service.paths import PathRefused
from planner.service.staging import Staged, digest_of, stage_machine, stage_mission, stage_site_refs
from planner.service.workers import Busy, JobRunner, SyncPool, WorkerDied, WorkerError, warm_context

if TYPE_CHECKING:
    from starlette.types import ASGIApp

__all__ = ["ServiceConfig", "create_app"]

_log = logging.getLogger("planner.service")
MB = 1_000_000


@dataclass
class ServiceConfig:
    """What ``planner serve`` was started with.

    Attributes:
        data_root: the folder submitted paths are confined to (None: no paths accepted).
        state_dir: the job table and the job folders.
        token: the bearer token (None: no authentication, for loopback use).
        workers: mission jobs run at once (local processes; ignored with ``scheduler``).
        sync_workers: warm processes answering the synchronous endpoints.
        max_queue: jobs queued or running before a submission gets 429.
        max_pending: synchronous requests waiting or running before one gets 429.
        max_body_bytes: the largest request body (413 beyond).
        scheduler: a Dask scheduler address for the mission jobs.
        cors_origins: origins allowed by CORS (none: no CORS headers at all).
        max_attempts: times a job is started before a restart fails it instead of re-running.
    """

    data_root: Path | None
    state_dir: Path
    token: str | None = None
    workers: int = 1
    sync_workers: int = 2
    max_queue: int = 32
    max_pending: int = 256
    max_body_bytes: int = 10 * MB
    scheduler: str | None = None
    cors_origins: list[str] = field(default_factory=list)
    max_attempts: int = 3


# --------------------------------------------------------------------------- request bodies

Vector = list[float]


def _vector(v: object) -> object:
    # "q1,q2,q3" as on the command line, or a JSON list
    if isinstance(v, str):
        try:
            return [float(p) for p in v.split(",") if p.strip()]
        except ValueError:
            raise ValueError(f"{v!r} is not a list of numbers") from None
    return v


class TrajectoryRequest(BaseModel):
    """``planner trajectory``'s options as JSON (joints SI: m, rad; tool tips m, base frame)."""

    model_config = ConfigDict(extra="forbid", populate_by_name=True)

    robot: str = Field(description="bundled arm name, or a model file in the data root")
    from_: Vector = Field(alias="from", description="start joints q1..qn (m, rad)")
    to: Vector | None = Field(default=None, description="goal joints (or give to_tool)")
    to_tool: Vector | None = Field(default=None, description="goal tool-tip x,y,z, m, by IK")
    via: list[Vector] | None = Field(default=None, description="joint via points")
    via_tool: list[Vector] | None = Field(default=None, description="tool-tip via points, m")
    method: Literal["toppra", "ocp", "ruckig", "compare"] = "toppra"
    payload_kg: float | None = Field(default=None, ge=0.0, le=10_000.0)
    verify: bool = Field(default=True, description="simulate the plan (verified)")
    grid_points: int = Field(default=100, ge=4, le=5000)
    voltage_headroom: float = Field(default=0.0, ge=0.0, lt=1.0)
    current_headroom: float = Field(default=0.02, ge=0.0, lt=1.0)
    path_shape: Literal["auto", "line"] = "auto"
    samples: bool = Field(default=True, description="include the 1 kHz samples")

    _v = field_validator("from_", "to", "to_tool", mode="before")(_vector)

    @field_validator("via", "via_tool", mode="before")
    @classmethod
    def _vias(cls, v: object) -> object:
        return [_vector(x) for x in v] if isinstance(v, list) else v


class PoseIn(BaseModel):
    """A pose: WGS84 lon/lat (deg) and heading (deg clockwise from north)."""

    model_config = ConfigDict(extra="forbid")

    lon_deg: float = Field(ge=-180.0, le=180.0)
    lat_deg: float = Field(ge=-90.0, le=90.0)
    heading_deg: float = Field(allow_inf_nan=False)


def _pose(v: object) -> object:
    v = _vector(v)
    if isinstance(v, list):
        if len(v) != 3:
            raise ValueError("a pose is LON,LAT,HDG (three numbers, degrees)")
        return {"lon_deg": v[0], "lat_deg": v[1], "heading_deg": v[2]}
    return v


class RouteRequest(BaseModel):
    """``planner route``'s options as JSON."""

    model_config = ConfigDict(extra="forbid", populate_by_name=True)

    site: str | dict[str, JsonValue] = Field(
        description="site map: path in the data root or GeoJSON"
    )
    terrain: str | dict[str, JsonValue] | None = Field(
        default=None, description="DEM: path in the data root, or {esri_ascii, prj}"
    )
    from_: PoseIn = Field(alias="from")
    to: PoseIn
    towing: bool = False
    comms: Literal["radio", "tether", "none"] = "radio"
    time_budget_s: float = Field(default=2.0, gt=0.0, le=120.0)
    iterations: int = Field(default=1500, ge=1, le=200_000)
    seed: int = Field(default=1, ge=1)
    vehicle: str = "guide_vehicle"
    payload_kg: float = Field(default=0.0, ge=0.0, le=100_000.0)
    margin_m: float = Field(default=0.5, ge=0.0, le=100.0)

    _p = field_validator("from_", "to", mode="before")(_pose)


_MISSION_BODY = {
    "requestBody": {
        "required": True,
        "content": {
            "application/x-yaml": {"schema": {"type": "string"}},
            "application/json": {"schema": {"type": "object"}},
        },
        "description": "a mission document (missions/README.md); site map, DEM and machine "
        "files inline or as paths inside the server's --data-root",
    }
}

_BEARER = HTTPBearer(auto_error=False, description="the content of the server's --token-file")
Authorized = Annotated[HTTPAuthorizationCredentials | None, Depends(_BEARER)]
"""The bearer scheme, declared for OpenAPI (and /docs' Authorize button); the check itself is
:class:`~planner.service.auth.Guard`'s, before the body is read."""

_TRAJ_NAME = re.compile(r"^[A-Za-z0-9_.-]{1,200}\.(csv|ros\.yaml)$")
"""A file of a plan's ``trajectories/``: CSV, or an arm move's ROS 2 JointTrajectory YAML."""
_JOB_ID = re.compile(r"^[0-9a-f]{32}$")


# --------------------------------------------------------------------------- the app


class _State:
    def __init__(self, cfg: ServiceConfig) -> None:
        self.cfg = cfg
        self.store = JobStore(cfg.state_dir)
        self.scratch = cfg.state_dir / "scratch"
        ctx = warm_context()
        self.pool = SyncPool(ctx, cfg.sync_workers, cfg.max_pending, self.scratch / "cwd")
        self.runner = JobRunner(self.store, ctx, cfg.workers, cfg.scheduler)


def _timing(plan_s: float, t0: float) -> dict[str, str]:
    # Server-Timing: the worker's time, and the server's from the body read to the answer
    total = time.perf_counter() - t0
    return {"Server-Timing": f"plan;dur={1e3 * plan_s:.1f}, server;dur={1e3 * total:.1f}"}


def _error(status: int, message: str, headers: dict[str, str] | None = None) -> JSONResponse:
    return JSONResponse({"error": message, "status": status}, status, headers=headers)


def create_app(cfg: ServiceConfig) -> ASGIApp:
    """The ASGI application: the FastAPI app behind the guard (token, body limit)."""
    state: dict[str, _State] = {}

    @asynccontextmanager
    async def lifespan(_app: FastAPI) -> AsyncIterator[None]:
        import shutil

        s = _State(cfg)
        shutil.rmtree(s.scratch, ignore_errors=True)
        s.scratch.mkdir(parents=True, exist_ok=True)
        for job_id, what in s.store.recover(cfg.max_attempts):
            _log.warning("job %s: %s after a restart", job_id, what)
        await asyncio.get_running_loop().run_in_executor(None, s.pool.start)
        s.runner.start()
        state["s"] = s
        try:
            yield
        finally:
            s.runner.stop()
            s.pool.close()
            s.store.close()

    app = FastAPI(
        title="planner",
        version="1",
        summary="Mission and trajectory planner for remote soil sampling: HTTP API",
        lifespan=lifespan,
    )

    def st() -> _State:
        return state["s"]

    # ------------------------------------------------------------------ errors

    @app.exception_handler(PlannerError)
    async def _planner_error(_r: Request, exc: PlannerError) -> JSONResponse:
        if isinstance(exc, QueueFull | Busy):
            return _error(429, str(exc), {"Retry-After": "5"})
        if isinstance(exc, WorkerDied):
            return _error(500, str(exc))
        if isinstance(exc, WorkerError):
            return _error(422 if exc.kind in ("input", "infeasible") else 500, str(exc))
        return _error(400, str(exc))

    @app.exception_handler(RequestValidationError)
    async def _invalid(_r: Request, exc: RequestValidationError) -> JSONResponse:
        lines = []
        for e in exc.errors():
            loc = ".".join(str(p) for p in e.get("loc", ()) if p != "body")
            lines.append(f"{loc or '(body)'}: {e.get('msg', 'invalid')}")
        return _error(422, "; ".join(dict.fromkeys(lines)))

    @app.exception_handler(StarletteHTTPException)
    async def _http(_r: Request, exc: StarletteHTTPException) -> JSONResponse:
        return _error(exc.status_code, str(exc.detail))

    @app.exception_handler(Exception)
    async def _bug(_r: Request, exc: Exception) -> JSONResponse:
        if isinstance(exc, RecursionError):  # a hostile body: JSON nested thousands deep
            return _error(400, "request body nested too deeply")
        _log.exception("internal error")
        return _error(500, f"internal error: {type(exc).__name__} (a bug in planner; see the log)")

    # ------------------------------------------------------------------ public

    web = resources.files("planner.service") / "web"

    @app.get("/healthz", tags=["service"], summary="liveness (no token needed)")
    async def healthz() -> dict[str, str]:
        s = state.get("s")
        return {"status": "ok" if s is not None else "starting"}

    @app.get("/", include_in_schema=False)
    async def index() -> HTMLResponse:
        return HTMLResponse((web / "index.html").read_text(encoding="utf-8"))

    app.mount("/static", StaticFiles(directory=str(web)), name="static")

    # ------------------------------------------------------------------ synchronous

    @app.post("/v1/trajectory", tags=["synchronous"], summary="plan one arm move")
    async def trajectory(req: TrajectoryRequest, _t: Authorized) -> Response:
        """The body is what ``planner trajectory`` takes; the answer is its JSON plus the
        trajectory samples (1 kHz) under ``trajectory``. Infeasible: 200, ``feasible: false``."""
        files: dict[str, bytes] = {}
        try:
            robot = await run_in_threadpool(stage_machine, req.robot, cfg.data_root, files, "robot")
        except InputError as exc:
            return _error(400, str(exc))
        params = {
            "q_from": req.from_,
            "q_to": req.to,
            "tool_to": req.to_tool,
            "via": req.via,
            "via_tool": req.via_tool,
            "method": req.method,
            "payload_kg": req.payload_kg,
            "verify": req.verify,
            "grid_points": req.grid_points,
            "voltage_headroom": req.voltage_headroom,
            "current_headroom": req.current_headroom,
            "path_shape": req.path_shape,
        }
        t0 = time.perf_counter()
        body, plan_s = await st().pool.run_timed(
            planning.trajectory_answer,
            robot,
            files,
            digest_of(files),
            st().scratch,
            params,
            req.samples,
        )
        return Response(body, media_type="application/json", headers=_timing(plan_s, t0))

    @app.post("/v1/route", tags=["synchronous"], summary="plan one vehicle route")
    async def route(req: RouteRequest, _t: Authorized) -> Response:
        """Like ``planner route``: plan with OMPL, time from the vehicle's limits, verify by
        simulation. The answer is ``planner route --json``'s document."""
        files: dict[str, bytes] = {}
        try:
            site = await run_in_threadpool(
                stage_site_refs, req.site, req.terrain, cfg.data_root, files
            )
            vehicle = await run_in_threadpool(
                stage_machine, req.vehicle, cfg.data_root, files, "vehicle"
            )
        except InputError as exc:
            return _error(400, str(exc))
        site_map = site.map
        assert site_map is not None  # RouteRequest.site is required
        options = {
            "towing": req.towing,
            "comms": req.comms,
            "payload_kg": req.payload_kg,
            "margin_m": req.margin_m,
            "time_budget_s": req.time_budget_s,
            "max_iterations": req.iterations,
            "seed": req.seed,
        }
        p0, p1 = req.from_, req.to
        t0 = time.perf_counter()
        body, plan_s = await st().pool.run_timed(
            planning.route_answer,
            files,
            digest_of(files),
            st().scratch,
            site_map,
            site.terrain,
            vehicle,
            (p0.lon_deg, p0.lat_deg, p0.heading_deg),
            (p1.lon_deg, p1.lat_deg, p1.heading_deg),
            options,
        )
        return Response(body, media_type="application/json", headers=_timing(plan_s, t0))

    async def _staged(request: Request) -> Staged:
        body = await request.body()
        ctype = request.headers.get("content-type", "")
        # reads the referenced files (a DEM can be large): off the event loop
        return await run_in_threadpool(stage_mission, body, ctype, cfg.data_root)

    @app.post(
        "/v1/check", tags=["synchronous"], summary="validate a mission", openapi_extra=_MISSION_BODY
    )
    async def check(request: Request, _t: Authorized) -> JSONResponse:
        """What ``planner check`` checks (schema, site, points, machines), without planning."""
        try:
            staged = await _staged(request)
        except InputError as exc:
            return _error(400, str(exc))
        result = await st().pool.run(
            planning.check_mission, staged.files, staged.digest, st().scratch
        )
        return JSONResponse(result)

    @app.get("/v1/models/{name:path}", tags=["synchronous"], summary="a machine description")
    async def model(
        name: str,
        _t: Authorized,
        full: Annotated[bool, Query(description="every field with its source")] = False,
    ) -> Response:
        """``planner model NAME --json [--full]``: a bundled name or a model file in the data
        root."""
        files: dict[str, bytes] = {}
        try:
            ref = stage_machine(name, cfg.data_root, files, "name")
        except PathRefused as exc:
            return _error(404 if "no such file" in exc.message else 400, str(exc))
        except InputError as exc:  # a model file that is not YAML
            return _error(422, str(exc))
        try:
            body = await st().pool.run(
                planning.model_answer, ref, files, digest_of(files), st().scratch, full
            )
        except WorkerError as exc:
            if exc.kind == "input" and "no such model" in str(exc):
                return _error(404, str(exc))
            raise
        return Response(body, media_type="application/json")

    # ------------------------------------------------------------------ jobs

    @app.post(
        "/v1/missions",
        tags=["jobs"],
        summary="submit a mission (202 and a job)",
        status_code=202,
        openapi_extra=_MISSION_BODY,
    )
    async def submit(
        request: Request,
        _t: Authorized,
        reuse: Annotated[
            bool, Query(description="answer an identical document from its stored result")
        ] = True,
    ) -> JSONResponse:
        """Accept a mission: 202 with the job (``Location``: the job). An identical document
        already queued, running or done is answered with that job (200, ``reused: true``)
        unless ``reuse=false``. 422 when the document is not a valid mission."""
        try:
            staged = await _staged(request)
        except InputError as exc:
            return _error(400, str(exc))
        await st().pool.run(planning.validate_mission, staged.files, staged.digest, st().scratch)
        loop = asyncio.get_running_loop()
        job, new = await loop.run_in_executor(
            None, st().store.submit, staged.files, staged.digest, staged.name, cfg.max_queue, reuse
        )
        if new:
            st().runner.wake()
        doc = {**job.to_json(), "reused": not new}
        return JSONResponse(
            doc,
            202 if new or job.state not in FINISHED else 200,
            headers={"Location": f"/v1/jobs/{job.id}"},
        )

    def _job_or_404(job_id: str) -> Job:
        job = st().store.get(job_id) if _JOB_ID.match(job_id) else None
        if job is None:
            raise StarletteHTTPException(404, f"no job {job_id!r}")
        return job

    @app.get("/v1/jobs", tags=["jobs"], summary="the jobs, newest first")
    async def jobs(
        _t: Authorized,
        state_: Annotated[
            Literal["queued", "running", "done", "failed", "cancelled"] | None,
            Query(alias="state"),
        ] = None,
        limit: Annotated[int, Query(ge=1, le=1000)] = 100,
    ) -> dict[str, list[dict[str, JsonValue]]]:
        """Every job (or those in ``state``) with its state, progress and error."""
        return {"jobs": [j.to_json() for j in st().store.list_jobs(limit, state_)]}

    @app.get("/v1/jobs/{job_id}", tags=["jobs"], summary="one job")
    async def job(job_id: str, _t: Authorized) -> dict[str, JsonValue]:
        """State (queued, running, done, failed, cancelled), progress (0..1), stage, error; once
        done: feasible, verified, total duration, binding constraint and the result files."""
        j = _job_or_404(job_id)
        doc = j.to_json()
        if j.state == "done":
            base = f"/v1/jobs/{j.id}"
            doc["files"] = {
                "plan.json": f"{base}/plan.json",
                "plan.geojson": f"{base}/plan.geojson",
                "report.html": f"{base}/report.html",
                "trajectories": f"{base}/trajectories/",
            }
        return doc

    @app.delete("/v1/jobs/{job_id}", tags=["jobs"], summary="cancel a job")
    async def cancel(job_id: str, _t: Authorized) -> dict[str, JsonValue]:
        """Cancel a queued or running job (its worker is stopped); 409 once it has finished."""
        _job_or_404(job_id)
        out = st().store.cancel(job_id)
        assert out is not None  # checked above; jobs are never deleted
        before, j = out
        if before in FINISHED:
            raise StarletteHTTPException(409, f"job {job_id} has already finished ({before})")
        st().runner.cancel(job_id)
        return j.to_json()

    def _result_file(job_id: str, rel: str) -> Path:
        j = _job_or_404(job_id)
        if j.state != "done":
            why = f": {j.error}" if j.error else ""
            raise StarletteHTTPException(409, f"job {job_id} is {j.state}, it has no result{why}")
        path = st().store.result_dir(job_id) / "out" / rel
        if not path.is_file():
            raise StarletteHTTPException(404, f"job {job_id} has no {rel}")
        return path

    @app.get("/v1/jobs/{job_id}/plan.json", tags=["jobs"], summary="the plan (plan.json)")
    async def plan_json(job_id: str, _t: Authorized) -> FileResponse:
        """The same ``plan.json`` as ``planner plan`` writes."""
        return FileResponse(_result_file(job_id, "plan.json"), media_type="application/json")

    @app.get("/v1/jobs/{job_id}/plan.geojson", tags=["jobs"], summary="the plan on the map")
    async def plan_geojson(job_id: str, _t: Authorized) -> FileResponse:
        """Base, samples, stops and drive legs as GeoJSON (lon/lat)."""
        return FileResponse(_result_file(job_id, "plan.geojson"), media_type="application/geo+json")

    @app.get("/v1/jobs/{job_id}/report.html", tags=["jobs"], summary="the HTML report")
    async def report(job_id: str, _t: Authorized) -> FileResponse:
        """The self-contained report of ``planner plan``."""
        return FileResponse(_result_file(job_id, "report.html"), media_type="text/html")

    @app.get("/v1/jobs/{job_id}/trajectories/", tags=["jobs"], summary="the trajectory files")
    async def trajectories(job_id: str, _t: Authorized) -> dict[str, list[str]]:
        """The names of the job's trajectory files: CSVs (arm moves and drive legs) and the arm
        moves' ROS 2 JointTrajectory YAML."""
        folder = _result_file(job_id, "plan.json").parent / "trajectories"
        names = (
            sorted(p.name for p in folder.iterdir() if _TRAJ_NAME.match(p.name))
            if folder.is_dir()
            else []
        )
        return {"trajectories": names}

    @app.get("/v1/jobs/{job_id}/trajectories/{name}", tags=["jobs"], summary="one trajectory file")
    async def trajectory_csv(job_id: str, name: str, _t: Authorized) -> FileResponse:
        """One file of ``trajectories/`` (CSV: 1 kHz arm moves, drive legs; ``.ros.yaml``: an
        arm move as a ROS 2 JointTrajectory)."""
        if not _TRAJ_NAME.match(name):
            raise StarletteHTTPException(400, f"{name!r} is not a trajectory file name")
        kind = "application/yaml" if name.endswith(".yaml") else "text/csv"
        return FileResponse(_result_file(job_id, f"trajectories/{name}"), media_type=kind)

    # the guard inside CORS: a preflight carries no token
    guarded: ASGIApp = Guard(app, cfg.token, cfg.max_body_bytes)
    if cfg.cors_origins:
        from starlette.middleware.cors import CORSMiddleware

        guarded = CORSMiddleware(
            guarded,
            allow_origins=cfg.cors_origins,
            allow_methods=["GET", "POST", "DELETE"],
            allow_headers=["Authorization", "Content-Type"],
        )
    return guarded
