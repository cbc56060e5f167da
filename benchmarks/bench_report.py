"""What a finished run directory costs to keep and to read: its size by kind of file, the time
of ``fxbench report`` on it, and how fast headless Chromium draws its index.html.

    python benchmarks/bench_report.py RUN_DIR [--runs N] [--no-browser]

The report is rebuilt on a temporary copy of RUN_DIR (the run directory itself is not
touched), ``--runs`` times, each in a fresh process (``python -m testbench.cli report``, with
this interpreter and its PYTHONPATH: run it once per tree to compare two versions in one
sitting: ``PYTHONPATH=/path/to/tree``). The browser part opens the copy's index.html in Debian's ``chromium`` over the
DevTools pipe (the client of tests/test_report_browser.py) and prints, from the page's own
performance timeline, when the document was parsed (DOMContentLoaded), loaded, first painted,
and when the summary chart (``#forest``, inline SVG) was laid out with its markers, as
milliseconds since the navigation started; the median over ``--runs`` loads. Figures depend on
the machine and its load (printed before and after).
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

#: file name -> kind, for the size table (anything else is "other")
KINDS = {
    "traces.parquet": "cell traces",
    "training.parquet": "cell training data",
    "eigenvalues.parquet": "cell eigenvalue tracks",
    "metrics.parquet": "cell metrics",
    "estimators.json": "cell estimator records",
    "tuning.json": "cell tuning records",
    "status.json": "cell status",
    "index.html": "index.html",
    "identification.parquet": "identification.parquet",
    "metadata.json": "metadata.json",
}


def sizes(run_dir: Path) -> dict[str, int]:
    """Bytes per kind of file of a run directory (files, not disk blocks)."""
    out: dict[str, int] = {}
    for p in run_dir.rglob("*"):
        if not p.is_file():
            continue
        rel = p.relative_to(run_dir)
        if rel.parts[0] == "pages":
            kind = "pages/ (per-cell pages)"
        elif rel.parts[0] == "cells":
            kind = KINDS.get(p.name, "cell other")
        else:
            kind = KINDS.get(p.name, "other top-level files")
        out[kind] = out.get(kind, 0) + p.stat().st_size
    return out


def time_report(run_dir: Path, runs: int) -> list[float]:
    """Wall times [s] of ``fxbench report`` on ``run_dir``, each in a fresh process."""
    times = []
    for _ in range(runs):
        t0 = time.perf_counter()
        # run where no testbench/ folder is: the one on PYTHONPATH (or installed) reports
        proc = subprocess.run(
            [sys.executable, "-m", "testbench.cli", "report", str(run_dir)],
            capture_output=True,
            text=True,
            cwd=run_dir.parent,
        )
        times.append(time.perf_counter() - t0)
        if proc.returncode not in (0, 1):
            sys.exit(f"fxbench report failed ({proc.returncode}): {proc.stderr[-2000:]}")
    return times


JS_TIMES = """(() => {
  const nav = performance.getEntriesByType('navigation')[0];
  const fcp = performance.getEntriesByName('first-contentful-paint')[0];
  const chart = document.getElementById('forest');
  const dots = chart ? chart.querySelectorAll('circle.forest-mean') : [];
  const drawn = Array.from(dots).filter(c => c.getBoundingClientRect().width > 0).length;
  return JSON.stringify({dcl: nav.domContentLoadedEventEnd, load: nav.loadEventEnd,
                         fcp: fcp ? fcp.startTime : null, chart: window.__chart_ms ?? null,
                         dots: dots.length, drawn: drawn});
})()"""

#: run before the page's own scripts: the time at which #forest first has a laid-out marker
JS_WATCH = """(() => {
  const done = () => { const c = document.getElementById('forest');
    const d = c && c.querySelector('circle.forest-mean');
    if (d && d.getBoundingClientRect().width > 0) { window.__chart_ms = performance.now(); return true; }
    return false; };
  new MutationObserver((_, obs) => { if (done()) obs.disconnect(); })
    .observe(document, {childList: true, subtree: true});
})()"""


def time_browser(index: Path, runs: int) -> list[dict]:
    sys.path.insert(0, str(ROOT / "tests"))
    from test_report_browser import CHROMIUM, Chromium  # the tests' DevTools client

    if CHROMIUM is None:
        sys.exit("chromium not found (Debian's chromium package); use --no-browser")
    b = Chromium(CHROMIUM)
    out = []
    try:
        b.open_page()
        b.send("Page.addScriptToEvaluateOnNewDocument", {"source": JS_WATCH})
        for _ in range(runs):
            b.navigate(index.resolve().as_uri())
            out.append(json.loads(b.evaluate(JS_TIMES)))
    finally:
        b.close()
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run_dir", type=Path)
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--no-browser", action="store_true")
    args = ap.parse_args()
    print(f"load average before: {os.getloadavg()[0]:.2f} (cores: {os.cpu_count()})")
    total = sizes(args.run_dir)
    print(f"{args.run_dir}: {sum(total.values()) / 1e6:.1f} MB")
    for kind, n in sorted(total.items(), key=lambda kv: -kv[1]):
        print(f"  {kind:<28} {n / 1e6:8.2f} MB")
    import testbench

    print(f"testbench from {Path(testbench.__file__).parent}")
    with tempfile.TemporaryDirectory(prefix="fxbench-bench-report-") as tmp:
        copy = Path(tmp) / args.run_dir.name
        shutil.copytree(args.run_dir, copy, ignore=shutil.ignore_patterns(".lock"))
        times = time_report(copy, args.runs)
        print(
            f"fxbench report: median {statistics.median(times):.2f} s over {len(times)} runs "
            f"({', '.join(f'{t:.2f}' for t in times)} s)"
        )
        index = copy / "index.html"
        print(f"index.html: {index.stat().st_size / 1e6:.2f} MB")
        if not args.no_browser:
            loads = time_browser(index, args.runs)
            for key, what in (
                ("dcl", "DOMContentLoaded"),
                ("load", "load event"),
                ("fcp", "first contentful paint"),
                ("chart", "summary chart laid out"),
            ):
                vals = [x[key] for x in loads if x[key] is not None]
                if vals:
                    print(
                        f"  {what:<24} median {statistics.median(vals):7.1f} ms ({', '.join(f'{v:.0f}' for v in vals)})"
                    )
                else:
                    print(f"  {what:<24} n/a")
            print(f"  chart markers: {loads[-1]['drawn']} of {loads[-1]['dots']} laid out")
    print(f"load average after: {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
