"""The package's layout rules, checked on its source: no import cycle among etruck_opt modules
(function-level imports count), no private name imported from another module, thin `__init__`s,
and no heavy dependency imported when the CLI or the registries are loaded."""
from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import networkx as nx

PKG = Path(__file__).resolve().parents[1] / "etruck_opt"


def _modules() -> dict[str, tuple[Path, bool]]:
    out = {}
    for p in PKG.rglob("*.py"):
        parts = list(p.relative_to(PKG.parent).with_suffix("").parts)
        is_pkg = parts[-1] == "__init__"
        out[".".join(parts[:-1] if is_pkg else parts)] = (p, is_pkg)
    return out


def _imports(name: str, path: Path, is_pkg: bool, mods: dict) -> list[tuple[str, str | None]]:
    """(imported module, imported name) pairs of one module, at any depth of its code."""
    base = name.split(".") if is_pkg else name.split(".")[:-1]
    found = []
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom):
            mod = ".".join(base[: len(base) - node.level + 1] + ([node.module] if node.module else [])) \
                if node.level else (node.module or "")
            if mod.split(".")[0] != "etruck_opt":
                continue
            for a in node.names:
                full = f"{mod}.{a.name}"
                found.append((full, None) if full in mods else (mod, a.name))
        elif isinstance(node, ast.Import):
            found += [(a.name, None) for a in node.names if a.name.split(".")[0] == "etruck_opt"]
    return found


def _graph() -> tuple[nx.DiGraph, list[tuple[str, str, str]]]:
    mods = _modules()
    g, private = nx.DiGraph(), []
    for name, (path, is_pkg) in mods.items():
        g.add_node(name)
        for target, attr in _imports(name, path, is_pkg, mods):
            while target and target not in mods:
                target = target.rpartition(".")[0]
            if attr and attr.startswith("_") and not attr.startswith("__"):
                private.append((name, target, attr))
            if target and target != name and not name.startswith(target + "."):
                g.add_edge(name, target)
    return g, private


def test_the_import_graph_has_no_cycle():
    g, _ = _graph()
    assert g.number_of_nodes() > 50
    cycles = [sorted(c) for c in nx.strongly_connected_components(g) if len(c) > 1]
    assert cycles == []


def test_no_private_name_is_imported_from_another_module():
    _, private = _graph()
    assert private == []


def test_init_modules_only_re_export():
    for path in PKG.rglob("__init__.py"):
        tree = ast.parse(path.read_text())
        body = [n for n in tree.body if not (isinstance(n, ast.Expr) and isinstance(n.value, ast.Constant))]
        allowed = (ast.Import, ast.ImportFrom, ast.Assign)
        assert all(isinstance(n, allowed) for n in body), path


def test_the_cli_and_the_registries_load_no_heavy_dependency():
    code = ("import sys; from etruck_opt.cli import build_parser; build_parser();"
            "from etruck_opt.policies.registry import policy_names; policy_names();"
            "from etruck_opt.solvers import method_names; method_names();"
            "print(sorted(m for m in ('torch', 'pyomo', 'ortools', 'cvxpy', 'highspy', 'ray') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"
