"""The package's architecture, checked from its source: layers, cycles, module budget.

Layers, lowest first. A module may import from its own layer and the layers below it,
never from a layer above (``docs/architecture.md``). Imports anywhere in a module count:
at the top, inside functions (lazy) and under ``TYPE_CHECKING``.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "olearm"

LAYERS: tuple[tuple[str, ...], ...] = (
    ("errors",),
    ("_files", "_package"),
    ("arm",),
    ("sensors",),
    ("recording",),
    ("calibration",),
    ("estimation",),
    ("mocap",),
    ("simulation",),
    ("stats",),
    ("network",),
    ("live",),
    ("viz",),
    ("bench",),
    ("cli",),
    ("__init__", "__main__"),
)
RANK = {name: rank for rank, names in enumerate(LAYERS) for name in names}


def _module_name(path: Path) -> str:
    parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _imports(path: Path) -> list[tuple[int, str]]:
    """(line, absolute module) of every olearm import in a file."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    me = _module_name(path)
    package = me if path.name == "__init__.py" else me.rpartition(".")[0]
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out += [(node.lineno, a.name) for a in node.names if a.name.startswith("olearm")]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[: len(base) - node.level + 1]
                mod = ".".join([*base, *([node.module] if node.module else [])])
            else:
                mod = node.module or ""
            if mod == "olearm":  # from olearm import x: x may be a subpackage
                out += [(node.lineno, f"olearm.{a.name}") for a in node.names]
            elif mod.startswith("olearm"):
                out.append((node.lineno, mod))
    return out


def _layer(module: str) -> str:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else "__init__"


def _sources() -> list[Path]:
    return sorted(PACKAGE.rglob("*.py"))


def test_every_top_level_part_has_a_layer() -> None:
    tops = {p.stem if p.suffix == ".py" else p.name for p in PACKAGE.iterdir()}
    tops -= {"py.typed", "data", "__pycache__"}
    assert sorted(tops - set(RANK)) == []


def test_no_module_imports_from_a_higher_layer() -> None:
    bad = []
    for path in _sources():
        me = _module_name(path)
        mine = RANK[_layer(me)] if me != "olearm" else RANK["__init__"]
        for line, target in _imports(path):
            theirs = RANK.get(_layer(target))
            assert theirs is not None, f"{path}:{line} imports {target}, which has no layer"
            if theirs > mine:
                bad.append(f"{path.relative_to(PACKAGE.parent)}:{line} ({_layer(me)}) -> {target}")
    assert bad == []


def _graph() -> dict[str, set[str]]:
    modules = {_module_name(p): p for p in _sources()}
    graph: dict[str, set[str]] = {}
    for name, path in modules.items():
        deps = set()
        for _, target in _imports(path):
            # a package import means its __init__; a name imported from a package may be a
            # submodule: take the longest module that exists
            while target not in modules and "." in target:
                target = target.rpartition(".")[0]
            if target != name and target in modules:
                deps.add(target)
        graph[name] = deps
    return graph


def test_no_import_cycles() -> None:
    graph = _graph()
    # package __init__ files only re-export their own submodules, lazily: leave them out,
    # they would close a trivial loop with every submodule that imports a sibling by package
    inits = {_module_name(p) for p in _sources() if p.name == "__init__.py"}
    g = {m: {d for d in ds if d not in inits} for m, ds in graph.items() if m not in inits}
    state: dict[str, int] = {}
    stack: list[str] = []
    cycles: list[list[str]] = []

    def visit(m: str) -> None:
        state[m] = 1
        stack.append(m)
        for d in sorted(g.get(m, ())):
            if state.get(d) == 1:
                cycles.append([*stack[stack.index(d) :], d])
            elif d not in state:
                visit(d)
        stack.pop()
        state[m] = 2

    for m in sorted(g):
        if m not in state:
            visit(m)
    assert cycles == []


def test_at_most_five_top_level_modules() -> None:
    modules = sorted(p.name for p in PACKAGE.glob("*.py"))
    assert len(modules) <= 5, modules


@pytest.mark.parametrize("path", _sources(), ids=lambda p: str(p.relative_to(PACKAGE)))
def test_every_module_declares_all(path: Path) -> None:
    if path.name == "__main__.py":
        return
    tree = ast.parse(path.read_text(encoding="utf-8"))
    names = {
        t.id
        for n in tree.body
        if isinstance(n, ast.Assign)
        for t in n.targets
        if isinstance(t, ast.Name)
    }
    assert "__all__" in names
