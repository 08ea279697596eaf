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


__all__ = [
    "GdilError",
    "InvalidInputError",
    "NonFiniteError",
    "NotFittedError",
    "NumericalError",
    "ShapeError",
    "UnreachedTargetWarning",
]
