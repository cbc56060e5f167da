"""Fault injection, files that are not what they claim: encodings, TOML, FMUs, JSON, Parquet.

Each case asserts the exit code (or exception) and the one line that names the file and what
was wrong; none may end in a traceback.
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest
from tiny_campaign import write_tiny_campaign

from testbench.campaign import ConfigError, load_config
from testbench.cli import main as cli_main
from testbench.tomlfile import decode


def _run(cfg: Path, tmp_path: Path, capsys, *extra: str) -> tuple[int, str]:
    code = cli_main(["run", str(cfg), "--jobs", "1", "--no-progress", "--reports-dir", str(tmp_path / "r"), *extra])
    err = capsys.readouterr().err
    assert "Traceback" not in err
    return code, err


# ---------------------------------------------------------------------------- encodings
@pytest.mark.parametrize(
    "encode, match",
    [
        (lambda t: t.encode("utf-16"), r"saved as UTF-16; TOML files must be UTF-8 \(re-save it as UTF-8\)"),
        (lambda t: t.encode("utf-32"), r"saved as UTF-32; TOML files must be UTF-8"),
        (
            lambda t: t.replace('name = "tiny"', 'name = "Prüfstand"').encode("latin-1"),
            r"not UTF-8 text: byte 0xfc at line 3, column 11; TOML files must be UTF-8",
        ),
        (lambda t: b"\x89PNG\r\n\x1a\n" + bytes(range(256)), r"not UTF-8 text: byte 0x89 at line 1, column 1"),
    ],
    ids=["utf16", "utf32", "latin1", "binary"],
)
def test_config_in_another_encoding_is_a_user_error(tmp_path, capsys, encode, match):
    cfg = write_tiny_campaign(tmp_path)
    cfg.write_bytes(encode(cfg.read_text(encoding="utf-8")))
    with pytest.raises(ConfigError, match=f"^{cfg}: " + match):
        load_config(cfg)
    code, err = _run(cfg, tmp_path, capsys)
    assert code == 2 and err.startswith(f"fxbench run: error: {cfg}: ") and len(err.splitlines()) == 1
    assert not (tmp_path / "r").exists()  # refused before a run directory was made


def test_scenario_in_another_encoding_names_the_scenario_file(tmp_path):
    cfg = write_tiny_campaign(tmp_path)
    scen = tmp_path / "scenarios" / "tiny_dyno.toml"
    scen.write_bytes(scen.read_text(encoding="utf-8").encode("utf-16"))
    with pytest.raises(ConfigError, match=f"{scen}: saved as UTF-16"):
        load_config(cfg)


def test_utf8_byte_order_mark_is_accepted(tmp_path):
    """Editors on Windows write a UTF-8 BOM; the file means the same as without it."""
    cfg = write_tiny_campaign(tmp_path)
    plain = load_config(cfg).raw
    cfg.write_bytes(b"\xef\xbb\xbf" + cfg.read_bytes())
    assert load_config(cfg).raw == plain


def test_decode_names_line_and_column_of_the_first_bad_byte():
    with pytest.raises(ValueError, match=r"^f.toml: not UTF-8 text: byte 0xff at line 3, column 4;"):
        decode(b"a = 1\nb = 2\nc =\xff 3\n", "f.toml", ValueError)
    assert decode("x = 'ü'".encode(), "f.toml", ValueError) == "x = 'ü'"


@pytest.mark.parametrize(
    "where, match",
    [
        ("file", r"cannot create run directories under .*reports: it is a file, not a folder"),
        ("proc", r"cannot create run directories under /proc/fxbench-reports"),
    ],
)
def test_a_reports_dir_that_cannot_hold_runs_is_a_user_error(tmp_path, capsys, where, match):
    cfg = write_tiny_campaign(tmp_path)
    if where == "file":
        reports = tmp_path / "reports"
        reports.write_text("not a folder")
    else:
        reports = Path("/proc/fxbench-reports")  # cannot be created, whoever runs the tests
    code = cli_main(["run", str(cfg), "--jobs", "1", "--no-progress", "--reports-dir", str(reports)])
    err = capsys.readouterr().err
    assert code == 2 and len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert re.search(match, err), err
