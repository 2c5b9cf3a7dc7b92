"""The architecture as the code states it: imports flow one way (reference <- engines <-
comparisons <- crashval's API and command), no import cycle (deferred imports included),
no module reaching into another's private names, and a command that only parses."""

import ast
import sys
from pathlib import Path

import pytest
from conftest import ROOT

PACKAGES = {"crashval": ROOT / "crashval", "crashval.reference": ROOT / "reference",
            "crashval.engines": ROOT / "engines", "crashval.comparisons": ROOT / "comparisons"}


def _modules() -> dict[str, Path]:
    out = {}
    for package, folder in PACKAGES.items():
        for path in folder.rglob("*.py"):
            parts = path.relative_to(folder).with_suffix("").parts
            name = ".".join((package,) + (parts[:-1] if parts[-1] == "__init__" else parts))
            out[name] = path
    return out


MODULES = _modules()


def _imports(name: str, path: Path) -> list[tuple[str, list[str], bool]]:
    """(imported module, names taken from it, deferred) for each import in the module,
    resolved to crashval's module names; `names` empty for `import x`."""
    tree = ast.parse(path.read_text())
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    out = []
    top = set(map(id, tree.body))
    for node in ast.walk(tree):
        deferred = id(node) not in top
        if isinstance(node, ast.Import):
            out += [(a.name, [], deferred) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = package.split(".")
                anchor = anchor[:len(anchor) - node.level + 1]
                base = ".".join(anchor + ([base] if base else []))
            for a in node.names:  # `from pkg import module` imports the module
                full = f"{base}.{a.name}"
                out.append((full, [], deferred) if full in MODULES else (base, [a.name], deferred))
    return [(m, names, d) for m, names, d in out if m.split(".")[0] == "crashval"]


GRAPH = {name: _imports(name, path) for name, path in MODULES.items()}
LAYER = {"crashval.reference": 0, "crashval.engines": 1, "crashval.comparisons": 2, "crashval": 3}


def _layer(module: str) -> int:
    return max(v for k, v in LAYER.items() if module == k or module.startswith(k + "."))


def test_imports_flow_one_way():
    backwards = [(m, target) for m, imports in GRAPH.items() for target, _, _ in imports
                 if _layer(target) > _layer(m)]
    assert not backwards


def test_no_import_cycle_deferred_imports_included():
    edges = {m: {t for t, _, _ in imports if t in MODULES and t != m} for m, imports in GRAPH.items()}
    # A package's __init__ importing its own submodules is how it re-exports them; the cycle
    # would be a submodule importing its package's __init__ names back.
    state, cycles = {}, []

    def visit(node, path):
        state[node] = "open"
        for nxt in edges[node]:
            if state.get(nxt) == "open":
                cycles.append(path[path.index(nxt):] + [nxt])
            elif nxt not in state:
                visit(nxt, path + [nxt])
        state[node] = "done"

    sys.setrecursionlimit(10_000)
    for m in edges:
        if m not in state:
            visit(m, [m])
    assert not cycles


def test_no_module_imports_another_modules_private_names():
    private = [(m, target, n) for m, imports in GRAPH.items() for target, names, _ in imports
               for n in names if n.startswith("_") and n != "__version__"]
    assert not private


@pytest.mark.parametrize("module", [m for m in MODULES if m.startswith("crashval.reference")])
def test_the_reference_imports_nothing_of_ours(module):
    assert all(t.startswith("crashval.reference") for t, _, _ in GRAPH[module])


@pytest.mark.parametrize("module", ["crashval.cli", "crashval.cli_commands"])
def test_the_command_only_parses_and_dispatches(module):
    # Everything it calls is crashval's API or a printing helper; it stays short.
    text = MODULES[module].read_text()
    assert len(text.splitlines()) < 250
    assert not any(t.startswith(("crashval.engines.", "crashval.comparisons.verify", "crashval.comparisons.sweep."))
                   for t, _, _ in GRAPH[module])


def test_the_entry_point_imports_nothing_heavy_before_its_ctrl_c_guard():
    # Its module-level imports are the standard library's; crashval's come inside main.
    assert not [t for t, _, deferred in GRAPH["crashval.cli"] if not deferred]
    assert not GRAPH["crashval"]  # the package's names load on first use
