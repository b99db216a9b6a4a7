"""Error messages about a mission file: one line, naming the file and each field once.

:func:`naming_mission_file` makes every input error raised while a mission is used name the
mission file, unless it already names the file at fault (a site map, a model file). Validation
errors are worded by the one formatter of machine, mission and study files,
:mod:`planner.machines.validation`.
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from planner.errors import DatasetError, InputError, ModelFileError
from planner.mission.inputs import MissionFieldError

__all__ = ["naming_mission_file"]


@contextmanager
def naming_mission_file(file: str | Path) -> Iterator[None]:
    """Re-raise input errors that do not name a file as errors of the mission ``file``.

    Errors that already name their file (a model file, a site map, the mission itself) pass
    unchanged; a :class:`MissionFieldError` becomes ``FILE: field: problem``.
    """
    from planner.mission.overrides import MissionError
    from planner.routing.site import SiteError
    from planner.routing.terrain import TerrainError

    name = str(file)
    try:
        yield
    except MissionError:
        raise
    except MissionFieldError as exc:
        raise MissionError(name, exc.field, exc.problem, exc.hint) from exc
    except (SiteError, TerrainError) as exc:
        if Path(exc.file).exists():
            raise  # the map or raster itself is at fault: named with its problem
        field = "site.map" if isinstance(exc, SiteError) else "site.terrain"
        raise MissionError(name, field, exc.message, exc.hint) from exc
    except (ModelFileError, DatasetError):
        raise  # these name the file at fault
    except InputError as exc:
        if name in exc.message:
            raise
        raise MissionError(name, "", exc.message, exc.hint) from exc
