"""The import contract: the package's layers, checked over the syntax tree of every module.

Every import counts, at the top of a module or inside a function (a lazy import hides a cycle, it
does not break it), and so does ``importlib.import_module("maglev_gym....")`` with a literal
name, and so does what a module's ``if __name__ == "__main__":`` block imports (a script block
that imports a higher layer is a command, and commands live in ``cli``).
A module may import its own layer and the layers below it, and no two modules may import
each other, directly or through others. A broken contract fails naming each import
(``file:line: importer -> imported``).
"""

from __future__ import annotations

import ast
import dataclasses
from collections.abc import Iterator
from pathlib import Path

import pytest

import maglev_gym

PACKAGE = "maglev_gym"
PACKAGE_DIR = Path(maglev_gym.__file__).resolve().parent

LAYERS: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("common", ("common",)),
    ("dynamics", ("dynamics",)),
    # the JAX env is a second implementation of the env (envs.make_vector_env(backend="jax")
    # builds it, and it builds on envs.core and envs.options); its package's from_scenario reads
    # scenario YAMLs, and its speed script and worked example use the harness: those sit higher
    ("envs", ("", "envs", "jax.env", "jax.ops", "jax.vector")),
    ("agents", ("agents",)),
    # the JAX package's from_scenario reads scenario YAMLs and its worked example (tune_pid)
    # evaluates through the harness; its speed script (bench) times the harness's agents too
    ("evaluation", ("evaluation", "jax", "jax.tune_pid", "jax.bench")),
    ("leaderboard and stress", ("leaderboard", "stress")),
    ("training", ("training",)),
    ("speed", ("speed",)),
    ("cli", ("cli", "demo")),
)
"""The layers from the bottom, each a list of module prefixes relative to ``maglev_gym`` ("" is
the package itself); a module belongs to the layer of its longest matching prefix."""


@dataclasses.dataclass(frozen=True)
class Import:
    """One import of a ``maglev_gym`` module by another."""

    importer: str
    imported: str
    path: Path
    line: int

    def __str__(self) -> str:
        where = self.path.relative_to(PACKAGE_DIR.parent)
        return f"{where}:{self.line}: {self.importer} -> {self.imported}"


def modules() -> dict[str, Path]:
    """Every module of the package by its dotted name (a package by its own name)."""
    found = {}
    for path in sorted(PACKAGE_DIR.rglob("*.py")):
        parts = list(path.relative_to(PACKAGE_DIR.parent).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts.pop()
        found[".".join(parts)] = path
    return found


def _module_of(name: str, known: dict[str, Path]) -> str | None:
    """The module a dotted name lies in (``a.b.func`` -> ``a.b``), None outside the package."""
    while name and name not in known:
        name = name.rpartition(".")[0]
    return name or None


def _named(node: ast.AST, package: str) -> Iterator[str]:
    """The dotted names an AST node imports: import statements (relative ones resolved) and
    ``import_module`` calls with a literal name."""
    if isinstance(node, ast.Import):
        yield from (alias.name for alias in node.names)
    elif isinstance(node, ast.ImportFrom):
        base = node.module or ""
        if node.level:
            parts = package.split(".")[:len(package.split(".")) - node.level + 1]
            base = ".".join([*parts, base] if base else parts)
        for alias in node.names:  # ``from a import b`` imports module a.b if there is one
            yield f"{base}.{alias.name}"
    elif isinstance(node, ast.Call) and node.args and isinstance(node.args[0], ast.Constant):
        func = node.func
        called = func.attr if isinstance(func, ast.Attribute) else getattr(func, "id", None)
        if called in ("import_module", "__import__") and isinstance(node.args[0].value, str):
            yield node.args[0].value


def imports(known: dict[str, Path] | None = None) -> list[Import]:
    """Every import of one package module by another, wherever in the module it stands."""
    known = modules() if known is None else known
    found = set()
    for name, path in known.items():
        package = name if path.name == "__init__.py" else name.rpartition(".")[0]
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            for target in _named(node, package):
                if target != PACKAGE and not target.startswith(PACKAGE + "."):
                    continue
                imported = _module_of(target, known)
                if imported is not None and imported != name:
                    found.add(Import(name, imported, path, getattr(node, "lineno", 0)))
    return sorted(found, key=lambda i: (i.importer, i.imported, i.line))


def layer_of(module: str) -> int:
    """The index in ``LAYERS`` of a module's layer (its longest matching prefix)."""
    relative = module.removeprefix(PACKAGE).removeprefix(".")
    best, best_len = -1, -1
    for index, (_, prefixes) in enumerate(LAYERS):
        for prefix in prefixes:
            matches = relative == prefix or (prefix == "" or relative.startswith(prefix + "."))
            if matches and len(prefix) > best_len:
                best, best_len = index, len(prefix)
    if best < 0:
        raise AssertionError(f"{module} is in no layer; add it to LAYERS in {__file__}")
    return best


def upward(found: list[Import]) -> list[str]:
    """The imports of a higher layer by a lower one, each with both layers named."""
    return [f"{i}  ({LAYERS[layer_of(i.importer)][0]} imports {LAYERS[layer_of(i.imported)][0]})"
            for i in found if layer_of(i.imported) > layer_of(i.importer)]


def cycles(found: list[Import]) -> list[list[str]]:
    """The import cycles: each strongly connected group of two or more modules (Tarjan)."""
    graph: dict[str, set[str]] = {}
    for i in found:
        graph.setdefault(i.importer, set()).add(i.imported)
        graph.setdefault(i.imported, set())
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    groups: list[list[str]] = []

    def visit(node: str) -> None:
        index[node] = low[node] = len(index)
        stack.append(node)
        on_stack.add(node)
        for nxt in sorted(graph[node]):
            if nxt not in index:
                visit(nxt)
                low[node] = min(low[node], low[nxt])
            elif nxt in on_stack:
                low[node] = min(low[node], index[nxt])
        if low[node] == index[node]:
            group = []
            while True:
                member = stack.pop()
                on_stack.discard(member)
                group.append(member)
                if member == node:
                    break
            if len(group) > 1:
                groups.append(sorted(group))

    for node in sorted(graph):
        if node not in index:
            visit(node)
    return groups


def test_every_module_has_a_layer() -> None:
    """Each module of the package is placed in one of the layers."""
    for module in modules():
        layer_of(module)


def test_no_module_imports_a_higher_layer() -> None:
    """The layers contract: a module imports only its own layer and those below it."""
    bad = upward(imports())
    assert not bad, "imports against the layers (" + " < ".join(n for n, _ in LAYERS) + "):\n" + \
        "\n".join(bad)


def test_no_import_cycles() -> None:
    """No module imports itself back through others, function-level imports counted."""
    found = imports()
    groups = cycles(found)
    lines = []
    for group in groups:
        members = set(group)
        lines.append("cycle " + " <-> ".join(group) + ":")
        lines += [f"  {i}" for i in found if i.importer in members and i.imported in members]
    assert not groups, "import cycles:\n" + "\n".join(lines)


def _write(tmp_path: Path, files: dict[str, str]) -> dict[str, Path]:
    known = {}
    for name, text in files.items():
        path = tmp_path / (name.replace(".", "/") + ".py")
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)
        known[name] = path
    return known


def test_the_check_sees_lazy_and_string_imports(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """A function-level import and an ``import_module`` string are found, and a cycle through
    them and an upward import are reported with file and line."""
    monkeypatch.setattr(f"{__name__}.PACKAGE_DIR", tmp_path / PACKAGE)
    known = _write(tmp_path, {
        "maglev_gym.common.a": "import os\n\ndef f():\n    from maglev_gym.envs.b import g\n",
        "maglev_gym.envs.b": "import importlib\n\ndef g():\n"
                             "    importlib.import_module('maglev_gym.common.a')\n",
        "maglev_gym.envs.c": "from . import b\nfrom .b import g\n\nif __name__ == '__main__':\n"
                             "    from maglev_gym.cli import main\n",
        "maglev_gym.cli": "",
    })
    found = imports(known)
    assert [str(i) for i in found] == [
        "maglev_gym/common/a.py:4: maglev_gym.common.a -> maglev_gym.envs.b",
        "maglev_gym/envs/b.py:4: maglev_gym.envs.b -> maglev_gym.common.a",
        "maglev_gym/envs/c.py:5: maglev_gym.envs.c -> maglev_gym.cli",
        "maglev_gym/envs/c.py:1: maglev_gym.envs.c -> maglev_gym.envs.b",
        "maglev_gym/envs/c.py:2: maglev_gym.envs.c -> maglev_gym.envs.b",
    ]
    assert cycles(found) == [["maglev_gym.common.a", "maglev_gym.envs.b"]]
    assert upward(found) == ["maglev_gym/common/a.py:4: maglev_gym.common.a -> maglev_gym.envs.b  "
                             "(common imports envs)",
                             "maglev_gym/envs/c.py:5: maglev_gym.envs.c -> maglev_gym.cli  "
                             "(envs imports cli)"]
