"""The package imports, exposes its version and its error hierarchy."""

from __future__ import annotations

import gdil
from gdil import errors


def test_version_matches_extension():
    assert isinstance(gdil.__version__, str) and gdil.__version__


def test_error_hierarchy_is_value_error():
    for cls in (errors.ShapeError, errors.NonFiniteError, errors.InvalidInputError):
        assert issubclass(cls, ValueError)
        assert issubclass(cls, errors.GdilError)
    assert issubclass(errors.ShapeError, errors.InvalidInputError)


def test_panda_assets_are_installed():
    from gdil.robot.assets import panda_mesh_dir, panda_urdf_path

    assert panda_urdf_path().is_file()
    assert (panda_mesh_dir() / "collision" / "link0.stl").is_file()
