"""Checks of user input at the edge: command-line values, input files, output folders.

Every check raises :class:`gdil.errors.CommandLineError` (or its
:class:`~gdil.errors.InputFileError`, which names the file and line) with a
message that names the argument or file and says what to change; ``gdil``'s
``main`` prints it on one line and exits 2. The ``argparse`` types
(:func:`count`, :func:`non_negative`, :func:`seed`, :func:`names`,
:func:`finite`, :func:`non_negative_real`, :func:`positive_real`) raise
``argparse.ArgumentTypeError`` instead, which ``argparse`` prefixes with the
option's name. Subcommands use these checks rather than their own, so every
command refuses bad input the same way.
"""

from __future__ import annotations

import argparse
import json
import math
import tempfile
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from .errors import CommandLineError, InputFileError

#: Seeds are 32-bit unsigned integers (NumPy's generators and the Rust core take them all).
SEED_MAX = 2**32 - 1

__all__ = [
    "SEED_MAX",
    "check_seed_range",
    "count",
    "finite",
    "load_document",
    "names",
    "non_negative",
    "non_negative_real",
    "output_dir",
    "parse_document",
    "positive_real",
    "read_text",
    "seed",
]


# ------------------------------------------------------------ argparse types
def _int(text: str) -> int:
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None


def count(text: str) -> int:
    """``argparse`` type: an integer ≥ 1 (trials, processes, objects…)."""
    n = _int(text)
    if n < 1:
        raise argparse.ArgumentTypeError(f"must be ≥ 1, got {n}")
    return n


def non_negative(text: str) -> int:
    """``argparse`` type: an integer ≥ 0 (retries…)."""
    n = _int(text)
    if n < 0:
        raise argparse.ArgumentTypeError(f"must be ≥ 0, got {n}")
    return n


def seed(text: str) -> int:
    """``argparse`` type: a seed in ``[0, SEED_MAX]``."""
    n = _int(text)
    if not 0 <= n <= SEED_MAX:
        raise argparse.ArgumentTypeError(f"must be in [0, {SEED_MAX}] (2**32 - 1), got {n}")
    return n


def names(valid: Sequence[str], what: str) -> Callable[[str], list[str]]:
    """``argparse`` type: a comma-separated, non-empty subset of ``valid``."""

    def parse(text: str) -> list[str]:
        got = [t.strip() for t in text.split(",") if t.strip()]
        if not got:
            raise argparse.ArgumentTypeError(f"no {what} given; choose from {','.join(valid)}")
        unknown = [t for t in got if t not in valid]
        if unknown:
            raise argparse.ArgumentTypeError(
                f"unknown {what} {','.join(unknown)}; choose from {','.join(valid)}"
            )
        return list(dict.fromkeys(got))

    return parse


def _real(text: str, *, low: float = -math.inf, strict: bool = False) -> float:
    """A finite number ≥ ``low`` (> ``low`` when ``strict``)."""
    try:
        x = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not math.isfinite(x):
        raise argparse.ArgumentTypeError(f"must be a finite number, got {text!r}")
    if x < low or (strict and x == low):
        raise argparse.ArgumentTypeError(f"must be {'>' if strict else '≥'} {low:g}, got {x:g}")
    return x


def finite(text: str) -> float:
    """``argparse`` type: a finite number (heights, offsets…)."""
    return _real(text)


def non_negative_real(text: str) -> float:
    """``argparse`` type: a finite number ≥ 0 (times…)."""
    return _real(text, low=0.0)


def positive_real(text: str) -> float:
    """``argparse`` type: a finite number > 0 (scales…)."""
    return _real(text, low=0.0, strict=True)


def check_seed_range(first: int, n: int, arg: str) -> None:
    """Raise unless the ``n`` seeds ``first, first + 1, …`` all lie in ``[0, SEED_MAX]``."""
    if not 0 <= first or first + n - 1 > SEED_MAX:
        raise CommandLineError(
            f"{arg}: seeds {first}..{first + n - 1} leave [0, {SEED_MAX}]; "
            "lower the first seed or the count"
        )


# -------------------------------------------------------------- input files
def read_text(path: str | Path) -> str:
    """The text of an input file; a missing, unreadable, non-UTF-8 or empty one raises."""
    p = Path(path)
    try:
        data = p.read_bytes()
    except FileNotFoundError:
        raise InputFileError(p, "no such file") from None
    except IsADirectoryError:
        raise InputFileError(p, "is a folder, not a file") from None
    except OSError as exc:
        raise InputFileError(p, f"cannot read it ({exc.strerror or exc})") from None
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = data[: exc.start].count(b"\n") + 1
        raise InputFileError(p, f"not UTF-8 text (byte {exc.start})", line) from None
    if not text.strip():
        raise InputFileError(p, "is empty")
    return text


def load_document(path: str | Path) -> Any:
    """Read a JSON (``.json``) or YAML (any other suffix) file; garbled text names its line.

    YAML needs PyYAML (``pip install 'gdil[ray]'`` or ``pyyaml``); JSON does not.
    """
    p = Path(path)
    return parse_document(p, read_text(p))


def parse_document(path: str | Path, text: str) -> Any:
    """Parse ``text``, read from ``path``, as :func:`load_document` does (errors name the file)."""
    p = Path(path)
    if p.suffix.lower() == ".json":
        try:
            return json.loads(text)
        except json.JSONDecodeError as exc:
            problem = f"not valid JSON: {exc.msg} (column {exc.colno})"
            raise InputFileError(p, problem, exc.lineno) from None
    try:
        import yaml
    except ImportError:
        raise InputFileError(
            p, "reading YAML needs PyYAML: pip install 'gdil[ray]' (or pyyaml), or write it as JSON"
        ) from None
    try:
        return yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None) or getattr(exc, "context_mark", None)
        problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
        context, opened = getattr(exc, "context", None), getattr(exc, "context_mark", None)
        if context and opened is not None and opened is not mark and opened.line != mark.line:
            problem += f" ({context} started on line {opened.line + 1})"  # e.g. an unclosed [
        line = mark.line + 1 if mark is not None else None
        raise InputFileError(p, f"not valid YAML: {problem}", line) from None


# ------------------------------------------------------------ output folders
def output_dir(path: str | Path, arg: str = "--out") -> Path:
    """Create the output folder ``path`` if needed and check that a file can be written there."""
    p = Path(path)
    try:
        p.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryFile(dir=p):
            pass
    except FileExistsError:
        raise CommandLineError(f"{arg} {p}: is a file, not a folder") from None
    except OSError as exc:
        raise CommandLineError(f"{arg} {p}: cannot write there ({exc.strerror or exc})") from None
    return p
