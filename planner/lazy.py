"""Package attributes imported on first use (PEP 562), for the stage packages whose
``__init__`` re-exports heavy modules: importing one light module of a stage must not load the
whole stage (``planner check`` and ``planner --help`` import no solver)."""

from __future__ import annotations

import importlib
from collections.abc import Callable, Mapping

__all__ = ["lazy_attributes"]


def lazy_attributes(package: str, where: Mapping[str, str]) -> Callable[[str], object]:
    """A module ``__getattr__`` for ``package``: ``name`` is read from the submodule
    ``where[name]`` (relative to the package) when first asked for.

    Use: ``__getattr__ = lazy_attributes(__name__, {"load_site": "site"})``, with the same
    names imported under ``if TYPE_CHECKING:`` so that type checkers see them.
    """

    def __getattr__(name: str) -> object:
        module = where.get(name)
        if module is None:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        return getattr(importlib.import_module(f"{package}.{module}"), name)

    return __getattr__
