"""Lines of the hand-written input readers of a source tree (issue 22: "at most half").

    python benchmarks/reader_lines.py TREE [BASE]

``TREE`` (and ``BASE``, e.g. a git worktree of 42b4f40) is the root of a checkout. The script
parses ``TREE/testbench/**/*.py`` with :mod:`ast` and :mod:`tokenize`, runs nothing, and prints
per module the functions it counts with their code lines, the declarations apart, the totals
and, with ``BASE``, the ratio TREE / BASE.

The rule (the same for every tree):

* **Entry points** are the functions the rest of the product calls to read an input file, by
  name (:data:`ENTRIES`: campaign file, scenario files, criteria, signal maps, sensor specs,
  estimator FMU tables, plug-in tables, search spaces, tracking and recorded scenarios,
  interference parameters, the TOML decoder); those the tree defines are used.
* **A reader** is an entry point and every function or method of ``testbench/`` it reaches: a
  name used in a reader's body (``f(...)``, a function passed as a value, ``Class.method``,
  ``self.method``, ``cls.method``), resolved in its own module, then through the module's
  ``from ... import``. Using a class reaches what runs when it is built or validated: its
  ``__init__``, ``__post_init__`` and pydantic validators (methods under a decorator whose name
  ends in ``validator``), and the names its body's field declarations use (so a field type
  ``Annotated[float, AfterValidator(_factor)]`` reaches ``_factor``). A module-level alias
  (``_Factor = Annotated[...]``) reaches the names of its value.
* **Code lines** are the physical lines of a reader that hold a token other than a comment or
  a line break, less its docstring. ``statements`` (format-independent) counts the statements.
* **Declarations** are counted apart: the body lines (methods and docstrings left out) of the
  classes readers reach that are pydantic models or dataclasses, and the aliases they reach.
* The generic checking library ``testbench/schema/`` is reported apart as ``library``: it
  checks any table and holds no knowledge of a format.
"""

from __future__ import annotations

import argparse
import ast
import io
import sys
import tokenize
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

#: functions that read an input file, by (qualified) name: the first of each found is an entry
ENTRIES = (
    "load_config",
    "merge_over_default",
    "available_scenarios",
    "load_scenario",
    "parse_scenario",
    "parse_recorded",
    "read_tracking",
    "parse_criteria",
    "load_mapping",
    "SensorSpec.from_mapping",
    "SensorSpec.from_table",
    "InterferenceParams.from_mapping",
    "read_estimator_fmus",
    "read_plugins",
    "check_space",
    "check_search_space",
    "read_toml",
)
LIBRARY = "testbench/schema/"
_SKIP = {tokenize.COMMENT, tokenize.NL, tokenize.NEWLINE, tokenize.INDENT, tokenize.DEDENT, tokenize.ENDMARKER}


@dataclass
class Unit:
    """A function, method, class declaration or alias of a module: where it is and what it uses."""

    module: str
    qualname: str
    kind: str  # "function", "class" or "alias"
    node: ast.AST
    uses: set[str] = field(default_factory=set)


@dataclass
class Module:
    path: str
    code_lines: set[int]
    imports: dict[str, tuple[str, str]]  # local name -> (module path, name)
    units: dict[str, Unit] = field(default_factory=dict)


def _code_lines(source: str) -> set[int]:
    """The line numbers that hold a token other than a comment or a line break."""
    out: set[int] = set()
    for tok in tokenize.generate_tokens(io.StringIO(source).readline):
        if tok.type not in _SKIP:
            out.update(range(tok.start[0], tok.end[0] + 1))
    return out


def _docstring_lines(node: ast.AST) -> set[int]:
    body = getattr(node, "body", None)
    if body and isinstance(body[0], ast.Expr) and isinstance(body[0].value, ast.Constant):
        if isinstance(body[0].value.value, str):
            return set(range(body[0].lineno, (body[0].end_lineno or body[0].lineno) + 1))
    return set()


def _span(node: ast.AST) -> set[int]:
    start = min([node.lineno] + [d.lineno for d in getattr(node, "decorator_list", [])])  # type: ignore[attr-defined]
    return set(range(start, (node.end_lineno or node.lineno) + 1)) - _docstring_lines(node)  # type: ignore[attr-defined]


def _names(nodes: Sequence[ast.AST], cls: str | None) -> set[str]:
    """Names a body uses: ``f``, ``Class.method``, and ``self.m`` / ``cls.m`` as ``<cls>.m``."""
    out: set[str] = set()
    for top in nodes:
        for n in ast.walk(top):
            if isinstance(n, ast.Name) and isinstance(n.ctx, ast.Load):
                out.add(n.id)
            elif isinstance(n, ast.Attribute) and isinstance(n.value, ast.Name):
                base = n.value.id
                if base in ("self", "cls") and cls:
                    out.add(f"{cls}.{n.attr}")
                else:
                    out.add(f"{base}.{n.attr}")
    return out


def _module_path(root: Path, current: str, node: ast.ImportFrom) -> str | None:
    parts = Path(current).with_suffix("").parts
    if node.level:
        pkg = list(parts[: len(parts) - node.level]) if not current.endswith("__init__.py") else list(parts[:-1])
        if current.endswith("__init__.py") and node.level > 1:
            pkg = list(parts[: len(parts) - node.level])
        target = pkg + (node.module.split(".") if node.module else [])
    else:
        target = (node.module or "").split(".")
    for cand in ("/".join(target) + ".py", "/".join(target) + "/__init__.py"):
        if (root / cand).is_file():
            return cand
    return None


def _is_declaration(node: ast.ClassDef) -> bool:
    deco = {ast.unparse(d).split("(")[0] for d in node.decorator_list}
    bases = {ast.unparse(b) for b in node.bases}
    return bool(deco & {"dataclass", "dataclasses.dataclass"}) or bool(bases - {"ValueError", "Exception", "object"})


def parse_module(root: Path, rel: str) -> Module:
    source = (root / rel).read_text(encoding="utf-8")
    tree = ast.parse(source)
    mod = Module(rel, _code_lines(source), {})
    for node in tree.body:
        if isinstance(node, ast.ImportFrom):
            target = _module_path(root, rel, node)
            if target:
                for a in node.names:
                    mod.imports[a.asname or a.name] = (target, a.name)
        elif isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            uses = _names([*node.body, *node.decorator_list], None)
            mod.units[node.name] = Unit(rel, node.name, "function", node, uses)
        elif isinstance(node, ast.ClassDef):
            fields = [s for s in node.body if not isinstance(s, (ast.FunctionDef, ast.AsyncFunctionDef))]
            used = [v for s in fields for v in (getattr(s, "annotation", None), getattr(s, "value", None)) if v]
            unit = Unit(rel, node.name, "class", node, _names(used + node.bases, node.name))
            mod.units[node.name] = unit
            for s in node.body:
                if isinstance(s, (ast.FunctionDef, ast.AsyncFunctionDef)):
                    q = f"{node.name}.{s.name}"
                    mod.units[q] = Unit(rel, q, "function", s, _names([*s.body, *s.decorator_list], node.name))
                    decos = [ast.unparse(d).split("(")[0] for d in s.decorator_list]
                    if s.name in ("__init__", "__post_init__") or any(d.endswith("validator") for d in decos):
                        unit.uses.add(q)
        elif isinstance(node, (ast.Assign, ast.AnnAssign)) and node.value is not None:
            targets = node.targets if isinstance(node, ast.Assign) else [node.target]
            for t in targets:
                if isinstance(t, ast.Name):
                    mod.units[t.id] = Unit(rel, t.id, "alias", node, _names([node.value], None))
    return mod


def load_tree(root: Path) -> dict[str, Module]:
    return {
        str(p.relative_to(root)): parse_module(root, str(p.relative_to(root)))
        for p in sorted((root / "testbench").rglob("*.py"))
    }


def _resolve(mods: dict[str, Module], mod: Module, name: str, depth: int = 0) -> Unit | None:
    """The unit ``name`` means in ``mod`` (``a.b``: ``a``'s unit ``b`` or class method)."""
    if depth > 8:
        return None
    if name in mod.units:
        return mod.units[name]
    head, _, tail = name.partition(".")
    if head in mod.imports:
        target, orig = mod.imports[head]
        if target in mods:
            return _resolve(mods, mods[target], f"{orig}.{tail}" if tail else orig, depth + 1)
    if tail and head in mod.units and mod.units[head].kind == "class":
        return mod.units.get(name)
    return None


def readers(mods: dict[str, Module], entries: tuple[str, ...] = ENTRIES) -> tuple[list[Unit], list[str]]:
    """Every unit the ``entries`` reach (the other entry points and what only they reach left
    out), and the entry points found."""
    found: list[str] = []
    todo: list[Unit] = []
    stops: set[tuple[str, str]] = set()
    for entry in ENTRIES:
        for mod in mods.values():
            if entry in mod.units and mod.units[entry].kind == "function":
                if entry in entries:
                    found.append(entry)
                    todo.append(mod.units[entry])
                else:
                    stops.add((mod.path, entry))
                break
    seen: dict[tuple[str, str], Unit] = {}
    while todo:
        u = todo.pop()
        key = (u.module, u.qualname)
        if key in seen or key in stops:
            continue
        seen[key] = u
        for name in u.uses:
            r = _resolve(mods, mods[u.module], name)
            if r is not None and (r.module, r.qualname) not in seen:
                todo.append(r)
    return list(seen.values()), found


@dataclass
class Count:
    code: int = 0
    statements: int = 0


def measure(root: Path, verbose: bool = True, entries: tuple[str, ...] = ENTRIES) -> tuple[dict[str, Count], list[str]]:
    """Code lines of the readers, the declarations and the library of the tree at ``root``, and
    the entry points found."""
    mods = load_tree(root)
    units, found = readers(mods, entries)
    totals = {"readers": Count(), "declarations": Count(), "library": Count()}
    rows: dict[str, list[tuple[str, str, int]]] = {}
    for u in sorted(units, key=lambda u: (u.module, u.node.lineno)):  # type: ignore[attr-defined]
        mod = mods[u.module]
        node = u.node
        if u.kind == "function":
            lines = _span(node) & mod.code_lines
            stmts = sum(isinstance(n, ast.stmt) for n in ast.walk(node)) - 1 - bool(_docstring_lines(node))
            what = "library" if u.module.startswith(LIBRARY) else "readers"
        elif u.kind == "class" and isinstance(node, ast.ClassDef) and _is_declaration(node):
            body = [s for s in node.body if not isinstance(s, (ast.FunctionDef, ast.AsyncFunctionDef))]
            lines = set().union(*(_span(s) for s in body)) - _docstring_lines(node) if body else set()
            lines = (lines | {node.lineno}) & mod.code_lines
            stmts = len(body) - bool(_docstring_lines(node))
            what = "library" if u.module.startswith(LIBRARY) else "declarations"
        elif u.kind == "alias":
            lines = _span(node) & mod.code_lines
            stmts = 1
            what = "library" if u.module.startswith(LIBRARY) else "declarations"
        else:
            continue
        totals[what].code += len(lines)
        totals[what].statements += stmts
        rows.setdefault(u.module, []).append((what, u.qualname, len(lines)))
    if verbose:
        print(f"== {root}")
        print("entry points: " + ", ".join(found))
        for module, items in rows.items():
            per = {w: sum(n for ww, _, n in items if ww == w) for w in ("readers", "declarations", "library")}
            print(f"{module}: " + ", ".join(f"{w} {n}" for w, n in per.items() if n))
            for what, name, n in items:
                print(f"    {n:4d}  {name}" + ("" if what == "readers" else f"  [{what}]"))
        for what, c in totals.items():
            print(f"  {what:12s} {c.code:5d} code lines, {c.statements:5d} statements")
    return totals, found


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("tree", type=Path, help="the checkout measured")
    ap.add_argument("base", type=Path, nargs="?", help="the checkout it is compared with")
    ap.add_argument("-q", "--quiet", action="store_true", help="totals only")
    args = ap.parse_args(argv)
    now, _ = measure(args.tree, not args.quiet)
    if args.base is None:
        return 0
    before, found = measure(args.base, not args.quiet)
    _compare("every format", before, now)
    if set(found) != set(ENTRIES):
        same, _ = measure(args.tree, False, tuple(found))
        _compare("the formats the base reads (entry points: " + ", ".join(found) + ")", before, same)
    return 0


def _compare(title: str, before: dict[str, Count], now: dict[str, Count]) -> None:
    print(f"\n{title}\n{'':14s}{'base':>8s}{'tree':>8s}{'ratio':>8s}   (code lines; statements in brackets)")
    for what in now:
        b, t = before[what], now[what]
        ratio = f"{t.code / b.code:8.0%}" if b.code else f"{'-':>8s}"
        sratio = f"{t.statements / b.statements:.0%}" if b.statements else "-"
        print(f"{what:14s}{b.code:8d}{t.code:8d}{ratio}   ({b.statements} -> {t.statements}, {sratio})")
    rb = before["readers"].code + before["declarations"].code
    rt = now["readers"].code + now["declarations"].code
    print(f"{'with decl.':14s}{rb:8d}{rt:8d}{rt / rb:8.0%}")


if __name__ == "__main__":
    sys.exit(main())
