"""Locating the robot description files that ship in installed packages.

``example-robot-data`` ships data only (no Python module): its files are under
``<site-packages>/cmeel.prefix/share/example-robot-data``. Nothing is ever
downloaded.
"""

from __future__ import annotations

import site
import sys
from functools import cache
from pathlib import Path

from ..errors import GdilError


class AssetNotFoundError(GdilError, FileNotFoundError):
    """A robot description shipped by a PyPI package is not installed."""


def _search_roots() -> list[Path]:
    roots = [Path(p) for p in site.getsitepackages()]
    user = site.getusersitepackages()
    if user:
        roots.append(Path(user))
    roots += [Path(p) for p in sys.path if p.endswith("site-packages")]
    return list(dict.fromkeys(roots))


@cache
def example_robot_data_dir() -> Path:
    """Return the ``robots`` folder of the installed ``example-robot-data``."""
    for root in _search_roots():
        cand = root / "cmeel.prefix" / "share" / "example-robot-data" / "robots"
        if cand.is_dir():
            return cand
    raise AssetNotFoundError(
        "example-robot-data is not installed: `pip install example-robot-data` "
        "(it provides the Franka Panda URDF and meshes)"
    )


def panda_urdf_path() -> Path:
    """Path of the Franka Panda URDF (with the hand) of example-robot-data."""
    path = example_robot_data_dir() / "panda_description" / "urdf" / "panda.urdf"
    if not path.is_file():
        raise AssetNotFoundError(f"the Panda URDF is missing from example-robot-data: {path}")
    return path


def panda_mesh_dir() -> Path:
    """Folder of the Panda's STL collision meshes."""
    return example_robot_data_dir() / "panda_description" / "meshes"
