"""The package's structure, checked on every module of ``bptt`` (the package is walked).

Layering enforced (an arrow points from a layer to what it may import):

    method   bptt/*.py (problem, adams, discrete, optimize, ...)   -> method
    vehicle  bptt/vehicle/                                         -> method, vehicle
    study    bptt/study/                                           -> method, vehicle, study
    shims    bptt/paper.py, bptt/bench.py (``python -m`` entries)  -> study only

and, over all modules: no import circle (every import statement counts, also those inside
functions), and no module reads another module's private names.
"""
import ast
import pathlib

import pytest

PKG = pathlib.Path(__file__).resolve().parents[1] / "bptt"
#: the command-line entry points kept at the top of the package: each imports bptt.study only
SHIMS = {"bptt.paper", "bptt.bench"}
ORDER = {"method": 0, "vehicle": 1, "study": 2}


def _modules():
    """Dotted name -> path of every module of the package."""
    out = {}
    for p in sorted(PKG.rglob("*.py")):
        if "__pycache__" in p.parts:
            continue
        parts = ("bptt",) + p.relative_to(PKG).with_suffix("").parts
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = p
    return out


MODULES = _modules()


def _imported(tree):
    """(module, names, level) of every import statement."""
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for a in node.names:
                yield a.name, [a.asname or a.name], 0
        elif isinstance(node, ast.ImportFrom):
            yield node.module or "", [a.name for a in node.names], node.level


def _targets(name, path):
    """The package's modules that module ``name`` imports (relative imports resolved; an
    imported name that is a submodule counts as that submodule; the parent packages that
    Python initialises on the way are not counted, as every module would import them)."""
    is_pkg = path.name == "__init__.py"
    here = name.split(".") if is_pkg else name.split(".")[:-1]
    found = set()
    for mod, names, level in _imported(ast.parse(path.read_text())):
        if level:
            base = here[:len(here) - (level - 1)]
            full = ".".join(base + ([mod] if mod else []))
        else:
            full = mod
        if not full.startswith("bptt"):
            continue
        hits = [f"{full}.{n}" for n in names if f"{full}.{n}" in MODULES]
        if hits:
            found.update(hits)
            if len(hits) < len(names):      # names read from the package's own namespace
                found.add(full)
        else:
            while full and full not in MODULES:
                full = full.rpartition(".")[0]
            if full:
                found.add(full)
    found.discard(name)
    return found


GRAPH = {name: _targets(name, path) for name, path in MODULES.items()}


def _layer(name):
    parts = name.split(".")
    if name in SHIMS:
        return "shim"
    if len(parts) > 1 and parts[1] in ("vehicle", "study"):
        return parts[1]
    return "method"


def test_the_walk_sees_every_layer():
    layers = {_layer(n) for n in MODULES}
    assert layers == {"method", "vehicle", "study", "shim"}, layers
    assert len(MODULES) >= 40, sorted(MODULES)


def test_resolver_on_known_imports():
    # independent spot checks of the graph the layering test relies on
    assert "bptt.discrete" in GRAPH["bptt.optimize"]
    assert "bptt.vehicle" in GRAPH["bptt.study.case"]
    assert "bptt.study.store" in GRAPH["bptt.study.paper.runner"]
    assert "bptt.study.paper.runner" in GRAPH["bptt.paper"]


@pytest.mark.parametrize("name", sorted(MODULES))
def test_layering(name):
    mine = _layer(name)
    for target in sorted(GRAPH[name]):
        theirs = _layer(target)
        if mine == "shim":
            assert theirs == "study" or target == "bptt", f"{name} imports {target}"
        elif target != "bptt":
            assert theirs != "shim", f"{name} imports the entry shim {target}"
            assert ORDER[theirs] <= ORDER[mine], \
                f"{name} ({mine}) imports {target} ({theirs}): an arrow up the layers"


def _cycles(graph):
    """Every strongly connected component with more than one module (Tarjan)."""
    index, low, stack, on, out = {}, {}, [], set(), []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in graph.get(v, ()):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def test_cycle_search_finds_a_planted_circle():
    g = {"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}
    assert _cycles(g) == [["a", "b", "c"]]
    assert _cycles({"a": {"b"}, "b": set()}) == []


def test_no_import_circle():
    cycles = _cycles(GRAPH)
    assert not cycles, "import circles:\n" + "\n".join(" <-> ".join(c) for c in cycles)


#: private names of another package read on purpose, with the reason
ALLOWED_PRIVATE = {
    "_dispatch.py": ({"ft._get_wrapper_address", "ft._get_jit_address",
                      "Dispatcher._reset_overloads", "Dispatcher._numba_type_"},
                     "numba's type and address look-ups of first-class function arguments, "
                     "kept while the function's overloads are unchanged (numba offers no "
                     "public hook for them)"),
}


def test_no_private_names_across_modules():
    bad = []
    for name, path in MODULES.items():
        tree = ast.parse(path.read_text())
        aliases = set()
        for mod, names, level in _imported(tree):
            if mod == "__future__":
                continue
            for n in names:
                if n.startswith("_") and not n.startswith("__"):
                    # a private module of the package may be imported; its private names not
                    if not any(m.endswith("." + n) for m in MODULES):
                        bad.append(f"{path.relative_to(PKG)}: from {'.' * level}{mod} import {n}")
        for node in ast.walk(tree):
            if isinstance(node, (ast.Import, ast.ImportFrom)):
                for a in node.names:
                    aliases.add(a.asname or a.name.split(".")[0])
        for node in ast.walk(tree):
            if (isinstance(node, ast.Attribute) and node.attr.startswith("_")
                    and not node.attr.startswith("__") and isinstance(node.value, ast.Name)
                    and node.value.id in aliases):
                where = str(path.relative_to(PKG))
                if f"{node.value.id}.{node.attr}" in ALLOWED_PRIVATE.get(where, ((),))[0]:
                    continue
                bad.append(f"{where}:{node.lineno}: {node.value.id}.{node.attr}")
    assert not bad, "private names read across modules:\n" + "\n".join(bad)
