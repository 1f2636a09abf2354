"""The package's import graph: no cycle between packages and no import from a lower layer to a higher one.

Every import counts, also those inside functions (a lazy import is still a dependency).
"""

import ast
from pathlib import Path

import pytest

PKG = Path(__file__).resolve().parents[1] / "advseg"
# Lowest first. A module may import its own package and any lower layer, never a higher one.
LAYERS = [
    {"config", "provenance", "transforms", "geometry", "stats", "jsonio", "folders", "checkpoint", "streaming", "lazy"},
    {"data", "metrics", "models", "losses", "report", "adaptation"},
    {"sim", "needle"},
    {"inference", "training", "robot"},
    {"evaluation", "explain", "tune", "export", "prediction", "selftrain"},
    {"jobs"},
    {"cli"},
]
LAYER_OF = {name: i for i, names in enumerate(LAYERS) for name in names}


def unit_of(path: Path) -> str:
    rel = path.relative_to(PKG)
    return rel.parts[0] if len(rel.parts) > 1 else rel.stem


def imported_units(path: Path) -> set[str]:
    """First-level advseg units (package or module) imported anywhere in a file."""
    tree = ast.parse(path.read_text())
    pkg_parts = list(path.relative_to(PKG).parent.parts)
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = pkg_parts[: len(pkg_parts) - (node.level - 1)]
                mod = base + (node.module.split(".") if node.module else [])
                if mod:
                    out.add(mod[0])
                else:  # "from . import x" at the top of the package
                    out.update(a.name for a in node.names)
            elif node.module and node.module.split(".")[0] == "advseg":
                parts = node.module.split(".")
                out.add(parts[1] if len(parts) > 1 else node.names[0].name)
        elif isinstance(node, ast.Import):
            for a in node.names:
                parts = a.name.split(".")
                if parts[0] == "advseg" and len(parts) > 1:
                    out.add(parts[1])
    return out


def graph() -> dict[str, set[str]]:
    g: dict[str, set[str]] = {}
    for path in PKG.rglob("*.py"):
        if path.name == "__init__.py" and path.parent == PKG:
            continue
        u = unit_of(path)
        g.setdefault(u, set()).update(v for v in imported_units(path) if v != u)
    return g


def test_every_unit_has_a_layer():
    assert set(graph()) <= set(LAYER_OF), f"give these a layer: {sorted(set(graph()) - set(LAYER_OF))}"


def test_no_upward_import():
    bad = [f"{u} (layer {LAYER_OF[u]}) imports {v} (layer {LAYER_OF[v]})"
           for u, deps in graph().items() for v in deps if LAYER_OF.get(v, -1) >= LAYER_OF[u]]
    assert not bad, "\n".join(sorted(bad))


def test_no_cycle():
    g = graph()
    state: dict[str, int] = {}

    def visit(u: str, stack: list[str]) -> None:
        state[u] = 1
        for v in g.get(u, ()):
            if state.get(v) == 1:
                pytest.fail("import cycle: " + " -> ".join(stack[stack.index(v):] + [v]))
            if not state.get(v):
                visit(v, stack + [v])
        state[u] = 2

    for u in g:
        if not state.get(u):
            visit(u, [u])


def test_the_checker_sees_an_upward_import(tmp_path):
    f = tmp_path / "advseg" / "data" / "x.py"
    f.parent.mkdir(parents=True)
    f.write_text("def f():\n    from ..training.run import train\n    from advseg.cli import entry\n")
    global PKG
    old, PKG = PKG, tmp_path / "advseg"
    try:
        assert imported_units(f) == {"training", "cli"}
    finally:
        PKG = old


def module_of(path: Path) -> str:
    rel = path.relative_to(PKG.parent).with_suffix("")
    parts = rel.parts[:-1] if rel.name == "__init__" else rel.parts
    return ".".join(parts)


def imported_modules(path: Path) -> set[str]:
    """The advseg modules a file imports anywhere (``from pkg import name`` counts ``pkg.name`` when it is a module)."""
    own = module_of(path).split(".")
    pkg = own if path.name == "__init__.py" else own[:-1]
    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom):
            base = (pkg[: len(pkg) - (node.level - 1)] if node.level else [])
            mod = ".".join(base + (node.module.split(".") if node.module else []))
            if not mod.startswith("advseg"):
                continue
            for a in node.names:
                sub = f"{mod}.{a.name}"
                out.add(sub if (PKG.parent / sub.replace(".", "/")).with_suffix(".py").is_file()
                        or (PKG.parent / sub.replace(".", "/")).is_dir() else mod)
        elif isinstance(node, ast.Import):
            out.update(a.name for a in node.names if a.name.startswith("advseg"))
    return out - {module_of(path)}


def module_cycle(g: dict[str, set[str]]) -> list[str] | None:
    state: dict[str, int] = {}

    def visit(u: str, stack: list[str]) -> list[str] | None:
        state[u] = 1
        for v in sorted(g.get(u, ())):
            if state.get(v) == 1:
                return stack[stack.index(v):] + [v]
            if not state.get(v) and (found := visit(v, stack + [v])):
                return found
        state[u] = 2
        return None

    for u in sorted(g):
        if not state.get(u) and (found := visit(u, [u])):
            return found
    return None


def test_no_module_cycle_inside_packages():
    """Module to module, lazy imports included; a package's ``__init__`` re-exporting its modules is not a
    cycle with them (the modules import each other, not the ``__init__``)."""
    g = {module_of(p): imported_modules(p) for p in PKG.rglob("*.py")}
    inits = {module_of(p) for p in PKG.rglob("__init__.py")}
    g = {u: {v for v in vs if v not in inits or not u.startswith(v + ".")} for u, vs in g.items()}
    cycle = module_cycle(g)
    assert cycle is None, "import cycle: " + " -> ".join(cycle)


def test_the_module_checker_finds_a_lazy_cycle():
    assert module_cycle({"a.x": {"a.y"}, "a.y": {"a.z"}, "a.z": {"a.x"}}) == ["a.x", "a.y", "a.z", "a.x"]
    assert module_cycle({"a.x": {"a.y"}, "a.y": set()}) is None


def test_no_library_module_imports_the_cli():
    bad = sorted(module_of(p) for p in PKG.rglob("*.py")
                 if unit_of(p) != "cli" and any(m.startswith("advseg.cli") for m in imported_modules(p)))
    assert not bad, f"library modules importing advseg.cli: {bad}"
