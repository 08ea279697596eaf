"""Old module paths (before the stage layout) as aliases of their new homes.

``import gdil.pipeline`` and friends keep working: each old path is a module
that forwards attribute look-ups to the new modules and warns once, naming
where the name lives now. New code imports from the new paths.
"""

from __future__ import annotations

import importlib
import importlib.abc
import importlib.util
import sys
import types
import warnings

#: old module -> the new modules its names now live in (first match wins).
MOVED: dict[str, tuple[str, ...]] = {
    "gdil.gmm": ("gdil.learn.gmm",),
    "gdil.gmr": ("gdil.learn.gmr",),
    "gdil.dtw": ("gdil.learn.dtw",),
    "gdil.dmp": ("gdil.learn.dmp",),
    "gdil.assets": ("gdil.robot.assets",),
    "gdil.camera": ("gdil.perception.camera", "gdil.sim.camera"),
    "gdil.scene": ("gdil.sim",),
    "gdil.scene.builder": ("gdil.sim.builder",),
    "gdil.scene.objects": ("gdil.sim.objects",),
    "gdil.scene._panda": ("gdil.sim.panda",),
    "gdil.scene.execution": ("gdil.sim.execution",),
    "gdil.scene.look": ("gdil.sim.look",),
    "gdil.scene.ik": ("gdil.sim.ik", "gdil.geometry"),
    "gdil.video": ("gdil.sim.video",),
    "gdil.grasp.camera": ("gdil.sim.camera",),
    "gdil.grasp.evaluate": ("gdil.experiments.grasp_eval",),
    "gdil.tsril": ("gdil.plan.tsril", "gdil.plan.trajectory", "gdil.geometry"),
    "gdil.pipeline": (
        "gdil.plan.loop",
        "gdil.experiments.factory",
        "gdil.experiments.trial",
        "gdil.experiments.demo",
    ),
    "gdil.evaluation": (
        "gdil.experiments.trials",
        "gdil.experiments.variants",
        "gdil.experiments.trial",
    ),
    "gdil.sweep": ("gdil.experiments.sweep", "gdil.experiments.factory"),
    "gdil.metrics": ("gdil.experiments.metrics", "gdil.geometry"),
    "gdil.plots": ("gdil.experiments.plots",),
}


class _MovedModule(types.ModuleType):
    """Forwards attribute look-ups of an old module path to the new modules."""

    def __init__(self, name: str, targets: tuple[str, ...]) -> None:
        super().__init__(name, f"Moved: {name} now lives in {', '.join(targets)}.")
        self.__path__: list[str] = []  # a package, so that old submodule paths resolve
        self._targets = targets
        self._warned = False

    def __getattr__(self, attr: str):
        if attr.startswith("__"):
            raise AttributeError(attr)
        for target in self._targets:
            module = importlib.import_module(target)
            if hasattr(module, attr):
                if not self._warned:
                    self._warned = True
                    warnings.warn(
                        f"{self.__name__} has moved: import {attr} from {target}",
                        DeprecationWarning,
                        stacklevel=2,
                    )
                return getattr(module, attr)
        raise AttributeError(
            f"module {self.__name__!r} has moved to {', '.join(self._targets)}, "
            f"none of which defines {attr!r}"
        )


class _MovedFinder(importlib.abc.MetaPathFinder, importlib.abc.Loader):
    def find_spec(self, fullname, path=None, target=None):
        if fullname not in MOVED:
            return None
        return importlib.util.spec_from_loader(fullname, self)

    def create_module(self, spec):
        return _MovedModule(spec.name, MOVED[spec.name])

    def exec_module(self, module) -> None:
        pass


def install() -> None:
    """Put the alias finder on ``sys.meta_path`` (idempotent)."""
    if not any(isinstance(f, _MovedFinder) for f in sys.meta_path):
        sys.meta_path.insert(0, _MovedFinder())  # before stale folders of old installs


def alias(modules: dict[str, types.ModuleType]) -> None:
    """Register public short paths (``gdil.pso``) as the very modules they name."""
    for name, module in modules.items():
        sys.modules.setdefault(name, module)
