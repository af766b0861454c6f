"""The package's imports point one way: down the layers of the README, and no module imports one
that imports it back (however far round, and counting imports inside functions)."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src"
PACKAGE = SRC / "tricopter"

LAYERS: tuple[tuple[str, ...], ...] = (
    ("errors", "units", "_version", "_stdio", "_threads", "_cache", "_lazy", "rotation", "streams"),
    ("_schema", "state"),
    ("params", "outputs"),
    ("dynamics", "sensors", "disturbances", "references", "allocation"),
    ("control", "estimation"),
    ("analysis",),
    ("sim",),
    ("sweep", "sitl", "replay", "experiments"),
    ("tune", "rl", "identify"),
    ("bench",),
    ("cli",),
    ("_entry",),
    ("__main__", "__init__"),
)
"""From the bottom up: a module may import its own part and the parts of lower layers only. The
README's order: command line -> experiments, sweeps -> simulation -> control, estimation ->
dynamics, sensors, disturbances, references -> parameters, state (``analysis`` computes metrics
for the simulation and draws figures of results, so it sits below ``sim``)."""

RANK = {part: i for i, layer in enumerate(LAYERS) for part in layer}


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(SRC).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _modules() -> dict[str, Path]:
    return {_module_name(p): p for p in sorted(PACKAGE.rglob("*.py"))}


def _imports(name: str, path: Path, modules: dict[str, Path]) -> set[str]:
    """The package's modules that ``name`` imports anywhere in its text."""
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    out: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - (node.level - 1)]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            subs = {f"{target}.{a.name}" for a in node.names} & modules.keys()
            out |= subs or ({target} & modules.keys())
        elif isinstance(node, ast.Import):
            out |= {a.name for a in node.names} & modules.keys()
    out.discard(name)
    return out


def _graph() -> dict[str, set[str]]:
    modules = _modules()
    return {name: _imports(name, path, modules) for name, path in modules.items()}


def _part(module: str) -> str:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else "__init__"


def _circles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components of more than one module (Tarjan)."""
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
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                found.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return found


def test_no_import_circles():
    assert _circles(_graph()) == []


def test_every_part_has_a_layer():
    parts = {_part(m) for m in _modules()} - {"presets"}
    assert parts - RANK.keys() == set(), "give every new part of the package its layer in LAYERS"


def test_imports_point_down_the_layers():
    upward = sorted(
        (a, b)
        for a, targets in _graph().items()
        for b in targets
        if _part(a) != _part(b) and RANK[_part(a)] <= RANK[_part(b)]
    )
    assert upward == []


@pytest.mark.parametrize(
    ("graph", "expected"),
    [
        ({"a": {"b"}, "b": {"c"}, "c": set()}, []),
        ({"a": {"b"}, "b": {"a"}}, [["a", "b"]]),
        ({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}, [["a", "b", "c"]]),
    ],
)
def test_the_circle_finder_finds_circles(graph, expected):
    assert _circles(graph) == expected


def test_the_import_reader_sees_imports_inside_functions(tmp_path):
    modules = {"tricopter.x": tmp_path / "x.py", "tricopter.y": tmp_path / "y.py", "tricopter.z.w": tmp_path / "w.py"}
    (tmp_path / "x.py").write_text("def f():\n    from .y import g\n    from .z import w\n")
    assert _imports("tricopter.x", tmp_path / "x.py", modules) == {"tricopter.y", "tricopter.z.w"}
