"""The command line of the benchmarks that measure on a finished run's traces
(``heating_vehicle.py``, ``tracking_levers.py``): the run directory, how many of its repeats and
which disturbance cases."""

from __future__ import annotations

import argparse
from pathlib import Path

#: the disturbance cases of the default campaign
CASES = ("clean", "noise", "interference")


def _cases(text: str) -> list[str]:
    """``"clean,noise"`` -> ``["clean", "noise"]``."""
    return [c for c in text.split(",") if c]


def finished_run_parser(doc: str) -> argparse.ArgumentParser:
    """A parser (description: the first line of ``doc``) with ``run_dir``, ``--repeats`` (the
    first N repeats, default 5) and ``--cases`` (comma-separated, a list once parsed; default
    all three)."""
    ap = argparse.ArgumentParser(description=doc.splitlines()[0])
    ap.add_argument("run_dir", type=Path, help="a finished run directory")
    ap.add_argument("--repeats", type=int, default=5, help="use the first N repeats (default 5)")
    ap.add_argument("--cases", type=_cases, default=list(CASES), help="comma-separated cases (default: all three)")
    return ap
