"""Progress output of ``fxbench run``: bars on a terminal, plain lines in a log."""

from __future__ import annotations

import io
import re

from tiny_campaign import TINY_CELLS, write_tiny_campaign

from testbench.campaign.progress import CellProgress
from testbench.cli import main as cli_main


class _Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def _drive(stream) -> None:
    p = CellProgress({"a__clean": 100, "b__clean": 50, "c__clean": 10}, {"c__clean"}, True, stream)
    for cid, state in (("a__clean", "done"), ("b__clean", "failed")):
        p.start(cid)
        p.update(cid, 40)
        p.finish(cid, state)
    p.close()


def test_a_log_gets_one_plain_line_per_finished_cell():
    log = io.StringIO()
    _drive(log)
    lines = log.getvalue().splitlines()
    assert len(lines) == 2
    assert re.fullmatch(r"\[2/3\] a__clean: done in \d+\.\d s", lines[0])
    assert re.fullmatch(r"\[3/3\] b__clean: failed in \d+\.\d s", lines[1])
    assert "\r" not in log.getvalue() and "\x1b" not in log.getvalue()


def test_a_terminal_gets_bars():
    term = _Terminal()
    _drive(term)
    out = term.getvalue()
    assert "\r" in out and "a__clean" in out and "done (earlier run)" in out
    assert "[2/3]" not in out


def test_disabled_writes_nothing():
    quiet = _Terminal()
    p = CellProgress({"a__clean": 10}, set(), False, quiet)
    p.start("a__clean")
    p.update("a__clean", 10)
    p.finish("a__clean", "done")
    p.close()
    assert quiet.getvalue() == ""


def test_fxbench_run_into_a_log_has_no_cursor_codes(tmp_path, capsys):
    cfg = write_tiny_campaign(tmp_path)
    code = cli_main(["run", str(cfg), "--jobs", "1", "--reports-dir", str(tmp_path / "r")])
    err = capsys.readouterr().err  # captured: not a terminal, as `fxbench run > run.log 2>&1`
    assert code == 0
    assert "\r" not in err and "\x1b" not in err
    lines = [ln for ln in err.splitlines() if ln.startswith("[")]
    assert len(lines) == len(TINY_CELLS)
    assert sorted(re.match(r"\[\d+/6\] (\S+): done in ", ln).group(1) for ln in lines) == sorted(TINY_CELLS)
    assert [int(re.match(r"\[(\d+)/", ln).group(1)) for ln in lines] == list(range(1, 7))
