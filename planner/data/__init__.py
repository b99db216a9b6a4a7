"""The data the package ships: bundled machine descriptions, configuration and example
missions (with their sites, studies and joint logs), found with :mod:`importlib.resources` so
that they are there in a normal (non-editable) install as in the repository.

In the repository, ``models/``, ``config/`` and ``missions/`` at the top are the files (users
edit and run the examples there: ``planner plan missions/auger_3x3.yaml``); ``planner/data/``
holds relative links to them, which a wheel build replaces by copies. One copy of each file
is kept in git.
"""

from __future__ import annotations

from importlib.resources import files
from pathlib import Path

from planner.errors import InputError, PlannerError

__all__ = [
    "config_file",
    "data_dir",
    "example_mission",
    "example_missions",
    "missions_dir",
    "models_dir",
]


def data_dir() -> Path:
    """The folder of the shipped data (holds ``models/``, ``config/`` and ``missions/``).

    Raises:
        PlannerError: the package is not installed as files (a zip import), so its data
            cannot be handed to the readers that need paths (GDAL, YAML).
    """
    root = files(__name__)
    if not isinstance(root, Path):
        raise PlannerError(
            f"planner's data is not on the file system ({root!r})",
            "install planner as files (pip install), not as a zip archive",
        )
    return root


def models_dir() -> Path:
    """The bundled machine descriptions (``<name>.yaml``)."""
    return data_dir() / "models"


def config_file(name: str) -> Path:
    """A bundled configuration file (``arm_mounts.yaml``)."""
    return data_dir() / "config" / name


def missions_dir() -> Path:
    """The example missions, with ``sites/``, ``studies/`` and ``joint_logs/``."""
    return data_dir() / "missions"


def example_missions() -> list[str]:
    """Names of the example missions (``auger_3x3``, ``trailer_ablation``)."""
    return sorted(p.stem for p in missions_dir().glob("*.yaml"))


def example_mission(name: str) -> Path:
    """The file of example mission ``name`` (``auger_3x3`` or ``auger_3x3.yaml``).

    Raises:
        InputError: no such example.
    """
    path = missions_dir() / f"{name.removesuffix('.yaml')}.yaml"
    if not path.is_file():
        raise InputError(
            f"no example mission {name!r}", f"examples are: {', '.join(example_missions())}"
        )
    return path
