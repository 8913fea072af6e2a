"""Every kernel of dgn_warp.kernels follows MuJoCo Warp's conventions (kernels/__init__.py): parameters grouped
``# Model:``, ``# Inputs:``, ``# Outputs:`` in that order, inputs named ``_in``, outputs ``_out``, model parameters
neither; and the modules never on a tape compile no adjoints."""

import importlib
import inspect
import pkgutil
import re

import pytest
import warp as wp

import dgn_warp.kernels

MODULES = [importlib.import_module(f"dgn_warp.kernels.{m.name}")
           for m in pkgutil.iter_modules(dgn_warp.kernels.__path__)]
KERNELS = [(mod.__name__, name, obj) for mod in MODULES for name, obj in vars(mod).items()
           if isinstance(obj, wp.Kernel) and obj.func.__module__ == mod.__name__]
GROUPS = ("Model", "Inputs", "Outputs")


def _groups(kernel) -> dict[str, list[str]]:
    """Parameter names per ``# Group:`` comment, in source order, from the kernel's signature."""
    src = inspect.getsource(kernel.func)
    start = src.index("(", src.index("def "))
    signature = src[start + 1:src.index("\n):", start)]
    groups, current = {}, None
    for line in signature.splitlines():
        line = line.strip()
        marker = re.fullmatch(r"# (\w+):", line)
        if marker:
            current = marker.group(1)
            groups[current] = []
        elif line and not line.startswith("#"):
            assert current is not None, f"{kernel.key}: parameter before any group comment: {line}"
            groups[current].append(line.split(":")[0].strip())
    return groups


def test_the_kernels_are_found():
    assert len(KERNELS) >= 20


@pytest.mark.parametrize("module,name,kernel", KERNELS, ids=[f"{m.split('.')[-1]}.{n}" for m, n, _ in KERNELS])
def test_kernel_parameters_are_grouped_and_suffixed(module, name, kernel):
    groups = _groups(kernel)
    assert set(groups) <= set(GROUPS) and "Outputs" in groups, f"{name}: groups {list(groups)}"
    assert list(groups) == [g for g in GROUPS if g in groups], f"{name}: groups out of order {list(groups)}"
    params = [p for g in groups.values() for p in g]
    assert params == list(inspect.signature(kernel.func).parameters), f"{name}: every parameter in a group"
    assert all(p.endswith("_out") for p in groups["Outputs"]), f"{name}: outputs {groups['Outputs']}"
    assert all(p.endswith("_in") for p in groups.get("Inputs", [])), f"{name}: inputs {groups['Inputs']}"
    assert not any(p.endswith(("_in", "_out")) for p in groups.get("Model", [])), f"{name}: model {groups['Model']}"


@pytest.mark.parametrize("name", ["annealing", "penetration", "validation", "object_sdf", "contact_queries"])
def test_modules_never_differentiated_compile_no_adjoints(name):
    module = importlib.import_module(f"dgn_warp.kernels.{name}")
    assert wp.get_module(module.__name__).options["enable_backward"] is False
