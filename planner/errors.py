"""One base exception for the whole package; subclasses carry the failing data.

Every error says what is wrong, where (file, field, joint, constraint) and, where it can, how to
fix it. The CLI turns ``InputError`` into exit code 2 and ``InfeasibleError`` into exit code 1;
nothing a user can cause reaches them as a traceback.
"""

from __future__ import annotations

__all__ = [
    "DatasetError",
    "InfeasibleError",
    "InputError",
    "ModelFileError",
    "PlannerError",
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
