"""The layout rules of docs/architecture.md, checked on the source: imports point down the layer
order, nobody imports another module's private names, there are no import cycles, and no source
file passes 500 lines."""

from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SRC = ROOT / "src"
PACKAGE = SRC / "affectmotion"
MAX_LINES = 500


def layer_table() -> dict[str, int]:
    """``{module prefix: layer}`` from the layer table in docs/architecture.md."""
    text = (ROOT / "docs" / "architecture.md").read_text(encoding="utf-8")
    section = text.split("<!-- layers -->", 2)[1]
    table: dict[str, int] = {}
    for line in section.splitlines():
        row = re.match(r"\|\s*(\d+)\s*\|([^|]+)\|", line)
        if row:
            for name in row.group(2).replace("`", "").split(","):
                table[f"affectmotion.{name.strip().removesuffix('/')}"] = int(row.group(1))
    return table


def module_name(path: Path) -> str:
    parts = path.relative_to(SRC).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def modules() -> dict[str, Path]:
    return {module_name(p): p for p in sorted(PACKAGE.rglob("*.py"))}


def layer_of(module: str, table: dict[str, int]) -> int:
    if module == "affectmotion":
        return 0
    best = max((p for p in table if module == p or module.startswith(p + ".")), key=len, default="")
    assert best, f"{module} is in no layer of docs/architecture.md"
    return table[best]


def imports_of(path: Path, known: dict[str, Path]) -> list[tuple[int, str, list[str]]]:
    """``(line, imported module, names)`` for every affectmotion import anywhere in the file
    (module level, in functions, under TYPE_CHECKING); ``from pkg import submodule`` counts as an
    import of the submodule."""
    this = module_name(path)
    package = this if path.name == "__init__.py" else this.rpartition(".")[0]
    return imports_in(path.read_text(encoding="utf-8"), package, known)


def imports_in(
    source: str, package: str, known: dict[str, Path]
) -> list[tuple[int, str, list[str]]]:
    found = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            found += [(node.lineno, a.name, []) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                up = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join([*up, *([node.module] if node.module else [])])
            for a in node.names:
                sub = f"{base}.{a.name}"
                if sub in known:  # ``from package import module``
                    found.append((node.lineno, sub, []))
                else:
                    found.append((node.lineno, base, [a.name]))
    return [f for f in found if f[1] == "affectmotion" or f[1].startswith("affectmotion.")]


def test_the_layer_table_names_every_package_and_module() -> None:
    table = layer_table()
    assert {"affectmotion.mocap", "affectmotion.model", "affectmotion.cli"} <= set(table)
    for module in modules():
        layer_of(module, table)  # raises for a module the table forgets


def test_imports_only_point_down_the_layer_order() -> None:
    table, known = layer_table(), modules()
    upward = []
    for module, path in known.items():
        own = layer_of(module, table)
        for line, target, _ in imports_of(path, known):
            if layer_of(target, table) > own:
                upward.append(f"{path.relative_to(ROOT)}:{line} imports {target}")
    assert not upward, "imports from a higher layer:\n" + "\n".join(upward)


def test_no_module_imports_another_modules_private_names() -> None:
    known = modules()
    private = []
    for module, path in known.items():
        for line, target, names in imports_of(path, known):
            leaf = target.rpartition(".")[2]
            bad = [n for n in names if n.startswith("_") and not n.endswith("__")]
            if target != module and (bad or (leaf.startswith("_") and leaf != "__init__")):
                private.append(f"{path.relative_to(ROOT)}:{line} imports {target} {bad}")
    assert not private, "private names imported:\n" + "\n".join(private)


def test_there_are_no_import_cycles() -> None:
    known = modules()
    graph = {m: set() for m in known}
    for module, path in known.items():
        for _, target, _ in imports_of(path, known):
            if target in known and target != module:
                graph[module].add(target)
    # Tarjan's strongly connected components; any component of two or more is a cycle
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    cycles: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        for w in graph[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                cycles.append(sorted(component))

    for v in graph:
        if v not in index:
            visit(v)
    assert not cycles, f"import cycles: {cycles}"


@pytest.mark.parametrize("folder", ["src", "tests", "benchmarks"])
def test_no_source_file_passes_500_lines(folder: str) -> None:
    long = {
        str(p.relative_to(ROOT)): n
        for p in sorted((ROOT / folder).rglob("*.py"))
        if (n := len(p.read_text(encoding="utf-8").splitlines())) > MAX_LINES
    }
    assert not long, f"files over {MAX_LINES} lines: {long}"


def test_the_walker_finds_local_relative_and_type_checking_imports() -> None:
    source = (
        "from typing import TYPE_CHECKING\n"
        "if TYPE_CHECKING:\n    from affectmotion.training import TrainingSet\n"
        "def f():\n    from ..generate import sampler\n    import affectmotion.cli.main\n"
        "from .skeleton import _private\n"
    )
    found = {(t, tuple(n)) for _, t, n in imports_in(source, "affectmotion.mocap", modules())}
    assert found == {
        ("affectmotion.training", ("TrainingSet",)),
        ("affectmotion.generate.sampler", ()),
        ("affectmotion.cli.main", ()),
        ("affectmotion.mocap.skeleton", ("_private",)),
    }
    table = layer_table()
    assert layer_of("affectmotion.training", table) > layer_of("affectmotion.mocap.bvh", table)
    assert layer_of("affectmotion.cli.train", table) > layer_of("affectmotion.model.fcrbm", table)
