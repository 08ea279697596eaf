"""Array coercion shared by the Python front: dtype, ndim and finiteness.

Real numeric input (bool excluded) of any layout is converted to a
C-contiguous float64 array; everything else raises a named error.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from .errors import InvalidInputError, NonFiniteError, ShapeError


def as_float_array(
    name: str,
    x: object,
    *,
    ndim: int | tuple[int, ...] | None = None,
    shape: tuple[int | None, ...] | None = None,
    finite: bool = True,
    min_rows: int = 0,
) -> np.ndarray:
    """Return ``x`` as a C-contiguous float64 array after checking it.

    Args:
        name: argument name used in error messages.
        x: array-like input.
        ndim: accepted number(s) of dimensions.
        shape: expected shape; ``None`` entries match any size.
        finite: reject NaN/inf.
        min_rows: minimum length of the first axis.
    """
    try:
        arr = np.asarray(x)
    except Exception as exc:  # ragged lists and the like
        raise InvalidInputError(f"{name}: cannot be converted to an array ({exc})") from exc
    if arr.dtype.kind not in "iuf":
        raise InvalidInputError(
            f"{name}: must hold real numbers (int or float), got dtype {arr.dtype}"
        )
    # (not ascontiguousarray: it turns 0-D input into 1-D)
    arr = np.asarray(arr, dtype=np.float64, order="C")
    if ndim is not None:
        allowed = (ndim,) if isinstance(ndim, int) else ndim
        if arr.ndim not in allowed:
            want = " or ".join(f"{d}-D" for d in allowed)
            raise ShapeError(f"{name} must be {want}, got shape {arr.shape}")
    if shape is not None:
        if len(shape) != arr.ndim or any(
            s is not None and s != a for s, a in zip(shape, arr.shape, strict=False)
        ):
            want = "(" + ", ".join("n" if s is None else str(s) for s in shape) + ")"
            raise ShapeError(f"{name} must have shape {want}, got {arr.shape}")
    if min_rows and (arr.ndim == 0 or arr.shape[0] < min_rows):
        got = 0 if arr.ndim == 0 else arr.shape[0]
        raise InvalidInputError(f"{name}: needs at least {min_rows} row(s), got {got}")
    if finite and arr.size and not np.isfinite(arr).all():
        bad = int(np.flatnonzero(~np.isfinite(arr.ravel()))[0])
        raise NonFiniteError(
            f"{name} contains a non-finite value (NaN or inf) at flat index {bad}; "
            "clean or drop those samples"
        )
    return arr


def check_random_state(random_state: object) -> int:
    """Turn a ``random_state`` (None or int) into a 64-bit seed for the core."""
    if random_state is None:
        return 0
    if isinstance(random_state, (bool, np.bool_)) or not isinstance(
        random_state, (int, np.integer)
    ):
        raise InvalidInputError(
            f"random_state: must be None or an int, got {type(random_state).__name__}"
        )
    return int(random_state) & 0xFFFF_FFFF_FFFF_FFFF


# ------------------------------------------------------------------ configs
# Every config dataclass of gdil is frozen and checks itself in __post_init__
# with these helpers, so that a bad field raises the same error type
# (InvalidInputError) with the same message shape: "Config.field: must be …, got …".


def _config_error(cfg: object, name: str, rule: str) -> InvalidInputError:
    value = getattr(cfg, name)
    return InvalidInputError(f"{type(cfg).__name__}.{name}: must be {rule}, got {value!r}")


def _is_int(v: object) -> bool:
    return isinstance(v, (int, np.integer)) and not isinstance(v, (bool, np.bool_))


def _is_real(v: object) -> bool:
    return isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(
        v, (bool, np.bool_)
    )


def check_config(
    cfg: object,
    *,
    choices: dict[str, tuple[object, ...]] | None = None,
    positive: tuple[str, ...] = (),
    nonneg: tuple[str, ...] = (),
    finite: tuple[str, ...] = (),
    fraction: tuple[str, ...] = (),
    ints: dict[str, int] | None = None,
    optional: tuple[str, ...] = (),
) -> None:
    """Check a config dataclass; raise :class:`InvalidInputError` on its first bad field.

    Args:
        cfg: the config (its class name prefixes the message).
        choices: ``{field: allowed values}``.
        positive, nonneg, finite: real fields that must be > 0, ≥ 0, finite.
        fraction: real fields in [0, 1].
        ints: ``{field: minimum}`` for integer fields.
        optional: fields that may also be None (then skipped).
    """
    for name, allowed in (choices or {}).items():
        if getattr(cfg, name) not in allowed:
            raise _config_error(cfg, name, f"one of {allowed}")
    rules = (
        (positive, lambda v: v > 0, "a finite number > 0"),
        (nonneg, lambda v: v >= 0, "a finite number ≥ 0"),
        (finite, lambda v: True, "a finite number"),
        (fraction, lambda v: 0 <= v <= 1, "a number in [0, 1]"),
    )
    for names, ok, rule in rules:
        for name in names:
            v = getattr(cfg, name)
            if v is None and name in optional:
                continue
            if not (_is_real(v) and np.isfinite(v) and ok(v)):
                raise _config_error(cfg, name, rule + (" or None" if name in optional else ""))
    for name, low in (ints or {}).items():
        v = getattr(cfg, name)
        if v is None and name in optional:
            continue
        if not (_is_int(v) and v >= low):
            raise _config_error(
                cfg, name, f"an int ≥ {low}" + (" or None" if name in optional else "")
            )


def check_vector(cfg: object, name: str, length: int) -> None:
    """A field holding ``length`` finite numbers (a tuple in a frozen config)."""
    v = getattr(cfg, name)
    if not (
        isinstance(v, (tuple, list, np.ndarray))
        and len(v) == length
        and all(_is_real(x) and np.isfinite(x) for x in v)
    ):
        raise _config_error(cfg, name, f"{length} finite numbers")


class KeywordConfig:
    """Base of the configs whose fields are keyword arguments of a callable.

    A field left at ``None`` keeps the callable's own default, so the config
    holds only what it changes; :meth:`kwargs` gives the arguments to pass.
    Subclasses are frozen dataclasses declared with ``repr=False``.
    """

    def kwargs(self) -> dict[str, object]:
        """The fields that are set, as keyword arguments."""
        return {
            f.name: getattr(self, f.name)
            for f in dataclasses.fields(self)  # type: ignore[arg-type]
            if getattr(self, f.name) is not None
        }

    def __repr__(self) -> str:
        args = ", ".join(f"{k}={v!r}" for k, v in self.kwargs().items())
        return f"{type(self).__name__}({args})"
