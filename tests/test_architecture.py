"""The module structure of docs/architecture.md: who may import whom, and no import cycles.

Imports are read from the sources (``ast``), including imports inside functions (lazy imports
are still dependencies); only ``if TYPE_CHECKING:`` blocks are left out.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("testbench", "estimators")


def _modules() -> dict[str, tuple[Path, bool]]:
    out = {}
    for pkg in PACKAGES:
        for f in sorted((ROOT / pkg).rglob("*.py")):
            parts = list(f.relative_to(ROOT).with_suffix("").parts)
            is_pkg = parts[-1] == "__init__"
            out[".".join(parts[:-1] if is_pkg else parts)] = (f, is_pkg)
    return out


def _imports(module: str, path: Path, is_pkg: bool) -> set[str]:
    """Every module name ``module`` imports (absolute; ``from a import b`` gives a and a.b)."""
    found: set[str] = set()

    class Visitor(ast.NodeVisitor):
        def visit_If(self, node: ast.If) -> None:
            if "TYPE_CHECKING" in ast.unparse(node.test):
                for child in node.orelse:
                    self.visit(child)
                return
            self.generic_visit(node)

        def visit_Import(self, node: ast.Import) -> None:
            found.update(a.name for a in node.names)

        def visit_ImportFrom(self, node: ast.ImportFrom) -> None:
            if node.level:
                parts = module.split(".")[: None if is_pkg else -1]
                parts = parts[: len(parts) - node.level + 1]
                base = ".".join(parts + ([node.module] if node.module else []))
            else:
                base = node.module or ""
            found.add(base)
            found.update(f"{base}.{a.name}" for a in node.names)

    Visitor().visit(ast.parse(path.read_text(encoding="utf-8")))
    return found


def import_graph() -> dict[str, set[str]]:
    """module -> the package modules it imports (importing a.b.c imports a and a.b too)."""
    mods = _modules()
    graph = {}
    for mod, (path, is_pkg) in mods.items():
        deps = set()
        for name in _imports(mod, path, is_pkg):
            parts = name.split(".")
            for k in range(1, len(parts) + 1):
                dep = ".".join(parts[:k])
                if dep in mods and dep != mod and not mod.startswith(dep + "."):
                    deps.add(dep)
        graph[mod] = deps
    return graph


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    out: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in graph[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


GRAPH = import_graph()


def _reach(start: str) -> set[str]:
    seen, todo = set(), [start]
    while todo:
        for dep in GRAPH[todo.pop()]:
            if dep not in seen:
                seen.add(dep)
                todo.append(dep)
    return seen


def test_the_cycle_finder_finds_a_planted_cycle():
    g = {"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}, "e": set()}
    assert cycles(g) == [["a", "b", "c"]]
    assert "testbench.rundir" in GRAPH["testbench.report.finish"]  # lazy and relative imports read


def test_no_import_cycles():
    assert cycles(GRAPH) == []


@pytest.mark.parametrize("module", sorted(m for m in GRAPH if m.startswith("testbench.report")))
def test_the_report_depends_on_neither_campaign_nor_runner(module):
    bad = {d for d in _reach(module) if d.startswith(("testbench.campaign", "testbench.cli.run", "testbench.sim.loop"))}
    assert not bad, f"{module} imports {sorted(bad)}"


@pytest.mark.parametrize("module", sorted(m for m in GRAPH if m.startswith("testbench.campaign")))
def test_the_campaign_does_not_import_the_report(module):
    bad = {d for d in _reach(module) if d.startswith(("testbench.report", "testbench.cli.run"))}
    assert not bad, f"{module} imports {sorted(bad)}"


@pytest.mark.parametrize("module", sorted(m for m in GRAPH if m.startswith("estimators")))
def test_estimators_import_nothing_of_the_testbench(module):
    imported = _imports(module, *_modules()[module])
    assert not {n for n in imported if n.split(".")[0] in ("testbench", "fmpy")}


def test_the_comparison_builds_on_the_report():
    """testbench.compare uses the report's statistics, figures, page and JUnit builders: the
    direction the layering test below forbids the other way round is really taken."""
    assert "testbench.report.page" in GRAPH["testbench.compare.page"]
    assert "testbench.report.junit" in GRAPH["testbench.compare.junit"]
    assert "testbench.report.intervals" in GRAPH["testbench.compare.comparison"]


@pytest.mark.parametrize(
    "module",
    sorted(
        m
        for m in GRAPH
        if m.startswith(("testbench.report", "testbench.campaign", "testbench.sim", "testbench.rundir"))
    ),
)
def test_nothing_below_the_comparison_imports_it(module):
    """A run's report, the campaign, the simulation and the run directory know nothing of
    baseline comparisons; only the commands (``testbench.cli``) and ``testbench.mil`` do."""
    bad = {d for d in _reach(module) if d.startswith("testbench.compare")}
    assert not bad, f"{module} imports {sorted(bad)}"


@pytest.mark.parametrize("module", sorted(m for m in GRAPH if m.startswith("testbench.compare")))
def test_the_comparison_depends_on_neither_campaign_nor_runner(module):
    """Like the report, the comparison reads run directories only: no campaign, no loop, no
    command (the commands import it)."""
    forbidden = ("testbench.campaign", "testbench.cli", "testbench.sim.loop", "testbench.mil")
    bad = {d for d in _reach(module) if d.startswith(forbidden)}
    assert not bad, f"{module} imports {sorted(bad)}"


@pytest.mark.parametrize("module", sorted(m for m in GRAPH if m.startswith("testbench.report")))
def test_the_report_does_not_import_the_estimators(module):
    """The report shows a run's methods as the run records them (metadata.json
    ``method_order``, ``method_labels``, ``identified_methods``), not as the estimators
    package defines them."""
    bad = {d for d in _reach(module) if d == "estimators" or d.startswith("estimators.")}
    assert not bad, f"{module} imports {sorted(bad)}"


def _test_module_imports(path: Path) -> set[str]:
    """Top-level names of the modules ``path`` imports (anywhere in the file)."""
    names: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            names |= {a.name.split(".")[0] for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names.add(node.module.split(".")[0])
    return names


def test_the_import_finder_sees_a_test_module_imported_in_a_function(tmp_path):
    planted = tmp_path / "test_x.py"
    planted.write_text("import os\n\ndef test_a():\n    from test_campaign import TINY_CELLS\n")
    assert _test_module_imports(planted) == {"os", "test_campaign"}


def test_no_test_module_imports_another():
    """Shared helpers live in support modules of tests/ (tiny_campaign.py, campaign_toml.py,
    cli_process.py, ...): importing a test module runs its module-level fixtures and tests'
    setup code in another module and hides what is shared."""
    tests = ROOT / "tests"
    found = {
        p.name: sorted(m for m in _test_module_imports(p) if m.startswith("test_") and (tests / f"{m}.py").is_file())
        for p in sorted(tests.glob("*.py"))
    }
    assert {k: v for k, v in found.items() if v} == {}
