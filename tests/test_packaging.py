"""The installed package: what a wheel ships, and where it finds its Modelica sources and
builds its plant FMUs (testbench.exporter.sources; README, Install)."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tarfile
import zipfile
from pathlib import Path

import pytest

from testbench.exporter import sources

REPO = Path(__file__).resolve().parents[1]
#: What a build reads from the repository (everything else stays out of the copy).
BUILD_INPUTS = ("pyproject.toml", "setup.py", "MANIFEST.in", "README.md", "testbench", "estimators", "modelica")
#: Package data that the testbench reads at run time, folder -> file patterns.
PACKAGE_DATA = {
    "testbench/exporter/c": ("*.c", "*.h"),
    "testbench/estimator_fmu/c": ("*.c", "*.h"),
    "testbench/scenarios": ("*.toml",),
    "testbench/campaign": ("*.toml",),
}


def _copy_build_inputs(dest: Path) -> Path:
    """The repository's build inputs, without caches, built FMUs or build folders."""
    dest.mkdir(parents=True)
    junk = shutil.ignore_patterns("__pycache__", "*.py[cod]", "*.fmu", ".build", "*.egg-info")
    for name in BUILD_INPUTS:
        src = REPO / name
        if src.is_dir():
            shutil.copytree(src, dest / name, ignore=junk)
        else:
            shutil.copy2(src, dest / name)
    return dest


@pytest.fixture(scope="module")
def built(tmp_path_factory) -> dict[str, Path]:
    """sdist and wheel of this tree, built as ``python -m build`` does (the wheel from the
    sdist), with the installed setuptools: no download."""
    root = tmp_path_factory.mktemp("build")
    src = _copy_build_inputs(root / "src")
    out = root / "dist"
    proc = subprocess.run(
        [sys.executable, "-m", "build", "--no-isolation", "--skip-dependency-check", "--outdir", str(out), str(src)],
        capture_output=True,
        text=True,
        cwd=root,
    )
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    (wheel,) = out.glob("fxbench-*.whl")
    (sdist,) = out.glob("fxbench-*.tar.gz")
    return {"wheel": wheel, "sdist": sdist, "root": root}


def _repo_files(folder: str, patterns: tuple[str, ...]) -> list[Path]:
    return sorted(p for pat in patterns for p in (REPO / folder).glob(pat))


@pytest.mark.slow
def test_wheel_ships_the_modelica_sources_and_c_files(built):
    """Every .mo file of modelica/ at testbench/exporter/modelica/ (same bytes), every C file
    and TOML file the testbench reads, no built FMU; the sdist carries modelica/ too."""
    mo_files = sorted((REPO / "modelica").rglob("*.mo"))
    assert mo_files, "the repository has no Modelica sources"
    with zipfile.ZipFile(built["wheel"]) as zf:
        names = set(zf.namelist())
        for path in mo_files:
            arc = "testbench/exporter/modelica/" + path.relative_to(REPO / "modelica").as_posix()
            assert arc in names, arc
            assert zf.read(arc) == path.read_bytes(), arc
        for folder, patterns in PACKAGE_DATA.items():
            files = _repo_files(folder, patterns)
            assert files, folder
            for path in files:
                arc = path.relative_to(REPO).as_posix()
                assert arc in names, arc
                assert zf.read(arc) == path.read_bytes(), arc
        assert not [n for n in names if n.endswith(".fmu") or n.startswith("modelica/")]
    with tarfile.open(built["sdist"]) as tf:
        members = {m.name.split("/", 1)[1] for m in tf.getmembers() if "/" in m.name}
    for path in mo_files:
        assert path.relative_to(REPO).as_posix() in members


@pytest.mark.slow
def test_unpacked_wheel_builds_its_fmu_beside_the_packaged_sources(built):
    """The wheel's files alone on sys.path, run from another folder: the sources are the
    packaged copy (same hash as the clone's), the FMU is built beside them, not in a clone."""
    site = built["root"] / "site"
    with zipfile.ZipFile(built["wheel"]) as zf:
        zf.extractall(site)
    cwd = built["root"] / "elsewhere"
    cwd.mkdir()
    script = (
        "import testbench.exporter as ex, testbench.exporter.sources as s;"
        "p = ex.ensure_fmu('ElectricDriveWheel');"
        "print(s.in_clone(), s.default_modelica_dir(), p, ex.source_hash(), "
        "ex.fmu_source_hash(p), ex.is_stale(p), sep='\\n')"
    )
    env = {**os.environ, "PYTHONPATH": str(site), "XDG_CACHE_HOME": str(built["root"] / "cache")}
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, cwd=cwd, env=env)
    assert proc.returncode == 0, proc.stderr[-3000:]
    clone, modelica, fmu, digest, recorded, stale = proc.stdout.split("\n")[:6]
    assert clone == "False"
    assert Path(modelica) == site / "testbench/exporter/modelica"
    assert Path(fmu) == site / "testbench/exporter/fmu/ElectricDriveWheel.fmu"
    assert Path(fmu).is_file()
    assert digest == recorded == sources.source_hash(REPO / "modelica") and stale == "False"


def _installed_layout(tmp_path: Path, monkeypatch) -> Path:
    """sources' paths pointed at a fake installed package below ``tmp_path/site``."""
    site = tmp_path / "site"
    package = site / "testbench" / "exporter"
    shutil.copytree(REPO / "modelica", package / "modelica")
    monkeypatch.setattr(sources, "REPO_ROOT", site)
    monkeypatch.setattr(sources, "PACKAGED_MODELICA_DIR", package / "modelica")
    monkeypatch.setattr(sources, "PACKAGED_FMU_DIR", package / "fmu")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    return package


@pytest.fixture
def read_only(tmp_path):
    """Makes a folder read-only for this process, root included (``chattr +i`` for root,
    whom permission bits do not stop); undone after the test."""
    made = []

    def make(folder: Path) -> None:
        folder.chmod(0o555)
        made.append(folder)
        if os.geteuid() == 0:
            proc = subprocess.run(["chattr", "+i", str(folder)], capture_output=True, text=True)
            if proc.returncode != 0:
                pytest.skip(f"cannot make a folder read-only for root here: {proc.stderr.strip()}")

    yield make
    for folder in made:
        if os.geteuid() == 0:
            subprocess.run(["chattr", "-i", str(folder)], capture_output=True)
        folder.chmod(0o755)


def test_fmu_dir_is_the_user_cache_when_the_package_folder_is_read_only(tmp_path, monkeypatch, read_only):
    package = _installed_layout(tmp_path, monkeypatch)
    read_only(package)
    with pytest.raises(OSError):  # the folder is read-only indeed
        (package / "probe").write_text("x")
    assert sources.default_fmu_dir() == tmp_path / "cache" / "fxbench" / "fmu"
    assert sources.default_modelica_dir() == package / "modelica"
    assert not (package / "fmu").exists()


def test_fmu_dir_is_beside_the_packaged_sources_when_writable(tmp_path, monkeypatch):
    package = _installed_layout(tmp_path, monkeypatch)
    assert sources.default_fmu_dir() == package / "fmu"
    assert (package / "fmu").is_dir() and not list((package / "fmu").iterdir())  # probe removed
    assert sources.default_modelica_dir() == package / "modelica"
    assert sources.source_hash() == sources.source_hash(REPO / "modelica")


def test_user_cache_without_xdg_is_under_home(tmp_path, monkeypatch):
    monkeypatch.delenv("XDG_CACHE_HOME", raising=False)
    monkeypatch.setenv("HOME", str(tmp_path))
    assert sources.user_cache_dir() == tmp_path / ".cache" / "fxbench" / "fmu"


def test_a_clone_keeps_its_own_folders(tmp_path, monkeypatch):
    """From a clone (modelica/ and pyproject.toml beside the packages), the clone's modelica/
    and fmu/ win over any packaged copy: the editable workflow."""
    package = _installed_layout(tmp_path, monkeypatch)
    clone = tmp_path / "clone"
    shutil.copytree(REPO / "modelica", clone / "modelica")
    (clone / "pyproject.toml").write_text("[project]\nname = 'fxbench'\n")
    monkeypatch.setattr(sources, "REPO_ROOT", clone)
    assert sources.in_clone()
    assert sources.default_modelica_dir() == clone / "modelica"
    assert sources.default_fmu_dir() == clone / "fmu"
    assert not (package / "fmu").exists()


def test_the_running_tree_is_a_clone():
    """These tests run from the repository: its own modelica/ and fmu/ are the defaults."""
    assert sources.in_clone()
    assert sources.default_modelica_dir() == REPO / "modelica"
    assert sources.default_fmu_dir() == REPO / "fmu"
