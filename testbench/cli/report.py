"""``fxbench report RUN_DIR``: (re)build the report and verdicts of a run directory."""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Collection
from typing import TextIO

from ..report.criteria import CriteriaError
from ..report.failures import failed_keys, failure_lines
from ..report.finish import RunOutcome, finish_run
from ..report.intervals import NO_VERDICT
from ..report.leaderboard import ERROR_METRIC, Pick, leaderboard, ratio_to_best
from ..report.statistics import RunStatistics
from ..rundir import RunDirError


def configure_parser(parser: argparse.ArgumentParser) -> None:
    """Add the arguments of ``fxbench report``."""
    parser.add_argument(
        "run_dir", metavar="RUN_DIR", help="run directory written by 'fxbench run' (reports/<time>-<config>)"
    )
    parser.epilog = (
        "Exit status: 0 when every acceptance criterion passed and every cell "
        "completed, 1 when a criterion, a cell or a method in a cell failed (unless "
        "the method is in [campaign].optional) or cells are missing (an "
        "unfinished run), 2 for a usage error (missing or damaged run directory, "
        "malformed criteria)."
    )


def summary_lines(
    stats: RunStatistics, failed: Collection[tuple[str, str, str, str]] = (), pick: Pick | None = None
) -> list[str]:
    """The validation cells for the console (mean error, mean over the wheels): per compared
    pair (CFF-SIR / C-SIR first) both means, with repeats their 95 % intervals, the paired
    ratio and the verdict from its interval (none with one repeat: one number is not a
    verdict); without any pair, every method's mean error per cell. A method of ``failed``
    ((manoeuvre, case, variant, method): it failed in a cell of that key) without a finite
    mean reads "failed", not "n/a". Then the leaderboard of every case
    (:func:`leaderboard_lines`; ``pick``: case -> method marked there)."""
    return _pair_lines(stats, failed) + leaderboard_lines(stats, failed, pick)


def leaderboard_lines(
    stats: RunStatistics, failed: Collection[tuple[str, str, str, str]] = (), pick: Pick | None = None
) -> list[str]:
    """The leaderboard of every case for the console: every method, ranked by the geometric
    mean over the case's validation cells of its mean absolute error over the cell's lowest
    (:mod:`testbench.report.leaderboard`), the cells it is best in, and per cell its mean error
    with the 95 % interval and its ratio to the best; ``pick`` (case -> method) is marked
    with ``*``. Empty without validation cells."""
    ratios = ratio_to_best(stats, ERROR_METRIC)
    if ratios.empty:
        return []
    board = leaderboard(ratios, pick)
    several = len(stats.variants) > 1
    over = (
        f"mean over wheels and {stats.repeats} repeats with 95 % intervals"
        if stats.repeats > 1
        else "mean over wheels, one repeat: no intervals"
    )

    def num(x: float, digits: int = 4) -> str:
        return f"{x:.{digits}g}" if math.isfinite(x) else "n/a"

    lines = [
        f"leaderboard per case: mean absolute Fx error [N], {over}; x: over the cell's "
        "lowest; ranked by the geometric mean of x over the case's cells"
        + ("; * the pick (best held-out tuning score; of one variant at least)" if pick else "")
        + ":"
    ]
    index = {(r.manoeuvre, r.case, r.variant, r.method): r for r in ratios.itertuples()}
    w_m = max(len(m) for m in board["method"]) + 1
    for case, g in board.groupby("case", sort=False):
        cells = list(dict.fromkeys((r.manoeuvre, r.variant) for r in ratios.itertuples() if r.case == case))
        texts: dict[str, list[str]] = {}
        for r in g.itertuples():
            row = []
            for man, var in cells:
                x = index.get((man, case, var, r.method))
                if x is None:
                    row.append("")
                elif not math.isfinite(x.mean) and (man, case, var, r.method) in failed:
                    row.append("failed")
                else:
                    t = num(x.mean)
                    if math.isfinite(x.ci_high):
                        t += f" [{num(x.ci_low, 3)}, {num(x.ci_high, 3)}]"
                    row.append(t + (f" x{x.ratio:.2f}" if math.isfinite(x.ratio) else " x n/a"))
            texts[r.method] = row
        widths = [
            max([len(f"{m}/{v}" if several else m)] + [len(t[k]) for t in texts.values()])
            for k, (m, v) in enumerate(cells)
        ]
        names = [f"{m}/{v}" if several else m for m, v in cells]
        lines.append(f"  case {case} ({len(cells)} cells)")
        lines.append(
            f"  {'':>3} {'method':<{w_m}} {'x geo.mean':>10} {'best in':>8}  "
            + "  ".join(f"{n:<{w}}" for n, w in zip(names, widths))
        )
        for r in g.itertuples():
            name = r.method + ("*" if r.pick else "")
            gm = (f"{r.gmean_ratio:.3f}" if math.isfinite(r.gmean_ratio) else "n/a") + (
                "" if r.cells == r.cells_total else f" ({r.cells})"
            )
            lines.append(
                f"  {r.rank:>3} {name:<{w_m}} {gm:>10} {f'{r.best_in}/{r.cells_total}':>8}  "
                + "  ".join(f"{t:<{w}}" for t, w in zip(texts[r.method], widths)).rstrip()
            )
    return lines


def _pair_lines(stats: RunStatistics, failed: Collection[tuple[str, str, str, str]] = ()) -> list[str]:
    """:func:`summary_lines` without the leaderboard."""

    def num(x: float) -> str:
        return f"{x:.4g}" if math.isfinite(x) else "n/a"

    def mean(man: str, case: str, variant: str, method: str) -> str:
        row = stats.mean(man, case, variant, method, "mae")
        finite = row is not None and math.isfinite(row["mean"])
        if not finite and (man, case, variant, method) in failed:
            return "failed"
        if row is None:
            return "n/a"
        text = num(row["mean"])
        if not math.isnan(row["ci_high"]):
            text += f" [{num(row['ci_low'])}, {num(row['ci_high'])}]"
        return text

    several = len(stats.variants) > 1
    w_man = max([12, *map(len, stats.summary["manoeuvre"])])
    w_case = max([12, *map(len, stats.summary["case"])])
    w_var = max([8, *map(len, stats.variants)])

    def cell(man: str, case: str, variant: str) -> str:
        return f"  {man:<{w_man}} {case:<{w_case}}" + (f" {variant:<{w_var}}" if several else "")

    over = (
        f"mean over wheels and {stats.repeats} repeats with 95 % intervals" if stats.repeats > 1 else "mean over wheels"
    )
    p = stats.paired
    p = p[(p["wheel"] == "mean") & (p["metric"] == "mae")]
    if p.empty:
        m = stats.summary
        m = m[(m["wheel"] == "mean") & (m["metric"] == "mae")]
        if m.empty:
            return []
        lines = [f"mean absolute Fx error [N], {over}:"]
        for (man, case, variant), g in m.groupby(["manoeuvre", "case", "variant"], sort=False):
            lines.append(
                cell(man, case, variant)
                + "  ".join(f" {meth} {mean(man, case, variant, meth)}" for meth in g["method"])
            )
        return lines
    if stats.repeats > 1:
        head = f"mean absolute Fx error [N], {over}; ratios paired by repeat:"
    else:
        head = (
            f"mean absolute Fx error [N], {over}; one repeat per cell: no interval, so no "
            "verdict (set [campaign] repeats for one):"
        )
    lines = [head]
    for r in p.itertuples():
        ratio = num(r.ratio)
        if not math.isnan(r.ci_high):
            ratio += f" [{num(r.ci_low)}, {num(r.ci_high)}]"
        verdict = "" if r.verdict == NO_VERDICT else f"  {r.method} {r.verdict}"
        lines.append(
            f"{cell(r.manoeuvre, r.case, r.variant)} {r.method} "
            f"{mean(r.manoeuvre, r.case, r.variant, r.method)}  {r.reference} "
            f"{mean(r.manoeuvre, r.case, r.variant, r.reference)}  ratio {ratio}"
            f"{verdict}"
        )
    return lines


def print_outcome(outcome: RunOutcome, stream: TextIO | None = None) -> None:
    """Print the verdict lines of a finished run, the report path last (default: stdout)."""
    stream = stream if stream is not None else sys.stdout
    for check in outcome.checks:
        if not check.passed:
            print(f"criterion {check.status.upper()}: {check.test_name}: {check.message}", file=stream)
    if outcome.checks:
        print(f"criteria: {outcome.passed} passed, {outcome.failed} failed (JUnit: {outcome.junit_xml})", file=stream)
    for cell in outcome.failed_cells:
        print(f"cell FAILED: {cell}", file=stream)
    for line in failure_lines(outcome.method_failures):
        print(line, file=stream)
    required = outcome.required_failures
    if required:
        methods = sorted({f.method for f in required})
        print(
            f"method(s) failed: {', '.join(methods)} in {len({f.cell_id for f in required})} "
            "cell(s): the run fails (declare a method in [campaign].optional to accept its "
            "failures)",
            file=stream,
        )
    nan = outcome.required_nan
    if nan:
        shown = ", ".join(f"{k[4]} in {k[0]}/{k[1]}/{k[2]}/repeat {k[3]}" for k in nan[:3])
        print(
            f"metrics NaN: {len(nan)} method(s) of finished cells with NaN errors and no "
            f"recorded failure ({shown}{', ...' if len(nan) > 3 else ''}): the run fails",
            file=stream,
        )
    if outcome.missing_cells:
        print(incomplete_line(outcome), file=stream)
    print(outcome.index_html, file=stream)


def incomplete_line(outcome: RunOutcome) -> str:
    """One line for a run whose planned cells did not all finish."""
    miss = outcome.missing_cells
    shown = ", ".join(miss[:5]) + (f", ... ({len(miss) - 5} more)" if len(miss) > 5 else "")
    if outcome.running:
        return (
            f"run INCOMPLETE: {len(miss)} of {outcome.planned} cells missing ({shown}); the run "
            f"is still running ({outcome.running}): report it again when it has finished"
        )
    return (
        f"run INCOMPLETE: {len(miss)} of {outcome.planned} cells missing ({shown}); the run "
        f"did not finish: complete it with 'fxbench run --resume {outcome.run_dir}'"
    )


def exit_code(outcome: RunOutcome) -> int:
    """0 when all criteria passed, every planned cell completed and no method that is not
    optional (``[campaign].optional``) failed in a cell or has NaN metrics, else 1."""
    return (
        1
        if (
            outcome.failed
            or outcome.failed_cells
            or outcome.missing_cells
            or outcome.required_failures
            or outcome.required_nan
        )
        else 0
    )


def main(args: argparse.Namespace) -> int:
    """Run ``fxbench report``; returns the exit status."""
    try:
        outcome = finish_run(args.run_dir)
    except (RunDirError, CriteriaError) as exc:
        print(f"fxbench report: error: {exc}", file=sys.stderr)
        return 2
    if outcome.statistics is not None:
        for line in summary_lines(outcome.statistics, failed_keys(outcome.method_failures), outcome.pick):
            print(line)
    print_outcome(outcome)
    return exit_code(outcome)
