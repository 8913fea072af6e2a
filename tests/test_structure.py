"""The package's shape: no import cycles (module-level or inside functions), the layers only import downwards
(CLI -> dataset -> pipeline -> stages and the rest, never back up), and no module over 300 lines without a reason
at its top."""

import ast
import os
import re

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
# folder -> the package it is installed as (pyproject.toml's package-dir)
PACKAGES = {"dgn_warp": "dgn_warp", "kernels": "dgn_warp.kernels", "hands": "dgn_warp.hands",
            "stages": "dgn_warp.stages"}
MAX_LINES = 300
REASON = re.compile(r"over 300 lines", re.IGNORECASE)


def _modules() -> dict[str, str]:
    """Installed module name -> file path, for every module of the package."""
    out = {}
    for folder, package in PACKAGES.items():
        base = os.path.join(ROOT, folder)
        for dirpath, dirnames, files in os.walk(base):
            dirnames[:] = [d for d in dirnames if d != "__pycache__" and os.path.isfile(os.path.join(dirpath, d,
                                                                                                     "__init__.py"))]
            rel = os.path.relpath(dirpath, base)
            prefix = package if rel == "." else f"{package}.{rel.replace(os.sep, '.')}"
            for name in files:
                if name.endswith(".py"):
                    out[prefix if name == "__init__.py" else f"{prefix}.{name[:-3]}"] = os.path.join(dirpath, name)
    return out


MODULES = _modules()


def _imports(name: str, path: str) -> set[str]:
    """The package modules ``name`` imports anywhere in its file (top level or inside functions)."""
    tree = ast.parse(open(path).read(), path)
    package = name if path.endswith("__init__.py") else name.rpartition(".")[0]
    found = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.rsplit(".", node.level - 1)[0] if node.level > 1 else package
                module = f"{base}.{node.module}" if node.module else base
            else:
                module = node.module or ""
            targets = [f"{module}.{a.name}" if f"{module}.{a.name}" in MODULES else module for a in node.names]
        else:
            continue
        for t in targets:
            while t and t not in MODULES:  # `import dgn_warp.x.y` of a name: its module
                t = t.rpartition(".")[0]
            if t and t != name:
                found.add(t)
    return found


GRAPH = {name: _imports(name, path) for name, path in MODULES.items()}


def test_the_package_is_found():
    assert {"dgn_warp.cli", "dgn_warp.pipeline.synthesizer", "dgn_warp.kernels.energy", "dgn_warp.stages.writer",
            "dgn_warp.hands.model"} <= set(MODULES)


def test_no_import_cycles():
    state: dict[str, int] = {}  # 1: on the current path, 2: done

    def visit(node, path):
        state[node] = 1
        for nxt in sorted(GRAPH[node]):
            if state.get(nxt) == 1:
                cycle = path[path.index(nxt):] + [nxt]
                pytest.fail("import cycle: " + " -> ".join(cycle))
            if nxt not in state:
                visit(nxt, path + [nxt])
        state[node] = 2

    for node in sorted(GRAPH):
        if node not in state:
            visit(node, [node])


# Layers, top first: a module may import its own layer and those below it, never one above.
LAYERS = (("dgn_warp.cli",), ("dgn_warp.dataset",), ("dgn_warp.pipeline",))


def _layer(name: str) -> int:
    for i, prefixes in enumerate(LAYERS):
        if any(name == p or name.startswith(p + ".") for p in prefixes):
            return i
    return len(LAYERS)  # the stages: energy, annealing, filter, validation, objects, hands, kernels, USD ...


@pytest.mark.parametrize("name", sorted(MODULES))
def test_imports_only_go_down_the_layers(name):
    up = sorted(t for t in GRAPH[name] if _layer(t) < _layer(name))
    assert not up, f"{name} imports a layer above it: {up}"


def test_kernels_import_no_host_orchestration():
    """Kernel modules use only the layout constants they share with the host (pose, GeomType), other kernels and
    Warp."""
    allowed = {"dgn_warp.pose", "dgn_warp.hands"}
    for name, deps in GRAPH.items():
        if name.startswith("dgn_warp.kernels"):
            bad = sorted(d for d in deps if not d.startswith("dgn_warp.kernels") and d not in allowed)
            assert not bad, f"{name} imports {bad}"


@pytest.mark.parametrize("name", sorted(MODULES))
def test_modules_over_300_lines_say_why_at_the_top(name):
    path = MODULES[name]
    lines = open(path).read().count("\n")
    if lines > MAX_LINES:
        doc = ast.get_docstring(ast.parse(open(path).read())) or ""
        head = "\n".join(doc.splitlines()[:8])
        assert REASON.search(head), f"{name}: {lines} lines and no 'over 300 lines' reason at the top of its docstring"
