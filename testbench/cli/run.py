"""``fxbench run``: a MiL campaign, then its report (the one place that composes the two).

:func:`load_campaign` validates the configuration, its acceptance criteria and its paired
comparisons (``[campaign] compare``) before any cell runs; :func:`main` runs
:func:`testbench.campaign.run_campaign`, then :func:`testbench.report.finish_run` on the run
directory. The campaign and the report know
nothing of each other: the run directory (:mod:`testbench.rundir`) is their only contract.

With ``--baseline BASELINE_RUN`` the run is then compared with a baseline run
(:mod:`testbench.compare`), as ``fxbench compare`` does.

Exit codes: 0 all cells done and every acceptance criterion passed (and, with ``--baseline``, no
value worse than the baseline); 1 a cell, a criterion or a method that is not optional
(``[campaign] optional``) failed, or a value is worse; 2 a user
error (bad configuration, missing FMU, bad run directory); 130 interrupted, 143 terminated
(finished cells are kept: ``fxbench run --resume RUN_DIR`` completes the run).
"""

from __future__ import annotations

import argparse
import contextlib
import os
import signal
import sys
from collections.abc import Iterator
from pathlib import Path

from ..campaign import CampaignConfig, ConfigError, load_config

__all__ = ["configure_parser", "load_campaign", "main"]

EPILOG = """\
The default CONFIG is the paper's campaign (identification on the chassis dynamometer, then the
dynamometer validation run, the J-turn and the variable-speed sine steering, each clean, with 5 %
noise and with 5 % interference, for every method). The run directory (reports/<time>-<config>/)
is printed, and the path of its index.html on the last line.

With --baseline BASELINE_RUN the run is compared with that run directory afterwards (as
'fxbench compare BASELINE_RUN RUN'; files in RUN/compare/); a different configuration is
refused before the first cell.

exit status: 0 all cells done and all criteria passed (and nothing worse than the baseline);
1 a cell, a criterion or a method in a cell failed (a method in [campaign] optional does not
count), or a value is worse than the baseline; 2 user error (also runs
not comparable with the baseline); 130 interrupted (Ctrl-C), 143 terminated (SIGTERM): finished
cells are kept, resume with --resume RUN_DIR.
"""


def configure_parser(parser: argparse.ArgumentParser) -> None:
    """Add the options of ``fxbench run`` to ``parser``."""
    parser.formatter_class = argparse.RawDescriptionHelpFormatter
    parser.epilog = EPILOG
    parser.add_argument(
        "config",
        nargs="?",
        metavar="CONFIG",
        default=None,
        help="campaign TOML file (default: the built-in paper campaign)",
    )
    parser.add_argument(
        "--quick",
        action="store_true",
        help="every manoeuvre, case and plant variant, shorter runs and 2 repeats (about a minute)",
    )
    parser.add_argument(
        "--jobs",
        "-j",
        type=int,
        default=None,
        metavar="N",
        help=f"parallel worker processes (default: the machine's cores, {os.cpu_count()}); "
        "each contains a crash of an FMU's native code to its cell",
    )
    parser.add_argument(
        "--scheduler",
        metavar="ADDRESS",
        default=None,
        help="submit the cells to a dask.distributed scheduler, e.g. tcp://host:8786",
    )
    parser.add_argument(
        "--resume", metavar="RUN_DIR", default=None, help="complete an interrupted run (keeps its finished cells)"
    )
    parser.add_argument(
        "--reports-dir",
        metavar="DIR",
        default="reports",
        help="where new run directories are created (default: reports/)",
    )
    parser.add_argument("--no-progress", action="store_true", help="no progress bars")
    parser.add_argument(
        "--baseline",
        metavar="BASELINE_RUN",
        default=None,
        help="then compare the run with this baseline run directory, as "
        "'fxbench compare' (exit 1 when a value is worse)",
    )
    from .compare import add_comparison_options

    add_comparison_options(parser)


def _error(msg: str) -> int:
    print(f"fxbench run: error: {msg}", file=sys.stderr)
    return 2


def _cell_error(run_dir: Path, cell_id: str, width: int = 300) -> str:
    """The error of a failed cell from its ``status.json``, on one line (at most ``width`` characters)."""
    import json

    path = run_dir / "cells" / cell_id / "status.json"
    try:
        status = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        return "no status.json (the cell did not finish)"
    except (OSError, ValueError) as exc:
        return f"status.json unreadable ({exc})"
    error = status.get("error") if isinstance(status, dict) else None
    if not error:
        return f"state {status.get('state')!r}, no error message" if isinstance(status, dict) else "no error message"
    line = " | ".join(part.strip() for part in str(error).splitlines() if part.strip())
    return line if len(line) <= width else line[: width - 3] + "..."


def load_campaign(path: str | os.PathLike[str] | None, quick: bool = False) -> CampaignConfig:
    """:func:`testbench.campaign.load_config`, and the syntax of its ``[[criteria]]`` checked,
    so that a malformed criterion stops the run before its first cell.

    Raises
    ------
    ConfigError
        The configuration or one of its criteria is invalid (every problem listed).
    """
    from ..report import CriteriaError, parse_criteria
    from ..report.statistics import StatisticsError, parse_pairs

    cfg = load_config(None if path is None else Path(path), quick=quick)
    try:
        criteria = parse_criteria(cfg.raw.get("criteria"), source=str(cfg.source))
        pairs = parse_pairs(cfg.raw.get("campaign", {}).get("compare"), source=str(cfg.source))
    except (CriteriaError, StatisticsError) as exc:
        raise ConfigError(str(exc)) from None
    given = cfg.raw.get("campaign", {}).get("compare") or []
    unknown = sorted({m for pair in pairs if list(pair) in given for m in pair} - set(cfg.methods))
    if unknown:
        raise ConfigError(
            f"{cfg.source} [campaign].compare: method(s) {unknown} not in this campaign's methods {list(cfg.methods)}"
        )
    problems = _criteria_names(criteria, cfg)
    if problems:
        raise ConfigError("invalid configuration:\n  " + "\n  ".join(problems))
    return cfg


def _criteria_names(criteria: list, cfg: CampaignConfig) -> list[str]:
    """Criteria that name a method, manoeuvre or case the campaign does not have (they could
    only fail, after every cell ran)."""
    names = {
        "method": list(cfg.all_methods),
        "manoeuvre": [cfg.identification.name] + [s.name for s in (*cfg.manoeuvres, *cfg.tracking)],
        "case": [c.name for c in cfg.cases],
    }
    out = []
    for c in criteria:
        for key, valid in names.items():
            out += [
                f"{cfg.source}: criteria[{c.index}] {key} {name!r} is not in this campaign; its {key}s: {valid}"
                for name in getattr(c, key)
                if name != "*" and name not in valid
            ]
        if c.better_than is not None and c.better_than not in names["method"]:
            out.append(
                f"{cfg.source}: criteria[{c.index}] better_than {c.better_than!r} is not in "
                f"this campaign; its methods: {names['method']}"
            )
    return out


class _Terminated(list):
    """Truthy once SIGTERM arrived (the handler appends to it)."""


@contextlib.contextmanager
def _terminate_as_interrupt() -> Iterator[_Terminated]:
    """While the cells run, SIGTERM (a CI job cancelled or timed out, ``kill``) stops the run
    as Ctrl-C does: workers stopped, finished cells kept, tables and metadata written, exit 143
    with the line to resume (was: the process died with its metadata still "running")."""
    got = _Terminated()

    def handler(signum: int, frame: object) -> None:
        got.append(signum)
        raise KeyboardInterrupt

    try:
        previous = signal.signal(signal.SIGTERM, handler)
    except ValueError:  # not the main thread: leave the signal alone
        yield got
        return
    try:
        yield got
    finally:
        signal.signal(signal.SIGTERM, previous)


def main(args: argparse.Namespace) -> int:
    """Run ``fxbench run`` with parsed ``args``; returns the exit status."""
    from ..campaign import CampaignError, CampaignInterrupted, run_campaign
    from ..campaign.executors import ExecutorError
    from ..report import CriteriaError, finish_run
    from ..report.failures import failed_keys
    from ..rundir import RunDirError, read_json
    from .report import exit_code, print_outcome, summary_lines

    if args.jobs is not None and args.jobs < 1:
        return _error(f"--jobs must be >= 1, got {args.jobs}")
    terminated = _Terminated()
    try:
        if args.resume:
            run_dir_in = Path(args.resume)
            if not (run_dir_in / "config.toml").is_file():
                return _error(f"--resume {args.resume}: not a run directory (no config.toml)")
            if args.config or args.quick:
                return _error(
                    "--resume takes the configuration of the run directory; do not give CONFIG or --quick with it"
                )
            cfg = load_campaign(run_dir_in / "config.toml")
        else:
            cfg = load_campaign(args.config, quick=args.quick)
        if args.baseline:
            _check_baseline(args.baseline, cfg.raw, args.ignore_config)
        with _terminate_as_interrupt() as terminated:
            run_dir = run_campaign(
                cfg,
                reports_dir=Path(args.reports_dir),
                jobs=args.jobs,
                scheduler=args.scheduler,
                resume=args.resume,
                progress=not args.no_progress,
            )
        meta = read_json(run_dir / "metadata.json")
    except (ConfigError, CampaignError, ExecutorError, RunDirError) as exc:
        return _error(str(exc))
    except CampaignInterrupted as exc:
        how = "terminated (SIGTERM)" if terminated else "interrupted"
        print(f"fxbench run: {how}; finished cells are kept in {exc.run_dir}", file=sys.stderr)
        print(f"resume with: fxbench run --resume {exc.run_dir}", file=sys.stderr)
        print(exc.run_dir)
        return 143 if terminated else 130
    failed_cells = [c for c, s in meta.get("cells", {}).items() if s != "done"]
    try:
        outcome = finish_run(run_dir)
    except (RunDirError, CriteriaError) as exc:
        outcome = None
        report_error = exc
    if outcome is not None and outcome.statistics is not None:
        for line in summary_lines(outcome.statistics, failed_keys(outcome.method_failures), outcome.pick):
            print(line)
    _print_picks(meta)
    if failed_cells:
        print(
            f"{len(failed_cells)} cell(s) failed: {', '.join(failed_cells)} (see cells/<id>/status.json)",
            file=sys.stderr,
        )
        for cid in failed_cells:
            print(f"  {cid}: {_cell_error(run_dir, cid)}", file=sys.stderr)
    print(f"run directory: {run_dir}")
    if outcome is None:
        print(f"fxbench run: error: the report could not be built: {report_error}", file=sys.stderr)
        print(run_dir)
        return 1
    print_outcome(outcome)  # failed criteria and cells, then index.html on the last line
    code = exit_code(outcome)
    if args.baseline:
        from .compare import run_comparison

        compared = run_comparison(args.baseline, run_dir, args, "fxbench run")
        code = compared if compared == 2 else max(code, compared)
    return code


def _print_picks(meta: dict) -> None:
    """The testbench's pick per case (testbench.report.tuning.pick_lines)."""
    from ..report.tuning import pick_lines

    for line in pick_lines(meta):
        print(line)


def _check_baseline(baseline: str, config: dict, ignore: list[str]) -> None:
    """Refuse a ``--baseline`` whose configuration differs before any cell runs (the plants
    and seeds are checked after the run, by the comparison)."""
    from ..compare import config_differences
    from ..rundir import load_run

    base = load_run(baseline)
    diffs = config_differences(base.config, config, ignore)
    if diffs:
        raise ConfigError(
            f"--baseline {baseline}: not comparable: "
            + "; ".join(msg for _, msg in diffs)
            + " (to accept: "
            + " ".join(f"--ignore-config {k}" for k, _ in diffs)
            + ")"
        )
