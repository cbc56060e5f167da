"""How close the identified estimators come to the model-based observer, read from a run.

Reads a run directory's ``metrics.csv`` (mean absolute Fx error of the wheel mean, averaged
over the repeats) and ``metadata.json`` (the tuning record), and prints, per validation cell
(manoeuvre, case, variant), the error of ``pio_model``, of **the pick** (the identified method
with the best mean held-out tuning score of the cell's case and variant,
:func:`testbench.report.tuning.picks`: what a user can choose without validation data), of the
oracle minimum over the identified methods (chosen on the very cell it is scored on: shown for
reference only, labelled as such) and of ``cffsir`` and ``csir``, each as a ratio to
``pio_model``. Then it counts the cells against the bars the identification work is held to:

* nominal plant, clean case: the pick <= 1.5 x pio_model;
* nominal plant, noise / interference cases: the pick <= 2.5 x pio_model;
* nominal plant, every case: cffsir and csir each <= 3 x pio_model;
* deviated plant: the pick below pio_model in at least 7 of the 9 cells.

    python benchmarks/identification_targets.py RUN_DIR

Figures only (nothing is asserted): they depend on the run's configuration and seed.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import pandas as pd

from testbench.report.tuning import picks

IDENTIFIED = ("cffsir", "csir", "aff", "rls", "riv")
REFERENCE = "pio_model"


def cell_errors(run_dir: Path, sort: bool = True) -> pd.DataFrame:
    """Mean over repeats of the wheel-mean MAE [N]: rows (manoeuvre, case, variant), one column
    per method; ``sort=False`` keeps the rows in the order of metrics.csv."""
    path = run_dir / "metrics.csv"
    if not path.is_file():
        raise SystemExit(f"{path}: no such file (a finished run directory of fxbench run is needed)")
    m = pd.read_csv(path)
    if "variant" not in m.columns:
        m["variant"] = "nominal"
    m = m[(m.metric == "mae") & (m.wheel == "mean") & (m.manoeuvre.isin(_validation(m)))]
    return m.groupby(["manoeuvre", "case", "variant", "method"], sort=sort).value.mean().unstack("method")


def _validation(m: pd.DataFrame) -> list[str]:
    """Manoeuvres on which the model-based reference was scored (the validation ones)."""
    return sorted(m[m.method == REFERENCE].manoeuvre.unique())


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run_dir", type=Path)
    a = ap.parse_args()
    err = cell_errors(a.run_dir)
    if REFERENCE not in err.columns:
        print(f"{a.run_dir}: method {REFERENCE!r} was not run; nothing to compare", file=sys.stderr)
        return 2
    ident = [m for m in IDENTIFIED if m in err.columns]
    if not ident:
        print(f"{a.run_dir}: none of {', '.join(IDENTIFIED)} was run", file=sys.stderr)
        return 2
    meta_path = a.run_dir / "metadata.json"
    chosen = picks(json.loads(meta_path.read_text())) if meta_path.is_file() else {}
    who = pd.Series([chosen.get((k[1], k[2]), {}).get("method") for k in err.index], index=err.index)
    best = pd.Series([err.at[k, who[k]] if who[k] in err.columns else float("nan") for k in err.index], index=err.index)
    oracle = err[ident].min(axis=1)
    ref = err[REFERENCE]
    print(
        f"{'manoeuvre':<12}{'case':<14}{'variant':<10}{REFERENCE + ' [N]':>14}{'pick':>8}"
        f"{'[N]':>8}{'ratio':>7}{'oracle x':>10}" + "".join(f"{m + ' x':>10}" for m in ("cffsir", "csir") if m in err)
    )
    for key in err.index:
        line = (
            f"{key[0]:<12}{key[1]:<14}{key[2]:<10}{ref[key]:14.2f}{str(who[key]):>8}{best[key]:8.2f}"
            f"{best[key] / ref[key]:7.2f}{oracle[key] / ref[key]:10.2f}"
        )
        line += "".join(f"{err.at[key, m] / ref[key]:10.2f}" for m in ("cffsir", "csir") if m in err)
        print(line)
    ratio = best / ref
    variant = err.index.get_level_values("variant")
    clean = err.index.get_level_values("case") == "clean"
    nominal = variant == "nominal"
    print()
    _bar("nominal clean: the pick <= 1.5 x", ratio[nominal & clean] <= 1.5)
    _bar("nominal disturbed: the pick <= 2.5 x", ratio[nominal & ~clean] <= 2.5)
    for m in ("cffsir", "csir"):
        if m in err:
            _bar(f"nominal: {m} <= 3 x", (err[m] / ref)[nominal] <= 3.0)
    deviated = ratio[variant == "deviated"]
    if len(deviated):
        print(
            f"deviated: the pick below {REFERENCE} in {int((deviated < 1).sum())} of "
            f"{len(deviated)} cells (bar: 7 of 9)"
        )
    return 0


def _bar(label: str, ok: pd.Series) -> None:
    print(f"{label}: {int(ok.sum())} of {len(ok)} cells")


if __name__ == "__main__":
    sys.exit(main())
