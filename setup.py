"""Build hook of fxbench: ships the repository's ``modelica/`` inside the wheel.

The Modelica sources stay at the top level of the repository; a wheel (or a non-editable
``pip install .``) carries a copy of their ``.mo`` files as package data of
``testbench.exporter`` (``testbench/exporter/modelica/``), where
``testbench.exporter.sources.default_modelica_dir`` finds them. An editable install copies
nothing: it reads the clone's ``modelica/``. Everything else is declared in pyproject.toml.
"""

from pathlib import Path

from setuptools import setup
from setuptools.command.build_py import build_py

MODELICA_DIR = Path(__file__).resolve().parent / "modelica"
PACKAGED = ("testbench", "exporter", "modelica")


class BuildPyWithModelica(build_py):
    """``build_py`` that also copies ``modelica/**/*.mo`` into ``testbench/exporter/modelica``."""

    def run(self) -> None:
        super().run()
        if getattr(self, "editable_mode", False):
            return
        files = sorted(MODELICA_DIR.rglob("*.mo"))
        if not files:
            raise SystemExit(
                f"fxbench build: no .mo file below {MODELICA_DIR}: the wheel would not build the plant FMUs"
            )
        dest = Path(self.build_lib, *PACKAGED)
        for path in files:
            target = dest / path.relative_to(MODELICA_DIR)
            self.mkpath(str(target.parent))
            self.copy_file(str(path), str(target))


setup(cmdclass={"build_py": BuildPyWithModelica})
