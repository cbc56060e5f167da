"""End to end: ``fxbench run`` with acceptance criteria gates on them (exit code, JUnit)."""

from __future__ import annotations

import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

SMALL = """
[campaign]
name = "gate"
identification = "dyno_ident"
manoeuvres = ["jturn"]
cases = ["clean"]
methods = ["cffsir", "csir"]
variants = ["nominal"]
repeats = 1

[quick]           # --quick runs the default's [quick] repeats unless told otherwise
repeats = 1

[tuning]          # one fixed point per method: the gate, not the tuner, is under test
budget = 1
[tuning.space.cffsir]
[tuning.space.csir]
[tuning.fixed]
cffsir = { window = 1000, block_rows = 10, update_every = 10 }
csir = { window = 700, block_rows = 10, update_every = 10 }
"""

PASSING = """
[[criteria]]
name = "finite NRMSE"
metric = "nrmse_pct"
method = "cffsir"
manoeuvre = "jturn"
max = 1e12
"""

FAILING = """
[[criteria]]
name = "impossible"
metric = "mae"
method = "csir"
manoeuvre = "jturn"
case = "clean"
max = 1e-9
"""


def fxbench(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "testbench.cli", *args], cwd=cwd, capture_output=True, text=True, timeout=900
    )


@pytest.mark.slow
def test_fxbench_run_exit_code_and_junit_follow_the_criteria(tmp_path):
    config = tmp_path / "gate.toml"
    config.write_text(SMALL + PASSING + FAILING, encoding="utf-8")
    proc = fxbench(
        "run",
        str(config),
        "--quick",
        "--no-progress",
        "--jobs",
        "2",
        "--reports-dir",
        str(tmp_path / "reports"),
        cwd=tmp_path,
    )
    assert proc.returncode == 1, proc.stdout[-2000:] + proc.stderr[-2000:]
    index = Path(proc.stdout.strip().splitlines()[-1])
    assert index.name == "index.html" and index.is_file()
    run = index.parent
    root = ET.parse(run / "junit.xml").getroot()
    assert (root.get("tests"), root.get("failures"), root.get("errors")) == ("2", "1", "0")
    cases = {c.get("name"): c for c in root.iter("testcase")}
    assert set(cases) == {"finite NRMSE [cffsir jturn/clean/mean]", "impossible [csir jturn/clean/mean]"}
    failure = cases["impossible [csir jturn/clean/mean]"].find("failure")
    assert failure.get("message").startswith("mae of csir on jturn/clean (wheel mean) = ")
    assert failure.get("message").endswith(" N: > max 1e-09 N")
    assert cases["finite NRMSE [cffsir jturn/clean/mean]"].find("failure") is None
    assert "1 FAILED" in index.read_text(encoding="utf-8")

    # the same run directory, criteria edited to pass only: fxbench report exits 0
    (run / "config.toml").write_text(
        (run / "config.toml").read_text().split("[[criteria]]")[0] + PASSING, encoding="utf-8"
    )
    again = fxbench("report", str(run), cwd=tmp_path)
    assert again.returncode == 0, again.stdout + again.stderr
    assert again.stdout.strip().splitlines()[-1] == str(index)
    root = ET.parse(run / "junit.xml").getroot()
    assert (root.get("tests"), root.get("failures")) == ("1", "0")


def test_fxbench_run_rejects_malformed_criteria_before_running(tmp_path):
    config = tmp_path / "bad.toml"
    config.write_text(SMALL + '[[criteria]]\nmetric = "nrmse"\nmethod = "cffsir"\nmaxx = 1\n', encoding="utf-8")
    proc = fxbench(
        "run", str(config), "--quick", "--no-progress", "--reports-dir", str(tmp_path / "reports"), cwd=tmp_path
    )
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr
    assert f"{config}: criteria[0]: unknown key 'maxx'; valid keys:" in proc.stderr
    assert "(did you mean 'max'?)" in proc.stderr
    assert f"{config}: criteria[0].metric: unknown metric" in proc.stderr
    assert not (tmp_path / "reports").exists() or not any((tmp_path / "reports").iterdir())
