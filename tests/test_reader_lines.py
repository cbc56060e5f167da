"""benchmarks/reader_lines.py on a tree small enough to count by hand."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

_SPEC = importlib.util.spec_from_file_location(
    "reader_lines", Path(__file__).resolve().parents[1] / "benchmarks" / "reader_lines.py"
)
assert _SPEC is not None and _SPEC.loader is not None
reader_lines = importlib.util.module_from_spec(_SPEC)
sys.modules["reader_lines"] = reader_lines
_SPEC.loader.exec_module(reader_lines)

CONFIG = '''"""A module docstring."""
from dataclasses import dataclass

from .helpers import check_value


@dataclass
class Config:
    """Not counted."""

    x: float
    y: int = 2

    def __post_init__(self):
        if self.x < 0:
            raise ValueError("x")

    def unused(self):
        return 1


def load_config(path):
    """Docstring,
    two lines."""
    # a comment line
    data = {
        "x": 1,
    }

    check_value(data)
    return Config(**data)


def never_called():
    return 0
'''

HELPERS = """def check_value(data):
    return _inner(data)


def _inner(data):
    return data


def other():
    return 2
"""


def test_counts_what_the_entry_reaches(tmp_path: Path) -> None:
    pkg = tmp_path / "testbench"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    (pkg / "config.py").write_text(CONFIG)
    (pkg / "helpers.py").write_text(HELPERS)
    totals, found = reader_lines.measure(tmp_path, verbose=False)
    assert found == ["load_config"]
    # load_config 6 (def, data = {, "x": 1, }, check_value, return; comment and docstring not),
    # Config.__post_init__ 3, check_value 2, _inner 2; unused, never_called and other not reached
    assert totals["readers"].code == 6 + 3 + 2 + 2
    # Config: the class line and its two fields
    assert totals["declarations"].code == 3
    assert totals["library"].code == 0


def test_ratio_against_a_base(tmp_path: Path, capsys) -> None:
    for name, body in (
        ("base", CONFIG),
        ("tree", CONFIG.replace('    data = {\n        "x": 1,\n    }\n', "    data = {'x': 1}\n")),
    ):
        pkg = tmp_path / name / "testbench"
        pkg.mkdir(parents=True)
        (pkg / "config.py").write_text(body)
        (pkg / "helpers.py").write_text(HELPERS)
    assert reader_lines.main([str(tmp_path / "tree"), str(tmp_path / "base"), "-q"]) == 0
    out = capsys.readouterr().out
    # readers 13 -> 11 code lines; the same statements
    assert "readers             13      11     85%" in out
