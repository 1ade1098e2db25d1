"""The packages import one way down, and no module imports itself back in a circle.

Layers, bottom up (a module may import its own layer and those below):

=========  ===========================================================
layer      what
=========  ===========================================================
common     base exception, atomic writes, CLI plumbing, worker set-up
features   identification (recording format, SSI, features)
generator  physics, simulator, environments, datasets
models     learning, the CSV diagnosis, the scorecard
top        ``train.py``, ``evaluate.py``, ``study/``, ``benchmarks/`` and
           every package's ``__main__`` (command lines)
=========  ===========================================================

The scripts at the root (``train.py``, ``evaluate.py``) are imported by no
module: what two of them share belongs in a library package.

Function-level imports count as much as module-level ones: they move an
import's time, not its direction.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
LAYERS = ("common", "features", "generator", "models")
"""Library packages, bottom first."""
TOP = len(LAYERS)
"""The layer of applications: scripts, the study, benchmarks, command lines."""


def project_modules(root: Path) -> dict[str, Path]:
    """Dotted module name -> file, for the library packages and the applications."""
    modules: dict[str, Path] = {}
    for folder in (*LAYERS, "study", "benchmarks"):
        for path in sorted((root / folder).rglob("*.py")):
            parts = path.relative_to(root).with_suffix("").parts
            name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
            modules[name] = path
    for path in sorted(root.glob("*.py")):
        modules[path.stem] = path
    return modules


def is_script(module: str, root: Path) -> bool:
    """True for a script at the repository's root (``train``, ``evaluate``)."""
    return "." not in module and (root / f"{module}.py").is_file()


def layer(module: str) -> int:
    """Layer index of a module name (:data:`TOP` for applications)."""
    head = module.split(".")[0]
    if head not in LAYERS or module.split(".")[-1] == "__main__":
        return TOP
    return LAYERS.index(head)


def imports(path: Path, name: str, modules: dict[str, Path]) -> set[str]:
    """Project modules that module ``name`` (file ``path``) imports, anywhere in it."""
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    found: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            targets = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join([*anchor, base] if base else anchor)
            # "from pkg import mod" imports the module pkg.mod; anything else, pkg itself
            targets = [
                f"{base}.{alias.name}" if f"{base}.{alias.name}" in modules else base
                for alias in node.names
            ]
        else:
            continue
        for target in targets:
            while target and target not in modules:  # "import a.b.c" of a package a.b
                target = target.rpartition(".")[0]
            if target and target != name:
                found.add(target)
    return found


def import_graph(root: Path) -> dict[str, set[str]]:
    modules = project_modules(root)
    return {name: imports(path, name, modules) for name, path in modules.items()}


def wrong_way(graph: dict[str, set[str]], root: Path) -> list[str]:
    """``"a -> b"`` for every import of a higher layer (or an application) from below,
    and of a root script from anywhere."""
    return sorted(
        f"{a} -> {b}"
        for a, targets in graph.items()
        for b in targets
        if layer(b) > layer(a) or is_script(b, root)
    )


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Every strongly connected group of two or more modules (Tarjan's algorithm)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph.get(v, ())):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            group = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                group.append(w)
                if w == v:
                    break
            if len(group) > 1:
                found.append(sorted(group))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return found


def test_the_project_imports_one_way_down_without_cycles():
    graph = import_graph(ROOT)
    assert len(graph) > 50  # the whole project was read
    assert wrong_way(graph, ROOT) == []
    assert cycles(graph) == []


def _tree(root: Path, files: dict[str, str]) -> Path:
    for name, text in files.items():
        path = root / name
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)
    return root


@pytest.mark.parametrize(
    ("files", "expected"),
    [
        (
            {"features/__init__.py": "", "features/a.py": "from generator.b import x\n"},
            "features.a -> generator.b",
        ),
        (
            {"models/__init__.py": "", "models/a.py": "def f():\n    import train\n"},
            "models.a -> train",
        ),
        (
            {"generator/__init__.py": "", "generator/a.py": "from generator.__main__ import m\n"},
            "generator.a -> generator.__main__",
        ),
        ({"evaluate.py": "from train import CACHE_DIR\n"}, "evaluate -> train"),
        ({"common/__init__.py": "", "common/a.py": "from . import b\n"}, None),
    ],
)
def test_a_wrong_way_import_is_caught(tmp_path, files, expected):
    files = {"generator/b.py": "", "train.py": "", "generator/__main__.py": "", **files}
    files.setdefault("common/b.py", "")
    graph = import_graph(_tree(tmp_path, files))
    assert wrong_way(graph, tmp_path) == ([] if expected is None else [expected])


def test_a_cycle_is_caught_even_through_a_function_level_import(tmp_path):
    files = {
        "generator/__init__.py": "",
        "generator/dataset.py": "from generator.env import Env\n",
        "generator/env.py": "def f():\n    from generator import dataset\n",
        "generator/other.py": "import generator.env\n",
    }
    graph = import_graph(_tree(tmp_path, files))
    assert cycles(graph) == [["generator.dataset", "generator.env"]]
    assert wrong_way(graph, tmp_path) == []
