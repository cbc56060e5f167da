"""The hand-written third-party test FMUs (``tests/fmu_sources``): the session fixture that
builds them once, the signal map of their estimator FMUs, and modified copies.

A pytest plugin of the suite (``pytest_plugins`` in tests/conftest.py): a test names ``fmus`` as
an argument; ``build_fmus`` (the builder module) is imported where a test builds one itself.
"""

from __future__ import annotations

import importlib.util
import textwrap
import zipfile
from pathlib import Path

import pytest

_spec = importlib.util.spec_from_file_location("build_fmus", Path(__file__).parent / "fmu_sources" / "build_fmus.py")
build_fmus = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(build_fmus)


@pytest.fixture(scope="session")
def fmus(tmp_path_factory) -> dict[str, Path]:
    """dict FMU name -> Path of a freshly built third-party test FMU."""
    return build_fmus.build_all(tmp_path_factory.mktemp("third_party_fmus"))


RPM = 0.10471975511965977  # rad/s per rpm

#: signal map of the estimator FMUs (lin_est, bad_est): inputs in V, A and rpm, output Fx_hat [N]
ESTIMATOR_SIGNAL_MAP = f"""
    [inputs]
    U = "volt"
    i = "amp"
    w = {{ variable = "speed", scale = {RPM!r} }}
    [outputs]
    Fx_hat = "force"
"""


def write_estimator_signal_map(folder: Path) -> Path:
    """:data:`ESTIMATOR_SIGNAL_MAP` as ``folder/map.toml`` (``signals = "map.toml"``)."""
    path = folder / "map.toml"
    path.write_text(textwrap.dedent(ESTIMATOR_SIGNAL_MAP))
    return path


def without_start(src: Path, dst: Path, variable: str) -> Path:
    """A copy of an FMI 2 FMU whose input ``variable`` declares no start value."""
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w") as zout:
        for item in zin.infolist():
            data = zin.read(item.filename)
            if item.filename == "modelDescription.xml":
                text = data.decode()
                head, _, tail = text.partition(f'name="{variable}"')
                assert tail, variable
                tail = tail.replace('<Real start="0"/>', "<Real/>", 1)
                data = (head + f'name="{variable}"' + tail).encode()
            zout.writestr(item, data)
    return dst
