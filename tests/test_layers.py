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
import re
from collections.abc import Iterator
from pathlib import Path

import pytest

import maglev_gym

PACKAGE = "maglev_gym"
PACKAGE_DIR = Path(maglev_gym.__file__).resolve().parent

LAYERS: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("common", ("common",)),
    ("dynamics", ("dynamics",)),
    # the JAX env is the envs' second backend (envs.make_vector_env(backend="jax") builds it);
    # the vehicle envs (MaglevVehicle-v0) are envs of their own beside MaglevEMS-v0's
    ("envs", ("", "envs", "jax", "vehicle")),
    ("agents", ("agents",)),
    ("evaluation", ("evaluation",)),
    ("leaderboard and stress", ("leaderboard", "stress")),
    ("training", ("training",)),
    ("speed", ("speed",)),
    ("cli", ("cli",)),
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


MODULE_LISTS_EXEMPT = {"cli": "its modules are its subcommands (cli.main.SUBCOMMANDS lists them)"}
"""Packages whose docstring need not name each module, and why."""


def packages() -> list[str]:
    """The top-level subpackages of ``maglev_gym`` (relative names)."""
    return sorted(path.parent.name for path in PACKAGE_DIR.glob("*/__init__.py"))


def docstring(package: str) -> str:
    """The docstring of ``maglev_gym.<package>`` (the package itself for "")."""
    path = PACKAGE_DIR / package / "__init__.py" if package else PACKAGE_DIR / "__init__.py"
    return ast.get_docstring(ast.parse(path.read_text())) or ""


def _layer_index(package: str) -> int:
    return layer_of(f"{PACKAGE}.{package}" if package else PACKAGE)


def may_import(package: str) -> set[str]:
    """The packages a package's docstring says it may import: those named (``name`` or
    ``maglev_gym.name``) in its paragraph that starts with "May import", up to a "never"; "every
    layer below ``X``" names each package below X's layer, "every layer" each package."""
    text = docstring(package)
    start = text.find("May import")
    assert start >= 0, f"maglev_gym.{package}'s docstring has no 'May import' paragraph"
    paragraph = re.split(r"\n\s*\n", text[start:])[0].split("never")[0]
    below = re.search(r"every layer below ``(?:maglev_gym\.)?(\w+)``", paragraph)
    if below:
        return {p for p in packages() if _layer_index(p) < _layer_index(below.group(1))}
    if "every layer" in paragraph:
        return set(packages())
    named = set(re.findall(r"``(?:maglev_gym\.)?(\w+)(?:\.\w+)*``", paragraph))
    return named & set(packages())


def imported_packages(found: list[Import] | None = None) -> dict[str, set[str]]:
    """For each top-level subpackage, the other subpackages its modules import."""
    out: dict[str, set[str]] = {p: set() for p in packages()}
    for i in imports() if found is None else found:
        importer, imported = (name.split(".")[1] if "." in name else ""
                              for name in (i.importer, i.imported))
        if importer in out and imported and importer != imported:
            out[importer].add(imported)
    return out


def test_package_docstrings_state_the_layers() -> None:
    """Each package's docstring names what it may import: only its own layer and those below
    (as ``LAYERS``), and every package it does import."""
    found = imported_packages()
    bad = []
    for package in packages():
        allowed = may_import(package)
        above = sorted(p for p in allowed if _layer_index(p) > _layer_index(package))
        unnamed = sorted(found[package] - allowed - {package})
        if above:
            bad.append(f"maglev_gym.{package}'s docstring allows higher layers {above}")
        if unnamed:
            bad.append(f"maglev_gym.{package} imports {unnamed}, which its docstring's "
                       f"'May import' paragraph does not name")
    assert not bad, "\n".join(bad)


def test_package_docstrings_name_their_modules() -> None:
    """Each package's docstring names each of its public modules (``name``), and the package's
    own docstring each subpackage."""
    missing = [f"maglev_gym (its docstring does not name ``{p}``)" for p in packages()
               if f"``{p}``" not in docstring("")]
    for package in packages():
        if package in MODULE_LISTS_EXEMPT:
            continue
        text = docstring(package)
        for path in sorted((PACKAGE_DIR / package).glob("*.py")):
            name = path.stem
            if not name.startswith("_") and f"``{name}``" not in text:
                missing.append(f"maglev_gym.{package}.{name} (add ``{name}`` to "
                               f"maglev_gym/{package}/__init__.py's docstring)")
    assert not missing, "modules no package docstring names:\n" + "\n".join(missing)


def test_the_docstring_contract_reads_layers_and_phrases(monkeypatch: pytest.MonkeyPatch) -> None:
    """The 'May import' paragraph: named packages, "every layer below", and a "never" clause
    that names forbidden ones."""
    texts = {"envs": "Envs.\n\nMay import: ``maglev_gym.dynamics``, ``common``; never ``cli``.",
             "speed": "Speed.\n\nMay import every layer below ``cli``.",
             "cli": "Cli.\n\nMay import every layer of ``maglev_gym``."}
    monkeypatch.setattr(f"{__name__}.docstring", texts.__getitem__)
    assert may_import("envs") == {"dynamics", "common"}
    assert may_import("speed") == {p for p in packages() if _layer_index(p) < _layer_index("cli")}
    assert may_import("cli") == set(packages())
