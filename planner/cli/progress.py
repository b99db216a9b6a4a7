"""A rich progress display on stderr for long single commands (``planner plan``, ``demo``).

:class:`StageProgress` is the ``progress`` callback the mission stage calls:
``progress(stage)`` when a stage starts, and ``progress(stage, done, total)`` as work inside a
stage advances (arm moves planned, legs routed), which fills the bar. Each stage change is also
logged at INFO on the ``planner.cli`` logger (shown with ``-v``).
"""

from __future__ import annotations

import logging
import time
from types import TracebackType
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from rich.progress import Progress, TaskID

__all__ = ["StageProgress"]

_log = logging.getLogger("planner.cli")


class StageProgress:
    """Spinner, stage name, bar (when counts are given), count and elapsed time, on stderr.

    Use as a context manager; ``enabled=False`` keeps the logging and draws nothing.
    """

    def __init__(self, title: str, enabled: bool = True) -> None:
        self.title = title
        self.enabled = enabled
        self.stage = ""
        self.stages: list[tuple[str, float]] = []
        self._t0 = time.perf_counter()
        self._bar: Progress | None = None
        self._task: TaskID | None = None

    def __enter__(self) -> StageProgress:
        self._t0 = time.perf_counter()
        if self.enabled:
            from rich.console import Console
            from rich.progress import (
                BarColumn,
                MofNCompleteColumn,
                Progress,
                SpinnerColumn,
                TextColumn,
                TimeElapsedColumn,
            )

            self._bar = Progress(
                SpinnerColumn(),
                TextColumn(f"[bold]{self.title}[/bold] {{task.description}}"),
                BarColumn(),
                MofNCompleteColumn(),
                TimeElapsedColumn(),
                console=Console(stderr=True),
                transient=True,
            )
            self._task = self._bar.add_task("starting", total=None)
            self._bar.start()
        return self

    def __call__(self, stage: str, done: int | None = None, total: int | None = None) -> None:
        if stage != self.stage:
            self.stage = stage
            self.stages.append((stage, time.perf_counter() - self._t0))
            _log.info("%s: %s (%.1f s)", self.title, stage, time.perf_counter() - self._t0)
        if self._bar is not None and self._task is not None:
            self._bar.update(self._task, description=stage, completed=done or 0, total=total)

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        if self._bar is not None:
            self._bar.stop()
            self._bar = None
