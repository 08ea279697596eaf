"""Exceptions raised by gdil.

Every input problem is a :class:`ValueError` subclass that names the argument
and says what to change; the Rust core maps its error enum onto these classes.
"""

from __future__ import annotations


class GdilError(Exception):
    """Base class of every gdil-specific error."""


class InvalidInputError(GdilError, ValueError):
    """An argument is outside its documented domain (wrong dtype, value, size)."""


class ShapeError(InvalidInputError):
    """An array argument has the wrong number of dimensions or the wrong shape."""


class NonFiniteError(InvalidInputError):
    """An array argument holds NaN or infinite values."""


class NumericalError(GdilError, ValueError):
    """Valid input, but the problem is degenerate (e.g. a singular covariance)."""


class NotFittedError(GdilError, AttributeError):
    """A model was used before ``fit``/``imitate``."""


class UnreachedTargetWarning(UserWarning):
    """A solve ended without reaching its target (the result is the best found)."""


class LookPostureWarning(UserWarning):
    """Look-out posture candidates were refused: their IK did not converge in time."""


class CommandLineError(InvalidInputError):
    """A bad command-line argument, input file or output folder.

    The ``gdil`` command prints it as one line (no traceback unless
    ``--debug``) and exits with status 2.
    """


class InputFileError(CommandLineError):
    """An input file that is missing, unreadable, empty or garbled.

    The message starts with ``PATH:`` or ``PATH:LINE:`` (1-based), as compilers
    print it, then says what is wrong.
    """

    def __init__(self, path: object, problem: str, line: int | None = None) -> None:
        self.path = str(path)
        self.line = line
        self.problem = problem
        where = self.path if line is None else f"{self.path}:{line}"
        super().__init__(f"{where}: {problem}")

    def __reduce__(self):  # picklable across worker processes
        return (type(self), (self.path, self.problem, self.line))


__all__ = [
    "CommandLineError",
    "GdilError",
    "InputFileError",
    "InvalidInputError",
    "LookPostureWarning",
    "NonFiniteError",
    "NotFittedError",
    "NumericalError",
    "ShapeError",
    "UnreachedTargetWarning",
]
