"""Wall time of whole campaigns with ``--jobs 1`` and ``--jobs 2``, and their ratio.

Runs ``fxbench run`` (the default campaign, ``--quick``, or a campaign file) as a user does, in a
fresh process each time, into a temporary reports folder, and prints the wall time of every run,
the median per job count and the speed-up (median jobs 1 / median jobs 2). It also prints, from
the run directories, the sum of the cells' own wall times (the work) and how it splits between
identification and validation cells, so a poor speed-up can be told from a slow cell, the CPU
time of the run's processes (user + system, workers included) and the load average before and
after (other processes on the machine stretch the wall time; the CPU time less so).

    python benchmarks/bench_campaign.py [CONFIG] [--quick] [--runs N] [--jobs 1 2] [--keep DIR]
    python benchmarks/bench_campaign.py --trees BASE OTHER [...] --jobs 2 --runs 3

With ``--trees``, each run uses the fxbench of one source tree (a git worktree of another
commit: ``PYTHONPATH`` and the working directory set to it), the trees taking turns (BASE,
OTHER, BASE, OTHER, ...) so that a change of the machine's load hits them alike; it prints the
median wall and CPU time per tree and their ratios to the first tree, and whether every run of a
tree wrote the same metrics.csv (the same numbers).

Figures depend on the machine and its load (other processes share the cores); the FMUs and the
numba cache should be warm (run the campaign once before).
"""

from __future__ import annotations

import argparse
import contextlib
import hashlib
import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any


def _children_cpu() -> float:
    ru = resource.getrusage(resource.RUSAGE_CHILDREN)
    return ru.ru_utime + ru.ru_stime


def run_once(
    config: str | None, quick: bool, jobs: int, keep: str | None = None, tree: str | None = None
) -> tuple[float, dict[str, Any], int]:
    """One ``fxbench run``: (wall time [s], cell wall time summed per kind [s], the run's CPU
    time [s] as ``"cpu"`` and the SHA-256 of its metrics.csv as ``"metrics"``, exit code);
    ``keep``: a folder the run directory is made in and left (default: a temporary one);
    ``tree``: the source tree whose fxbench runs (default: the one this interpreter imports)."""
    if keep:
        os.makedirs(keep, exist_ok=True)
    where = (
        contextlib.nullcontext(tempfile.mkdtemp(dir=keep, prefix=f"jobs{jobs}-"))
        if keep
        else tempfile.TemporaryDirectory()
    )
    with where as tmp:
        cmd = (
            [sys.executable, "-m", "testbench.cli", "run", "--jobs", str(jobs), "--no-progress", "--reports-dir", tmp]
            + (["--quick"] if quick else [])
            + ([config] if config else [])
        )
        env, cwd = None, None
        if tree is not None:
            env = {**os.environ, "PYTHONPATH": os.path.abspath(tree)}
            cwd = os.path.abspath(tree)
            if config:
                cmd[-1] = os.path.abspath(config)
        cpu0 = _children_cpu()
        t0 = time.perf_counter()
        res = subprocess.run(cmd, capture_output=True, text=True, env=env, cwd=cwd)
        wall = time.perf_counter() - t0
        work: dict[str, Any] = {"identification": 0.0, "validation": 0.0, "cpu": _children_cpu() - cpu0}
        for st in Path(tmp).glob("*/cells/*/status.json"):
            s = json.loads(st.read_text())
            work[s.get("kind", "?")] = work.get(s.get("kind", "?"), 0.0) + float(s.get("wall_time_s") or 0.0)
        if res.returncode not in (0, 1):
            print(res.stderr[-2000:], file=sys.stderr)
        csv = sorted(Path(tmp).glob("*/metrics.csv"))
        work["metrics"] = hashlib.sha256(csv[0].read_bytes()).hexdigest()[:16] if csv else "none"
        return wall, work, res.returncode


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("config", nargs="?", help="campaign TOML (default: the built-in one)")
    ap.add_argument("--quick", action="store_true", help="the --quick campaign")
    ap.add_argument("--runs", type=int, default=1, help="runs per job count (median printed)")
    ap.add_argument("--jobs", type=int, nargs="+", default=[1, 2], help="job counts to time")
    ap.add_argument("--keep", metavar="DIR", help="make the run directories in DIR and keep them (default: deleted)")
    ap.add_argument("--trees", nargs="+", metavar="DIR", help="source trees to time in turns (ratios to the first)")
    a = ap.parse_args()
    if a.trees:
        compare_trees(a.trees, a.config, a.quick, a.jobs, a.runs, a.keep)
        return
    label = (a.config or "default campaign") + (" --quick" if a.quick else "")
    medians = {}
    for jobs in a.jobs:
        walls = []
        for _ in range(a.runs):
            load0 = os.getloadavg()[0]
            wall, work, code = run_once(a.config, a.quick, jobs, a.keep)
            walls.append(wall)
            print(
                f"{label}, --jobs {jobs}: {wall:6.1f} s wall (exit {code}); cells' own wall time: "
                f"identification {work.get('identification', 0):.1f} s, validation "
                f"{work.get('validation', 0):.1f} s; CPU {work['cpu']:.1f} s; load average "
                f"{load0:.2f} before, {os.getloadavg()[0]:.2f} after; metrics.csv sha256 "
                f"{work['metrics']}",
                flush=True,
            )
        medians[jobs] = statistics.median(walls)
        print(f"  median over {a.runs} run(s), --jobs {jobs}: {medians[jobs]:.1f} s", flush=True)
    if 1 in medians:
        for jobs, m in medians.items():
            if jobs != 1:
                print(f"speed-up --jobs {jobs} vs --jobs 1: {medians[1] / m:.2f}x")


def compare_trees(
    trees: list[str], config: str | None, quick: bool, jobs_list: list[int], runs: int, keep: str | None
) -> None:
    """The campaign of each tree, the trees taking turns; medians and ratios to the first."""
    label = (config or "default campaign") + (" --quick" if quick else "")
    for jobs in jobs_list:
        walls: dict[str, list[float]] = {t: [] for t in trees}
        cpus: dict[str, list[float]] = {t: [] for t in trees}
        hashes: dict[str, set[str]] = {t: set() for t in trees}
        for n in range(runs):
            for tree in trees:
                load0 = os.getloadavg()[0]
                wall, work, code = run_once(config, quick, jobs, keep, tree)
                walls[tree].append(wall)
                cpus[tree].append(work["cpu"])
                hashes[tree].add(work["metrics"])
                kinds = ", ".join(f"{k} {v:.1f} s" for k, v in sorted(work.items()) if k not in ("cpu", "metrics"))
                print(
                    f"{label}, --jobs {jobs}, run {n + 1}, {tree}: {wall:6.1f} s wall, CPU "
                    f"{work['cpu']:.1f} s (exit {code}); cells' own wall time: {kinds}; load "
                    f"average {load0:.2f} before, {os.getloadavg()[0]:.2f} after; metrics.csv "
                    f"sha256 {work['metrics']}",
                    flush=True,
                )
        base = trees[0]
        w0, c0 = statistics.median(walls[base]), statistics.median(cpus[base])
        print(f"medians over {runs} run(s), --jobs {jobs}:")
        for tree in trees:
            w, c = statistics.median(walls[tree]), statistics.median(cpus[tree])
            same = "one metrics.csv" if len(hashes[tree]) == 1 else f"{len(hashes[tree])} different metrics.csv"
            print(
                f"  {tree}: wall {w:.1f} s ({w / w0:.2f}x of the first), CPU {c:.1f} s "
                f"({c / c0:.2f}x); {same} ({', '.join(sorted(hashes[tree]))})",
                flush=True,
            )


if __name__ == "__main__":
    main()
