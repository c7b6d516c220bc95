"""Errors raised by olearm.

Every problem with user input (files, messages, arrays, names) raises an
:class:`OlearmError` (or a subclass) whose message says what is wrong and where.
"""

from __future__ import annotations

__all__ = [
    "CalibrationError",
    "FormatError",
    "MissingDependencyError",
    "OlearmError",
    "ShapeError",
    "UnknownNameError",
]


class OlearmError(Exception):
    """Base class of every error olearm raises on bad input."""


class FormatError(OlearmError):
    """A file or message does not follow its format.

    Attributes:
        source: file name or stream description.
        line: 1-based line number, or None.
        field: name of the offending field, or None.
    """

    def __init__(
        self, message: str, *, source: str = "", line: int | None = None, field: str | None = None
    ) -> None:
        where = source
        if line is not None:
            where += f" line {line}"
        if field is not None:
            where += f" field '{field}'"
        super().__init__(f"{where.strip()}: {message}" if where.strip() else message)
        self.source = source
        self.line = line
        self.field = field


class ShapeError(OlearmError):
    """An array has the wrong shape.

    Attributes:
        name: name of the argument.
        expected: expected shape description.
        got: actual shape.
    """

    def __init__(self, name: str, expected: str, got: tuple[int, ...]) -> None:
        super().__init__(f"{name}: expected shape {expected}, got {got}")
        self.name = name
        self.expected = expected
        self.got = got


class UnknownNameError(OlearmError):
    """A joint, frame, node or method name is not known.

    Attributes:
        kind: what kind of name ("joint", "frame", ...).
        name: the unknown name.
        known: the names that would have been accepted.
    """

    def __init__(self, kind: str, name: str, known: list[str] | tuple[str, ...]) -> None:
        super().__init__(f"unknown {kind} '{name}'; known: {', '.join(known)}")
        self.kind = kind
        self.name = name
        self.known = tuple(known)


class CalibrationError(OlearmError):
    """A calibration file or session is unusable."""


class MissingDependencyError(OlearmError, ImportError):
    """An optional dependency of the feature in use is not installed.

    Attributes:
        package: the distribution to install.
        extra: the olearm extra that brings it (``pip install "olearm[<extra>]"``).
    """

    def __init__(self, package: str, extra: str, feature: str) -> None:
        super().__init__(
            f"{feature} needs {package}, which is not installed: "
            f'pip install "olearm[{extra}]" (or "olearm[dev]" for everything)'
        )
        self.package = package
        self.extra = extra
