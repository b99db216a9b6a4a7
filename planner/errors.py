"""One base exception for the whole package; subclasses carry the failing data.

Every error says what is wrong, where (file, field, joint, constraint) and, where it can, how to
fix it. The CLI turns ``InputError`` into exit code 2 and ``InfeasibleError`` into exit code 1;
nothing a user can cause reaches them as a traceback.
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = [
    "DatasetError",
    "InfeasibleError",
    "InputError",
    "ModelFileError",
    "PlannerError",
    "Violation",
]


class PlannerError(Exception):
    """Base of every error this package raises on purpose.

    Attributes:
        message: what is wrong.
        hint: how to fix it (may be empty).
        exit_code: the CLI's exit code for this error.
    """

    exit_code: int = 2

    def __init__(self, message: str, hint: str = "") -> None:
        self.message = message
        self.hint = hint
        super().__init__(self.__str__())

    def __str__(self) -> str:
        return f"{self.message} ({self.hint})" if self.hint else self.message


class InputError(PlannerError):
    """Bad input from the user: a file, an argument, a value. Exit code 2."""

    exit_code = 2


class ModelFileError(InputError):
    """A machine description that cannot be read or is not valid.

    Attributes:
        path: the file (or model name) that failed.
        field: dotted path of the failing field inside it ("" for the whole file).
    """

    def __init__(self, path: str, field: str, message: str, hint: str = "") -> None:
        self.path = path
        self.field = field
        where = f"{path}: {field}" if field else path
        super().__init__(f"{where}: {message}", hint)


class DatasetError(InputError):
    """A joint-log data set that is missing a file or holds data that cannot be used.

    Attributes:
        file: the file at fault (the folder when the folder itself is at fault).
    """

    def __init__(self, file: str, message: str, hint: str = "") -> None:
        self.file = file
        super().__init__(f"{file}: {message}", hint)


class InfeasibleError(PlannerError):
    """The input is well formed but no plan satisfies the limits. Exit code 1.

    Attributes:
        constraint: name of the binding constraint (e.g. "voltage", "joint_limit").
        where: which joint, leg, point or time it binds at.
    """

    exit_code = 1

    def __init__(self, constraint: str, where: str, message: str, hint: str = "") -> None:
        self.constraint = constraint
        self.where = where
        super().__init__(f"infeasible: {constraint} at {where}: {message}", hint)


@dataclass(frozen=True)
class Violation:
    """One limit a plan, or the simulation of a plan, did not keep: the one type the trajectory,
    routing and mission stages report failures with (``plan.json`` ``violations``).

    Attributes:
        constraint: what failed (``"voltage"``, ``"tracking"``, ``"clearance"``,
            ``"route:unreachable"``, ``"stop_pose"`` ...).
        where: where it failed (a joint, a leg, a point, a time), for people.
        message: a sentence for the user.
        joint: the joint, for a joint limit ("" for the tool tip or the whole arm; None when
            no joint is concerned).
        time_s: when it happened first, s (None when not a simulated limit).
        value: the worst value reached, in the SI unit of the limit (None when not measured).
        limit: the limit, SI (None when not a numeric limit).
    """

    constraint: str
    where: str
    message: str
    joint: str | None = None
    time_s: float | None = None
    value: float | None = None
    limit: float | None = None

    def to_json(self) -> dict[str, str | float]:
        """Plain-JSON form; the figures that do not apply (None) are left out."""
        out: dict[str, str | float] = {
            "constraint": self.constraint,
            "where": self.where,
            "message": self.message,
        }
        for key, value in (
            ("joint", self.joint),
            ("time_s", self.time_s),
            ("value", self.value),
            ("limit", self.limit),
        ):
            if value is not None:
                out[key] = value
        return out
