"""Fault injection, user errors that were reported as internal errors (exit 3) or with a
misleading line, and input that was silently accepted.

Each case: the exit status of the README's contract (2 a user error) and one line naming the
file, key or argument, no traceback.
"""

from __future__ import annotations

import argparse
import errno
import os
import shutil
import zipfile
from pathlib import Path

import pytest
from tiny_campaign import write_tiny_campaign

from testbench import cli
from testbench.cli import check_fmu


def _check(argv: list, capsys) -> tuple[int, str, str]:
    parser = argparse.ArgumentParser(prog="fxbench check-fmu")
    check_fmu.configure_parser(parser)
    code = check_fmu.main(parser.parse_args([str(a) for a in argv]))
    cap = capsys.readouterr()
    return code, cap.out, cap.err


def _one_line(err: str) -> str:
    assert "Traceback" not in err
    lines = [ln for ln in err.strip().splitlines() if ln.strip()]
    assert len(lines) == 1, err
    return lines[0]


def test_a_symlink_loop_in_scenario_dirs(tmp_path, capsys):
    """Was: internal error, RuntimeError: Symlink loop."""
    cfg = write_tiny_campaign(tmp_path)
    (tmp_path / "a").symlink_to(tmp_path / "b")
    (tmp_path / "b").symlink_to(tmp_path / "a")
    cfg.write_text(cfg.read_text().replace('scenario_dirs = ["scenarios"]', 'scenario_dirs = ["a"]'))
    assert cli.main(["run", str(cfg), "--no-progress", "--reports-dir", str(tmp_path / "r")]) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err and err.startswith("fxbench run: error: invalid configuration:\n"), err
    (line,) = err.splitlines()[1:]
    assert line.startswith(
        f"  {cfg} [campaign].scenario_dirs[0]: scenario folder or file 'a' cannot be resolved: Symlink loop from"
    )


def test_nan_in_a_speed_profile_is_refused_before_any_cell(tmp_path, capsys):
    """Was: preflight passed, every cell failed with "cannot convert float NaN to integer"."""
    cfg = write_tiny_campaign(tmp_path)
    scen = tmp_path / "scenarios" / "tiny_turn.toml"
    text = scen.read_text()
    assert "speed_profile = [[0.0, 15.0], [1.0, 15.0]]" in text
    scen.write_text(text.replace("[1.0, 15.0]]", "[1.0, nan]]"))
    assert cli.main(["run", str(cfg), "--no-progress", "--reports-dir", str(tmp_path / "r")]) == 2
    err = capsys.readouterr().err
    assert (
        f"{scen} [driver]: non-finite value(s) (NaN or inf) in speed_profile.points[1][1]" in err
    ) and "Traceback" not in err
    assert not (tmp_path / "r").exists()  # refused before a run directory was made


def _with_member(src: Path, dst: Path, name: str, data: bytes = b"x") -> Path:
    shutil.copy(src, dst)
    with zipfile.ZipFile(dst, "a") as zf:
        zf.writestr(name, data)
    return dst


@pytest.mark.parametrize("member", ["/etc/evil.txt", "../evil.txt", "binaries/../../evil.txt"])
def test_check_fmu_refuses_zip_entries_outside_the_folder(fmus, tmp_path, capsys, member):
    """Was: exit 3 (an absolute entry: fmpy's "Illegal path") or "OK" (a '..' entry)."""
    bad = _with_member(fmus["stiff_me"], tmp_path / "slip.fmu", member)
    code, out, err = _check([bad], capsys)
    assert code == 2 and out == ""
    assert _one_line(err) == (
        f"error: {bad}: unsafe zip entry [{member!r}] (an absolute path or "
        "'..' would be extracted outside the FMU's folder); not a valid FMU"
    )


def test_check_fmu_on_a_non_fmi_model_description(tmp_path, capsys):
    """Was: "'NoneType' object has no attribute 'startswith'"."""
    html = tmp_path / "html.fmu"
    with zipfile.ZipFile(html, "w") as zf:
        zf.writestr("modelDescription.xml", '<?xml version="1.0"?><html><body/></html>')
    code, _, err = _check([html], capsys)
    assert code == 2 and _one_line(err) == (
        f"error: {html}: modelDescription.xml is not an FMI model description (its root element "
        "is <html>, expected <fmiModelDescription>)"
    )
    nover = tmp_path / "nover.fmu"
    with zipfile.ZipFile(nover, "w") as zf:
        zf.writestr("modelDescription.xml", '<fmiModelDescription modelName="m"/>')
    code, _, err = _check([nover], capsys)
    assert code == 2 and "has no fmiVersion attribute on <fmiModelDescription>" in err
    assert "NoneType" not in err


def test_check_fmu_on_a_folder_a_fifo_and_an_unzipped_fmu(fmus, tmp_path, capsys):
    """Was: "FMU not found" for each."""
    folder = tmp_path / "folder"
    folder.mkdir()
    code, _, err = _check([folder], capsys)
    assert code == 2 and _one_line(err) == f"error: {folder} is a folder, not an FMU file (.fmu, a zip archive)"
    unzipped = tmp_path / "unzipped"
    with zipfile.ZipFile(fmus["stiff_me"]) as zf:
        zf.extractall(unzipped)
    code, _, err = _check([unzipped], capsys)
    assert code == 2 and _one_line(err).startswith(
        f"error: {unzipped} is a folder holding an unzipped FMU; an FMU is the zip archive"
    )
    fifo = tmp_path / "fifo.fmu"
    os.mkfifo(fifo)
    code, _, err = _check([fifo], capsys)
    assert code == 2 and _one_line(err) == (
        f"error: {fifo} is not a regular file (a FIFO, a device or a socket), not an FMU"
    )


def test_check_fmu_unknown_input_is_a_usage_error(fmus, capsys):
    """Was: exit 1 ("simulation failed"), where a malformed --input exits 2."""
    code, _, err = _check([fmus["stiff_me"], "--input", "nope=2"], capsys)
    assert code == 2
    assert "error: --input: nope not an input signal; inputs are drive.u" in err
    assert "simulation failed" not in err


@pytest.fixture(scope="module")
def tiny(tmp_path_factory) -> Path:
    from testbench.campaign import load_config, run_campaign

    base = tmp_path_factory.mktemp("tiny")
    return run_campaign(load_config(write_tiny_campaign(base)), reports_dir=base / "r", jobs=1, progress=False)


def test_report_into_a_directory_it_cannot_write(tiny, tmp_path, monkeypatch, capsys):
    """A read-only run directory (was: internal error, PermissionError); simulated, since the
    tests may run as root, whom file modes do not stop."""
    from testbench.rundir import atomic

    run = tmp_path / tiny.name
    shutil.copytree(tiny, run)
    real = atomic.temporary_beside

    def refuse(path):
        if Path(path).parent == run:
            raise PermissionError(errno.EACCES, "Permission denied", str(path.parent))
        return real(path)

    monkeypatch.setattr(atomic, "temporary_beside", refuse)
    assert cli.main(["report", str(run)]) == 2
    line = _one_line(capsys.readouterr().err)
    assert line == f"fxbench report: error: cannot write {run / 'statistics.csv'}: Permission denied"


def test_a_full_disk_names_the_file(tmp_path, monkeypatch, capsys):
    """Was: "[Errno 27] File too large" without the file, as an internal error."""
    from testbench.cli import report as report_cli

    def full(run_dir):
        raise OSError(errno.EFBIG, "File too large", str(tmp_path / "index.html"))

    monkeypatch.setattr(report_cli, "finish_run", full)
    assert cli.main(["report", str(tmp_path)]) == 2
    assert _one_line(capsys.readouterr().err) == (
        f"fxbench report: error: File too large: {tmp_path / 'index.html'}; free space or choose a writable place"
    )


def test_compare_output_onto_a_file(tiny, tmp_path, capsys):
    """Was: "[Errno 17] File exists"."""
    target = tmp_path / "taken"
    target.write_text("x")
    assert cli.main(["compare", str(tiny), str(tiny), "--output", str(target)]) == 2
    assert _one_line(capsys.readouterr().err) == (
        f"fxbench compare: error: --output {target}: {target} is a file, not a folder (the "
        "comparison writes index.html, compare.csv, junit.xml and compare.json into a folder)"
    )


def test_export_estimator_where_its_folder_is_a_file(tiny, tmp_path, capsys):
    """Was: exit 1, "File exists"."""
    run = tmp_path / tiny.name
    shutil.copytree(tiny, run)
    (run / "estimator_fmus").write_text("a file where the folder goes")
    assert cli.main(["export-estimator", str(run), "--method", "pio_model"]) == 2
    line = _one_line(capsys.readouterr().err)
    assert line.startswith(
        f"fxbench export-estimator: error: {run / 'estimator_fmus'} is a file, not a folder: cannot write "
    )
