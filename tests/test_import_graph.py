"""The import graph of host/ and hil_sim/, read from the source (ast): the CLI on top of the library, each command
group importing only host/cli/common.py and the library, hil_sim below host, no cycle, and every import inside a
function of host/ saying why it is there. Checked on this tree and, to show each check can fail, on synthetic trees."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("host", "hil_sim")
CLI = "host.cli"
CLI_COMMON = "host.cli.common"


def _module_name(root: Path, path: Path) -> str:
    parts = list(path.relative_to(root).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _sources(root: Path) -> dict[str, Path]:
    """Every module of the packages under root: dotted name -> file."""
    return {_module_name(root, path): path for package in PACKAGES for path in sorted((root / package).rglob("*.py"))}


def _resolve(name: str, modules: dict[str, Path]) -> str | None:
    """The module of the tree that `name` (a module or a name in one) is, or lives in; None outside the tree."""
    while name:
        if name in modules:
            return name
        name = name.rpartition(".")[0]
    return None


def _targets(node: ast.Import | ast.ImportFrom, module: str, is_package: bool) -> list[str]:
    """The dotted names an import statement asks for (`from a import b` asks for a.b, which may be a name in a)."""
    if isinstance(node, ast.Import):
        return [alias.name for alias in node.names]
    base = node.module or ""
    if node.level:
        package = module if is_package else module.rpartition(".")[0]
        for _ in range(node.level - 1):
            package = package.rpartition(".")[0]
        base = f"{package}.{base}" if base else package
    return [f"{base}.{alias.name}" for alias in node.names] or [base]


def import_graph(root: Path) -> tuple[dict[str, set[str]], list[tuple[str, int, str]]]:
    """(edges, local): each module's imports of modules in the tree, those inside functions included (importing
    a.b.c is an edge to a.b.c only, not to the packages a and a.b); and every import inside a function of host/ as
    (module, line number, source line)."""
    modules = _sources(root)
    edges: dict[str, set[str]] = {name: set() for name in modules}
    local: list[tuple[str, int, str]] = []
    for name, path in modules.items():
        text = path.read_text()
        lines = text.splitlines()
        tree = ast.parse(text, filename=str(path))
        inside = {
            id(sub)
            for node in ast.walk(tree)
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef))
            for sub in ast.walk(node)
        }
        for node in ast.walk(tree):
            if not isinstance(node, (ast.Import, ast.ImportFrom)):
                continue
            for target in _targets(node, name, path.name == "__init__.py"):
                found = _resolve(target, modules)
                if found is not None:
                    edges[name].add(found)
            if id(node) in inside and name.split(".")[0] == "host":
                local.append((name, node.lineno, lines[node.lineno - 1]))
    return edges, local


def _cycles(edges: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components with more than one module, or a module importing itself (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(edges[v]):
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
            if len(component) > 1 or v in edges[v]:
                found.append(sorted(component))

    for v in sorted(edges):
        if v not in index:
            visit(v)
    return found


def _in_cli(module: str) -> bool:
    return module == CLI or module.startswith(CLI + ".")


def violations(root: Path) -> list[str]:
    """Every broken rule of the import graph under root, one line each (empty: the graph is in order)."""
    edges, local = import_graph(root)
    out = []
    for module, targets in sorted(edges.items()):
        for target in sorted(targets):
            if module.startswith("hil_sim") and target.split(".")[0] == "host":
                out.append(f"{module} imports {target}: hil_sim must not import host")
            elif module.startswith("host") and not _in_cli(module) and _in_cli(target):
                out.append(f"{module} imports {target}: a library module must not import the CLI")
            elif (
                _in_cli(module)
                and module not in (CLI, CLI + ".__main__")
                and _in_cli(target)
                and (target != CLI_COMMON or module == CLI_COMMON)
            ):
                out.append(f"{module} imports {target}: a command group imports only {CLI_COMMON} and the library")
    for component in _cycles(edges):
        out.append(f"import cycle among {', '.join(component)}")
    for module, line, source in local:
        if "#" not in source:
            out.append(f"{module}:{line} imports inside a function without a comment saying why: {source.strip()}")
    return out


def test_the_import_graph_of_this_tree_is_in_order():
    assert violations(ROOT) == []


def test_the_graph_sees_the_cli_package_and_its_groups():
    edges, _ = import_graph(ROOT)
    groups = {m for m in edges[CLI] if m.startswith(CLI + ".")}
    assert {"host.cli.drive", "host.cli.logger", "host.cli.trial", "host.cli.study", "host.cli.common"} <= groups
    assert all(CLI_COMMON in edges[g] for g in groups - {CLI_COMMON})
    assert "host.board_session" in edges["host.cli.drive"] and "host.trial" in edges["host.cli.common"]


CLEAN = {
    "host/__init__.py": "",
    "host/cli/__init__.py": "from host.cli import alpha, beta\nfrom host.cli.common import EXIT\n",
    "host/cli/__main__.py": "from host.cli import main\n",
    "host/cli/common.py": "import argparse\nEXIT = 1\n",
    "host/cli/alpha.py": "from host.cli.common import EXIT\nfrom host import library\n",
    "host/cli/beta.py": "from host.cli import common\nimport host.library\n",
    "host/library.py": "import json\nimport hil_sim\n\n\ndef f():\n    import numba  # numba: heavy\n",
    "host/other.py": "from . import library\n",
    "hil_sim/__init__.py": "",
    "hil_sim/model.py": "import math\n",
}

BROKEN = {
    "a library module imports the CLI": (
        "host/library.py",
        "from host.cli.common import EXIT\n",
        "host.library imports host.cli.common: a library module must not import",
    ),
    "a library module imports the CLI package": (
        "host/other.py",
        "import host.cli\n",
        "host.other imports host.cli: a library module",
    ),
    "one group imports another": (
        "host/cli/alpha.py",
        "from host.cli import beta\n",
        "host.cli.alpha imports host.cli.beta: a command group imports only",
    ),
    "the common module imports a group": (
        "host/cli/common.py",
        "from host.cli.alpha import x\n",
        "host.cli.common imports host.cli.alpha",
    ),
    "hil_sim imports host": (
        "hil_sim/model.py",
        "from host.library import f\n",
        "hil_sim.model imports host.library: hil_sim must not import host",
    ),
    "a cycle through a function-local import": ("hil_sim/__init__.py", "def g():\n    from hil_sim import model  # x\n", None),
    "a cycle": ("host/other.py", "from host import library\n", None),
    "a function-local import without its comment": (
        "host/other.py",
        "def g():\n    import numba\n",
        "host.other:3 imports inside a function without a comment",
    ),
}


def _tree(tmp_path: Path, files: dict[str, str]) -> Path:
    for name, text in files.items():
        (tmp_path / name).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / name).write_text(text)
    return tmp_path


def test_a_clean_synthetic_tree_passes(tmp_path):
    assert violations(_tree(tmp_path, CLEAN)) == []


@pytest.mark.parametrize("case", list(BROKEN))
def test_each_rule_fails_on_a_tree_that_breaks_it(tmp_path, case):
    path, text, expected = BROKEN[case]
    files = dict(CLEAN)
    if case == "a cycle":
        files["hil_sim/model.py"] = "import math\n"
        files["host/library.py"] = "from host import other\n"
        files[path] = text
    elif case == "a cycle through a function-local import":
        files["hil_sim/model.py"] = "import hil_sim\n"
        files[path] = text
    else:
        files[path] = files[path] + text
    found = violations(_tree(tmp_path, files))
    if expected is None:
        assert found and all(line.startswith("import cycle among ") for line in found), found
    else:
        assert any(line.startswith(expected) for line in found), found
        assert all(line.startswith((expected, "import cycle among ")) for line in found), found
