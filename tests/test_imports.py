"""The package's imports flow one way, from the top, without circles (issue 12).

Stages, lowest first: the foundation (``geometry``, ``errors``, ``_validation``,
``inputs``, ``_core``), then ``bags`` (reading ROS bags), then ``learn``, ``robot``
and ``perception``, then ``grasp``, then ``plan``, then ``sim`` (it implements the
plan's environment protocol), then ``experiments``, then the command line and the
package itself. A module may import its own stage or a lower one, never a higher
one; inside a function it may import only the optional extras.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "python" / "gdil"

#: stage of each top-level module or subpackage of gdil
STAGE = {
    "_core": 0,
    "errors": 0,
    "_validation": 0,
    "inputs": 0,
    "geometry": 0,
    "bags": 0.5,  # ROS bags, tf, JointState: below learn (teaching recordings) and io
    "learn": 1,
    "robot": 2,
    "perception": 2,
    "grasp": 3,
    "plan": 4,
    "sim": 5,
    "experiments": 6,
    "viz": 6,
    "io": 7,
    "cli": 7,
    "__main__": 8,
    "__init__": 8,
    "_compat": 8,
}

#: what may be imported inside a function: the optional extras, matplotlib
#: (figures only), pinocchio (it reads URDFs, 0.5 s to import) and MuJoCo's
#: rendering back ends (chosen at run time)
LAZY_OK = {"ray", "yaml", "imageio", "matplotlib", "mpl_toolkits", "pinocchio", "rosbags", "rerun"}
LAZY_OK_MODULES = {"mujoco.egl", "mujoco.rendering.classic"}
#: the command line imports a subcommand's stack when it runs, so that
#: ``gdil --help`` answers at once
LAZY_GDIL_OK = {"gdil.cli"}


def _modules() -> list[tuple[str, Path]]:
    out = []
    for path in sorted(PACKAGE.rglob("*.py")):
        rel = path.relative_to(PACKAGE).with_suffix("")
        parts = list(rel.parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out.append((".".join(["gdil", *parts]), path))
    return out


def _stage(module: str) -> int:
    parts = module.split(".")
    key = parts[1] if len(parts) > 1 else "__init__"
    return STAGE[key]


def _resolve(module: str, path: Path, node: ast.ImportFrom) -> list[str]:
    if node.level == 0:
        base = node.module or ""
    else:
        pkg = module.split(".") if path.name == "__init__.py" else module.split(".")[:-1]
        pkg = pkg[: len(pkg) - (node.level - 1)]
        base = ".".join([*pkg, node.module] if node.module else pkg)
    names = [base]
    for alias in node.names:  # ``from . import x`` imports the submodule x
        candidate = f"{base}.{alias.name}"
        if base.startswith("gdil") and _is_module(candidate):
            names.append(candidate)
    return names


def _is_module(name: str) -> bool:
    rel = Path(*name.split(".")[1:])
    return (PACKAGE / rel).with_suffix(".py").exists() or (PACKAGE / rel / "__init__.py").exists()


def _imports(module: str, path: Path) -> list[tuple[str, bool]]:
    """(imported module, at top level?) of every import statement of ``path``."""
    tree = ast.parse(path.read_text())
    top = set(map(id, tree.body))
    for node in tree.body:  # imports under a top-level ``if``/``try`` count as top level
        if isinstance(node, (ast.If, ast.Try)):
            top |= {id(n) for n in ast.walk(node)}
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out += [(a.name, id(node) in top) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            out += [(n, id(node) in top) for n in _resolve(module, path, node)]
    return out


MODULES = _modules()


@pytest.mark.parametrize("module,path", MODULES, ids=[m for m, _ in MODULES])
def test_imports_flow_down_the_stages_and_sit_at_the_top(module, path):
    if module == "gdil._compat":
        return  # the aliases of the old module paths point everywhere by design
    for name, at_top in _imports(module, path):
        if name.startswith("gdil"):
            if name == "gdil" or name.startswith("gdil._compat"):
                continue
            assert at_top or module in LAZY_GDIL_OK, (
                f"{module} imports {name} inside a function; import it at the top"
            )
            assert _stage(name) <= _stage(module), (
                f"{module} (stage {_stage(module)}) imports {name} (stage {_stage(name)}): "
                "imports must flow from experiments to plan/sim to the models to geometry"
            )
        elif not at_top:
            root = name.split(".")[0]
            assert root in LAZY_OK or name in LAZY_OK_MODULES, (
                f"{module} imports {name} inside a function; import it at the top"
            )


def test_no_import_circles_between_modules():
    graph = {m: set() for m, _ in MODULES}
    for module, path in MODULES:
        for name, _ in _imports(module, path):
            while name and name not in graph:  # gdil.sim.look.look_pose -> gdil.sim.look
                name = name.rpartition(".")[0]
            if name and name != module and not name.startswith("gdil._compat"):
                if not module.startswith(name + "."):  # a package's own __init__
                    graph[module].add(name)
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(m: str) -> None:
        state[m] = 1
        stack.append(m)
        for n in sorted(graph[m]):
            if state.get(n) == 1:
                cycle = stack[stack.index(n) :] + [n]
                raise AssertionError("import circle: " + " -> ".join(cycle))
            if n not in state:
                visit(n)
        stack.pop()
        state[m] = 2

    for m in sorted(graph):
        if m not in state and m not in ("gdil", "gdil._compat"):
            visit(m)
