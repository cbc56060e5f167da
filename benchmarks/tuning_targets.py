"""The fair-tuning targets, read from a finished run (and, side by side, from a run before).

Reads ``metrics.csv`` (mean absolute Fx error of the wheel mean, averaged over the repeats) and
``metadata.json`` (the tuning record) of a run directory and prints:

* per validation cell (manoeuvre, case, variant) every method's error [N], and with
  ``--before RUN_DIR`` the same cell of that run beside it;
* the pick per case and variant (:func:`testbench.report.tuning.picks`: the identified method
  with the best held-out tuning score; never chosen on validation data);
* the edge count: chosen knob values at an end of their range (a run of the tuner:
  ``at_edge``; a run from before it, with grids: knobs with at least 3 values tried whose chosen
  value is the lowest or highest tried, a set of poles counting as one knob);
* the targets: the Kalman filter within 1.1x of the cell's best method in every nominal noise
  cell; ``pio_model`` within 1.1x of ``pi_classic`` in every disturbed cell; the pick within 1.5x
  of ``pio_model`` in every nominal cell; on the deviated plant the pick below ``pio_model`` in
  at least 7 of 9 cells.

    python benchmarks/tuning_targets.py RUN_DIR [--before RUN_DIR]

Figures only (nothing is asserted); the CPU-time target is ``benchmarks/bench_campaign.py``'s.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

import pandas as pd
from identification_targets import REFERENCE, cell_errors

from testbench.report.tuning import edge_hits, picks, tuning_records


def metadata(run_dir: Path) -> dict[str, Any]:
    path = run_dir / "metadata.json"
    if not path.is_file():
        raise SystemExit(f"{path}: no such file")
    return json.loads(path.read_text())


def edge_count(meta: dict[str, Any]) -> tuple[int, int]:
    """(knob values at an end of their range, knob values tuned) over every case and method."""
    rows = tuning_records(meta)
    if any(r["at_edge"] for r in rows):
        return len(edge_hits(meta)), sum(len(r["at_edge"]) for r in rows)
    hits = total = 0  # a run with grids: the points of each record
    for per_method in meta.get("tuning", {}).get("chosen", {}).values():
        for rec in per_method.values():
            points, chosen = rec.get("points"), rec.get("chosen")
            if not isinstance(points, list) or not isinstance(chosen, dict):
                continue
            for key in chosen:
                tried = {json.dumps(p.get(key)) for p in points if key in p}
                if len(tried) >= 3:
                    tried = sorted(tried, key=lambda v: _order(json.loads(v)))
                    total += 1
                    hits += json.dumps(chosen[key]) in (tried[0], tried[-1])
    return hits, total


def _order(v: Any) -> float:
    if isinstance(v, list):  # poles: by the force pair's magnitude
        return abs(float(v[0]))
    return float(v)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run_dir", type=Path)
    ap.add_argument("--before", type=Path, default=None, help="a run to show beside it")
    a = ap.parse_args()
    err, meta = cell_errors(a.run_dir, sort=False), metadata(a.run_dir)
    before = cell_errors(a.before, sort=False) if a.before else None
    methods = list(err.columns)
    print(
        "mean absolute error [N], wheel mean, mean over repeats" + (" (before -> after)" if before is not None else "")
    )
    print(f"{'manoeuvre':<12}{'case':<14}{'variant':<10}" + "".join(f"{m:>16}" for m in methods))
    for key in err.index:
        cells = []
        for m in methods:
            now = err.at[key, m]
            if before is not None and m in before.columns and key in before.index:
                cells.append(f"{before.at[key, m]:7.1f}->{now:7.1f}")
            else:
                cells.append(f"{now:16.1f}")
        print(f"{key[0]:<12}{key[1]:<14}{key[2]:<10}" + "".join(f"{c:>16}" for c in cells))
    chosen = picks(meta)
    print("\nthe pick (best mean held-out tuning score among the identified methods):")
    for (case, variant), c in chosen.items():
        print(
            f"  {case:<14}{variant:<10}{c['method']}  ("
            + ", ".join(f"{m} {s:.2f}" for m, s in sorted(c["scores"].items(), key=lambda kv: kv[1]))
            + ")"
        )
    hits, total = edge_count(meta)
    print(
        f"\nedge hits: {hits} of {total} tuned knob values"
        + (" (before: {} of {})".format(*edge_count(metadata(a.before))) if a.before else "")
    )
    for h in sorted({(h["method"], h["knob"], h["edge"]) for h in edge_hits(meta)}):
        n = sum(1 for e in edge_hits(meta) if (e["method"], e["knob"], e["edge"]) == h)
        print(f"  {h[0]:<11}{h[1]:<16}{h[2]:<5}{n:4d}")
    variant = err.index.get_level_values("variant")
    case = err.index.get_level_values("case")
    nominal = variant == "nominal"
    print("\ntargets:")
    if "kalman" in err:
        r = (err["kalman"] / err.min(axis=1))[nominal & (case == "noise")]
        print(
            f"  kalman within 1.1x of the cell's best, nominal noise cells: {int((r <= 1.1).sum())} "
            f"of {len(r)} (ratios {', '.join(f'{x:.2f}' for x in r)})"
        )
    if {"pio_model", "pi_classic"} <= set(err):
        r = (err["pio_model"] / err["pi_classic"])[case != "clean"]
        print(
            f"  pio_model within 1.1x of pi_classic, disturbed cells: {int((r <= 1.1).sum())} of "
            f"{len(r)} (worst {r.max():.2f})"
        )
    pick_err = pd.Series(
        [
            err.at[k, chosen[(k[1], k[2])]["method"]]
            if (k[1], k[2]) in chosen and chosen[(k[1], k[2])]["method"] in err
            else float("nan")
            for k in err.index
        ],
        index=err.index,
    )
    r = pick_err / err[REFERENCE]
    print(
        f"  the pick within 1.5x of pio_model, nominal cells: {int((r[nominal] <= 1.5).sum())} of "
        f"{int(nominal.sum())} (worst {r[nominal].max():.2f}: clean {r[nominal & (case == 'clean')].max():.2f}, "
        f"disturbed {r[nominal & (case != 'clean')].max():.2f})"
    )
    dev = r[variant == "deviated"]
    if len(dev):
        print(f"  deviated: the pick below pio_model in {int((dev < 1).sum())} of {len(dev)} cells (bar: 7 of 9)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
