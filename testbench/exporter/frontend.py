"""Flatten a Modelica model with pymoca and translate it to CasADi, working around the gaps of
pymoca 0.12 with casadi 3.8 (docs/plant.md, "Exporter design").

Gaps handled here, on the flattened syntax tree before CasADi symbols are generated:

* ``/`` and ``./`` map to ``MX.__div__``, which casadi 3.8 no longer has: renamed to
  ``__truediv__``.
* Elementary functions are looked up as MX methods by their Modelica name: ``atan``, ``asin``,
  ``acos``, ``atan2`` are renamed to ``arctan``, ``arcsin``, ``arccos``, ``arctan2``.
* ``noEvent(e)`` and ``smooth(n, e)`` have no MX method: replaced by ``e`` (this backend
  generates no events anyway, so both are exact).
* Constructs the backend cannot translate (when-equations, algorithm sections, ``pre``,
  ``delay``, user functions, ...) raise :class:`UnsupportedConstructError` naming them instead of
  an obscure CasADi error.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from .errors import UnknownModelError, UnsupportedConstructError

#: Modelica function name -> casadi MX method name
RENAMED_FUNCTIONS = {
    "/": "__truediv__",
    "./": "__truediv__",
    "atan": "arctan",
    "asin": "arcsin",
    "acos": "arccos",
    "atan2": "arctan2",
}
#: Operators that are the identity for a backend without events
TRANSPARENT_FUNCTIONS = {"noEvent", "smooth"}
#: Built-in operators handled by pymoca's generator itself
GENERATOR_OPERATORS = {
    "der",
    "+",
    "-",
    "*",
    ".*",
    "^",
    ".^",
    ">",
    "<",
    ">=",
    "<=",
    "==",
    "!=",
    "<>",
    "and",
    "or",
    "not",
    "min",
    "max",
    "abs",
    "sum",
    "transpose",
    "fill",
    "zeros",
    "ones",
    "identity",
    "cat",
    "linspace",
    "diagonal",
}
#: Elementary functions accepted (looked up as MX methods after renaming)
ELEMENTARY_FUNCTIONS = {
    "sin",
    "cos",
    "tan",
    "arcsin",
    "arccos",
    "arctan",
    "arctan2",
    "sinh",
    "cosh",
    "tanh",
    "exp",
    "log",
    "log10",
    "sqrt",
    "sign",
    "floor",
    "ceil",
    "__truediv__",
}
#: Constructs known not to be supported, with the reason given to the user
UNSUPPORTED_FUNCTIONS = {
    "pre": "discrete-time operator pre() needs event handling",
    "edge": "edge() needs event handling",
    "change": "change() needs event handling",
    "reinit": "reinit() needs event handling",
    "sample": "sample() needs clocked/event handling",
    "initial": "initial() needs event handling",
    "terminal": "terminal() needs event handling",
    "delay": "delay() is not exported by the casadi FMU generator",
    "homotopy": "homotopy() is not supported",
    "semiLinear": "semiLinear() is not supported",
    "spatialDistribution": "spatialDistribution() is not supported",
    "cardinality": "cardinality() is not supported",
}


def _operator_name(expr) -> str:
    from pymoca import ast

    op = expr.operator
    if isinstance(op, ast.ComponentRef):
        names = [op.name]
        child = op.child
        while child:
            names.append(child[0].name)
            child = child[0].child
        return ".".join(names)
    return str(op)


class _Rewriter:
    """Walks a flattened pymoca class, renaming operators and collecting unsupported ones."""

    SKIP = ("parent", "parent_instance", "scope", "__deepcopy__")

    def __init__(self, model_name: str):
        self.model_name = model_name
        self.problems: list[str] = []
        self._seen: set[int] = set()

    def visit(self, node):
        from pymoca import ast

        if isinstance(node, ast.Expression):
            name = _operator_name(node)
            if name in TRANSPARENT_FUNCTIONS:
                inner = node.operands[-1] if name == "smooth" else node.operands[0]
                return self.visit(inner)
            if name in RENAMED_FUNCTIONS:
                node.operator = RENAMED_FUNCTIONS[name]
                name = node.operator
            if name in UNSUPPORTED_FUNCTIONS:
                self.problems.append(f"'{name}()': {UNSUPPORTED_FUNCTIONS[name]}")
            elif name not in GENERATOR_OPERATORS and name not in ELEMENTARY_FUNCTIONS:
                self.problems.append(
                    f"function '{name}()' (user functions and this operator are not supported; "
                    f"inline it as an equation)"
                )
        elif isinstance(node, (ast.WhenEquation, ast.WhenStatement)):
            self.problems.append("when-equation/statement (events are not supported)")
        self._descend(node)
        return node

    def _descend(self, node):
        from pymoca import ast

        if id(node) in self._seen:
            return
        self._seen.add(id(node))
        if isinstance(node, list):
            for k, item in enumerate(node):
                node[k] = self.visit(item)
        elif isinstance(node, dict):
            for key in list(node):
                node[key] = self.visit(node[key])
        elif isinstance(node, ast.Node):
            for key, value in list(node.__dict__.items()):
                if key in self.SKIP or isinstance(value, (str, int, float, bool)) or value is None:
                    continue
                node.__dict__[key] = self.visit(value)


@dataclass
class FlatModel:
    """The flattened model as pymoca's casadi backend produced it, plus variable metadata.

    Attributes
    ----------
    name : str
        Class name inside the package, e.g. ``"Vehicle4WIDEV"``.
    description : str
        The class description string.
    model : pymoca.backends.casadi.model.Model
        pymoca's CasADi model (residual equations, states, algebraics, parameters).
    comments, units : dict
        Flat variable name -> description string / unit string.
    """

    name: str
    description: str
    model: Any  # pymoca ships no type information
    comments: dict[str, str] = field(default_factory=dict)
    units: dict[str, str] = field(default_factory=dict)


def _class_of(tree, package: str, name: str):
    pkg = tree.classes.get(package)
    if pkg is None:
        builtin = ("Real", "Integer", "Boolean", "String", "StateSelect", "Clock")
        found = ", ".join(k for k in tree.classes if k not in builtin) or "none"
        raise UnknownModelError(f"Modelica package '{package}' not found in the sources (top-level classes: {found})")
    cls = pkg.classes.get(name)
    if cls is None or cls.type not in ("model", "block", "class"):
        models = sorted(k for k, c in pkg.classes.items() if c.type in ("model", "block"))
        raise UnknownModelError(f"unknown model '{name}' in package {package}; available: {', '.join(models)}")
    return cls


def flatten_model(tree, package: str, name: str) -> FlatModel:
    """Flatten ``package.name`` and translate it to pymoca's CasADi model.

    Raises
    ------
    UnknownModelError
        If the class does not exist in the package.
    UnsupportedConstructError
        Naming every construct of the model the backend cannot translate.
    """
    from pymoca import ast
    from pymoca.backends.casadi.generator import Generator
    from pymoca.tree import TreeWalker, flatten

    cls = _class_of(tree, package, name)
    full = f"{package}.{name}"
    if cls.partial:
        raise UnknownModelError(f"model '{name}' is partial and cannot be exported")
    try:
        flat_tree = flatten(tree, ast.ComponentRef.from_string(full))
    except Exception as exc:  # pymoca raises bare Exceptions with a message
        raise UnsupportedConstructError(f"pymoca cannot flatten {full}: {exc}") from exc
    flat = flat_tree.classes[full]
    rewriter = _Rewriter(full)
    rewriter.visit(flat.equations)
    rewriter.visit(flat.initial_equations)
    rewriter.visit(list(flat.symbols.values()))
    if flat.statements or flat.initial_statements:
        rewriter.problems.append("algorithm section (only equations are supported)")
    if rewriter.problems:
        unique = list(dict.fromkeys(rewriter.problems))
        raise UnsupportedConstructError(
            f"model {full} uses constructs the casadi backend does not support: "
            + "; ".join(unique)
            + " (use --backend openmodelica for full Modelica)"
        )
    options = {
        "expand_vectors": True,
        "expand_mx": True,
        "library_folders": [],
    }
    from pymoca.backends.casadi._options import _merge_default_options

    options = _merge_default_options(options)
    generator = Generator(flat_tree, full, options)
    try:
        TreeWalker().walk(generator, flat_tree)
        model = generator.model
        model.check_balanced()
        model.simplify(options)
        model._post_checks()
    except UnsupportedConstructError:
        raise
    except Exception as exc:
        raise UnsupportedConstructError(
            f"pymoca/casadi could not translate {full}: {type(exc).__name__}: {exc}"
        ) from exc
    comments = {k: (s.comment or "") for k, s in flat.symbols.items()}
    units = {}
    for k, s in flat.symbols.items():
        unit = getattr(s, "unit", None)
        value = getattr(unit, "value", unit)
        if isinstance(value, str) and value:
            units[k] = value
    return FlatModel(name=name, description=cls.comment or "", model=model, comments=comments, units=units)
