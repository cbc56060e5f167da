"""``fxbench compare BASELINE_RUN RUN``: regressions of a run against a baseline run."""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path
from typing import TextIO

from ..compare import (
    COMPARE_DIR,
    DEFAULT_TOLERANCE,
    ComparisonOutcome,
    NotComparableError,
    UnfinishedRunError,
    change_message,
    finish_comparison,
)
from ..report.criteria import METRICS
from ..report.statistics import StatisticsError
from ..rundir import RunDirError

EPILOG = f"""\
Per manoeuvre, case, variant, method and metric (mean over the wheels): the relative change
run / baseline - 1 with its 95 % interval when both runs have repeats, and a verdict: worse,
better, unchanged or not comparable (a cell or method missing on one side). The runs must have
the same configuration (apart from names, descriptions, criteria and the selection of methods,
manoeuvres, cases, variants, repeats), the same plant FMU source hashes, and, unless both have
at least two repeats, the same seeds; otherwise the comparison is refused, naming each
difference. Writes index.html, compare.csv, junit.xml and compare.json to RUN/{COMPARE_DIR}/
(or --output) and prints the path of index.html on the last line.

exit status: 0 no cell worse; 1 a cell worse than the baseline, or a run unfinished (still
running, or planned cells missing); 2 user error (missing or
malformed run directory, runs not comparable, bad option).
"""


def _tolerance(text: str) -> float:
    """A relative tolerance: ``0.02`` or ``2%``."""
    raw = text.strip()
    try:
        value = float(raw[:-1]) / 100.0 if raw.endswith("%") else float(raw)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a relative change such as 0.02 or 2%, got {text!r}") from None
    if not (math.isfinite(value) and value >= 0):
        raise argparse.ArgumentTypeError(f"must be a finite value >= 0, got {text!r}")
    return value


def _metrics(text: str) -> list[str]:
    names = [m.strip() for m in text.split(",") if m.strip()]
    bad = [m for m in names if m not in METRICS]
    if bad or not names:
        raise argparse.ArgumentTypeError(f"unknown metric(s) {bad or [text]}; valid metrics: {', '.join(METRICS)}")
    return names


def add_comparison_options(parser: argparse.ArgumentParser) -> None:
    """The options shared by ``fxbench compare`` and ``fxbench run --baseline``."""
    parser.add_argument(
        "--tolerance",
        type=_tolerance,
        default=DEFAULT_TOLERANCE,
        metavar="REL",
        help="relative change that counts at all, e.g. 0.02 or 2%% "
        f"(default {DEFAULT_TOLERANCE:g} = {100 * DEFAULT_TOLERANCE:g} %%)",
    )
    parser.add_argument(
        "--ignore-config",
        action="append",
        default=[],
        metavar="KEY",
        help="accept a difference of this configuration key (dotted, e.g. "
        "tuning.space.cffsir); repeatable; listed on the page",
    )
    parser.add_argument(
        "--metrics",
        type=_metrics,
        default=None,
        metavar="M1,M2",
        help=f"metrics to compare (default: all of {', '.join(METRICS)})",
    )


def configure_parser(parser: argparse.ArgumentParser) -> None:
    """Add the arguments of ``fxbench compare``."""
    parser.formatter_class = argparse.RawDescriptionHelpFormatter
    parser.epilog = EPILOG
    parser.add_argument("baseline", metavar="BASELINE_RUN", help="the accepted run directory (reports/<time>-<config>)")
    parser.add_argument("run", metavar="RUN", help="the run directory to check")
    add_comparison_options(parser)
    parser.add_argument(
        "--output", metavar="DIR", default=None, help=f"folder for the comparison's files (default RUN/{COMPARE_DIR})"
    )


def print_comparison(outcome: ComparisonOutcome, stream: TextIO | None = None) -> None:
    """Print the regressions, the counts and the page's path (last line)."""
    stream = stream if stream is not None else sys.stdout
    comp = outcome.comparison
    for c in sorted(comp.worse, key=lambda c: -c.change if c.change == c.change else 0.0):
        print(change_message(c), file=stream)
    counts = ", ".join(f"{comp.count(v)} {v}" for v in ("worse", "better", "unchanged", "not comparable"))
    print(
        f"baseline comparison ({comp.mode}, tolerance {100 * comp.tolerance:g} %): {counts} "
        f"(JUnit: {outcome.junit_xml})",
        file=stream,
    )
    print(outcome.index_html, file=stream)


def run_comparison(
    baseline: str | Path, run: str | Path, args: argparse.Namespace, prog: str, out_dir: str | None = None
) -> int:
    """Compare, print, and return the exit status (0, 1 worse, 2 user error)."""
    try:
        outcome = finish_comparison(
            baseline, run, out_dir=out_dir, tolerance=args.tolerance, ignore=args.ignore_config, metrics=args.metrics
        )
    except NotComparableError as exc:
        hint = ""
        if exc.config_keys:
            hint = (
                " (to accept the configuration differences: "
                + " ".join(f"--ignore-config {k}" for k in exc.config_keys)
                + ")"
            )
        print(f"{prog}: error: {Path(run).name} is {exc}{hint}", file=sys.stderr)
        return 2
    except UnfinishedRunError as exc:
        print(f"{prog}: {exc}", file=sys.stderr)
        return 1
    except (RunDirError, StatisticsError, OSError) as exc:
        print(f"{prog}: error: {exc}", file=sys.stderr)
        return 2
    print_comparison(outcome)
    return 1 if outcome.worse else 0


def main(args: argparse.Namespace) -> int:
    """Run ``fxbench compare``; returns the exit status."""
    if args.output is not None:
        out = Path(args.output)
        blocking = next((p for p in (out, *out.parents) if p.exists() and not p.is_dir()), None)
        if blocking is not None:
            print(
                f"fxbench compare: error: --output {args.output}: {blocking} is a file, not a "
                "folder (the comparison writes index.html, compare.csv, junit.xml and "
                "compare.json into a folder)",
                file=sys.stderr,
            )
            return 2
    return run_comparison(args.baseline, args.run, args, "fxbench compare", args.output)
