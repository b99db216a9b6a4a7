"""The planner as an HTTP service (``planner serve``): FastAPI + uvicorn.

Modules: :mod:`~planner.service.app` (routes, errors, life cycle), :mod:`~planner.service.auth`
(bearer token, body limit), :mod:`~planner.service.paths` (confinement to ``--data-root``),
:mod:`~planner.service.staging` (submitted documents → self-contained input folders),
:mod:`~planner.service.jobs` (the durable SQLite job table), :mod:`~planner.service.workers`
(warm processes, the job dispatcher, Dask) and :mod:`~planner.service.planning`, the one
adapter to the planning library. ``web/`` holds the page served at ``/``.
"""

from planner.service.app import ServiceConfig, create_app

__all__ = ["ServiceConfig", "create_app"]
