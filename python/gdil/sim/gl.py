"""Headless OpenGL for MuJoCo rendering, whichever of mujoco and gdil is imported first.

MuJoCo picks its OpenGL backend once, when ``mujoco`` is imported, from
``MUJOCO_GL`` (unset: GLFW, which needs a display). ``import gdil`` sets
``MUJOCO_GL=egl`` when there is no display, but that is too late when a user
script imported mujoco first. :func:`ensure_headless_gl` then swaps the GLFW
context class for the EGL one (OSMesa if EGL cannot be loaded) in the module
MuJoCo's renderer reads it from: ``mujoco.gl_context`` (mujoco 3.x) and
``mujoco.rendering.classic.gl_context`` (4.x). A backend the user chose
(``MUJOCO_GL`` set before importing mujoco) is never replaced.

:func:`new_renderer` creates a :class:`mujoco.Renderer` and turns MuJoCo's bare
``gladLoadGL error`` into an error that says what to set.
"""

from __future__ import annotations

import importlib
import os
import sys
from typing import Any

import mujoco

from ..errors import InvalidInputError

#: the module paths where MuJoCo's renderer looks up ``GLContext``, by mujoco version
_GL_MODULES = ("mujoco.gl_context", "mujoco.rendering.classic.gl_context")


class RenderingUnavailableError(InvalidInputError):
    """No OpenGL context could be made for MuJoCo's offscreen renderer."""


def _has_display() -> bool:
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def _headless_context_class() -> Any:
    """EGL's GLContext, else OSMesa's, else ``None`` (PyOpenGL bound to another platform)."""
    platform = os.environ.get("PYOPENGL_PLATFORM", "").lower()
    for backend in ("egl", "osmesa"):
        if platform and platform != backend and "OpenGL" in sys.modules:
            continue  # PyOpenGL is already initialised for another platform
        try:
            return importlib.import_module(f"mujoco.{backend}").GLContext
        except Exception:  # noqa: BLE001 - missing libEGL/libOSMesa: try the next one
            continue
    return None


def ensure_headless_gl() -> bool:
    """Make MuJoCo render headless if it picked GLFW without a display.

    Returns True when MuJoCo's context class was replaced. Does nothing with a
    display or when ``MUJOCO_GL`` was set before mujoco was imported (by the
    user, or by ``import gdil`` when mujoco came after it).
    """
    if _has_display():
        return False
    replaced = False
    for path in _GL_MODULES:
        mod = sys.modules.get(path)
        if mod is None:
            try:
                mod = importlib.import_module(path)
            except ImportError:
                continue
        chosen = getattr(mod, "_MUJOCO_GL", None)
        ctx = getattr(mod, "GLContext", None)
        if chosen not in ("", None) or ctx is None:
            continue  # the user chose a backend, or rendering is disabled
        if not getattr(ctx, "__module__", "").startswith("mujoco.glfw"):
            continue
        headless = _headless_context_class()
        if headless is None:
            continue
        mod.GLContext = headless
        replaced = True
    return replaced


def new_renderer(model: Any, height: int, width: int) -> Any:
    """A :class:`mujoco.Renderer` of ``width`` x ``height``, with a clear error on GL failure."""
    ensure_headless_gl()
    try:
        return mujoco.Renderer(model, height, width)
    except mujoco.FatalError as exc:
        raise RenderingUnavailableError(
            f"MuJoCo could not create an OpenGL context ({exc}). Without a display set "
            "MUJOCO_GL=egl (or osmesa) in the environment before Python starts, or "
            "import gdil before mujoco; Debian packages: libegl1 libopengl0 libegl-mesa0 "
            "libgl1-mesa-dri (EGL) or libosmesa6 (OSMesa)"
        ) from exc


__all__ = ["RenderingUnavailableError", "ensure_headless_gl", "new_renderer"]
