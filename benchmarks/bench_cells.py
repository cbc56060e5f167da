"""CPU time of single campaign cells (an identification cell and its tracking cells) of several
source trees, the trees taking turns.

    python benchmarks/bench_cells.py --trees BASE OTHER [...] [--case noise] [--rounds 3]

Each round runs, for every tree in turn, a fresh process with that tree on ``PYTHONPATH`` which
builds the default campaign's tasks (``fxbench run``'s own loader and task factory), runs the
identification cell of ``--case`` (nominal plant, repeat 0) once to warm up (FMUs, numba
kernels), then again and then each tracking cell of that case, through the campaign's cell
entry point (:func:`testbench.campaign.cells.execute_cell`, one BLAS thread) in that process,
and reports each cell's CPU time (user + system of the process, ``time.process_time``) and wall
time. It prints per tree and cell kind the median CPU time over the rounds and its ratio to the
first tree, whether every run of a tree gave the same cell metrics (a hash of each cell's
metrics table: the same numbers), and the load average before and after each round.

CPU time is what the cells cost; on a machine shared with other jobs the wall time follows the
load more than the code (quote CPU and the load). Run the campaign of each tree once before, so
that its numba cache is warm.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
from pathlib import Path

#: the driver each tree's process runs: the cells of one case, their CPU and wall times and the
#: hash of their metrics rows, as one JSON line
_DRIVER = r"""
import hashlib, json, sys, time
try:
    from testbench.cli.run import load_campaign
except ImportError:  # a tree from before testbench/cli/ (42b4f40)
    from testbench.run_command import load_campaign
from testbench.campaign.runner import _resolve_fmus, _tasks
from testbench.campaign.cells import execute_cell

case = sys.argv[1]
cfg = load_campaign(None)
tasks, _ = _tasks(cfg, _resolve_fmus(cfg))
tag = f"__{case}__{cfg.variants[0]}__r0"
ident = next(t for c, t in tasks.items() if t.kind == "identification" and c.endswith(tag))
execute_cell(ident)  # warm-up: FMUs, kernels

def timed(task):
    c0, t0 = time.process_time(), time.perf_counter()
    out = execute_cell(task)
    cpu, wall = time.process_time() - c0, time.perf_counter() - t0
    if out.state != "done":
        raise SystemExit(f"cell {task.cell_id} failed: {out.error}")
    digest = hashlib.sha256(out.metrics.to_csv(index=False).encode()).hexdigest()[:12]
    return {"cell": task.cell_id, "kind": task.kind, "cpu": cpu, "wall": wall, "metrics": digest}, out

rows = []
row, out = timed(ident)
rows.append(row)
for cid, t in tasks.items():
    if t.kind == "tracking" and cid.endswith(tag):
        t.ident_spec = out.ident_spec
        rows.append(timed(t)[0])
print(json.dumps(rows))
"""


def run_tree(tree: str, case: str) -> list[dict]:
    """The cells of ``case`` in a fresh process of ``tree``: one record per cell."""
    env = {**os.environ, "PYTHONPATH": os.path.abspath(tree), "OPENBLAS_NUM_THREADS": "1"}
    res = subprocess.run(
        [sys.executable, "-c", _DRIVER, case], capture_output=True, text=True, env=env, cwd=os.path.abspath(tree)
    )
    if res.returncode != 0:
        raise SystemExit(f"{tree}: {res.stderr[-2000:]}")
    return json.loads(res.stdout.strip().splitlines()[-1])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trees", nargs="+", required=True, metavar="DIR", help="source trees (ratios to the first)")
    ap.add_argument("--case", default="noise", help="disturbance case of the cells (default: noise)")
    ap.add_argument("--rounds", type=int, default=3, help="rounds, each tree once per round (median printed)")
    a = ap.parse_args()
    cpu: dict[str, dict[str, list[float]]] = {t: {} for t in a.trees}
    digests: dict[str, dict[str, set[str]]] = {t: {} for t in a.trees}
    for n in range(a.rounds):
        for tree in a.trees:
            load0 = os.getloadavg()[0]
            rows = run_tree(tree, a.case)
            load1 = os.getloadavg()[0]
            line = ", ".join(f"{r['cell']} {r['cpu']:.2f} s CPU ({r['wall']:.2f} s wall)" for r in rows)
            print(f"round {n + 1}, {Path(tree).name}: {line}; load {load0:.1f} before, {load1:.1f} after", flush=True)
            for r in rows:
                key = r["cell"].split("__")[0]
                cpu[tree].setdefault(key, []).append(r["cpu"])
                digests[tree].setdefault(key, set()).add(r["metrics"])
    base = a.trees[0]
    print("median CPU time per cell [s] over the rounds, ratio to the first tree:")
    for tree in a.trees:
        parts = []
        total = 0.0
        for key, values in cpu[tree].items():
            med = statistics.median(values)
            total += med
            ref = statistics.median(cpu[base].get(key, [float("nan")]))
            same = "same metrics" if len(digests[tree][key]) == 1 else "METRICS DIFFER between runs"
            parts.append(f"{key} {med:.2f} ({med / ref:.2f}x; {same})")
        ref_total = sum(statistics.median(v) for v in cpu[base].values())
        print(f"  {Path(tree).name}: " + ", ".join(parts) + f"; sum {total:.2f} ({total / ref_total:.2f}x)")
    keys = set.intersection(*(set(digests[t]) for t in a.trees))
    for key in sorted(keys):
        if len({d for t in a.trees for d in digests[t][key]}) > 1:
            print(f"  note: the trees' metrics of {key} differ")


if __name__ == "__main__":
    main()
