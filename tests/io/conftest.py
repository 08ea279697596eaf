"""Fixtures shared by the io tests: the rendered look and the full method's loop."""

from __future__ import annotations

import _recordings as R
import pytest


@pytest.fixture(scope="module")
def look():
    """The wrist camera at the look-out pose of a seeded scene (tests/io/_recordings.py)."""
    return R.render_look()


@pytest.fixture(scope="module")
def loop():
    """The full method's loop on the Panda (its detector and TS-RIL)."""
    from gdil.experiments.factory import build_gdil

    return build_gdil()
