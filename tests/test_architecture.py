"""The package's structure, checked: the method knows nothing of the vehicle or the
reproduction, and no module reads another module's private names."""
import ast
import pathlib

import pytest

PKG = pathlib.Path(__file__).resolve().parents[1] / "bptt"
SOLVER = ["problem", "adams", "discrete", "gradient", "optimize", "directions", "steps",
          "result", "lbfgsb", "ilqr", "_ilqr_kernels", "_kernels", "_signatures", "layout",
          "examples", "differences", "controls"]


def _modules():
    return sorted(p for p in PKG.rglob("*.py") if "__pycache__" not in p.parts)


def _imported(tree):
    """(module, names) of every import statement, relative imports kept with their dots."""
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for a in node.names:
                yield a.name, [a.asname or a.name]
        elif isinstance(node, ast.ImportFrom):
            yield "." * node.level + (node.module or ""), [a.name for a in node.names]


@pytest.mark.parametrize("name", SOLVER)
def test_solver_imports_nothing_of_vehicle_or_reproduce(name):
    path = PKG / f"{name}.py"
    if not path.exists():
        pytest.fail(f"solver module {name}.py is missing")
    for mod, names in _imported(ast.parse(path.read_text())):
        words = mod.replace(".", " ").split() + names
        assert "vehicle" not in words and "study" not in words, (name, mod, names)


def test_no_private_names_across_modules():
    bad = []
    for path in _modules():
        tree = ast.parse(path.read_text())
        aliases = set()
        for mod, names in _imported(tree):
            if mod == "__future__":
                continue
            for n in names:
                if n.startswith("_") and not n.startswith("__"):
                    # a private module of the package may be imported; its private names not
                    if not (PKG / f"{n}.py").exists() and not (path.parent / f"{n}.py").exists():
                        bad.append(f"{path.relative_to(PKG)}: from {mod} import {n}")
        for node in ast.walk(tree):
            if isinstance(node, (ast.Import, ast.ImportFrom)):
                for a in node.names:
                    aliases.add(a.asname or a.name.split(".")[0])
        for node in ast.walk(tree):
            if (isinstance(node, ast.Attribute) and node.attr.startswith("_")
                    and not node.attr.startswith("__") and isinstance(node.value, ast.Name)
                    and node.value.id in aliases):
                bad.append(f"{path.relative_to(PKG)}:{node.lineno}: {node.value.id}.{node.attr}")
    assert not bad, "private names read across modules:\n" + "\n".join(bad)
