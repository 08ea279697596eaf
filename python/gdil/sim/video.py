"""Record a trial as an MP4 from the scene's fixed ``view`` camera.

Needs the optional ``video`` extra (``pip install 'gdil[video]'``: imageio and
the ``imageio-ffmpeg`` binary wheel); nothing is downloaded at run time.
"""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np

from ..errors import GdilError


class VideoUnavailableError(GdilError, ImportError):
    """imageio / imageio-ffmpeg are not installed."""


class Recorder:
    """A frame hook for :class:`gdil.scene.execution.Executor` (``frame_hook``).

    Renders ``camera`` every ``1/fps`` simulated seconds at ``width × height``.
    """

    def __init__(self, model, camera: str, *, fps: int = 15, width: int = 480, height: int = 360):
        try:
            import imageio.v2 as imageio  # noqa: F401
        except ImportError as exc:  # pragma: no cover - depends on the extra
            raise VideoUnavailableError(
                "video output needs the optional extra: pip install 'gdil[video]'"
            ) from exc
        self.camera = camera
        self.fps = int(fps)
        self.renderer = mujoco.Renderer(model, height, width)
        self.frames: list[np.ndarray] = []
        self._next = 0.0

    def __call__(self, data) -> None:
        if data.time + 1e-9 < self._next:
            return
        self._next = data.time + 1.0 / self.fps
        self.renderer.update_scene(data, camera=self.camera)
        self.frames.append(self.renderer.render().copy())

    def write(self, path: str | Path) -> Path:
        """Encode the frames as H.264 MP4 and release the renderer."""
        import imageio.v2 as imageio

        path = Path(path)
        imageio.mimwrite(path, self.frames, fps=self.fps, macro_block_size=8)
        self.renderer.close()
        return path
